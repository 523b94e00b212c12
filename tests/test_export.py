"""Tests of avi_helpers.export: discretisation, second-order sections, the verified discrete loop,
the files and the loader, on a small lightly damped plant with a verified H-infinity design."""

import json
import math

import control
import numpy as np
import pytest
import scipy.io
import scipy.linalg as sla
import scipy.signal as sig
from reference import modal_plant

from avi_helpers import design as d
from avi_helpers import export as xp
from avi_helpers import robustness as rob
from avi_helpers.discrete_controller import discretise_controller
from avi_helpers.lti import freqresp, matrices, state_space
from avi_helpers.robustness import closed_loop

BAND = (30.0, 200.0)
FP = math.sqrt(BAND[0] * BAND[1])


@pytest.fixture(scope="module")
def plant():
    """G = 1 + lightly damped modes at 4-9 Hz and 80 Hz (the shape of the paper's G)."""
    return modal_plant([4.1, 7.4, 9.1, 80.0], [0.06, 0.026, 0.014, 0.08], [0.6, 0.3, 0.2, 0.05])


@pytest.fixture(scope="module")
def controller(plant):
    W1 = d.band_weight(30, 200, 0.3, 10, 0.3, order=2)
    W2 = d.band_weight(10, 400, 20, 0.5, 20, order=2)
    V = d.v_weight(d.lowest_modes(plant, 2), zeta_factor=2.0)
    P = d.generalized_plant(plant, W1, W2, V)
    return d.reduce_controller(d.synthesize(P).F, 10, P).F


def _k(fs, fp):
    return 2 * np.pi * fp / math.tan(np.pi * fp / fs)


# ----------------------------------------------------------------------------- discretisation


@pytest.mark.parametrize("fs", [1000.0, 5000.0, 40000.0])
def test_tustin_is_the_prewarped_bilinear_map(controller, fs):
    Fd = xp.tustin(controller, fs, FP)
    assert Fd.dt == pytest.approx(1 / fs, rel=1e-15)
    f = np.geomspace(1.0, 0.45 * fs, 300)
    # F_d(e^{i w T}) = F(i k tan(w T / 2)), evaluated independently in continuous time
    w_warp = _k(fs, FP) * np.tan(np.pi * f / fs)
    np.testing.assert_allclose(xp.discrete_freqresp(Fd, f), freqresp(controller, w_warp), rtol=1e-8)
    hp = xp.discrete_freqresp(Fd, np.array([FP]))[0]
    assert abs(hp - freqresp(controller, np.array([2 * np.pi * FP]))[0]) < 1e-10 * abs(hp)


def test_tustin_agrees_with_scipy_bilinear(controller):
    fs = 8000.0
    k = _k(fs, FP)
    # scipy's bilinear map is s = (2/dt)(z - 1)/(z + 1): with dt = 2/k it is the prewarped one
    Ad, Bd, Cd, Dd, _ = sig.cont2discrete(matrices(controller), 2.0 / k, method="bilinear")
    ref = xp.discrete_state_space(Ad, Bd, Cd, Dd, 1 / fs)
    f = np.geomspace(1, 3900, 200)
    np.testing.assert_allclose(
        xp.discrete_freqresp(xp.tustin(controller, fs, FP), f),
        xp.discrete_freqresp(ref, f),
        rtol=1e-9,
    )


def test_tustin_keeps_stability_and_maps_poles(controller):
    fs = 3000.0
    Fd = xp.tustin(controller, fs, FP)
    pc = np.linalg.eigvals(np.asarray(controller.A))
    pd = np.linalg.eigvals(np.asarray(Fd.A))
    k = _k(fs, FP)
    for p in pc:
        assert np.min(np.abs(pd - (k + p) / (k - p))) < 1e-8
    assert (np.abs(pd) < 1).all() == (pc.real < 0).all()


