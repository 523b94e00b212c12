"""Notebook 03 runs to its end on a small model file and with non-paper parameter values."""

import json

import numpy as np

from avi_helpers import reproduce
from avi_helpers.model_io import save_model


def _chain(path):
    """A 3-mass chain on a passive stage (machine - stage - two receiver masses - ground)."""
    m = np.array([20.0, 5.0, 8.0])
    k_stage, k2, k3 = 4.0e4, 3.0e5, 6.0e5
    K = np.array([[k_stage, -k_stage, 0.0],
                  [-k_stage, k_stage + k2, -k2],
                  [0.0, -k2, k2 + k3]])
    q = np.array([1.0, -1.0, 0.0])          # the actuator acts across the stage
    v = np.array([0.0, 1.0, 0.0])           # acceleration of the receiver's first mass
    save_model(path, np.diag(m), K, q, v, k_stage, 150.0, zeta=0.02, name="3-mass chain")


def test_notebook03_runs_on_a_3_mass_chain_with_clipped_orders(tmp_path):
    model = tmp_path / "chain3.npz"
    _chain(model)
    params = {"model_path": str(model), "n_reduced": 12, "n_candidates": 20, "much_smaller": 4.0}
    status = reproduce.run(["03"], params=params, output_dir=tmp_path / "out", html=False,
                           progress=False, log=lambda *a: None)
    assert status == {"03_engine_model": None}, status
    vals = json.loads((tmp_path / "out" / "values" / "03_engine_model.json").read_text())
    v = vals["values"]
    # 3 complex modes, 6 states: the largest order a subset leaving a mode out can have is 4
    assert v["n_reduced_used"]["reproduced"] == 4
    assert "not possible" in v["n_reduced_used"]["note"]
    assert v["much_smaller"]["reproduced"] == 4.0
    # a model file carries no paper numbers and no verdicts on the paper
    assert all(x["paper"] is None for x in v.values())
    assert vals["verdicts"] == {}
    # the errors are finite numbers of the chain, within their bounds
    e, b = v["err_modal_hinf"]["reproduced"], v["modal_sum_bound"]["reproduced"]
    assert 0 < e <= b * (1 + 1e-8)
