"""Tests of the model-updating fit of the engine model to Table 1 (avi_helpers.engine.updating)."""

import numpy as np
import pytest

from avi_helpers.engine import build_engine_model, load_parameters, load_table1, plain
from avi_helpers.engine.updating import (apply_parameters, evaluate, fit, fit_parameters,
                                         load_fit_report, pair_modes, table_groups)


@pytest.fixture(scope="module")
def params():
    return load_parameters()


@pytest.fixture(scope="module")
def report():
    return load_fit_report()


def _target_value(tree, target):
    """The parameter-tree entry a fit target names (its ``path`` and optional ``index``)."""
    node = tree
    for k in target["path"].split("."):
        node = node[k]
    v = node["value"]
    for k in target.get("index", []):
        v = v[k]
    return v


def test_stored_parameters_reproduce_stored_residuals(params, report):
    ev = evaluate(params)
    np.testing.assert_allclose(ev.residual, report["residual"], rtol=1e-6, atol=1e-9)
    assert ev.cost == pytest.approx(report["cost"], rel=1e-6)
    got = [int(ev.pairing[i]) + 1 for i in range(len(ev.pairing))]
    assert got == [m["model_mode"] for m in report["modes"]]


def test_every_fitted_value_inside_its_bounds(params):
    for fp in fit_parameters(params):
        assert fp.fitted is not None, fp.name
        lo, hi = fp.bounds
        assert lo <= fp.fitted <= hi, (fp.name, fp.fitted, fp.bounds)
        # the value in the parameter leaves is the fitted one
        t = fp.targets[0]
        assert _target_value(params, t) == pytest.approx(t["nominal"] * fp.fitted / fp.nominal,
                                                         rel=1e-12)


def test_nominal_start_is_reproducible_from_the_fitted_file(params):
    """apply_parameters at the nominal values restores every nominal target entry."""
    fitp = fit_parameters(params)
    p0 = apply_parameters(params, fitp, [fp.nominal for fp in fitp])
    for fp in fitp:
        for t in fp.targets:
            assert _target_value(p0, t) == pytest.approx(t["nominal"], rel=1e-12)


def test_short_fit_from_perturbed_start_lowers_the_cost(params):
    fitp = fit_parameters(params)
    names = ["RHS_kx", "RHS_ky", "LHS_kz", "B1_kx", "engine_Izz"]
    x = np.array([fp.fitted for fp in fitp])
    rng = np.random.default_rng(3)
    for n in names:
        i = [fp.name for fp in fitp].index(n)
        lo, hi = fitp[i].bounds
        x[i] = np.clip(x[i] * np.exp(rng.choice([-1, 1]) * 0.15), lo, hi)
    res = fit(params, start=x, free=names, max_nfev=6, max_rounds=1)
    assert res.cost < 0.9 * res.cost0
    assert np.all(res.x >= [fp.bounds[0] for fp in fitp]) and np.all(res.x <= [fp.bounds[1] for fp in fitp])
    # the parameters that were not free stay where they started
    fixed = [i for i, fp in enumerate(fitp) if fp.name not in names]
    np.testing.assert_array_equal(res.x[fixed], x[fixed])


def test_residual_is_the_log_frequency_and_damping_error(params):
    """The first 43 residuals are w_f log(f / f_T1) of an independent eigenvalue computation."""
    ev = evaluate(params)
    m = build_engine_model(params)
    s = m.system
    n = s.n
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(s.M, s.K), -np.linalg.solve(s.M, s.C)]])
    lam = np.linalg.eigvals(A)
    table = load_table1()
    groups, _ = table_groups(table)
    w = plain(params["model_updating"]["weights"])
    for i, r in enumerate(table):
        p = ev.poles[ev.pairing[i]]
        j = int(np.argmin(np.abs(lam - p)))
        assert abs(lam[j] - p) < 1e-8 * abs(p)
        f_model = abs(lam[j]) / (2 * np.pi) if r["im_hz"] else abs(lam[j].real) / (2 * np.pi)
        f_table = r["f0_hz"] if r["im_hz"] else abs(r["re_hz"])
        assert ev.residual[ev.parts["freq"]][i] == pytest.approx(
            w["frequency"][groups[i]] * np.log(f_model / f_table), rel=1e-9, abs=1e-12)


def test_pairing_by_rank_within_groups():
    # two groups; inside each the pairing is the frequency rank, whatever the input order
    tf, tg = [10.0, 20.0, 100.0, 200.0], ["E", "E", "SF", "SF"]
    mf, mg = [210.0, 11.0, 90.0, 19.0], ["SF", "E", "SF", "E"]
    assert pair_modes(tf, tg, mf, mg).tolist() == [1, 3, 2, 0]
    # a group of the model short of one mode: the left-over entry takes a left-over pole
    mg2 = ["SF", "E", "SF", "SF"]
    out = pair_modes(tf, tg, [210.0, 11.0, 90.0, 19.0], mg2)
    assert sorted(out.tolist()) == [0, 1, 2, 3] and out[0] == 1


def test_bad_fit_input_is_refused(params):
    with pytest.raises(ValueError, match="unknown free parameters"):
        fit(params, free=["no_such_parameter"], max_nfev=2)
    with pytest.raises(ValueError, match="outside their bounds"):
        fit(params, start=[fp.bounds[1] * 2 for fp in fit_parameters(params)], max_nfev=2)