def test_zoh_is_step_invariant(plant):
    fs = 2000.0
    T = 1 / fs
    Gd = xp.zoh(plant, fs)
    A, B, C, D = matrices(plant)
    n_steps = 40
    # continuous step response at the samples, closed form y(t) = C A^-1 (e^{At} - I) B + D
    y_c = np.array(
        [
            (C @ np.linalg.solve(A, (sla.expm(A * k * T) - np.eye(A.shape[0])) @ B) + D)[0, 0]
            for k in range(n_steps)
        ]
    )
    _, y_d = sig.dstep(
        (np.asarray(Gd.A), np.asarray(Gd.B), np.asarray(Gd.C), np.asarray(Gd.D), T), n=n_steps
    )
    np.testing.assert_allclose(y_d[0][:, 0], y_c, rtol=1e-9, atol=1e-12)


def test_zoh_delay_is_a_pure_shift(plant):
    fs = 2000.0
    f = np.geomspace(1, 990, 100)
    h0 = xp.discrete_freqresp(xp.zoh(plant, fs), f)
    h2 = xp.discrete_freqresp(xp.zoh(plant, fs, delay_samples=2), f)
    np.testing.assert_allclose(h2, h0 * np.exp(-2j * 2 * np.pi * f / fs), rtol=1e-10)


def test_tustin_zpk_of_a_first_order_lead():
    # F = 3 (s + 2) / (s + 50): pole and zero map to (k + a)/(k - a); the gain follows
    F = state_space([[-50.0]], [[1.0]], [[3 * (2.0 - 50.0)]], [[3.0]])
    fs, fp = 1000.0, 20.0
    k = _k(fs, fp)
    z, p, g = xp.tustin_zpk(F, fs, fp)
    assert z == pytest.approx([(k - 2) / (k + 2)], rel=1e-9)
    assert p == pytest.approx([(k - 50) / (k + 50)], rel=1e-12)
    assert g == pytest.approx(3 * (k + 2) / (k + 50), rel=1e-9)


def test_tustin_zpk_puts_infinite_zeros_at_minus_one():
    F = state_space([[0.0, 1.0], [-400.0, -4.0]], [[0.0], [1.0]], [[400.0, 0.0]], [[0.0]])
    z, p, g = xp.tustin_zpk(F, 2000.0, 50.0)
    assert np.allclose(z, -1.0)
    assert z.size == 2


# ------------------------------------------------------------------------------ the discrete loop


def test_discrete_loop_sensitivity_matches_its_parts(plant, controller):
    fs = 4000.0
    Gd, Fd = xp.zoh(plant, fs), xp.tustin(controller, fs, FP)
    loop = xp.discrete_closed_loop(Gd, Fd)
    f = np.geomspace(1, 1990, 300)
    s_parts = 1 / (1 + xp.discrete_freqresp(Gd, f) * xp.discrete_freqresp(Fd, f))
    np.testing.assert_allclose(xp.discrete_freqresp(loop.S, f), s_parts, rtol=1e-8)
    assert loop.poles.size == plant.nstates + controller.nstates


def test_discrete_poles_approach_the_continuous_ones(plant, controller):
    # at a high sample rate the slow closed-loop poles are those of the continuous loop, e^{pT}
    fs = 100000.0
    loop = xp.discrete_closed_loop(xp.zoh(plant, fs), xp.tustin(controller, fs, FP))
    pc = closed_loop(plant, controller).poles
    pc = pc[np.abs(pc) < 2 * np.pi * 100]
    s_d = np.log(loop.poles.astype(complex)) * fs
    for p in pc:
        assert np.min(np.abs(s_d - p)) < 1e-2 * abs(p)


