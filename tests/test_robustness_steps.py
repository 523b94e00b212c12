"""Notebook 05's step functions on small systems, each against a computation of its own: the
largest Delta of eq. (43) including DC, eq. (47)'s in-band numbers, the verdict on V read from
study 1's summaries and the line of computing times."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from avi_helpers.lti import freqresp, series, state_space
from avi_helpers.report import robustness_steps as rs
from avi_helpers.report import robustness_studies as studies
from avi_helpers.report.section import Section
from avi_helpers.report.values import ValueBook
from avi_helpers.report.workflow import DesignParams
from avi_helpers.subjects.examples import two_dof_ss


def _first_order(b, a, k=1.0):
    """``k (s + b) / (s + a)`` as a state-space system."""
    return state_space([[-a]], [[1.0]], [[k * (b - a)]], [[k]])


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _recorded(values, key):
    return values.values[key]["reproduced"]


def test_delta_of_eq43_takes_its_largest_error_at_dc():
    # G0 = G (s + 1)/(s + 2): Delta = -1/(s + 2), largest at DC (0.5), below it on any grid;
    # with G_bt = G0 (s + 2)/(s + 1): Delta_bt = 1/(s + 1), 1 at DC
    G0 = two_dof_ss(1.0, 0.1, 1.0, 1.0, 0.0315, 10.0)
    G = series(G0, _first_order(2.0, 1.0))
    G_bt = series(G0, _first_order(1.0, 2.0))
    design = Section(
        G0=G0,
        G=G,
        G_bt=G_bt,
        G_rigid=None,
        dm_name="BST",
        paper_config=False,
        spec_all={"evaluation": {"f_min_hz": 0.05, "f_max_hz": 5.0}},
        params=DesignParams(n_freq=300),
    )
    values = ValueBook("05_robustness", compare=False)
    sec = rs.delta_of_eq43(values, design, dc_f_min_hz=1e-3)
    assert _recorded(values, "delta_max_pct") == pytest.approx(50.0, rel=1e-9)
    assert _recorded(values, "delta_max_freq_hz") == 0
    assert _recorded(values, "delta_classical_bt_max_pct") == pytest.approx(100.0, rel=1e-9)
    s = 2j * np.pi * sec["f"]
    np.testing.assert_allclose(sec["delta"], -1 / (s + 2), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(sec["delta_bt"], 1 / (s + 1), rtol=1e-8, atol=1e-12)
    assert sec["f_dc"].min() == pytest.approx(1e-3) and sec["f"].min() == pytest.approx(0.05)
    assert "= 50.0 % at DC" in " ".join(repr(sec).split())
    assert "paper:" not in repr(sec)  # not the paper's configuration: no paper number beside
    assert values.verdicts == {}  # no rigid-subframe model: no verdict on the paper's


def test_eq47_numbers_are_those_of_the_two_loops():
    G0 = two_dof_ss(1.0, 0.1, 1.0, 1.0, 0.0315, 10.0)
    G = two_dof_ss(1.0, 0.1, 1.0, 1.0, 0.0315, 11.0)
    F = state_space([[-50.0]], [[50.0]], [[0.05]], [[0.0]])  # 0.05 / (s / 50 + 1): a stable loop
    spec = {"band_hz": [0.3, 0.8], "outband_hz": [0.1, 2.0], "sf_low_f_hz": 0.1, "s_band_db": -20}
    f = np.geomspace(0.02, 5.0, 2000)
    w = 2 * np.pi * f
    g0, g, fr = freqresp(G0, w), freqresp(G, w), freqresp(F, w)
    t = g * fr / (1 + g * fr)
    design = Section(G0=G0, G=G, F=F, spec=spec, band=spec["band_hz"], engine=False)
    eq43 = Section(f=f, w=w, delta=g0 / g - 1)
    eq44 = Section(rs={"t": t, "delta_t_norm": None})
    values = ValueBook("05_robustness", compare=False)
    sec = rs.eq47_degradation(values, design, eq43, eq44)
    s0, s = 1 / (1 + g0 * fr), 1 / (1 + g * fr)
    np.testing.assert_allclose(sec["S0"], s0, rtol=1e-10)
    inb = (f >= 0.3) & (f <= 0.8)
    dz = 100 * np.abs(s0[inb] / s[inb] - 1).max()
    assert dz > 1  # the two loops differ in the band: the check below sees a wrong loop
    assert _recorded(values, "dz_band_max_pct") == pytest.approx(dz, rel=1e-8)
    deg = np.abs(20 * np.log10(np.abs(s0[inb] / s[inb]))).max()
    assert _recorded(values, "s0_vs_s_band_max_db") == pytest.approx(deg, rel=1e-8)
    assert "0.3-0.8 Hz" in values.values["dz_band_max_pct"]["note"]
    assert sec["figure"] is not None


def _summary(share_band, peak_p95):
    return {
        "share_band": share_band,
        "share_40": 0.0,
        "s_peak_db_p95": peak_p95,
        "stable_share": 1.0,
    }


@pytest.mark.parametrize(
    "without_v, status",
    [
        ((0.5, 12.0), "agrees on our model"),  # V better on both measures in both families
        ((0.5, 9.0), "differs on our model"),  # a lower peak without V in one family
    ],
)
def test_v_verdict_needs_v_better_in_every_family(without_v, status):
    summ = {
        "mounts": {
            "with V, truncated": _summary(0.9, 10.0),
            "without V, truncated": _summary(0.8, 11.0),
        },
        "modes": {
            "with V, truncated": _summary(0.6, 10.0),
            "without V, truncated": _summary(*without_v),
        },
    }
    design = Section(spec={"s_band_db": -20.0}, params=DesignParams())
    values = ValueBook("05_robustness")
    sec = studies.v_and_robustness(values, design, Section(summary=summ))
    assert sec["helps"] is (status == "agrees on our model")
    v = values.verdicts["v_improves_robustness"]
    assert v["status"] == status
    assert (
        "modes: in-band |S0| <= -20 dB on 60 % of the plants with V against 50 %" in v["evidence"]
    )


def test_v_verdict_is_not_recorded_without_study_1():
    values = ValueBook("05_robustness")
    sec = studies.v_and_robustness(values, Section(), Section(summary=None))
    assert sec["helps"] is None and values.verdicts == {} and repr(sec) == ""


def test_computing_times_leave_out_the_steps_that_did_not_run():
    steps = {"design": Section(seconds=8.2), "Monte Carlo": Section(seconds=None)}
    assert repr(rs.computing_times(20.0, steps)) == (
        "notebook computed in 20 s (design 8 s, the rest 12 s)"
    )


def test_run_up_figure_leaves_out_the_silent_rest_of_the_record():
    from avi_helpers.report import robustness_figures as rfig

    t = np.linspace(0.0, 20.0, 2001)
    y = np.zeros((t.size, 3))
    y[t <= 4.0] = np.sin(2 * np.pi * 3 * t[t <= 4.0])[:, None]  # a 4 s burst, then silence
    f = np.geomspace(1.0, 1000.0, 50)
    spectra = dict(f=f, open=np.ones(50), closed=np.ones(50), actuator=np.ones(50))
    spectra["disturbance"] = np.ones(50)
    fig = rfig.run_up_figure(t, y, 0.5 * y, spectra, f, np.ones(50), (30.0, 200.0))
    for ax in fig.axes[:2]:
        assert ax.get_xlim()[1] == pytest.approx(1.05 * 4.0, rel=0.01)
        assert "the last 15.8 s of the record" in ax.get_xlabel()
    y[-1] = 1.0  # a signal up to the end: the whole record is shown
    fig = rfig.run_up_figure(t, y, 0.5 * y, spectra, f, np.ones(50), (30.0, 200.0))
    assert fig.axes[0].get_xlim()[1] == 20.0 and fig.axes[0].get_xlabel() == "time (s)"
