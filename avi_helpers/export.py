"""Taking a controller away: a continuous SISO controller, its discrete-time version and its
second-order sections, written to ``.npz`` and ``.mat`` files after the discrete loop is verified.

Conventions as in :mod:`avi_helpers.design`: the controller ``F`` closes the loop as
``u = -F y`` (``y`` the measured output of the plant ``G``, ``u`` its actuator input), so the
actuator command is **minus** the output of every system written here.

What :func:`export_controller` does, in order:

1. checks its input (SISO and finite; ``F`` stabilises ``G`` in continuous time; a
   sample rate at least twice the highest frequency of interest; a prewarp frequency
   between 0 and the Nyquist frequency);
2. discretises ``F`` by the bilinear (Tustin) transform with prewarping at ``f_p``,
   ``s = w_p / tan(w_p T / 2) (z - 1) / (z + 1)`` with ``w_p = 2 pi f_p`` (:func:`tustin`), so
   that ``F_d(e^{i w_p T}) = F(i w_p)`` exactly and the left half plane maps into the unit
   disc: a stable ``F`` gives a stable ``F_d``;
3. discretises ``G`` with a zero-order hold (:func:`zoh`), optionally behind a computation
   delay of whole samples. The ZOH equivalent is the exact sampled model of a plant driven by
   a DAC that holds its value over a sample and measured by a sampler at the sampling
   instants; Tustin would only approximate it and would miss the half-sample lag of the hold;
4. verifies the discrete closed loop ``(G_zoh, F_d)``: every pole inside the circle of radius
   ``exp(-margin T)`` (``margin`` an equivalent continuous decay rate, 1/s), and reports its
   in-band maximum of ``|S|`` beside the continuous loop's on the same grid;
5. forms second-order sections of ``F_d`` from the poles and zeros of ``F`` mapped by the same
   transform (a zero at infinity of ``F`` becomes a zero at ``z = -1``), with
   ``scipy.signal.zpk2sos`` (``pairing='nearest'``); the cascade is checked against the
   discrete state space up to the Nyquist frequency, and converted back to a state space
   whose closed loop with ``G_zoh`` must be stable too.

Files (:func:`load_controller` reads the ``.npz`` back without pickle):

``A, B, C, D``        the continuous controller (s)
``Ad, Bd, Cd, Dd``    the discrete controller, ``x[k+1] = Ad x[k] + Bd y[k]``,
                      ``v[k] = Cd x[k] + Dd y[k]``, ``u[k] = -v[k]``
``dt``                the sample period (s); ``sample_rate_hz``, ``prewarp_hz``
``sos``               ``n x 6`` rows ``[b0, b1, b2, a0, a1, a2]`` with ``a0 = 1``,
                      ``F_d(z) = prod_k (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``
                      (the ``sosfilt`` format of scipy, MATLAB and Octave); the overall gain is
                      in the first row; the rows run from the poles farthest from the unit
                      circle to those closest to it; an odd count of poles or zeros is padded
                      with one at the origin (``a2 = 0`` or ``b2 = 0`` in that row)
``meta_json``         the metadata (signal names and units, convention, discretisation,
                      versions) and the verification numbers, as JSON text (also a struct
                      ``meta`` in the ``.mat`` file)
"""

import json
import math
import warnings
from dataclasses import dataclass, field
from importlib import metadata as _metadata
from pathlib import Path

import control
import numpy as np
import scipy.io
import scipy.linalg as sla
import scipy.signal as sig

from . import __version__
from .lti import as_siso, freqresp, lft, matrices, negate, series, state_space
from .realization import zeros as transmission_zeros
from .reduction import hinf_norm
from .robustness import closed_loop, sensitivities

__all__ = ["tustin", "tustin_zpk", "zoh", "discrete_freqresp", "discrete_hinf_norm",
           "DiscreteLoop", "discrete_closed_loop", "sos_to_state_space", "controller_sos",
           "quantise_sos", "fixed_point_check", "DiscreteController", "ExportedController",
           "UnstableDiscreteLoop", "InaccurateSections", "discretise_controller",
           "export_controller", "load_controller", "summary_table", "SOS_COLUMNS", "CONVENTION"]

#: The column meaning of the ``sos`` array (one row per section).
SOS_COLUMNS = ("b0", "b1", "b2", "a0", "a1", "a2")
#: How the written controllers close the loop.
CONVENTION = "u = -F y (the actuator command is minus the controller output)"


class UnstableDiscreteLoop(ValueError):
    """The sampled loop is not stable with the required margin (the sample rate is too low for
    the controller, or the computation delay too long): a property of the choice of rate, not
    a malformed argument."""


class InaccurateSections(RuntimeError):
    """The second-order sections do not reproduce the discrete state space to the tolerance
    (poles crowded next to ``z = 1`` at a very high sample rate, where double precision no
    longer places them)."""


_NPZ_KEYS = ("A", "B", "C", "D", "Ad", "Bd", "Cd", "Dd", "dt", "sos", "sample_rate_hz",
             "prewarp_hz", "meta_json")


# ----------------------------------------------------------------------------------------------
# checks of the arguments
# ----------------------------------------------------------------------------------------------

def _positive(name, x):
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {type(x).__name__}")
    if not np.isfinite(x) or x <= 0:
        raise ValueError(f"{name} must be finite and positive, got {x}")
    return float(x)


def _rates(sample_rate_hz, prewarp_hz):
    fs = _positive("sample_rate_hz", sample_rate_hz)
    fp = _positive("prewarp_hz", prewarp_hz)
    if fp >= fs / 2:
        raise ValueError(f"prewarp_hz = {fp:g} Hz must lie below the Nyquist frequency "
                         f"{fs / 2:g} Hz of sample_rate_hz = {fs:g} Hz")
    return fs, fp


