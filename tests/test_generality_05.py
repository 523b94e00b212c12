"""Notebook 05 runs to its end away from the paper's configuration: three engine parameter
sets that are not the paper's (orders, Monte Carlo size, spread (down to +-2 %) and seed,
run-up) and a 3-DOF chain whose total force has a double zero at s = 0, with cheap settings.
Each run must give Monte Carlo fractions in [0, 1] and a simulated run-up within 0.5 dB of the
attenuation predicted from the frequency responses (see ``generality.py`` for what every run must pass)."""

import pytest

from generality import CHEAP_05, model_file_checks, run_notebook, write_double_zero_chain

pytestmark = pytest.mark.notebook_runs          # scheduled first: the longest work


@pytest.fixture(scope="module")
def double_zero_chain(tmp_path_factory):
    return write_double_zero_chain(tmp_path_factory.mktemp("model"))


NB05_ENGINE = {
    "bst10-ctrl14": dict(design_model_order=10, controller_order=14, mc_n=12, mc_spread=0.1,
                         v_zeta_factor=1.5),
    "bst6-ctrl10": dict(design_model_order=6, controller_order=10, mc_n=8, mc_spread=0.02, n_freq=2000, seed=7),
    "wide-spread": dict(mc_n=10, mc_spread=0.35, sweep_f_start=40.0, sweep_f_end=180.0,
                        sweep_exponent=1.0, sweep_duration=0.3),        # shorter than two default fades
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
    data, v, _ = run_notebook(tmp_path, "05", dict(CHEAP_05, **params))
    assert isinstance(v["accel_rigid_stabilises"], bool)
    assert v["accel_search_scope"].startswith("quick")
    _check_05(v, params)


def test_05_on_a_chain_with_a_double_zero(tmp_path, double_zero_chain):
    data, v, text = run_notebook(tmp_path, "05", dict(CHEAP_05, model_path=str(double_zero_chain)))
    model_file_checks(data)
    assert "clipped to 6" in text
    assert "skipped: this study needs the engine model" in text
    assert v["delta_stable_bst"] is False                   # zeros of G at s = 0: Delta not stable
    _check_05(v, {}, engine=False)
