"""Notebooks 03-05 run to their end away from the paper's configuration.

Each notebook runs with three parameter sets that are not the paper's (engine model) and on a
small model file: notebook 03 on the 3-DOF chain and the plate isolator (reduced to 30 modes)
of ``data/examples`` and on a 2-DOF isolator,
notebooks 04 and 05 on a 3-DOF chain whose total force has a double zero at s = 0 (both written
here), with cheap settings (``quick=True`` where the notebook offers it, coarse frequency grids). Each run
must finish; the runner must label it as not the paper's configuration and set no paper number
beside ours; and the values it saved must satisfy a property that could fail: error bounds
(eqs. (33), (38)), the bracket of the gamma iteration, probabilities in [0, 1], the simulated
attenuation against the one predicted from the frequency responses.

Cost: 14 notebook runs, about 1.5 minutes of CPU; they cover the runs of the former
``test_notebook03_small_model.py`` and ``test_design_notebooks.py``.
"""

import json

import numpy as np
import pytest

from avi_helpers import reproduce
from avi_helpers.model_io import save_model
from avi_helpers.structures import CHAIN_FILE, EXAMPLE_FILE
from avi_helpers.values import comparison_rows

CHEAP_03 = dict(n_freq=800, sweep_y=[-0.14, 0.14], sweep_c=[300.0], damping_factors=[1.5])
CHEAP_05 = dict(quick=True, n_freq=1500, mc_n_band=60, mc_n_wide=120, sweep_duration=0.5)


@pytest.fixture(scope="module")
def two_dof_file(tmp_path_factory):
    """A 2-DOF isolator: a 25 kg machine on the active stage (3e4 N/m, 120 N s/m) above a
    6 kg receiver on a stiff, lightly damped mount to the ground (2.5e6 N/m, 1 % damping);
    the accelerometer on the receiver."""
    q = np.array([1.0, -1.0])
    k, c = 3.0e4, 120.0
    Kg = np.array([[0.0, 0.0], [0.0, 2.5e6]])
    path = tmp_path_factory.mktemp("model") / "isolator2.npz"
    save_model(path, np.diag([25.0, 6.0]), k * np.outer(q, q) + Kg, q, [0.0, 1.0], k, c,
               C=c * np.outer(q, q) + 2 * 0.01 / (2 * np.pi * 103.0) * Kg, name="2-DOF isolator")
    return path


@pytest.fixture(scope="module")
def double_zero_chain(tmp_path_factory):
    """A 3-DOF chain: a machine held by the active stage alone (so the total force has a double
    zero at s = 0), a receiver mass and a grounded mass."""
    q = np.array([1.0, -1.0, 0.0])
    k, c = 4e4, 250.0
    Ks = np.array([[0.0, 0, 0], [0, 1e6, -1e6], [0, -1e6, 3e6]])
    path = tmp_path_factory.mktemp("model") / "chain3.npz"
    save_model(path, np.diag([40.0, 10.0, 20.0]), k * np.outer(q, q) + Ks, q, [0.0, 1.0, 0.0], k, c,
               C=c * np.outer(q, q) + 2e-4 * Ks, name="three-mass chain")
    return path


def _run(tmp_path, nb, params):
    out = tmp_path / "out"
    status = reproduce.run([nb], params=params, output_dir=out, html=False, progress=False,
                           log=lambda *a: None)
    (stem, err), = status.items()
    assert err is None, f"{stem} failed with {params}: {err}"
    data = json.loads((out / "values" / f"{stem}.json").read_text())
    # the runner labels the run, and the comparison sets no paper number beside ours
    assert data["provenance"]["configuration"] != "paper"
    rows = comparison_rows(out / "values", run_id=data["provenance"]["run_id"])
    assert rows and all(r["paper"] is None for r in rows)
    text = "".join(
        "".join(o.get("text", "")) for c in json.loads(
            (out / "notebooks" / f"{stem}.ipynb").read_text())["cells"]
        if c["cell_type"] == "code" for o in c.get("outputs", []) if o.get("name") == "stdout")
    return data, {k: v["reproduced"] for k, v in data["values"].items()}, text


def _model_file_checks(data):
    # a model file carries no paper numbers and no verdicts on the paper
    assert all(v["paper"] is None for v in data["values"].values())
    assert data["verdicts"] == {}


# --- notebook 03 -----------------------------------------------------------------------------

NB03_ENGINE = {
    "flex12-order6": dict(n_flex=12, n_reduced=6, n_candidates=8),
    "soft-mounts": dict(sweep_c=[150.0], damping_factors=[0.5], much_smaller=5.0,
                        band=[30.0, 600.0]),
    "order10": dict(n_reduced=10, n_candidates=12, much_smaller=20.0, f_max=2000.0),
}


def _check_03(v):
    # eq. (38): the modal truncation error below the modal-sum bound; eq. (33) for BT
    assert 0 < v["err_modal_hinf"] <= v["modal_sum_bound"] * (1 + 1e-8)
    assert 0 < v["err_bt8_hinf"] <= v["bt_bound"] * (1 + 1e-6)
    assert v["n_reduced_used"] <= 2 * v["n_states_full"]


@pytest.mark.parametrize("params", NB03_ENGINE.values(), ids=NB03_ENGINE.keys())
def test_03_engine_non_paper_parameters(tmp_path, params):
    data, v, _ = _run(tmp_path, "03", dict(CHEAP_03, **params))
    assert v["n_reduced_used"] == params.get("n_reduced", 8)
    assert v["much_smaller"] == params.get("much_smaller", 10.0)
    _check_03(v)


