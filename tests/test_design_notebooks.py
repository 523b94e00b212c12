"""Notebooks 04 and 05 run to the end on a small model file whose total force has a double
zero at s = 0 (non-paper engine parameters: tests/test_notebook_generality.py).

`quick=True` keeps every code path of the notebooks (searches, Monte Carlo, simulation) and
shrinks their scopes; orders larger than a model allows must be clipped with a printed note.
"""

import json

import numpy as np
import pytest

from avi_helpers.model_io import save_model
from avi_helpers.paths import REPO_ROOT

import papermill as pm

NB = REPO_ROOT / "notebooks"


def _run(tmp_path, name, **params):
    out_dir = tmp_path / "out"
    params = dict(params, output_dir=str(out_dir), quick=True)
    out_nb = tmp_path / f"{name}.ipynb"
    pm.execute_notebook(str(NB / f"{name}.ipynb"), str(out_nb), parameters=params, kernel_name="python3",
                        cwd=str(REPO_ROOT), progress_bar=False)
    nb = json.loads(out_nb.read_text())
    text = "".join("".join(o.get("text", "")) for c in nb["cells"] if c["cell_type"] == "code"
                   for o in c.get("outputs", []) if o.get("name") == "stdout")
    vals = json.loads((out_dir / "values" / f"{name}.json").read_text())
    return text, vals


@pytest.fixture(scope="module")
def chain_file(tmp_path_factory):
    """A 3-DOF chain: a machine held by the active stage alone (so the total force has a double
    zero at s = 0), a receiver mass and a grounded mass."""
    q = np.array([1.0, -1.0, 0.0])
    k, c = 4e4, 250.0
    Ks = np.array([[0.0, 0, 0], [0, 1e6, -1e6], [0, -1e6, 3e6]])
    path = tmp_path_factory.mktemp("model") / "chain3.npz"
    save_model(path, np.diag([40.0, 10.0, 20.0]), k * np.outer(q, q) + Ks, q, [0.0, 1.0, 0.0], k, c,
               C=c * np.outer(q, q) + 2e-4 * Ks, name="three-mass chain")
    return path


def test_04_on_a_small_model_file(tmp_path, chain_file):
    text, vals = _run(tmp_path, "04_controller_design", model_path=str(chain_file))
    v = vals["values"]
    assert "clipped to 6" in text                               # design_model_order 8 > 6 states
    assert v["design_model_order"]["reproduced"] == 6
    assert "no relative-error reduction" in text                # zeros at s = 0: BST refused, said so
    assert vals["verdicts"] == {}                               # no judgement on the paper for a model file
    assert v["spec40_search_scope"]["reproduced"].startswith("quick")
    assert all(e["paper"] is None for e in v.values())


def test_05_on_a_small_model_file(tmp_path, chain_file):
    text, vals = _run(tmp_path, "05_robustness", model_path=str(chain_file))
    assert "clipped to 6" in text
    assert "skipped: this study needs the engine model" in text
    v = vals["values"]
    assert v["delta_stable_bst"]["reproduced"] is False          # zeros of G at s = 0: Delta not stable
    assert abs(v["tf_attenuation_db"]["reproduced"] - v["tf_attenuation_pred_db"]["reproduced"]) < 0.5
