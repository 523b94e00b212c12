"""Two runs of the same notebook with the same parameters give identical values and verdicts.

The default run is shared with the baseline test; the cheap notebooks run once more here and
must agree with it to the last digit (the baseline compares every notebook within tolerance).
A model-file run is checked the same way.
"""

import json

import pytest

from avi_helpers import reproduce


def _values(out, stem):
    data = json.loads((out / "values" / f"{stem}.json").read_text())
    return data["values"], data["verdicts"]


def _run(nb, params, out):
    status = reproduce.run([nb], params=params, output_dir=out, html=False, progress=False,
                           log=lambda *a: None)
    assert all(v is None for v in status.values()), status
    (path,) = (out / "values").glob("*.json")
    return path.stem


@pytest.mark.parametrize("nb", ["01", "02", "03"])
def test_rerun_gives_identical_values(nb, default_run, tmp_path):
    stem = _run(nb, {}, tmp_path)
    again = _values(tmp_path, stem)
    assert again == _values(default_run, stem)
    assert len(again[0]) >= 5


def test_model_file_run_is_deterministic(tmp_path):
    params = {"model_path": "data/examples/plate_isolator.npz"}
    a = _run("03", params, tmp_path / "a")
    b = _run("03", params, tmp_path / "b")
    assert _values(tmp_path / "a", a) == _values(tmp_path / "b", b)
