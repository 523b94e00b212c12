"""Two runs of the same notebook with the same parameters give identical values JSON."""

import json

import pytest

from avi_helpers import reproduce

# The theory notebooks are cheap; the model notebooks are covered by nbval's own run.
NOTEBOOKS = ["01", "02"]


@pytest.mark.parametrize("nb", NOTEBOOKS)
def test_values_are_deterministic(nb, tmp_path):
    runs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        status = reproduce.run([nb], output_dir=out, html=False, progress=False, log=lambda *a: None)
        assert all(v is None for v in status.values()), status
        (path,) = (out / "values").glob("*.json")
        runs.append(json.loads(path.read_text()))
    assert runs[0] == runs[1]
    assert len(runs[0]) >= 5