def test_discrete_hinf_norm_of_a_resonance():
    # H(z) = 1 / (1 - 2 r cos(t) z^-1 + r^2 z^-2): peak near the pole angle, checked on a fine grid
    r, t, fs = 0.9995, 0.01, 1000.0
    Fd = xp.discrete_state_space(
        [[2 * r * np.cos(t), -r * r], [1.0, 0.0]],
        [[1.0], [0.0]],
        [[2 * r * np.cos(t), -r * r]],
        [[1.0]],
        1 / fs,
    )
    val, f = xp.discrete_hinf_norm(Fd)
    f_pole = t * fs / (2 * np.pi)
    fg = np.concatenate(
        [np.linspace(0, fs / 2, 20001), np.linspace(f_pole - 0.5, f_pole + 0.5, 200001)]
    )
    _, h = sig.freqz([1.0], [1.0, -2 * r * np.cos(t), r * r], worN=2 * np.pi * fg / fs)
    assert val == pytest.approx(np.abs(h).max(), rel=1e-8)
    assert f == pytest.approx(fg[np.argmax(np.abs(h))], abs=1e-4)
    with pytest.raises(ValueError, match="not stable"):
        xp.discrete_hinf_norm(xp.discrete_state_space([[1.01]], [[1.0]], [[1.0]], [[0.0]], 1e-3))


# ----------------------------------------------------------------------------------- sections


def test_sos_cascade_reproduces_the_state_space_in_time(controller):
    fs = 5000.0
    sos, err = xp.controller_sos(controller, fs, FP, BAND)
    assert err < 1e-6
    Fd = xp.tustin(controller, fs, FP)
    x = np.zeros(4000)
    x[0] = 1.0
    _, y_ss, _ = sig.dlsim((*matrices(Fd), 1 / fs), x)
    y_sos = sig.sosfilt(sos, x)
    assert np.max(np.abs(y_sos - y_ss[:, 0])) < 1e-8 * np.max(np.abs(y_ss))


def test_sos_layout(controller):
    sos, _ = xp.controller_sos(controller, 5000.0, FP, BAND)
    assert sos.shape == (math.ceil(controller.nstates / 2), 6)
    assert np.all(sos[:, 3] == 1.0)
    assert np.all(sos[1:, 0] == 1.0)  # the gain sits in the first row
    radius = [np.abs(np.roots(r[3:])).max() for r in sos]
    assert radius[-1] == pytest.approx(max(radius))  # poles closest to the unit circle last
    # the cascade converted back to a state space has the same response
    f = np.geomspace(1, 2400, 200)
    np.testing.assert_allclose(
        xp.discrete_freqresp(xp.sos_to_state_space(sos, 1 / 5000.0), f),
        xp.discrete_freqresp(xp.tustin(controller, 5000.0, FP), f),
        rtol=1e-7,
    )


def test_unstable_controller_is_exported():
    # F = 4/(s - 1) is unstable but stabilises G = 5/(s + 2): 1 + G F = 0 at s^2 + s + 18 = 0
    G = state_space([[-2.0]], [[1.0]], [[5.0]], [[0.0]])
    F = state_space([[1.0]], [[1.0]], [[4.0]], [[0.0]])
    dc = discretise_controller(F, G, 1000.0, 5.0, (1.0, 20.0))
    assert np.abs(np.linalg.eigvals(np.asarray(dc.Fd.A))).max() > 1
    assert dc.report["pole_radius_max"] < 1
    assert dc.report["sos_error"] < 1e-6


def test_quantised_sections():
    sos = np.array([[0.123456789, 0.2, 0.3, 1.0, -1.99, 0.990025]])
    q = xp.quantise_sos(sos, 12)
    assert np.all(q[:, [0, 1, 2, 4, 5]] * 2**12 == np.round(q[:, [0, 1, 2, 4, 5]] * 2**12))
    assert np.abs(q - sos).max() <= 2.0**-13
    with pytest.raises(ValueError, match="frac_bits"):
        xp.quantise_sos(sos, 0)


# ------------------------------------------------------------------ verification and report