@pytest.mark.parametrize("which", ["chain3", "isolator2"])
def test_03_on_small_model_files(tmp_path, which, two_dof_file):
    path = CHAIN_FILE if which == "chain3" else two_dof_file
    data, v, text = _run(tmp_path, "03", dict(CHEAP_03, model_path=str(path)))
    _model_file_checks(data)
    n_dof = 3 if which == "chain3" else 2
    # the paper's order 8 cannot be kept: clipped, with a note, below the full order
    assert v["n_reduced_used"] < 2 * n_dof and "not possible" in data["values"]["n_reduced_used"]["note"]
    assert 0 < v["err_modal_hinf"] <= v["modal_sum_bound"] * (1 + 1e-8)


def test_03_on_the_example_plate_file_reduced_by_the_loader(tmp_path):
    data, v, _ = _run(tmp_path, "03", dict(CHEAP_03, model_path=str(EXAMPLE_FILE), n_modes=30))
    _model_file_checks(data)
    assert "269 DOFs reduced to 30 modes" in data["values"]["model"]["note"]
    assert v["n_reduced_used"] == 8                 # the paper's order fits in 60 states
    _check_03(v)


# --- notebook 04 -----------------------------------------------------------------------------

NB04_ENGINE = {
    "bst6-ctrl10": dict(design_model_order=6, controller_order=10, v_zeta_factor=3.0,
                        gamma_factor=1.1),
    "bst10-ctrl14": dict(design_model_order=10, controller_order=14, v_zeta_factor=1.5,
                         gamma_rtol=1e-2),
    "bst8-ctrl8": dict(design_model_order=8, controller_order=8, gamma_factor=1.02,
                       n_freq=2000),
}


def _check_04(v, params):
    # the gamma iteration brackets the optimum; the design gamma is gamma_factor above it;
    # the controller designed at that gamma achieves no more than it on the design model
    assert v["gamma_lower"] <= v["gamma_opt"] * (1 + 1e-9)
    assert v["gamma"] == pytest.approx(params.get("gamma_factor", 1.05) * v["gamma_opt"], rel=1e-9)
    assert v["gamma_achieved"] <= v["gamma"] * (1 + 1e-6)


@pytest.mark.parametrize("params", NB04_ENGINE.values(), ids=NB04_ENGINE.keys())
def test_04_engine_non_paper_parameters(tmp_path, params):
    data, v, _ = _run(tmp_path, "04", dict(params, quick=True))
    assert v["design_model_order"] == params["design_model_order"]
    assert v["controller_order_reduced"] == params["controller_order"]
    assert v["design_model_min_phase"] is True          # BST of a minimum-phase model
    assert str(params["controller_order"]) in v["spec40_search_scope"]   # always among the orders searched
    assert "eq42_an_sign" in data["verdicts"]           # the engine model: the paper's claims are judged
    _check_04(v, params)


def test_04_on_a_chain_with_a_double_zero(tmp_path, double_zero_chain):
    data, v, text = _run(tmp_path, "04", dict(quick=True, model_path=str(double_zero_chain)))
    _model_file_checks(data)
    assert "clipped to 6" in text                           # order 8 > the model's 6 states
    assert v["design_model_order"] == 6
    assert "no relative-error reduction" in text            # zeros at s = 0: BST refused, said so
    assert v["spec40_search_scope"].startswith("quick")
    _check_04(v, {})


# --- notebook 05 -----------------------------------------------------------------------------

NB05_ENGINE = {
    "bst10-ctrl14": dict(design_model_order=10, controller_order=14, mc_n=12, mc_spread=0.1,
                         v_zeta_factor=1.5),
    "bst6-ctrl10": dict(design_model_order=6, controller_order=10, mc_n=8, n_freq=2000, seed=7),
    "wide-spread": dict(mc_n=10, mc_spread=0.35, sweep_f_start=40.0, sweep_f_end=180.0,
                        sweep_exponent=1.0),
}


def _check_05(v, params, engine=True):
    if engine:        # the Monte Carlo perturbs the engine model's parameters
        assert v["mc_n"] == params.get("mc_n", 40)
        for k in ("mc_stable_frac_with_v_full", "mc_stable_frac_without_v_full"):
            assert 0.0 <= v[k] <= 1.0
    assert v["delta_max_pct"] >= 0
    # the simulated run-up against the attenuation predicted from the frequency responses
    assert abs(v["tf_attenuation_db"] - v["tf_attenuation_pred_db"]) < 0.5


@pytest.mark.parametrize("params", NB05_ENGINE.values(), ids=NB05_ENGINE.keys())
def test_05_engine_non_paper_parameters(tmp_path, params):
    data, v, _ = _run(tmp_path, "05", dict(CHEAP_05, **params))
    assert isinstance(v["accel_rigid_stabilises"], bool)
    assert v["accel_search_scope"].startswith("quick")
    _check_05(v, params)


def test_05_on_a_chain_with_a_double_zero(tmp_path, double_zero_chain):
    data, v, text = _run(tmp_path, "05", dict(CHEAP_05, model_path=str(double_zero_chain)))
    _model_file_checks(data)
    assert "clipped to 6" in text
    assert "skipped: this study needs the engine model" in text
    assert v["delta_stable_bst"] is False                   # zeros of G at s = 0: Delta not stable
    _check_05(v, {}, engine=False)