def _band(band_hz):
    try:
        lo, hi = (float(x) for x in band_hz)
    except (TypeError, ValueError):
        raise ValueError(f"band_hz must be two frequencies (lo, hi) in Hz, got {band_hz!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"band_hz must satisfy 0 < lo < hi (finite), got ({lo}, {hi})")
    return lo, hi


def _discrete_ss(A, B, C, D, dt):
    """``control.StateSpace`` with sample period ``dt`` (deprecation notices silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return control.ss(np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C), np.atleast_2d(D),
                          dt)


def _prewarp_gain(fs, fp):
    """``k = w_p / tan(w_p T / 2)`` of the prewarped bilinear map ``s = k (z - 1)/(z + 1)``."""
    wp = 2 * np.pi * fp
    return wp / math.tan(wp / (2 * fs))


# ----------------------------------------------------------------------------------------------
# discretisation
# ----------------------------------------------------------------------------------------------

def tustin(F, sample_rate_hz, prewarp_hz):
    """Bilinear (Tustin) discretisation of a continuous SISO system with prewarping.

    ``s = k (z - 1) / (z + 1)``, ``k = w_p / tan(w_p T / 2)``, ``w_p = 2 pi prewarp_hz``,
    ``T = 1 / sample_rate_hz``, so that ``F_d(e^{i w T}) = F(i k tan(w T / 2))``: the discrete
    response at ``prewarp_hz`` equals the continuous one there, and other frequencies are
    mapped onto ``k tan(w T / 2)`` (compressed towards the Nyquist frequency).

    The realisation is ``Ad = (I - A/k)^-1 (I + A/k)``, ``Bd = (2/k) (I - A/k)^-1 B``,
    ``Cd = C (I - A/k)^-1``, ``Dd = D + C (I - A/k)^-1 B / k``.

    Returns
    -------
    control.StateSpace
        Discrete-time, ``dt = 1 / sample_rate_hz``.

    Raises
    ------
    ValueError
        For a non-SISO or non-finite system, bad rates, or a pole of ``F`` at ``s = k``
        (it would map to ``z = infinity``).
    """
    F = as_siso(F, "F")
    fs, fp = _rates(sample_rate_hz, prewarp_hz)
    k = _prewarp_gain(fs, fp)
    A, B, C, D = matrices(F)
    n = A.shape[0]
    if n == 0:
        return _discrete_ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), D, 1.0 / fs)
    M = np.eye(n) - A / k
    if np.linalg.cond(M) > 1e12:
        raise ValueError(f"F has a pole at (or next to) s = {k:.6g} rad/s, which the bilinear map "
                         f"sends to z = infinity: choose another prewarp_hz or sample_rate_hz")
    lu = sla.lu_factor(M)
    MiB = sla.lu_solve(lu, B)
    Ad = sla.lu_solve(lu, np.eye(n) + A / k)
    Bd = (2.0 / k) * MiB
    Cd = sla.lu_solve(lu, C.T, trans=1).T
    Dd = D + C @ MiB / k
    return _discrete_ss(Ad, Bd, Cd, Dd, 1.0 / fs)


def tustin_zpk(F, sample_rate_hz, prewarp_hz):
    """Zeros, poles and gain of the discrete system of :func:`tustin`, mapped one by one.

    A finite pole or zero ``a`` of ``F`` maps to ``(k + a) / (k - a)``; each zero at infinity
    (the relative degree of ``F``) to ``z = -1``. The gain is fitted to the discrete state
    space's response on the unit circle (one real number, least squares over the grid of
    :func:`controller_sos`), so poles and zeros are the exact images and only the gain is
    measured.

    Returns ``(z, p, gain)`` of ``F_d(z) = gain prod (z - z_i) / prod (z - p_j)``.
    """
    F = as_siso(F, "F")
    fs, fp = _rates(sample_rate_hz, prewarp_hz)
    k = _prewarp_gain(fs, fp)
    A = matrices(F)[0]
    pc = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    zc = transmission_zeros(F) if A.size else np.zeros(0, complex)
    zc = zc[np.isfinite(zc)]
    if np.any(np.abs(k - pc) <= 1e-12 * np.maximum(np.abs(k + pc), 1.0)):
        raise ValueError(f"F has a pole at s = {k:.6g} rad/s, which the bilinear map sends to "
                         "z = infinity: choose another prewarp_hz or sample_rate_hz")
    # a zero at s = k maps to z = infinity: its factor (s - k) becomes -2k / (z + 1), so it
    # drops out and the discrete controller has one zero fewer than poles. A zero next to k
    # maps to |z_d| > 1e8, where (z - z_d) is a constant to 1e-8 on the unit circle: it is
    # dropped too and the fitted gain takes the constant
    with np.errstate(divide="ignore", invalid="ignore"):
        zmap = (k + zc) / (k - zc)
    far = ~np.isfinite(zmap) | (np.abs(zmap) > 1e8)
    zd = np.concatenate([zmap[~far], -np.ones(pc.size - zc.size)])
    pd = (k + pc) / (k - pc)
    Fd = tustin(F, fs, fp)
    f = _check_grid(fs, (fp / 10, fp), pd)
    zz = np.exp(2j * np.pi * f / fs)
    h = discrete_freqresp(Fd, f)
    q = _zpk_eval(zd, pd, 1.0, zz)
    gain = np.vdot(q, h) / np.vdot(q, q)
    return _conj_pairs(zd), _conj_pairs(pd), float(gain.real)


def _conj_pairs(r):
    """Roots made exactly conjugate-symmetric (real ones real), as ``zpk2sos`` requires."""
    r = np.asarray(r, complex)
    tol = 1e-9 * np.maximum(np.abs(r), 1.0)
    real = np.abs(r.imag) <= tol
    up = r[(~real) & (r.imag > 0)]
    lo = r[(~real) & (r.imag < 0)]
    if up.size != lo.size:
        raise ValueError("the poles or zeros of F are not in conjugate pairs: F must be real")
    used = np.zeros(lo.size, bool)
    out = [r[real].real.astype(complex)]
    for u in up:
        d = np.abs(lo - np.conj(u))
        d[used] = np.inf
        used[int(np.argmin(d))] = True
        out.append(np.array([u, np.conj(u)]))
    return np.concatenate(out) if out else np.zeros(0, complex)


def _zpk_eval(z, p, k, zz):
    num = np.prod(zz[:, None] - np.asarray(z)[None, :], axis=1) if len(z) else np.ones(zz.shape)
    den = np.prod(zz[:, None] - np.asarray(p)[None, :], axis=1) if len(p) else np.ones(zz.shape)
    return k * num / den


def zoh(G, sample_rate_hz, delay_samples=0):
    """Zero-order-hold discretisation of a continuous SISO plant, optionally behind a delay.

    The exact sampled model of ``G`` between a DAC that holds ``u`` over each sample and a
    sampler of ``y``: ``Ad = e^{A T}``, ``Bd = int_0^T e^{A t} dt B`` (one matrix exponential,
    ``scipy.signal.cont2discrete``), ``Cd = C``, ``Dd = D``. ``delay_samples`` whole samples of
    computation delay are put in front (``u`` reaches the DAC that many samples later).
    """
    G = as_siso(G, "G")
    fs = _positive("sample_rate_hz", sample_rate_hz)
    if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)) \
            or delay_samples < 0:
        raise ValueError(f"delay_samples must be a non-negative integer, got {delay_samples!r}")
    A, B, C, D = matrices(G)
    if A.shape[0]:
        Ad, Bd, Cd, Dd, _ = sig.cont2discrete((A, B, C, D), 1.0 / fs, method="zoh")
    else:
        Ad, Bd, Cd, Dd = A, B, C, D
    Gd = (Ad, Bd, Cd, Dd)
    d = int(delay_samples)
    if d:
        # shift register z^-d in front of the plant: no feed-through left
        Ash = np.eye(d, k=-1)
        Bsh = np.zeros((d, 1))
        Bsh[0, 0] = 1.0
        Csh = np.zeros((1, d))
        Csh[0, -1] = 1.0
        n = Ad.shape[0]
        A2 = np.block([[Ash, np.zeros((d, n))], [Bd @ Csh, Ad]])
        B2 = np.vstack([Bsh, np.zeros((n, 1))])
        C2 = np.hstack([Dd @ Csh, Cd])
        Gd = (A2, B2, C2, np.zeros((1, 1)))
    return _discrete_ss(*Gd, 1.0 / fs)


def discrete_freqresp(sys, f_hz):
    """Complex response of a discrete SISO system at ``z = e^{i 2 pi f dt}`` (``f_hz`` in Hz).

    Evaluated by slycot ``tb05ad`` (python-control's ``horner``), one Hessenberg solve per
    frequency; above 64 states from one eigendecomposition of ``A`` (a modal sum) when its
    eigenvectors are well conditioned (condition number up to 1e8).
    """
    if not isinstance(sys, control.StateSpace) or not sys.isdtime(strict=True) \
            or sys.dt is True:
        raise ValueError("discrete_freqresp needs a discrete-time control.StateSpace with a "
                         "numeric dt")
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)):
        raise ValueError("frequencies contain NaN or inf")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"discrete_freqresp handles SISO systems, got {sys.noutputs}x{sys.ninputs}")
    zz = np.exp(2j * np.pi * f.ravel() * sys.dt)
    if sys.nstates == 0:
        return np.full(f.shape, float(np.asarray(sys.D)[0, 0]), dtype=complex)
    if sys.nstates > 64 and zz.size > 16:
        h = _eig_response(*matrices(sys), zz)
        if h is not None:
            return h.reshape(f.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = sys.horner(zz)
    return np.asarray(h)[0, 0].reshape(f.shape)


def _eig_response(A, B, C, D, zz, max_cond=1e8):
    """``C (z I - A)^-1 B + D`` from one eigendecomposition (a loop with a large structural
    model: a Hessenberg solve per frequency is O(n^3) each), or None when the eigenvectors are
    too ill-conditioned for it (nearly defective ``A``); the caller then solves per frequency."""
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > max_cond:
        return None
    cb = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
    out = np.empty(zz.size, complex)
    for i in range(0, zz.size, 256):          # blocks bound the memory to 256 x n
        z = zz[i:i + 256]
        out[i:i + 256] = (cb[None, :] / (z[:, None] - lam[None, :])).sum(axis=1)
    return out + D[0, 0]


def discrete_hinf_norm(sys, tol=1e-10):
    """H-infinity norm of a stable discrete SISO system, ``max |H(e^{i w dt})|``, and the
    frequency (Hz) where it is attained.

    The inverse bilinear map ``z = (k + s)/(k - s)``, ``k = 2 / dt``, carries the unit circle
    onto the imaginary axis (``z = e^{i w dt}`` to ``s = i k tan(w dt / 2)``) and the unit disc
    onto the left half plane, so the norm is that of the continuous system
    ``A = k (Ad + I)^-1 (Ad - I)``, ``B = k (Ad + I)^-1 Bd``, ``C = 2 Cd (Ad + I)^-1``,
    ``D = Dd - Cd (Ad + I)^-1 Bd``, computed by :func:`avi_helpers.reduction.hinf_norm`
    (``control.linfnorm``'s ``ab13dd`` under-estimated a lightly damped discrete peak by
    1.4e-4 relative at its tolerance 1e-8).
    """
    if not isinstance(sys, control.StateSpace) or not sys.isdtime(strict=True) or sys.dt is True:
        raise ValueError("discrete_hinf_norm needs a discrete-time control.StateSpace with a numeric dt")
    Ad, Bd, Cd, Dd = matrices(sys)
    n = Ad.shape[0]
    if n == 0:
        return float(np.abs(Dd).max()), 0.0
    lam = np.linalg.eigvals(Ad)
    if not np.abs(lam).max() < 1:
        raise ValueError(f"the system is not stable (largest pole modulus {np.abs(lam).max():.9g})")
    k = 2.0 / sys.dt
    M = Ad + np.eye(n)
    if np.linalg.cond(M) > 1e12:
        raise ValueError("the system has a pole at z = -1 (the Nyquist frequency): no bilinear image")
    lu = sla.lu_factor(M)
    A = k * sla.lu_solve(lu, Ad - np.eye(n))
    B = k * sla.lu_solve(lu, Bd)
    C = 2.0 * sla.lu_solve(lu, Cd.T, trans=1).T
    D = Dd - Cd @ sla.lu_solve(lu, Bd)
    val, wc = hinf_norm(state_space(A, B, C, D), tol=tol, return_freq=True)
    f = 0.5 / sys.dt if not np.isfinite(wc) else float(np.arctan(wc / k) / (np.pi * sys.dt))
    return float(val), f


@dataclass
class DiscreteLoop:
    """The sampled loop ``y = G_d u + w``, ``u = -F_d y``.

    Attributes
    ----------
    S : control.StateSpace
        ``w -> y`` (discrete sensitivity).
    poles : ndarray
        Closed-loop poles (z-plane).
    radius : float
        Largest pole modulus.
    decay_rate : float
        ``-ln(radius) / dt`` (1/s): the slowest decay, as a continuous real part.
    """

    S: control.StateSpace
    poles: np.ndarray
    radius: float
    decay_rate: float


def discrete_closed_loop(Gd, Fd):
    """The discrete loop ``y = G_d u + w``, ``u = -F_d y`` (both on the same ``dt``).

    The interconnection is the lower LFT of :func:`avi_helpers.lti.lft` (the same algebra in
    discrete time); its poles are the eigenvalues of the closed-loop ``A``.
    """
    for s, what in ((Gd, "Gd"), (Fd, "Fd")):
        if not isinstance(s, control.StateSpace) or not s.isdtime(strict=True) or s.dt is True:
            raise ValueError(f"{what} must be a discrete-time control.StateSpace with a numeric dt")
    if not np.isclose(Gd.dt, Fd.dt, rtol=1e-12, atol=0):
        raise ValueError(f"Gd and Fd have different sample periods ({Gd.dt} s, {Fd.dt} s)")
    Ag, Bg, Cg, Dg = matrices(Gd)
    n = Ag.shape[0]
    # [w, u] -> [y, y] with y = G u + w, closed by u = -F y
    P = state_space(Ag, np.hstack([np.zeros((n, 1)), Bg]), np.vstack([Cg, Cg]),
                    np.array([[1.0, Dg[0, 0]], [1.0, Dg[0, 0]]]))
    Fc = state_space(*matrices(Fd))
    A, B, C, D = matrices(lft(P, negate(Fc)))
    lam = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    r = float(np.abs(lam).max()) if lam.size else 0.0
    decay = float(-np.log(r) / Gd.dt) if r > 0 else np.inf
    return DiscreteLoop(S=_discrete_ss(A, B, C, D, Gd.dt), poles=lam, radius=r, decay_rate=decay)


# ----------------------------------------------------------------------------------------------
# second-order sections
# ----------------------------------------------------------------------------------------------

def _check_grid(fs, band, pd, n=2000):
    """Frequencies (Hz) from ``band[0]/100`` to just below Nyquist, log-spaced, plus the angle
    of every discrete pole (where lightly damped sections peak)."""
    lo = max(min(band[0] / 100, fs * 1e-6), fs * 1e-9)
    f = np.geomspace(lo, fs / 2 * (1 - 1e-9), n)
    ang = np.abs(np.angle(np.asarray(pd))) * fs / (2 * np.pi)
    ang = ang[(ang > lo) & (ang < fs / 2)]
    return np.unique(np.concatenate([f, ang]))


def sos_to_state_space(sos, dt):
    """The cascade of second-order sections as one discrete state space (a realisation of each
    section in series, first row first)."""
    sos = _check_sos(sos)
    out = None
    for row in sos:
        b, a = row[:3], row[3:]
        b, a = (b[:2], a[:2]) if a[2] == 0 and b[2] == 0 else (b, a)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            A, B, C, D = sig.tf2ss(b, a)
        s = state_space(A if A.size else np.zeros((0, 0)), B if A.size else np.zeros((0, 1)),
                        C if A.size else np.zeros((1, 0)), D)
        out = s if out is None else series(s, out)
    return _discrete_ss(*matrices(out), dt)


def _check_sos(sos):
    sos = np.asarray(sos, dtype=float)
    if sos.ndim != 2 or sos.shape[1] != 6 or sos.shape[0] == 0:
        raise ValueError(f"sos must be an n x 6 array, got shape {sos.shape}")
    if not np.all(np.isfinite(sos)):
        raise ValueError("sos contains NaN or inf")
    if not np.allclose(sos[:, 3], 1.0):
        raise ValueError("every section must have a0 = 1")
    return sos


def quantise_sos(sos, frac_bits):
    """The sections with every coefficient rounded to a multiple of ``2**-frac_bits``, as a
    fixed-point word with ``frac_bits`` fractional bits stores it (the integer bits needed are
    the user's choice: ``|a1| < 2`` needs one besides the sign; the first row carries the gain).
    ``a0`` stays 1."""
    sos = _check_sos(sos)
    if isinstance(frac_bits, bool) or not isinstance(frac_bits, (int, np.integer)) \
            or not 1 <= frac_bits <= 62:
        raise ValueError(f"frac_bits must be an integer from 1 to 62, got {frac_bits!r}")
    q = np.round(sos * 2.0 ** frac_bits) / 2.0 ** frac_bits
    q[:, 3] = 1.0
    return q


def fixed_point_check(sos, Gd, band_hz, frac_bits=(15, 23, 31), n_freq=500):
    """What rounding the section coefficients does, for each word of ``frac_bits`` fractional
    bits: the largest relative change of the cascade's response over ``band_hz``, the largest
    pole modulus of the quantised sections, and whether the loop with ``Gd`` stays stable.

    A reading aid, not a pass/fail check: poles of lightly damped, low-frequency sections sit
    close to ``z = 1`` when the sample rate is high, and the coefficients needed to place them
    grow in length as the sample rate rises.

    Returns a dict of lists, one entry per word: ``frac_bits``, ``band_max_rel_error``,
    ``section_pole_radius_max``, ``loop_pole_radius_max``, ``loop_stable``.
    """
    sos = _check_sos(sos)
    lo, hi = _band(band_hz)
    dt = Gd.dt
    wn = 2 * np.pi * np.geomspace(lo, hi, int(n_freq)) * dt
    _, h = sig.sosfreqz(sos, worN=wn)
    out = {"frac_bits": [], "band_max_rel_error": [], "section_pole_radius_max": [],
           "loop_pole_radius_max": [], "loop_stable": []}
    for b in frac_bits:
        q = quantise_sos(sos, b)
        _, hq = sig.sosfreqz(q, worN=wn)
        rad = max(float(np.abs(np.roots(r[3:])).max()) if r[5] else abs(float(r[4])) for r in q)
        loop = discrete_closed_loop(Gd, sos_to_state_space(q, dt))
        out["frac_bits"].append(int(b))
        out["band_max_rel_error"].append(float(np.max(np.abs(hq - h) / np.abs(h))))
        out["section_pole_radius_max"].append(rad)
        out["loop_pole_radius_max"].append(loop.radius)
        out["loop_stable"].append(bool(loop.radius < 1.0))
    return out


def controller_sos(F, sample_rate_hz, prewarp_hz, band_hz=None, rtol=1e-6):
    """Second-order sections of the Tustin-discretised controller, checked.

    Poles and zeros from :func:`tustin_zpk`; sections by ``scipy.signal.zpk2sos`` with
    ``pairing='nearest'`` (each pole pair, starting with the one closest to the unit circle,
    gets the nearest zeros; this keeps the peak gain of each section small). The rows come out
    with the poles closest to the unit circle last; all the gain sits in the first row (the
    other rows have ``b0 = 1``): scale between sections for a fixed-point word as its range
    requires.

    Returns
    -------
    sos : ndarray
        ``n x 6``, rows ``[b0, b1, b2, 1, a1, a2]``.
    error : float
        ``max |F_sos - F_d| / max(|F_d|, 1e-6 max |F_d|)`` over a grid from ``band_hz[0]/100``
        to the Nyquist frequency plus every pole angle.

    Raises
    ------
    InaccurateSections
        (a ``RuntimeError``) If ``error > rtol``.
    """
    fs, fp = _rates(sample_rate_hz, prewarp_hz)
    band = _band(band_hz) if band_hz is not None else (fp / 10, fp)
    rtol = _positive("rtol", rtol)
    z, p, gain = tustin_zpk(F, fs, fp)
    if p.size == 0:
        sos = np.array([[gain, 0.0, 0.0, 1.0, 0.0, 0.0]])
    else:
        sos = sig.zpk2sos(z, p, gain, pairing="nearest")
        # zpk2sos pads missing zeros with zeros at z = 0, which multiplies the filter by
        # z^(n_p - n_z), a time advance (zpk2sos([], [0.5], 1) is 1 / (1 - 0.5 z^-1)); each
        # padded zero sits in a row with b2 = 0: removing it delays that row's numerator,
        # [b0, b1, 0] -> [0, b0, b1]
        for _ in range(p.size - z.size):
            rows = np.flatnonzero((sos[:, 2] == 0) & (np.abs(sos[:, :3]).sum(axis=1) > 0))
            if rows.size == 0:
                raise InaccurateSections("no section holds a zero at the origin to remove")
            i = rows[-1]
            sos[i, :3] = [0.0, sos[i, 0], sos[i, 1]]
    Fd = tustin(F, fs, fp)
    f = _check_grid(fs, band, p)
    h = discrete_freqresp(Fd, f)
    _, hs = sig.sosfreqz(sos, worN=2 * np.pi * f / fs)
    floor = 1e-6 * np.abs(h).max()
    err = float(np.max(np.abs(hs - h) / np.maximum(np.abs(h), floor)))
    if not err <= rtol:
        raise InaccurateSections(f"the second-order sections differ from the discrete state space by "
                           f"{err:.3g} (relative) on the unit circle, above rtol = {rtol:g}")
    return sos, err


# ----------------------------------------------------------------------------------------------
# the verified discrete controller, files, loader
# ----------------------------------------------------------------------------------------------

@dataclass
class DiscreteController:
    """A continuous controller and its verified discrete-time implementation.

    Attributes
    ----------
    F, Fd : control.StateSpace
        Continuous controller and its prewarped Tustin discretisation (``dt = 1 / fs``).
    sos : ndarray
        ``n x 6`` second-order sections of ``Fd`` (columns :data:`SOS_COLUMNS`).
    Gd : control.StateSpace
        The zero-order-hold plant (with the computation delay) the loop was verified on.
    report : dict
        The verification numbers (see :func:`discretise_controller`).
    """

    F: control.StateSpace
    Fd: control.StateSpace
    sos: np.ndarray
    Gd: control.StateSpace
    report: dict


def discretise_controller(F, G, sample_rate_hz, prewarp_hz, band_hz, f_max_hz=None,
                          delay_samples=0, margin=1e-3, sos_rtol=1e-6, n_freq=2000,
                          frac_bits=(15, 23, 31)):
    """Discretise ``F`` (Tustin, prewarped at ``prewarp_hz``) and verify it on ``G`` (ZOH).

    Parameters
    ----------
    F, G : control.StateSpace
        Continuous SISO controller (``u = -F y``) and the plant it was designed for; ``F`` must
        stabilise ``G``.
    sample_rate_hz : float
        Sample rate of the implementation.
    prewarp_hz : float
        Frequency where the discrete controller equals the continuous one, below Nyquist (for
        example the band centre, ``sqrt(lo hi)``).
    band_hz : (float, float)
        The band over which the discrete and continuous responses are compared and ``|S|`` is
        reported.
    f_max_hz : float, optional
        Highest frequency of interest (default ``band_hz[1]``); the sample rate must be at
        least twice it.
    delay_samples : int
        Whole samples of computation delay between the sampler and the DAC (0: the output is
        computed at the sampling instant, as the discrete state space assumes).
    margin : float
        Required decay rate (1/s) of the slowest discrete closed-loop pole: every pole inside
        ``|z| < exp(-margin / fs)``.
    sos_rtol : float
        Tolerance on the relative difference between the SOS cascade and ``Fd``.
    n_freq : int
        Log-spaced points over ``band_hz``.
    frac_bits : tuple of int
        Fixed-point words (fractional bits) for which :func:`fixed_point_check` reports what
        rounding the section coefficients does (reported, not required).

    Returns
    -------
    DiscreteController
        With ``report`` holding ``prewarp_error`` (relative, at ``prewarp_hz``),
        ``band_max_rel_error`` / ``band_max_db_error`` / ``band_max_phase_error_deg`` of
        ``Fd`` against ``F`` over the band (the first at ``band_max_error_hz``), ``sos_error``, the discrete loop's
        ``pole_radius_max`` and ``decay_rate_per_s`` (None for a loop without states),
        ``s_band_max_db_discrete`` and ``s_band_max_db_continuous`` (same grid), ``s_peak_db_discrete`` / ``_continuous``
        (H-infinity norms of S, :func:`discrete_hinf_norm`) and their frequencies
        ``s_peak_hz_*``, ``decay_rate_continuous_per_s`` of the continuous loop, and
        ``fixed_point`` (:func:`fixed_point_check`).

    Raises
    ------
    ValueError
        For bad input.
    UnstableDiscreteLoop
        (a ``ValueError``) If the discrete loop, with the controller or with its SOS cascade,
        is not stable with the margin.
    InaccurateSections
        (a ``RuntimeError``) If the SOS cascade misses ``Fd`` by more than ``sos_rtol``.
    RuntimeError
        If the discrete controller misses the continuous one at the prewarp frequency.
    """
    F = as_siso(F, "F")
    G = as_siso(G, "G")
    fs, fp = _rates(sample_rate_hz, prewarp_hz)
    lo, hi = _band(band_hz)
    fmax = hi if f_max_hz is None else _positive("f_max_hz", f_max_hz)
    if fs < 2 * fmax:
        raise ValueError(f"sample_rate_hz = {fs:g} Hz is below twice the highest frequency of "
                         f"interest ({fmax:g} Hz): at least {2 * fmax:g} Hz is needed")
    if hi >= fs / 2:
        raise ValueError(f"band_hz reaches {hi:g} Hz, not below the Nyquist frequency {fs / 2:g} Hz")
    if margin != 0:
        margin = _positive("margin", margin)
    if isinstance(n_freq, bool) or not isinstance(n_freq, (int, np.integer)) or n_freq < 2:
        raise ValueError(f"n_freq must be an integer >= 2, got {n_freq!r}")
    cl_c = closed_loop(G, F)
    if not cl_c.stable:
        raise ValueError("F does not stabilise G in continuous time: nothing to discretise")

    Fd = tustin(F, fs, fp)
    wp = 2 * np.pi * fp
    hc = complex(freqresp(F, np.array([wp]))[0])
    hd = complex(discrete_freqresp(Fd, np.array([fp]))[0])
    prewarp_err = abs(hd - hc) / max(abs(hc), 1e-300)
    if not prewarp_err <= 1e-8:
        raise RuntimeError(f"the discrete controller misses the continuous one at the prewarp "
                           f"frequency by {prewarp_err:.3g} (relative): the realisation is "
                           "ill-conditioned at this sample rate")
    f = np.geomspace(lo, hi, int(n_freq))
    fc = freqresp(F, 2 * np.pi * f)
    fdr = discrete_freqresp(Fd, f)
    rel = np.abs(fdr - fc) / np.abs(fc)
    dbe = np.abs(20 * np.log10(np.abs(fdr) / np.abs(fc)))
    phe = np.abs(np.degrees(np.angle(fdr / fc)))

    Gd = zoh(G, fs, delay_samples)
    loop = discrete_closed_loop(Gd, Fd)
    r_ok = np.exp(-margin / fs)
    if not loop.radius < r_ok:
        # the loop gain at the Nyquist frequency says whether a higher rate can help at all
        ln = abs(complex(discrete_freqresp(Gd, np.array([fs / 2]))[0]
                         * discrete_freqresp(Fd, np.array([fs / 2]))[0]))
        hint = (f"the loop gain at the Nyquist frequency is {ln:.3g} > 1, where the delay turns the "
                "phase, so a higher sample rate cannot be expected to help: the controller must roll "
                "off (or be designed with the delay)"
                if ln > 1 and delay_samples else "raise the sample rate or redesign for the delay")
        raise UnstableDiscreteLoop(f"the discrete closed loop (ZOH plant, {delay_samples} sample(s) "
                                   f"of delay, Tustin controller at {fs:g} Hz) is not stable with "
                                   f"the margin: largest pole modulus {loop.radius:.9f}, limit "
                                   f"exp(-margin T) = {r_ok:.9f}; {hint}")
    sos, sos_err = controller_sos(F, fs, fp, (lo, hi), rtol=sos_rtol)
    loop_sos = discrete_closed_loop(Gd, sos_to_state_space(sos, 1.0 / fs))
    if not loop_sos.radius < r_ok:
        raise UnstableDiscreteLoop(f"the closed loop with the SOS cascade is not stable with the "
                                   f"margin: largest pole modulus {loop_sos.radius:.9f} "
                                   f"(limit {r_ok:.9f})")

    s_d = discrete_freqresp(loop.S, f)
    s_c = sensitivities(G, F, 2 * np.pi * f)[0]
    peak_d, f_peak_d = discrete_hinf_norm(loop.S)
    peak_c, w_peak_c = hinf_norm(cl_c.S, return_freq=True)
    report = {
        "sample_rate_hz": fs, "prewarp_hz": fp, "band_hz": [lo, hi], "f_max_hz": fmax,
        "delay_samples": int(delay_samples), "margin_per_s": float(margin),
        "prewarp_error": float(prewarp_err),
        "band_max_rel_error": float(rel.max()), "band_max_db_error": float(dbe.max()),
        "band_max_phase_error_deg": float(phe.max()),
        "band_max_error_hz": float(f[int(np.argmax(rel))]),
        "sos_error": sos_err, "sos_rtol": float(sos_rtol), "n_sections": int(sos.shape[0]),
        "pole_radius_max": loop.radius,
        "decay_rate_per_s": loop.decay_rate if loop.poles.size else None,
        "decay_rate_continuous_per_s": float(-cl_c.poles.real.max()) if cl_c.poles.size else None,
        "pole_radius_max_sos": loop_sos.radius,
        "controller_pole_radius_max": float(np.abs(np.linalg.eigvals(np.asarray(Fd.A))).max())
        if Fd.nstates else 0.0,
        "s_band_max_db_discrete": float(20 * np.log10(np.abs(s_d).max())),
        "s_band_max_db_continuous": float(20 * np.log10(np.abs(s_c).max())),
        "s_peak_db_discrete": float(20 * np.log10(peak_d)),
        "s_peak_db_continuous": float(20 * np.log10(peak_c)),
        "s_peak_hz_discrete": f_peak_d, "s_peak_hz_continuous": float(w_peak_c / (2 * np.pi)),
        "n_band_points": int(n_freq),
        "fixed_point": fixed_point_check(sos, Gd, (lo, hi), frac_bits),
    }
    return DiscreteController(F=F, Fd=Fd, sos=sos, Gd=Gd, report=report)


@dataclass
class ExportedController:
    """A controller as written to (or read from) disk.

    Attributes
    ----------
    F, Fd : control.StateSpace
        Continuous controller and discrete controller (``dt`` set), ``u = -F y``.
    sos : ndarray
        ``n x 6`` second-order sections of ``Fd`` (columns :data:`SOS_COLUMNS`).
    meta : dict
        Signal names and units, convention, discretisation, versions and the verification
        report of :func:`discretise_controller` (under ``"verification"``).
    paths : dict
        ``{"npz": Path, "mat": Path}`` of the files (only ``"npz"`` when loaded).
    """

    F: control.StateSpace
    Fd: control.StateSpace
    sos: np.ndarray
    meta: dict
    paths: dict = field(default_factory=dict)


def _name(name):
    if not isinstance(name, str) or not name or any(c in name for c in '/\\:*?"<>|') \
            or name.startswith("."):
        raise ValueError(f"name must be a non-empty file stem without path separators, got {name!r}")
    return name


def _label(what, x):
    if not isinstance(x, str) or not x.strip():
        raise ValueError(f"{what} must be a non-empty string, got {x!r}")
    return x


def _versions():
    out = {"avi_helpers": __version__}
    for d in ("numpy", "scipy", "control"):
        try:
            out[d] = _metadata.version(d)
        except _metadata.PackageNotFoundError:
            out[d] = "unknown"
    return out


def _mat_struct(d):
    """A metadata dict as ``savemat`` writes it (nested dicts become structs, None becomes '')."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _mat_struct(v)
        elif v is None:
            out[k] = ""
        elif isinstance(v, (list, tuple)):
            out[k] = np.asarray(v, dtype=float) if all(isinstance(x, (int, float)) for x in v) \
                else np.asarray([str(x) for x in v], dtype=object)
        else:
            out[k] = v
    return out


def export_controller(F, G, folder, name, sample_rate_hz, prewarp_hz, band_hz,
                      input_name="y", input_unit="N", output_name="u", output_unit="N",
                      description="", **verify_kw):
    """Discretise, verify and write a controller to ``folder/name.npz`` and ``folder/name.mat``.

    Parameters
    ----------
    F, G : control.StateSpace
        Continuous SISO controller (``u = -F y``) and the plant it was designed for.
    folder : str or Path
        Created if missing.
    name : str
        File stem.
    sample_rate_hz, prewarp_hz, band_hz
        As in :func:`discretise_controller` (which also takes ``f_max_hz``, ``delay_samples``,
        ``margin``, ``sos_rtol``, ``n_freq`` as keywords).
    input_name, input_unit, output_name, output_unit : str
        The controller's input (the plant's measured output) and output (the actuator
        command, before the minus sign of ``u = -F y``) and their units, for the metadata.
    description : str
        Free text stored with the metadata.

    Returns
    -------
    ExportedController
        What was written, verified (:func:`discretise_controller`); the files are read back
        and compared before returning.
    """
    name = _name(name)
    labels = {k: _label(k, v) for k, v in (("input_name", input_name), ("input_unit", input_unit),
                                           ("output_name", output_name),
                                           ("output_unit", output_unit))}
    if not isinstance(description, str):
        raise ValueError(f"description must be a string, got {type(description).__name__}")
    dc = discretise_controller(F, G, sample_rate_hz, prewarp_hz, band_hz, **verify_kw)
    fs, fp = dc.report["sample_rate_hz"], dc.report["prewarp_hz"]
    meta = {
        "name": name, "description": description, "convention": CONVENTION,
        "input": {"name": labels["input_name"], "unit": labels["input_unit"]},
        "output": {"name": labels["output_name"], "unit": labels["output_unit"]},
        "continuous_order": int(dc.F.nstates), "discrete_order": int(dc.Fd.nstates),
        "sample_rate_hz": fs, "dt_s": 1.0 / fs, "prewarp_hz": fp,
        "discretisation": "bilinear (Tustin) with prewarping: s = wp / tan(wp T / 2) (z - 1) / (z + 1), "
                          "wp = 2 pi prewarp_hz, T = dt_s",
        "plant_discretisation": "zero-order hold (exact for a DAC holding u over each sample), "
                                f"{dc.report['delay_samples']} samples of computation delay",
        "sos_columns": list(SOS_COLUMNS),
        "sos_format": "F_d(z) = prod over rows of (b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2), "
                      "a0 = 1; overall gain in the first row; rows ordered by scipy.signal.zpk2sos "
                      "(pairing 'nearest'): poles closest to the unit circle last",
        "versions": _versions(),
        "verification": dc.report,
    }
    A, B, C, D = matrices(dc.F)
    Ad, Bd, Cd, Dd = matrices(dc.Fd)
    arrays = {"A": A, "B": B, "C": C, "D": D, "Ad": Ad, "Bd": Bd, "Cd": Cd, "Dd": Dd,
              "dt": np.float64(1.0 / fs), "sos": dc.sos, "sample_rate_hz": np.float64(fs),
              "prewarp_hz": np.float64(fp)}
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    npz, mat = folder / f"{name}.npz", folder / f"{name}.mat"
    text = json.dumps(meta, indent=1, sort_keys=True)
    np.savez(npz, **arrays, meta_json=np.array(text))
    scipy.io.savemat(mat, {**arrays, "meta_json": text, "meta": _mat_struct(meta)},
                     oned_as="column", do_compression=False)
    load_controller(npz)                      # the loader's own checks
    with np.load(npz, allow_pickle=False) as z:
        nback = {k: z[k] for k in arrays}
    mback = scipy.io.loadmat(mat, squeeze_me=False)
    for k, v in arrays.items():
        if not (np.array_equal(nback[k], np.asarray(v))
                and np.array_equal(np.atleast_2d(mback[k]), np.atleast_2d(v))):
            raise RuntimeError(f"{k} read back from the written files differs from what was written")
    return ExportedController(F=dc.F, Fd=dc.Fd, sos=dc.sos, meta=meta, paths={"npz": npz, "mat": mat})


def load_controller(path):
    """Read a controller written by :func:`export_controller` from its ``.npz`` (no pickle).

    Returns
    -------
    ExportedController
        ``F`` (continuous), ``Fd`` (discrete, ``dt`` set), ``sos`` and ``meta``.

    Raises
    ------
    ValueError
        For a missing file, another format, missing or malformed arrays.
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"load_controller reads the .npz file, got {path.name!r} "
                         "(the .mat file is for MATLAB/Octave: scipy.io.loadmat reads it)")
    if not path.is_file():
        raise ValueError(f"no controller file at {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except ValueError as e:
        raise ValueError(f"{path.name} is not a controller file written by export_controller: "
                         f"{e}") from None
    missing = [k for k in _NPZ_KEYS if k not in data]
    if missing:
        raise ValueError(f"{path.name} lacks the arrays {missing}")
    for k in _NPZ_KEYS[:-1]:
        if not np.issubdtype(data[k].dtype, np.number) or not np.all(np.isfinite(data[k])):
            raise ValueError(f"{path.name}: {k} must be a finite numeric array")
    try:
        meta = json.loads(str(data["meta_json"]))
    except json.JSONDecodeError as e:
        raise ValueError(f"{path.name}: meta_json is not JSON ({e})") from None
    dt = float(data["dt"])
    if not dt > 0 or not np.isclose(dt * float(data["sample_rate_hz"]), 1.0, rtol=1e-12):
        raise ValueError(f"{path.name}: dt = {dt} does not match sample_rate_hz = "
                         f"{float(data['sample_rate_hz'])}")
    F = as_siso(state_space(*(data[k] for k in "ABCD")), "the stored controller")
    Fd = _discrete_ss(*(data[k] for k in ("Ad", "Bd", "Cd", "Dd")), dt)
    if Fd.ninputs != 1 or Fd.noutputs != 1:
        raise ValueError(f"{path.name}: the discrete controller is not SISO")
    return ExportedController(F=F, Fd=Fd, sos=_check_sos(data["sos"]), meta=meta,
                              paths={"npz": path})


def _fmt(x):
    return "–" if x is None else f"{x:.2f}"


def summary_table(exported):
    """A markdown table of the verification numbers of ``{label: ExportedController}``: the
    discrete controller's worst error against the continuous one over the band (dB and
    degrees), the SOS check, the slowest closed-loop pole, the worst in-band ``|S|`` of the
    discrete and of the continuous loop, and the loop with the rounded sections."""
    if not exported:
        return "No controller was written."
    bits = None
    rows = []
    for label, e in exported.items():
        r = e.meta["verification"]
        fx = r["fixed_point"]
        bits = bits or fx["frac_bits"]
        rows.append(f"| `{label}` | {e.F.nstates} | {r['band_max_db_error']:.3f} / "
                    f"{r['band_max_phase_error_deg']:.2f} | {r['sos_error']:.1e} | "
                    f"{r['pole_radius_max']:.6f} ({_fmt(r['decay_rate_per_s'])}) | "
                    f"{r['s_band_max_db_discrete']:.2f} / {r['s_band_max_db_continuous']:.2f} | "
                    + " / ".join("stable" if ok else "**unstable**" for ok in fx["loop_stable"]) + " |")
    lo, hi = next(iter(exported.values())).meta["verification"]["band_hz"]
    head = (f"| file | states | \\|F_d/F\\| error over {lo:g}–{hi:g} Hz: dB / ° | "
            "SOS against state space | largest closed-loop \\|z\\| (decay, 1/s) | "
            "worst \\|S\\| in band: discrete / continuous (dB) | "
            f"loop with the SOS rounded to {' / '.join(str(b) for b in bits or [])} fractional bits |\n"
            "|---|---|---|---|---|---|---|\n")
    return head + "\n".join(rows)