def test_report_numbers(plant, controller):
    fs = 10000.0
    dc = discretise_controller(controller, plant, fs, FP, BAND)
    r = dc.report
    assert r["prewarp_error"] < 1e-10
    fb = np.array([r["band_max_error_hz"]])
    e_at = abs(xp.discrete_freqresp(dc.Fd, fb)[0] / freqresp(controller, 2 * np.pi * fb)[0] - 1)
    assert e_at == pytest.approx(r["band_max_rel_error"], rel=1e-9)
    # independent recomputation of the in-band |S| of both loops on the same grid
    f = np.geomspace(*BAND, r["n_band_points"])
    s_c = 1 / (1 + freqresp(plant, 2 * np.pi * f) * freqresp(controller, 2 * np.pi * f))
    Gd = xp.zoh(plant, fs)
    s_d = 1 / (1 + xp.discrete_freqresp(Gd, f) * xp.discrete_freqresp(dc.Fd, f))
    assert r["s_band_max_db_continuous"] == pytest.approx(
        20 * np.log10(np.abs(s_c).max()), abs=1e-9
    )
    assert r["s_band_max_db_discrete"] == pytest.approx(20 * np.log10(np.abs(s_d).max()), abs=1e-9)
    # the peak of |S| by norm is attained where it says, and no point of a dense grid exceeds it
    fg = np.geomspace(0.1, fs / 2 * 0.999, 50000)
    s_dg = 1 / (1 + xp.discrete_freqresp(Gd, fg) * xp.discrete_freqresp(dc.Fd, fg))
    assert 20 * np.log10(np.abs(s_dg).max()) <= r["s_peak_db_discrete"] + 1e-9
    s_at = xp.discrete_freqresp(
        xp.discrete_closed_loop(Gd, dc.Fd).S, np.array([r["s_peak_hz_discrete"]])
    )
    assert 20 * np.log10(np.abs(s_at[0])) == pytest.approx(r["s_peak_db_discrete"], abs=1e-7)
    assert r["pole_radius_max"] < np.exp(-1e-3 / fs)
    # Tustin's band error shrinks with the sample rate (warping ~ (w T)^2)
    r4 = discretise_controller(controller, plant, 2500.0, FP, BAND).report
    assert r4["band_max_rel_error"] > r["band_max_rel_error"]
    fx = r["fixed_point"]
    assert fx["frac_bits"] == [15, 23, 31]
    assert fx["band_max_rel_error"][2] < fx["band_max_rel_error"][0]
    assert fx["loop_stable"][2]


def test_a_long_delay_is_refused(plant, controller):
    with pytest.raises(xp.UnstableDiscreteLoop, match="raise the sample rate"):
        discretise_controller(controller, plant, 450.0, FP, BAND, delay_samples=3)


def test_a_delay_with_loop_gain_above_one_is_refused_at_any_rate():
    # G = 1, F = 3: stable without delay (1 + 3 = 4); with one sample 1 + 3 z^-1 has its root at -3
    G = state_space(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]])
    F = state_space(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[3.0]])
    assert discretise_controller(F, G, 1000.0, 10.0, (1.0, 100.0)).report["pole_radius_max"] == 0.0
    for fs in (1e3, 1e5):
        with pytest.raises(xp.UnstableDiscreteLoop, match="cannot be expected to help") as ex:
            discretise_controller(F, G, fs, 10.0, (1.0, 100.0), delay_samples=1)
        assert "3.000000000" in str(ex.value)


def test_section_check_can_fail(plant, controller):
    with pytest.raises(xp.InaccurateSections, match="rtol"):
        xp.controller_sos(controller, 5000.0, FP, BAND, rtol=1e-16)


def test_summary_table(plant, controller, tmp_path):
    e = xp.export_controller(controller, plant, tmp_path, "F", 5000.0, FP, BAND)
    t = xp.summary_table({"F": e})
    lines = t.splitlines()
    assert (
        len(lines) == 9 and lines[2].startswith("| `F` | 10 |") and lines[8].startswith("| `F` |")
    )
    assert all(ln.count("|") - ln.count("\\|") == 6 for ln in lines[:3])  # 5 columns each
    assert all(ln.count("|") - ln.count("\\|") == 5 for ln in lines[6:])  # 4 columns each
    assert f"{e.meta['verification']['s_band_max_db_discrete']:.2f}" in lines[8]
    assert xp.summary_table({}) == "No controller was written."


