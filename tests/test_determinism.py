"""Two runs of the same notebook with the same parameters give identical values JSON."""

import json

import pytest

from avi_helpers import reproduce

# (notebook, parameters): the model notebooks run once more here than under nbval, so the
# robustness notebook uses its `quick` setting (the same code on fewer Monte Carlo plants).
CASES = [("01", {}), ("02", {}), ("03", {}), ("05", {"quick": True}),
         ("03", {"model_path": "data/examples/plate_isolator.npz"})]


@pytest.mark.parametrize("nb, params", CASES, ids=[f"{n}-{'-'.join(p) or 'default'}" for n, p in CASES])
def test_values_are_deterministic(nb, params, tmp_path):
    runs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        status = reproduce.run([nb], params=params, output_dir=out, html=False, progress=False,
                               log=lambda *a: None)
        assert all(v is None for v in status.values()), status
        (path,) = (out / "values").glob("*.json")
        runs.append(json.loads(path.read_text()))
    assert runs[0] == runs[1]
    assert len(runs[0]["values"]) >= 5