# ------------------------------------------------------------------------ files and loader


def test_export_and_load_round_trip(plant, controller, tmp_path):
    fs = 8000.0
    e = xp.export_controller(
        controller,
        plant,
        tmp_path / "ctrl",
        "F10",
        fs,
        FP,
        BAND,
        input_name="total force",
        output_name="actuator force",
        description="test design",
    )
    assert e.paths["npz"].is_file() and e.paths["mat"].is_file()
    back = xp.load_controller(e.paths["npz"])
    for a, b in zip(matrices(back.F), matrices(controller)):
        np.testing.assert_array_equal(a, b)
    assert back.Fd.dt == pytest.approx(1 / fs, rel=1e-15)
    f = np.geomspace(1, 3999, 100)
    np.testing.assert_allclose(
        xp.discrete_freqresp(back.Fd, f),
        xp.discrete_freqresp(xp.tustin(controller, fs, FP), f),
        rtol=1e-12,
    )
    np.testing.assert_array_equal(back.sos, e.sos)
    assert back.meta["input"] == {"name": "total force", "unit": "N"}
    assert back.meta["convention"] == xp.CONVENTION
    assert back.meta["sample_rate_hz"] == fs and back.meta["prewarp_hz"] == pytest.approx(FP)
    assert back.meta["verification"] == json.loads(json.dumps(e.meta["verification"]))
    m = scipy.io.loadmat(e.paths["mat"])
    np.testing.assert_array_equal(m["Ad"], matrices(e.Fd)[0])
    np.testing.assert_array_equal(m["sos"], e.sos)
    assert float(m["dt"][0, 0]) == 1 / fs
    assert json.loads(str(m["meta_json"][0]))["output"]["name"] == "actuator force"
    assert str(m["meta"]["convention"][0, 0][0]) == xp.CONVENTION
    with np.load(e.paths["npz"], allow_pickle=False) as z:  # readable without pickle
        assert set(z.files) == set(xp.NPZ_KEYS)


def test_loader_errors(tmp_path):
    with pytest.raises(ValueError, match=".npz"):
        xp.load_controller(tmp_path / "F.mat")
    with pytest.raises(ValueError, match="no controller file"):
        xp.load_controller(tmp_path / "missing.npz")
    np.savez(tmp_path / "partial.npz", A=np.zeros((1, 1)))
    with pytest.raises(ValueError, match="lacks the arrays"):
        xp.load_controller(tmp_path / "partial.npz")
    np.savez(tmp_path / "pickled.npz", A=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match="not a controller file"):
        xp.load_controller(tmp_path / "pickled.npz")


# ------------------------------------------------------------------------------- bad input


def _mimo():
    return state_space(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(F="mimo"), "SISO"),
        (dict(F="nan"), "NaN"),
        (dict(G="mimo"), "SISO"),
        (dict(sample_rate_hz=300.0), "below twice"),
        (dict(sample_rate_hz=float("nan")), "sample_rate_hz"),
        (dict(sample_rate_hz=-1000.0), "sample_rate_hz"),
        (dict(prewarp_hz=600.0, sample_rate_hz=1000.0), "Nyquist"),
        (dict(prewarp_hz=0.0), "prewarp_hz"),
        (dict(prewarp_hz=float("nan")), "prewarp_hz"),
        (dict(band_hz=(200.0, 30.0)), "band_hz"),
        (dict(band_hz=(30.0, float("nan"))), "band_hz"),
        (dict(f_max_hz=5000.0), "below twice"),
        (dict(delay_samples=-1), "delay_samples"),
        (dict(margin=-1.0), "margin"),
        (dict(F="destabilising"), "does not stabilise"),
    ],
)
def test_bad_input(plant, controller, kw, match):
    F = {
        "mimo": _mimo(),
        "nan": state_space([[np.nan]], [[1.0]], [[1.0]], [[0.0]]),
        "destabilising": state_space(
            np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[-0.6]]
        ),
        None: controller,
    }[kw.pop("F", None)]
    G = _mimo() if kw.pop("G", None) == "mimo" else plant
    args = dict(sample_rate_hz=5000.0, prewarp_hz=FP, band_hz=BAND) | kw
    with pytest.raises(ValueError, match=match):
        discretise_controller(F, G, **args)


@pytest.mark.parametrize("name", ["", "a/b", "../x", ".hidden", 3])
def test_bad_file_name(plant, controller, tmp_path, name):
    with pytest.raises(ValueError, match="name"):
        xp.export_controller(controller, plant, tmp_path, name, 5000.0, FP, BAND)


def test_large_discrete_response_by_eigendecomposition(plant, controller):
    # a 100-mode plant: the modal sum above 64 states against the Hessenberg solve per frequency
    rng = np.random.default_rng(3)
    G = modal_plant(
        np.sort(rng.uniform(3, 2000, 100)),
        rng.uniform(0.005, 0.05, 100),
        rng.uniform(0.01, 0.3, 100),
    )
    Gd = xp.zoh(G, 10000.0)
    f = np.geomspace(1, 4999, 300)
    h_eig = xp.discrete_freqresp(Gd, f)
    h_ref = np.asarray(Gd.horner(np.exp(2j * np.pi * f / 10000.0)))[0, 0]
    np.testing.assert_allclose(h_eig, h_ref, rtol=1e-8, atol=1e-12 * np.abs(h_ref).max())


def test_a_zero_at_the_prewarp_gain_drops_out():
    # F = (s - k)/(s + 10): its zero maps to z = infinity, F_d = gain / (z - p)
    fs, fp = 1000.0, 50.0
    k = _k(fs, fp)
    F = state_space([[-10.0]], [[1.0]], [[-(k + 10.0)]], [[1.0]])
    z, p, g = xp.tustin_zpk(F, fs, fp)
    assert z.size == 0 and p == pytest.approx([(k - 10) / (k + 10)])
    assert g == pytest.approx(-2 * k / (k + 10), rel=1e-9)
    sos, err = xp.controller_sos(F, fs, fp, (5.0, 200.0))
    assert err < 1e-9
    # the impulse response starts one sample late (no direct feed-through), as g / (z - p) does
    x = np.zeros(50)
    x[0] = 1.0
    y = sig.sosfilt(sos, x)
    assert y[0] == 0.0
    np.testing.assert_allclose(y[1:], g * p[0].real ** np.arange(49), rtol=1e-12)


def test_export_controllers_writes_the_stabilising_ones_and_says_why_not(
    plant, controller, tmp_path
):
    destabilising = -50.0 * controller  # positive feedback of a high gain
    exported, notes = xp.export_controllers(
        {"good": controller, "missing": None, "bad": destabilising},
        plant,
        tmp_path,
        10_000.0,
        77.5,
        (30.0, 200.0),
    )
    assert set(exported) == {"good"}
    assert (tmp_path / "good.npz").exists() and not (tmp_path / "bad.npz").exists()
    assert any(n.startswith("missing:") and "no such controller" in n for n in notes)
    assert any(n.startswith("bad:") and "does not stabilise" in n for n in notes)
    back = xp.load_controller(tmp_path / "good.npz")
    w = 2 * np.pi * np.array([30.0, 77.5, 200.0])
    np.testing.assert_allclose(freqresp(back.F, w), freqresp(controller, w), rtol=1e-12)


def test_delay_check_on_a_static_loop():
    # G = 1, F = k: with one sample of delay the loop is 1 + k z^-1, its root at z = -k
    G = state_space(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]])
    for k, stable in ((0.5, True), (3.0, False)):
        F = state_space(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]])
        ok, msg = xp.delay_check(F, G, 1000.0, 10.0, (1.0, 100.0), delay_samples=1)
        assert ok is stable
        assert ("stable with 1 sample" in msg) if stable else ("not stable" in msg)


# ------------------------------------------------------------- malformed and tampered files


@pytest.fixture(scope="module")
def written(plant, controller, tmp_path_factory):
    folder = tmp_path_factory.mktemp("written")
    e = xp.export_controller(controller, plant, folder, "F", 8000.0, FP, BAND)
    with np.load(e.paths["npz"], allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _rewrite(tmp_path, arrays, **changes):
    out = dict(arrays)
    out.update(changes)
    p = tmp_path / "bad.npz"
    np.savez(p, **out)
    return p


@pytest.mark.parametrize(
    "change, match",
    [
        (
            lambda a: dict(A=a["A"] + 1e-3j),
            r"bad.npz: A must be a real finite numeric array, got one complex",
        ),
        (lambda a: dict(Bd=a["Bd"] * np.nan), r"bad.npz: Bd must be a real .* NaN or inf"),
        (
            lambda a: dict(meta_json=np.array("3.5")),
            r"bad.npz: meta_json must hold a JSON object, got float",
        ),
        (
            lambda a: dict(meta_json=np.array("[1, 2]")),
            r"bad.npz: meta_json must hold a JSON object, got list",
        ),
        (lambda a: dict(meta_json=np.array("{}")), r"bad.npz: meta_json has no verification"),
        (lambda a: dict(meta_json=np.array(b"{}")), r"bad.npz: meta_json must be one string"),
        (lambda a: dict(B=np.vstack([a["B"], [[1.0]]])), r"bad.npz: B has shape .* must be"),
        (lambda a: dict(C=a["C"].T), r"bad.npz: C has shape .* must be"),
        (
            lambda a: dict(Ad=a["Ad"][:-1, :-1], Bd=a["Bd"][:-1], Cd=a["Cd"][:, :-1]),
            r"bad.npz: Ad has \d+ states but A has \d+",
        ),
        (lambda a: dict(A=a["A"][:, :-1]), r"bad.npz: A must be a square matrix"),
        (lambda a: dict(sos=a["sos"][:, :5]), r"bad.npz: sos must be an n x 6 array"),
        (lambda a: dict(dt=np.array([1e-3, 2e-3])), r"bad.npz: dt must be a scalar"),
        (lambda a: dict(dt=np.float64(1e-3)), r"bad.npz: dt = 0.001 does not match sample_rate_hz"),
        (
            lambda a: dict(prewarp_hz=np.float64(5000.0)),
            r"bad.npz: prewarp_hz = 5000.0 is not between",
        ),
        (lambda a: dict(sos=a["sos"] * [1.001, 1, 1, 1, 1, 1]), r"bad.npz: sos does not realise"),
    ],
)
def test_malformed_controller_file_is_refused_by_field(written, tmp_path, change, match):
    p = _rewrite(tmp_path, written, **change(written))
    with pytest.raises(ValueError, match=match):
        xp.load_controller(p)


def test_tampered_unstable_discrete_controller_is_refused(written, plant, tmp_path):
    # one pole of Ad pushed outside the unit circle, B, C, D untouched
    Ad = np.asarray(written["Ad"], dtype=float)
    lam, V = np.linalg.eig(Ad)
    i = int(np.argmax(np.abs(lam)))
    lam[i] = lam[i] / abs(lam[i]) * 1.05
    if abs(lam[i].imag) > 0:
        j = int(np.argmin(np.abs(lam - np.conj(lam[i])) + (np.arange(lam.size) == i)))
        lam[j] = np.conj(lam[i])
    bad = np.real(V @ np.diag(lam) @ np.linalg.inv(V))
    assert np.abs(np.linalg.eigvals(bad)).max() > 1.04
    with pytest.raises(ValueError, match=r"bad.npz: Ad, Bd, Cd, Dd are not the Tustin map"):
        xp.load_controller(_rewrite(tmp_path, written, Ad=bad))
    # ... and with its verification rewritten to match: the continuous controller says no
    meta = json.loads(str(written["meta_json"]))
    meta["verification"]["controller_pole_radius_max"] = float(np.abs(np.linalg.eigvals(bad)).max())
    with pytest.raises(ValueError, match=r"not the Tustin map"):
        xp.load_controller(
            _rewrite(tmp_path, written, Ad=bad, meta_json=np.array(json.dumps(meta)))
        )


def test_stored_verification_must_match_the_matrices(written, plant, tmp_path):
    meta = json.loads(str(written["meta_json"]))
    meta["verification"]["controller_pole_radius_max"] = 0.5
    p = _rewrite(tmp_path, written, meta_json=np.array(json.dumps(meta)))
    with pytest.raises(ValueError, match=r"controller_pole_radius_max = 0.5, but the stored Ad"):
        xp.load_controller(p)
    # the loop's poles, rebuilt from the stored controller and the plant
    good = _rewrite(tmp_path, written)
    back = xp.load_controller(good, plant=plant)
    assert back.meta["verification"]["pole_radius_max"] < 1
    meta = json.loads(str(written["meta_json"]))
    meta["verification"]["pole_radius_max"] = 0.1
    p = _rewrite(tmp_path, written, meta_json=np.array(json.dumps(meta)))
    xp.load_controller(p)  # without the plant the loop is not known
    with pytest.raises(ValueError, match=r"pole_radius_max = 0.1, but the discrete loop"):
        xp.load_controller(p, plant=plant)
    other = modal_plant([4.1, 7.4], [0.06, 0.02], [5.0, 3.0], d=-2.0)
    with pytest.raises(ValueError, match=r"bad.npz: verification.pole_radius_max"):
        xp.load_controller(good, plant=other)


def test_not_a_zip_or_a_memory_bomb_is_one_clear_error(written, tmp_path):
    import zipfile

    p = tmp_path / "junk.npz"
    p.write_bytes(b"PK\x03\x04 this is not a zip archive")
    with pytest.raises(ValueError, match=r"junk.npz is not a controller file .* not a zip"):
        xp.load_controller(p)
    # a member whose header promises 2**40 float64 values
    big = tmp_path / "big.npz"
    with zipfile.ZipFile(big, "w") as zf:
        for k, v in written.items():
            import io

            if k == "A":
                continue
            buf = io.BytesIO()
            np.save(buf, v)
            zf.writestr(f"{k}.npy", buf.getvalue())
        header = (
            "{'descr': '<f8', 'fortran_order': False, 'shape': (1099511627776,), }".ljust(117)
            + "\n"
        )
        zf.writestr(
            "A.npy", b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode()
        )
    with pytest.raises(ValueError, match=r"big.npz .*field A"):
        xp.load_controller(big)


def test_a_controller_that_does_not_roll_off_is_written_as_not_implementable(
    plant, controller, tmp_path
):
    # G(inf) = 1 and F(inf) = 20: with one sample of delay the sampled loop u_k = -20 u_{k-1}...
    # diverges; the file is written (it is a valid controller of the continuous loop) but says so
    A, B, C, D = (np.asarray(m) for m in (controller.A, controller.B, controller.C, controller.D))
    F_stiff = control.ss(A, B, C, D + 20.0)
    # the premise: a valid controller of the continuous loop
    assert rob.closed_loop(plant, F_stiff).stable, (
        "the stiffened controller must stabilise the loop"
    )
    exported, notes = xp.export_controllers(
        {"stiff": F_stiff, "good": controller}, plant, tmp_path, 10_000.0, 77.5, (30.0, 200.0)
    )
    back = xp.load_controller(tmp_path / "stiff.npz")
    assert (
        back.meta["implementable"] is False
        and back.meta["implementation"]["stable_causal"] is False
    )
    assert "1 sample(s) of delay" in back.meta["not_implementable_because"]
    assert any(n.startswith("stiff:") and "NOT implementable" in n for n in notes)
    im = xp.load_controller(tmp_path / "good.npz").meta["implementation"]
    assert im["delay_samples"] == 1 and im["high_frequency_loop_gain"] >= 0
    # the verification of an implementable controller is the causal loop's
    if exported["good"].meta["implementable"]:
        assert exported["good"].meta["verification"]["delay_samples"] == 1
