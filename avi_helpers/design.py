"""H-infinity mixed-sensitivity design in Kwakernaak's form, Sec. 4.1 of the paper.

The problem is eq. (41),

    min_F || [ W1 S V ; W2 S F V ] ||_inf,   S = (1 + G F)^-1  (eq. (39)),

with the controller in negative feedback, ``u = -F y``, and the output disturbance entering
through the weight ``V = M D^-1`` of eq. (42): ``y = G u + V w``. The poles of ``V`` are put
on two lightly damped poles of ``G`` so that the controller does not cancel them.

What is here:

* a small weight builder (:func:`shelf`, :func:`band_weight`) instead of hand-typed
  polynomials, and :func:`v_weight` for ``V = M D^-1``;
* :func:`generalized_plant`, which realises ``y = G u + V w`` on ``G``'s own states when the
  poles of ``V`` are poles of ``G`` (the generalized plant is then minimal, and so is the
  controller), with the standard assumptions checked (:func:`check_assumptions`);
* :func:`synthesize`, a gamma bisection on slycot's fixed-gamma solver (``sb10ad`` with
  ``job=4``) that accepts a gamma only after the closed loop, formed here, is stable and its
  H-infinity norm, computed independently (``ab13dd``), is at most gamma;
* controller reduction by balanced truncation with the unstable modes kept
  (:func:`reduce_controller`), re-verified;
* a minimal realisation before zeros are judged, and the pole/zero-cancellation measures
  (:func:`minimal_controller`, :func:`cancellation_distances`).

python-control's ``mixsyn`` / ``hinfsyn`` are not used: on lightly damped plants they report
gammas the returned controller does not achieve, and can return destabilising controllers.
"""

import copy
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg as sla
import slycot

from .realization import is_stable, zeros
from .reduction import balanced_truncation, gramians, hinf_norm
from .lti import (as_siso as _as_ss, freqresp, lft, matrices as _mats, negate as _negate,
                  parallel as _parallel, series as _series, stable_unstable_split,
                  state_space as _ss)

__all__ = [
    "shelf", "band_weight", "VWeight", "v_weight", "lowest_modes", "design_model",
    "balanced_minimal",
    "GeneralizedPlant", "generalized_plant", "check_assumptions",
    "lft", "SynthesisResult", "synthesize", "fixed_gamma_controller",
    "stable_unstable_split", "ReducedController", "reduce_controller",
    "minimal_controller", "zeros", "freqresp", "cancellation_distances", "inverse_weight",
    "pointwise_gamma_bound", "weights_from_params", "Design", "mixed_sensitivity_design",
    "weight_sweep",
]


def _positive(name, x):
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {x!r}")
    if not (np.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be positive and finite, got {x}")
    return float(x)


# ----------------------------------------------------------------------------------------------
# Weights
# ----------------------------------------------------------------------------------------------

def shelf(f_corner_hz, g_low, g_high, order=1):
    """A biproper shelving weight: gain ``g_low`` at low and ``g_high`` at high frequency.

    Each of the ``order`` first-order sections has its pole and zero placed geometrically
    symmetric about ``f_corner_hz``, so that the transition is centred there and
    ``|W(i 2 pi f_corner)| = sqrt(g_low g_high)``.

    Parameters
    ----------
    f_corner_hz : float
        Centre of the transition (Hz).
    g_low, g_high : float
        Gains (absolute, not dB) for ``f -> 0`` and ``f -> inf``.
    order : int
        Number of first-order sections (slope ``20 * order`` dB/decade at most).

    Returns
    -------
    control.StateSpace
    """
    f = _positive("f_corner_hz", f_corner_hz)
    g0, gi = _positive("g_low", g_low), _positive("g_high", g_high)
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    wc = 2 * np.pi * f
    r = (g0 / gi) ** (1.0 / order)          # per-section ratio low/high
    wz, wp = wc * np.sqrt(r), wc / np.sqrt(r)
    k = gi ** (1.0 / order)
    sec = _ss([[-wp]], [[1.0]], [[k * (wz - wp)]], [[k]])   # k (s + wz)/(s + wp)
    out = sec
    for _ in range(order - 1):
        out = _series(out, sec)
    return out


def band_weight(f_lo_hz, f_hi_hz, g_low, g_band, g_high, order=1):
    """A band weight built from two shelves: ``g_low`` below ``f_lo``, ``g_band`` between,
    ``g_high`` above ``f_hi``.

    A band-pass weight (``g_band`` large) suits ``W1`` on ``S`` (eq. (40): ``|S| <= -20 dB``
    over 30-200 Hz); a band-stop weight (``g_band`` small) suits ``W2`` on ``S F`` (no control
    action outside the band). The two transitions interact when ``f_lo`` and ``f_hi`` are
    close; check the result with a frequency response.
    """
    f_lo, f_hi = _positive("f_lo_hz", f_lo_hz), _positive("f_hi_hz", f_hi_hz)
    if not f_lo < f_hi:
        raise ValueError(f"need f_lo_hz < f_hi_hz, got {f_lo} and {f_hi}")
    g0, gb, gi = (_positive(n, g) for n, g in (("g_low", g_low), ("g_band", g_band),
                                               ("g_high", g_high)))
    return _series(shelf(f_lo, g0, gb, order), shelf(f_hi, 1.0, gi / gb, order))


def inverse_weight(w_rad, weights, eps=0.0):
    """``|(prod(weights) + eps)^-1|`` on ``w_rad`` (the curves of Fig. 11; ``eps`` as in the paper)."""
    h = np.ones(np.shape(w_rad), dtype=complex)
    for W in weights:
        h = h * freqresp(_as_ss(W, "weight"), w_rad)
    return 1.0 / np.abs(h + eps)


# ----------------------------------------------------------------------------------------------
# V = M D^-1, eq. (42)
# ----------------------------------------------------------------------------------------------

def lowest_modes(G, n=2, max_damping=1.0):
    """The ``n`` lowest-frequency complex pole pairs of ``G`` (upper half plane), ascending.

    Poles with damping ratio ``>= max_damping`` (and real poles) are skipped.
    """
    lam = np.linalg.eigvals(_mats(_as_ss(G, "G"))[0])
    up = lam[lam.imag > 1e-9 * np.maximum(1.0, np.abs(lam))]
    up = up[-up.real / np.abs(up) < max_damping]
    up = up[np.argsort(np.abs(up))]
    if up.size < n:
        raise ValueError(f"G has only {up.size} complex pole pairs with damping below "
                         f"{max_damping}; {n} were asked for")
    return up[:n]


@dataclass
class VWeight:
    """``V = M D^-1`` of eq. (42) as a product of second-order sections.

    Attributes
    ----------
    poles : ndarray
        The upper-half-plane poles of ``V`` (the zeros of ``D``), i.e. the chosen plant poles
        ``p_n = a_n + i b_n``.
    zeros : ndarray
        The upper-half-plane zeros of ``V`` (the zeros of ``M``): same natural frequency,
        damping ``zeta_factor`` times that of ``p_n``. Closed-loop poles land on them.
    sys : control.StateSpace
        A separate (observable canonical per section) realisation, ``V(inf) = 1``.
    """

    poles: np.ndarray
    zeros: np.ndarray
    sys: control.StateSpace

    @property
    def dc_gain(self):
        return float(np.prod(np.abs(self.zeros) ** 2 / np.abs(self.poles) ** 2))


def v_weight(poles, zeta_factor=2.0, zeta_add=0.0):
    """``V = M D^-1`` of eq. (42) with ``D`` from the given poles and ``M`` from slightly more
    damped pairs at the same natural frequencies.

    ``D(s) = prod_n (s^2 - 2 a_n s + a_n^2 + b_n^2)`` for ``p_n = a_n + i b_n`` (``a_n < 0``;
    the paper prints ``+ 2 s a_n`` with ``a_n`` meaning ``|Re p_n|``). Each section of ``M`` is
    ``s^2 + 2 zeta_m w_n s + w_n^2`` with ``w_n = |p_n|`` and
    ``zeta_m = zeta_factor * zeta_n + zeta_add``. Then ``V`` is biproper with ``V(inf) = 1``
    and has a peak of about ``zeta_m / zeta_n`` at each ``w_n``; ``1/V`` has notches there,
    which is the paper's "notch filter ``m_n`` ... with a little higher damping".
    """
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    if poles.size == 0:
        raise ValueError("V needs at least one pole pair")
    zf, za = float(zeta_factor), float(zeta_add)
    if not (np.isfinite(zf) and np.isfinite(za)):
        raise ValueError("zeta_factor and zeta_add must be finite")
    A = np.zeros((0, 0)); B = np.zeros((0, 1)); C = np.zeros((1, 0)); D = np.ones((1, 1))
    out = _ss(A, B, C, D)
    zeros = []
    for p in poles:
        if not (p.real < 0 and p.imag > 0):
            raise ValueError(f"V's poles must be stable upper-half-plane poles, got {p}")
        wn, zp = abs(p), -p.real / abs(p)
        zm = zf * zp + za
        if not 0 < zm < 1:
            raise ValueError(f"the damping of M's section at {wn / 2 / np.pi:.3g} Hz is {zm:.3g}; "
                             "it must lie in (0, 1)")
        # (s^2 + 2 zm wn s + wn^2)/(s^2 + 2 zp wn s + wn^2) = 1 + (2 (zm - zp) wn s)/(den)
        Ai = np.array([[0.0, 1.0], [-wn ** 2, -2 * zp * wn]])
        Bi = np.array([[0.0], [1.0]])
        Ci = np.array([[0.0, 2 * (zm - zp) * wn]])
        out = _series(out, _ss(Ai, Bi, Ci, [[1.0]]))
        zeros.append(wn * (-zm + 1j * np.sqrt(1 - zm ** 2)))
    return VWeight(poles=poles, zeros=np.array(zeros), sys=out)


def balanced_minimal(sys, rtol=1e-9):
    """A balanced minimal realisation of a stable system: the square-root method keeping the
    Hankel singular values above ``rtol`` times the largest."""
    sys = _as_ss(sys, "system")
    Wc, Wo = gramians(sys)

    def fac(W):
        ev, U = np.linalg.eigh(0.5 * (W + W.T))
        return U * np.sqrt(np.clip(ev, 0.0, None))

    Lc, Lo = fac(Wc), fac(Wo)
    U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
    r = int(np.sum(hsv > rtol * hsv[0]))
    si = 1.0 / np.sqrt(hsv[:r])
    T = Lc @ Vt[:r].T * si
    Ti = (U[:, :r] * si).T @ Lo.T
    A, B, C, D = _mats(sys)
    return _ss(Ti @ A @ T, Ti @ B, C @ T, D)


def design_model(plant, order=8):
    """The design model ``G = 1 + G_D`` of Sec. 4: ``G_D`` is the balanced truncation to
    ``order`` states of the dynamic part ``H_1D^ss`` of a total-force model (the
    rigid-subframe model for the paper's design; the flexible one for the Sec. 3.4 variant);
    the feedthrough is kept exactly.

    The engine model's ``H_1D`` is numerically non-minimal (modes nearly orthogonal to the
    actuator); the reduction is that of :func:`avi_helpers.engine.analysis.balanced_reduction`
    (square-root balanced truncation in modal coordinates), the same one notebook 03 uses.

    Returns
    -------
    G : control.StateSpace
        The design model.
    info : dict
        The reduction's record (``error`` = ``||plant - G||_inf``, ``bound``, ``hsv``).
    """
    from .engine.analysis import balanced_reduction
    from .realization import ModalForm

    plant = _as_ss(plant, "plant")
    info = balanced_reduction(ModalForm(plant), order=order)
    A, B, C, _ = _mats(info["sys"])
    G = _ss(A, B, C, _mats(plant)[3])
    return G, info


# ----------------------------------------------------------------------------------------------
# The generalized plant of eq. (41)
# ----------------------------------------------------------------------------------------------

@dataclass
class GeneralizedPlant:
    """The generalized plant of eq. (41): inputs ``[w, u]``, outputs ``[z1, z2, y]``.

    ``z1 = W1 y``, ``z2 = W2 u``, ``y = G u + V w``; the controller is ``u = K y`` with
    ``K = -F``. ``states`` names the blocks of the state vector in order.
    """

    sys: control.StateSpace
    G: control.StateSpace
    W1: control.StateSpace
    W2: control.StateSpace
    V: control.StateSpace
    v_on_plant_states: bool
    states: dict = field(default_factory=dict)

    nw = 1
    nu = 1
    nz = 2
    ny = 1

    def closed_loop(self, F):
        """The closed loop ``w -> [z1, z2]`` with the controller ``F`` (``u = -F y``)."""
        return lft(self.sys, _negate(_as_ss(F, "F")))

    def direct(self, F, w_rad):
        """``[W1 S V, -W2 S F V]`` on ``w_rad``, computed from the frequency responses of the
        blocks (no generalized plant). The minus sign is that of ``u = -F y``."""
        g = freqresp(self.G, w_rad)
        f = freqresp(_as_ss(F, "F"), w_rad)
        s = 1.0 / (1.0 + g * f)
        v = freqresp(self.V, w_rad)
        return np.array([freqresp(self.W1, w_rad) * s * v,
                         -freqresp(self.W2, w_rad) * s * f * v])


def _modal_split(A, sel):
    """A real similarity ``x = T [x_s; x_r]`` block-diagonalising ``A`` with the eigenvalues
    ``sel`` (and conjugates) in ``x_s``. Returns ``T, Tinv, k`` with ``k`` the size of ``x_s``."""
    n = A.shape[0]
    lam = np.linalg.eigvals(A)
    tol = 1e-6 * np.maximum(1.0, np.abs(lam))
    want = np.zeros(n, bool)
    for p in sel:
        for q in (p, np.conj(p)):
            d = np.abs(lam - q)
            d[want] = np.inf
            i = int(np.argmin(d))
            if d[i] > 1e-6 * max(1.0, abs(q)):
                raise ValueError(f"{q} is not a pole of G (nearest {lam[i]})")
            want[i] = True
    k = int(want.sum())
    chosen = lam[want]

    def pick(re, im):        # scipy passes real and imaginary parts for the real Schur form
        x = complex(re, im)
        return bool(np.min(np.abs(chosen - x)) <= 1e-6 * max(1.0, abs(x)))

    T_, Z, sdim = sla.schur(A, output="real", sort=pick)
    if sdim != k:
        raise ValueError("could not separate the chosen poles of G (repeated eigenvalues?)")
    A11, A12, A22 = T_[:k, :k], T_[:k, k:], T_[k:, k:]
    X = sla.solve_sylvester(A11, -A22, -A12)          # A11 X - X A22 = -A12
    Tb = np.eye(n)
    Tb[:k, k:] = X
    T = Z @ Tb
    Tinv = np.linalg.solve(Tb, Z.T) if n else Tb
    return T, Tinv, k


def _poles_are_plant_poles(Ag, Av):
    lam, mu = np.linalg.eigvals(Ag), np.linalg.eigvals(Av)
    return bool(lam.size and all(np.min(np.abs(lam - q)) <= 1e-6 * max(1.0, abs(q)) for q in mu))


def generalized_plant(G, W1, W2, V=1.0, v_poles=None, v_on_plant_states="auto"):
    """The generalized plant of eq. (41) for ``min || [W1 S V ; W2 S F V] ||_inf``.

    Parameters
    ----------
    G : control.StateSpace
        The (SISO) design plant.
    W1, W2 : number, TransferFunction or StateSpace
        Weights on ``S`` and ``S F``. ``D12 = [W1(inf) G(inf); W2(inf)]`` must not vanish:
        ``W2`` biproper, or ``W1`` biproper when ``G`` is.
    V : number, VWeight, TransferFunction or StateSpace
        The disturbance weight, biproper (``D21 = V(inf) != 0``).
    v_poles : array_like, optional
        The poles of ``V`` when ``V`` is not a :class:`VWeight` (upper half plane).
    v_on_plant_states : {"auto", True, False}
        Realise ``y = G u + V w`` on ``G``'s own states, which needs the poles of ``V`` to be
        poles of ``G`` (the generalized plant is then minimal). ``"auto"`` does so when they
        are and gives ``V`` its own states otherwise; ``True`` insists (``ValueError`` if not
        possible). With its own states and poles shared with ``G`` the plant is not minimal and
        the controller has hidden modes exactly at those poles.

    Returns
    -------
    GeneralizedPlant

    Raises
    ------
    ValueError
        If an input is malformed or an assumption of the H-infinity problem fails
        (see :func:`check_assumptions`).
    """
    G = _as_ss(G, "G")
    W1 = _as_ss(W1, "W1")
    W2 = _as_ss(W2, "W2")
    if isinstance(V, VWeight):
        v_poles = V.poles if v_poles is None else v_poles
        V = V.sys
    V = _as_ss(V, "V")
    Ag, Bg, Cg, Dg = _mats(G)
    Av, Bv, Cv, Dv = _mats(V)
    ng = Ag.shape[0]
    if v_on_plant_states not in ("auto", True, False):
        raise ValueError(f"v_on_plant_states must be 'auto', True or False, got {v_on_plant_states!r}")
    if v_on_plant_states == "auto":
        on_plant = Av.shape[0] > 0 and _poles_are_plant_poles(Ag, Av)
    else:
        on_plant = bool(v_on_plant_states and Av.shape[0] > 0)
    if on_plant:
        if v_poles is None:
            v_poles = np.linalg.eigvals(Av)
            v_poles = v_poles[v_poles.imag > 0]
        T, Tinv, k = _modal_split(Ag, v_poles)
        if k != Av.shape[0]:
            raise ValueError(f"V has {Av.shape[0]} states but its poles match {k} poles of G")
        As, Cs = (Tinv @ Ag @ T)[:k, :k], (Cg @ T)[:, :k]
        # C_s (sI - A_s)^-1 b = C_v (sI - A_v)^-1 B_v  <=>  equal Markov parameters
        ws = max(np.abs(np.linalg.eigvals(As)).max(), 1e-300)
        O = np.vstack([Cs @ np.linalg.matrix_power(As / ws, i) for i in range(k)])
        mv = np.vstack([Cv @ np.linalg.matrix_power(Av / ws, i) @ Bv for i in range(k)])
        if np.linalg.cond(O) > 1e12:
            raise ValueError("the poles of V are (nearly) unobservable in G's output, so y = G u "
                             "+ V w cannot be realised on G's states; pass v_on_plant_states="
                             "False")
        b = np.linalg.solve(O, mv)
        Bw_g = T[:, :k] @ b
        wchk = np.abs(np.concatenate([np.linalg.eigvals(Av)])) * np.array([0.5, 1.0, 2.0])[:, None]
        wchk = wchk.ravel()
        lhs = freqresp(_ss(Ag, Bw_g, Cg, Dv), wchk)
        rhs = freqresp(V, wchk)
        if np.max(np.abs(lhs - rhs) / np.abs(rhs)) > 1e-6:
            raise RuntimeError("realising V on G's states failed its frequency-response check")
        Av_, Bv_, Cv_ = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    else:
        Bw_g = np.zeros((ng, 1))
        Av_, Bv_, Cv_ = Av, Bv, Cv
    A1, B1, C1, D1 = _mats(W1)
    A2, B2, C2, D2 = _mats(W2)
    nv, n1, n2 = Av_.shape[0], A1.shape[0], A2.shape[0]
    Z = np.zeros
    A = np.block([
        [Ag, Z((ng, nv)), Z((ng, n1)), Z((ng, n2))],
        [Z((nv, ng)), Av_, Z((nv, n1)), Z((nv, n2))],
        [B1 @ Cg, B1 @ Cv_, A1, Z((n1, n2))],
        [Z((n2, ng)), Z((n2, nv)), Z((n2, n1)), A2]])
    Bw = np.vstack([Bw_g, Bv_, B1 @ Dv, Z((n2, 1))])
    Bu = np.vstack([Bg, Z((nv, 1)), B1 @ Dg, B2])
    Cz1 = np.hstack([D1 @ Cg, D1 @ Cv_, C1, Z((1, n2))])
    Cz2 = np.hstack([Z((1, ng)), Z((1, nv)), Z((1, n1)), C2])
    Cy = np.hstack([Cg, Cv_, Z((1, n1)), Z((1, n2))])
    B = np.hstack([Bw, Bu])
    C = np.vstack([Cz1, Cz2, Cy])
    D = np.array([[D1[0, 0] * Dv[0, 0], D1[0, 0] * Dg[0, 0]],
                  [0.0, D2[0, 0]],
                  [Dv[0, 0], Dg[0, 0]]])
    sys = _ss(A, B, C, D)
    names = {"G": (0, ng), "V": (ng, ng + nv), "W1": (ng + nv, ng + nv + n1),
             "W2": (ng + nv + n1, ng + nv + n1 + n2)}
    P = GeneralizedPlant(sys=sys, G=G, W1=W1, W2=W2, V=V, v_on_plant_states=on_plant,
                         states=names)
    check_assumptions(P.sys, nw=1, nu=1, nz=2, ny=1)
    return P


def check_assumptions(P, nw, nu, nz, ny, tol=1e-8):
    """Check the standard H-infinity assumptions (A1)-(A4) and raise ``ValueError`` naming the
    one that fails.

    (A1) ``(A, B2)`` stabilisable and ``(C2, A)`` detectable (PBH test at every eigenvalue
    with non-negative real part); (A2) ``D12`` full column rank, ``D21`` full row rank;
    (A3) ``[A - jwI, B2; C1, D12]`` full column rank and (A4) ``[A - jwI, B1; C2, D21]`` full
    row rank for all real ``w``: with (A2) these fail exactly at the imaginary-axis
    unobservable modes of ``(A - B2 D12^+ C1, (I - D12 D12^+) C1)`` and uncontrollable modes of
    ``(A - B1 D21^+ C2, B1 (I - D21^+ D21))``, which is what is tested.
    """
    A, B, C, D = _mats(P)
    n = A.shape[0]
    if B.shape[1] != nw + nu or C.shape[0] != nz + ny:
        raise ValueError(f"the plant has {B.shape[1]} inputs and {C.shape[0]} outputs, expected "
                         f"{nw}+{nu} and {nz}+{ny}")
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D12, D21 = D[:nz, nw:], D[nz:, :nw]
    scale = max(1.0, np.abs(D).max())
    if np.linalg.matrix_rank(D12, tol=tol * scale) < nu:
        raise ValueError("D12 is not full column rank: the control input does not reach the "
                         "performance outputs directly; make W2 biproper (a non-zero gain at "
                         "infinite frequency), or W1 biproper when G is")
    if np.linalg.matrix_rank(D21, tol=tol * scale) < ny:
        raise ValueError("D21 is not full row rank: the disturbance does not reach the "
                         "measurement directly; make V biproper (V(inf) != 0)")
    if n:
        # a diagonal similarity (LAPACK gebal, powers of 2: exact) first, so that the verdicts
        # do not depend on how the states are scaled (a weight in companion form has entries
        # of 1e11 beside a plant's of 1); then each mode is judged on its own scale
        _, (dsc, _) = sla.matrix_balance(A, permute=False, separate=True)
        A = A * (1.0 / dsc)[:, None] * dsc[None, :]
        B, C = B / dsc[:, None], C * dsc[None, :]
        B1, B2 = B[:, :nw], B[:, nw:]
        C1, C2 = C[:nz], C[nz:]
    lam = np.linalg.eigvals(A) if n else np.zeros(0)

    def _rank_deficient(M, p):
        # smallest singular value against the scale of the mode and of the matrix's columns
        sv = np.linalg.svd(M, compute_uv=False)
        ref = max(abs(p), np.linalg.norm(A, 2) * 1e-6, np.finfo(float).tiny)
        return sv[n - 1] <= 1e-9 * ref if sv.size >= n else True

    unstable = lam[lam.real >= -1e-10 * np.maximum(np.abs(lam), np.finfo(float).tiny)]
    for p in unstable:
        if _rank_deficient(np.hstack([A - p * np.eye(n), B2]), p):
            raise ValueError(f"(A, B2) is not stabilisable: the mode at {p:.6g} rad/s is "
                             "unstable and not reachable from the control input")
        if _rank_deficient(np.vstack([A - p * np.eye(n), C2]), p):
            raise ValueError(f"(C2, A) is not detectable: the mode at {p:.6g} rad/s is "
                             "unstable and not seen by the measurement")
    # (A3): with D12 of full column rank, [A - sI, B2; C1, D12] loses column rank exactly at
    # the unobservable modes of (A - B2 D12^+ C1, (I - D12 D12^+) C1); (A4) is the dual.
    D12p, D21p = np.linalg.pinv(D12), np.linalg.pinv(D21)
    pairs = (("(A3) [A - jwI, B2; C1, D12] has full column rank",
              A - B2 @ D12p @ C1, ((np.eye(nz) - D12 @ D12p) @ C1), "obs"),
             ("(A4) [A - jwI, B1; C2, D21] has full row rank",
              A - B1 @ D21p @ C2, (B1 @ (np.eye(nw) - D21p @ D21)), "ctr"))
    for what, At, X, kind in pairs:
        if n == 0:
            continue
        for p in np.linalg.eigvals(At):
            if abs(p.real) > 1e-8 * max(1.0, abs(p)):
                continue
            M_ = (np.vstack([At - p * np.eye(n), X]) if kind == "obs"
                  else np.hstack([At - p * np.eye(n), X]))
            if _rank_deficient(M_, p):
                raise ValueError(f"assumption {what} fails at w = {p.imag:.6g} rad/s: the "
                                 "plant or a weight has a zero or pole on the imaginary axis "
                                 "there")


# ----------------------------------------------------------------------------------------------
# Closed loop and synthesis
# ----------------------------------------------------------------------------------------------

def _time_scale(P, w0):
    """``P(w0 s')``: the plant with frequencies divided by ``w0``."""
    A, B, C, D = _mats(P)
    return _ss(A / w0, B / w0, C, D)


def fixed_gamma_controller(P, gamma, w0=1.0, nu=1, ny=1):
    """slycot ``sb10ad`` (``job=4``: a suboptimal controller for this gamma only).

    The plant is time-scaled by ``w0`` (rad/s) first and the controller scaled back.
    Returns ``(K, rcond)`` with ``K`` for ``u = K y``; raises ``slycot`` errors as they come.
    """
    Ps = _time_scale(P, w0) if w0 != 1.0 else P
    A, B, C, D = _mats(Ps)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    out = slycot.sb10ad(n, m, p, nu, ny, float(gamma), A, B, C, D, job=4)
    Ak, Bk, Ck, Dk = out[1:5]
    rcond = out[-1]
    return _ss(Ak * w0, Bk * w0, Ck, Dk), np.asarray(rcond)


@dataclass
class SynthesisResult:
    """The outcome of :func:`synthesize`.

    Attributes
    ----------
    F : control.StateSpace
        The controller for ``u = -F y`` (the paper's ``F(s)``), full order.
    K : control.StateSpace
        The same controller for ``u = K y`` (``K = -F``).
    gamma : float
        The gamma the returned controller was designed for.
    gamma_opt : float
        The smallest verified gamma found by the bisection.
    gamma_lower : float
        The largest gamma refused (0 if none); the optimum lies in ``(gamma_lower, gamma_opt]``
        as far as the fixed-gamma solver can tell, to the relative tolerance ``rtol``.
    gamma_achieved : float
        The closed-loop H-infinity norm of the returned controller, computed independently.
    closed_loop : control.StateSpace
        ``w -> [z1, z2]`` with the returned controller.
    history : list of dict
        Every trial: gamma, accepted, reason, achieved norm.
    """

    F: control.StateSpace
    K: control.StateSpace
    gamma: float
    gamma_opt: float
    gamma_lower: float
    gamma_achieved: float
    closed_loop: control.StateSpace
    rtol: float
    norm_tol: float
    history: list = field(default_factory=list)

    @property
    def order(self):
        return self.F.nstates


def _try_gamma(P, gamma, w0, norm_tol, stab_margin):
    try:
        K, rcond = fixed_gamma_controller(P, gamma, w0=w0)
    except slycot.exceptions.SlycotError as e:      # infeasible or numerically refused
        info = getattr(e, "info", None)
        return None, dict(gamma=gamma, accepted=False, reason=f"sb10ad info={info}",
                          achieved=np.nan)
    cl = lft(P, K)
    lam = np.linalg.eigvals(_mats(cl)[0])
    if lam.size and lam.real.max() >= -stab_margin * max(1.0, np.abs(lam).max()):
        return None, dict(gamma=gamma, accepted=False, reason="closed loop unstable",
                          achieved=np.nan, max_real_pole=float(lam.real.max()))
    nrm = hinf_norm(cl, tol=1e-8)
    ok = nrm <= gamma * (1 + norm_tol)
    return ((K, cl, nrm) if ok else None), dict(
        gamma=gamma, accepted=bool(ok), reason="ok" if ok else "norm above gamma",
        achieved=nrm, rcond=[float(x) for x in rcond])


def synthesize(P, rtol=1e-3, norm_tol=1e-6, gamma_factor=1.05, gamma_start=1.0,
               w0=None, stab_margin=1e-10, max_iter=80):
    """H-infinity synthesis of eq. (41) by a verified gamma bisection.

    A gamma counts as achieved only if ``sb10ad`` returns a controller, the closed loop formed
    by :func:`lft` is stable and its H-infinity norm (``ab13dd``) is at most
    ``gamma (1 + norm_tol)``. The bisection runs (geometrically) until the largest refused and
    smallest accepted gamma differ by less than ``rtol`` relative. The returned controller is
    then designed at ``gamma_factor * gamma_opt`` (near the optimum the Riccati solutions are
    ill-conditioned and the controller has very fast poles) and verified again.

    Parameters
    ----------
    P : GeneralizedPlant or control.StateSpace
        The generalized plant (inputs ``[w, u]``, outputs ``[z1, z2, y]``, one ``u`` and ``y``).
    rtol : float
        Relative tolerance on ``gamma_opt``.
    norm_tol : float
        Relative slack allowed between the achieved norm and gamma.
    gamma_factor : float
        ``>= 1``; the design gamma relative to ``gamma_opt``.
    gamma_start : float
        First gamma tried.
    w0 : float, optional
        Time scaling (rad/s) for the solver; default the geometric mean of the magnitudes of
        the plant's poles (so 1 Hz to 2 kHz become 1e-2 .. 1e2 or so).

    Returns
    -------
    SynthesisResult

    Raises
    ------
    RuntimeError
        If no gamma up to ``1e8`` gives a verified controller.
    """
    if isinstance(P, GeneralizedPlant):
        P = P.sys
    if not isinstance(P, control.StateSpace):
        raise ValueError(f"P must be a GeneralizedPlant or StateSpace, got {type(P).__name__}")
    rtol = _positive("rtol", rtol)
    norm_tol = float(norm_tol)
    if not gamma_factor >= 1:
        raise ValueError(f"gamma_factor must be >= 1, got {gamma_factor}")
    check_assumptions(P, nw=P.ninputs - 1, nu=1, nz=P.noutputs - 1, ny=1)
    if w0 is None:
        lam = np.abs(np.linalg.eigvals(_mats(P)[0]))
        lam = lam[lam > 0]
        w0 = float(np.exp(np.mean(np.log(lam)))) if lam.size else 1.0
    history = []
    best = None
    hi = lo = None
    g = _positive("gamma_start", gamma_start)
    # bracket
    while True:
        res, rec = _try_gamma(P, g, w0, norm_tol, stab_margin)
        history.append(rec)
        if res is not None:
            best, hi = res, g
            break
        lo = g
        g *= 4.0
        if g > 1e8:
            raise RuntimeError("no gamma up to 1e8 gave a verified stabilising controller; "
                               f"last verdict: {rec['reason']}")
    if lo is None:
        g = hi
        while lo is None:
            g /= 4.0
            if g < 1e-8:
                lo = 0.0
                break
            res, rec = _try_gamma(P, g, w0, norm_tol, stab_margin)
            history.append(rec)
            if res is not None:
                best, hi = res, g
            else:
                lo = g
    it = 0
    while hi - lo > rtol * hi and it < max_iter:
        g = np.sqrt(lo * hi) if lo > 0 else 0.5 * hi
        res, rec = _try_gamma(P, g, w0, norm_tol, stab_margin)
        history.append(rec)
        if res is not None:
            best, hi = res, g
        else:
            lo = g
        it += 1
    gamma_opt = hi
    gamma = gamma_opt
    if gamma_factor > 1:
        res, rec = _try_gamma(P, gamma_factor * gamma_opt, w0, norm_tol, stab_margin)
        history.append(rec)
        if res is not None:
            best, gamma = res, gamma_factor * gamma_opt
    K, cl, nrm = best
    return SynthesisResult(F=_negate(K), K=K, gamma=float(gamma), gamma_opt=float(gamma_opt),
                           gamma_lower=float(lo), gamma_achieved=float(nrm), closed_loop=cl,
                           rtol=rtol, norm_tol=norm_tol, history=history)


def pointwise_gamma_bound(G, W1, W2, V, w_rad):
    """A lower bound on the optimal gamma of eq. (41), frequency by frequency.

    For any controller, at each ``w`` the value ``|W1 S V|^2 + |W2 S F V|^2`` is at least its
    minimum over a complex number ``f``, ``|V W1 W2|^2 / (|W1 G|^2 + |W2|^2)``. The maximum
    over ``w_rad`` of its square root bounds gamma_opt from below.
    """
    g, w1, w2, v = (freqresp(_as_ss(x, n), w_rad)
                    for x, n in ((G, "G"), (W1, "W1"), (W2, "W2"),
                                 (V.sys if isinstance(V, VWeight) else V, "V")))
    return float(np.max(np.abs(v * w1 * w2) / np.sqrt(np.abs(w1 * g) ** 2 + np.abs(w2) ** 2)))


# ----------------------------------------------------------------------------------------------
# Controller reduction, minimal realisation, zeros and cancellations
# ----------------------------------------------------------------------------------------------

def minimal_controller(F, tol=1e-9):
    """A minimal realisation of the controller (slycot ``tb01pd`` via ``control.minreal``),
    needed before zeros are judged: hidden modes would show up as exact pole/zero pairs.

    Returns ``(F_min, n_removed)``.
    """
    F = _as_ss(F, "F")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Fm = control.minreal(F, tol=tol, verbose=False)
    return Fm, F.nstates - Fm.nstates


@dataclass
class ReducedController:
    """A reduced controller, verified on the generalized plant it was designed for.

    Attributes
    ----------
    F : control.StateSpace
        Reduced controller (``u = -F y``).
    order : int
    n_unstable : int
        Unstable controller modes, kept unchanged.
    hsv : ndarray
        HSVs of the stable part of the (minimal) full controller.
    bound : float
        ``2 sum`` of the eliminated HSVs (bound on ``||F - F_r||_inf``).
    error : float
        ``||F - F_r||_inf`` (the unstable parts cancel exactly).
    closed_loop_stable : bool
    achieved : float
        Closed-loop H-infinity norm on the generalized plant (``nan`` if unstable).
    """

    F: control.StateSpace
    order: int
    n_unstable: int
    hsv: np.ndarray
    bound: float
    error: float
    closed_loop_stable: bool
    achieved: float


def reduce_controller(F, order, P=None, minimal_tol=1e-9):
    """Balanced truncation of the controller to ``order`` states, unstable modes kept.

    The controller is first made minimal, split into stable and unstable parts
    (:func:`stable_unstable_split`); the stable part is balanced and truncated to
    ``order - n_unstable`` states; the unstable part is kept as is. If the generalized plant
    ``P`` is given the closed loop is formed again and checked.

    Raises
    ------
    ValueError
        If ``order`` is below the number of unstable controller modes or above the order.
    """
    F = _as_ss(F, "F")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"order must be a non-negative integer, got {order!r}")
    Fm, _ = minimal_controller(F, tol=minimal_tol)
    if order > Fm.nstates:
        raise ValueError(f"order {order} exceeds the controller's minimal order {Fm.nstates}")
    Fs, Fu = stable_unstable_split(Fm)
    nu_ = Fu.nstates
    if order < nu_:
        raise ValueError(f"order {order} is below the {nu_} unstable controller modes, which "
                         "balanced truncation must keep")
    # a balanced minimal realisation of the stable part first (tb01pd can leave states with
    # HSVs at round-off level, which the balanced truncation refuses)
    Fs = balanced_minimal(Fs, rtol=minimal_tol)
    if order - nu_ >= Fs.nstates:
        raise ValueError(f"order {order} is not below the controller's minimal order "
                         f"{Fs.nstates + nu_}: nothing to reduce")
    bt = balanced_truncation(Fs, order=order - nu_)
    Fr = _parallel(bt.sys, Fu) if nu_ else bt.sys
    stable, ach = None, np.nan
    if P is not None:
        Psys = P.sys if isinstance(P, GeneralizedPlant) else P
        cl = lft(Psys, _negate(Fr))
        stable = is_stable(cl)
        ach = hinf_norm(cl, tol=1e-8) if stable else np.nan
    return ReducedController(F=Fr, order=Fr.nstates, n_unstable=nu_, hsv=bt.hsv,
                             bound=bt.bound, error=bt.error, closed_loop_stable=stable,
                             achieved=ach)


def cancellation_distances(F, G, max_damping=0.2, v_zeros=None, closed_loop_poles=None,
                           minimal_tol=1e-9):
    """Pole/zero-cancellation measures of a controller.

    Parameters
    ----------
    F : control.StateSpace
        The controller; a minimal realisation is taken first.
    G : control.StateSpace
        The design plant.
    max_damping : float
        Plant poles with damping ratio below this count as lightly damped.
    v_zeros : array_like, optional
        Zeros of ``M`` (upper half plane): the distance of each to the nearest closed-loop
        pole is reported.
    closed_loop_poles : array_like, optional
        Needed with ``v_zeros``.

    Returns
    -------
    dict
        ``plant_poles`` (lightly damped, upper half plane), ``controller_zeros`` (of the
        minimal controller), ``dist`` (for each plant pole, the distance in rad/s to the nearest
        controller zero), ``rel_dist`` (``dist / |pole|``), ``min_dist``, ``min_rel_dist``,
        ``n_removed`` (hidden modes removed by the minimal realisation) and, with ``v_zeros``,
        ``m_zero_cl_dist`` (rad/s) and ``m_zero_cl_rel_dist``.
    """
    Fm, nrem = minimal_controller(F, tol=minimal_tol)
    z = zeros(Fm)
    lam = np.linalg.eigvals(_mats(_as_ss(G, "G"))[0])
    lam = lam[(lam.imag > 0) & (-lam.real / np.abs(lam) < max_damping)]
    lam = lam[np.argsort(np.abs(lam))]
    if z.size:
        d = np.array([np.min(np.abs(z - p)) for p in lam])
    else:
        d = np.full(lam.shape, np.inf)
    out = dict(plant_poles=lam, controller_zeros=z, dist=d, rel_dist=d / np.abs(lam),
               min_dist=float(d.min()) if d.size else np.inf,
               min_rel_dist=float((d / np.abs(lam)).min()) if d.size else np.inf,
               n_removed=int(nrem))
    if v_zeros is not None:
        if closed_loop_poles is None:
            raise ValueError("v_zeros needs closed_loop_poles")
        cl = np.asarray(closed_loop_poles, dtype=complex)
        vz = np.asarray(v_zeros, dtype=complex)
        dm = np.array([np.min(np.abs(cl - q)) for q in vz])
        out.update(m_zeros=vz, m_zero_cl_dist=dm, m_zero_cl_rel_dist=dm / np.abs(vz))
    return out


# ----------------------------------------------------------------------------------------------
# The whole procedure from a parameter dictionary
# ----------------------------------------------------------------------------------------------

_BAND_KEYS = ("f_lo_hz", "f_hi_hz", "g_low", "g_band", "g_high", "order")


def weights_from_params(G, params):
    """``(W1, W2, V)`` from a parameter dictionary (the layout of ``data/design_spec.json``).

    ``params["W1"]`` and ``params["W2"]`` hold the :func:`band_weight` arguments
    (``f_lo_hz, f_hi_hz, g_low, g_band, g_high, order``); ``params["V"]`` is ``None`` (``V = 1``)
    or ``{"n_modes": 2, "zeta_factor": ...}`` for :func:`v_weight` on the ``n_modes``
    lowest-frequency poles of ``G``.
    """
    out = []
    for name in ("W1", "W2"):
        p = params.get(name)
        if not isinstance(p, dict):
            raise ValueError(f"params[{name!r}] must be a dict with keys {_BAND_KEYS}")
        missing = [k for k in _BAND_KEYS if k not in p]
        if missing:
            raise ValueError(f"params[{name!r}] lacks {missing}")
        out.append(band_weight(*(p[k] for k in _BAND_KEYS)))
    pv = params.get("V")
    if pv is None:
        V = 1.0
    else:
        V = v_weight(lowest_modes(G, int(pv.get("n_modes", 2))),
                     zeta_factor=pv.get("zeta_factor", 2.0), zeta_add=pv.get("zeta_add", 0.0))
    return out[0], out[1], V


@dataclass
class Design:
    """A complete mixed-sensitivity design: weights, plant, synthesis and reduced controller."""

    params: dict
    W1: control.StateSpace
    W2: control.StateSpace
    V: object
    P: GeneralizedPlant
    result: SynthesisResult
    reduced: object = None

    @property
    def F(self):
        """The reduced controller if there is one, else the full one."""
        return self.reduced.F if self.reduced is not None else self.result.F


def mixed_sensitivity_design(G, params, reduced_order=None, strict=True, **synth_kw):
    """Weights from ``params``, the generalized plant, the verified synthesis and, if
    ``reduced_order`` is given, the reduced controller verified on the same plant.

    Raises
    ------
    RuntimeError
        If ``strict`` and the reduced controller does not stabilise the design model (with
        ``strict=False`` the design is returned and ``reduced.closed_loop_stable`` is False).
    """
    W1, W2, V = weights_from_params(G, params)
    P = generalized_plant(G, W1, W2, V)
    res = synthesize(P, **synth_kw)
    red = None
    if reduced_order is not None and reduced_order < res.order:
        red = reduce_controller(res.F, reduced_order, P)
        if strict and not red.closed_loop_stable:
            raise RuntimeError(f"the controller reduced to order {reduced_order} does not "
                               "stabilise the design model")
    return Design(params=params, W1=W1, W2=W2, V=V, P=P, result=res, reduced=red)


def weight_sweep(G, spec_all, f_hz, controller_order=12, base=None, synth_kw=None):
    """The weight sweep and selection rule of ``data/design_spec.json`` on the design model ``G``.

    For each point of ``spec_all["sweep"]`` (``W1.g_band`` x ``W2.g_low``) the weights are
    ``base`` (default ``spec_all["weights_base"]``) with those two gains replaced; the
    controller is synthesised by :func:`mixed_sensitivity_design` (verified gamma iteration)
    and reduced to ``controller_order`` states. A design whose synthesis fails, or whose
    reduced controller does not stabilise ``G``, is kept as a row with ``stable = False``.
    The design chosen meets ``|S| <= spec_40.s_band_db`` over the band with the smallest
    worst ``|S F|`` below ``spec_40.sf_low_f_hz``; if none meets the band requirement, the
    one with the lowest worst in-band ``|S|`` is chosen and ``meets_band`` is False.

    Parameters
    ----------
    G : control.StateSpace
        The design model.
    spec_all : dict
        The parsed ``data/design_spec.json``.
    f_hz : array_like
        Evaluation grid (Hz) for :func:`avi_helpers.robustness.spec_metrics`.
    controller_order : int or None
        Order of the reduced controller (None: the full controller).
    base : dict, optional
        Weight parameters (the layout of ``weights_base``); ``base["V"] = None`` means V = 1.
    synth_kw : dict, optional
        Options of :func:`synthesize` (default: ``spec_all["synthesis"]``).

    Returns
    -------
    dict
        ``rows`` (one per sweep point: ``g_band, g_low, gamma, stable`` and the metrics, or
        ``error``), ``designs`` (``(g_band, g_low) -> Design``), ``chosen`` (its row),
        ``design`` (the chosen :class:`Design`), ``meets_band`` (bool).
    """
    from .robustness import spec_metrics

    spec = dict(spec_all["spec_40"], outband_hz=spec_all["evaluation"]["outband_hz"])
    if synth_kw is None:
        syn = spec_all["synthesis"]
        synth_kw = dict(rtol=syn["rtol"], gamma_factor=syn["gamma_factor"], norm_tol=syn["norm_tol"])
    base = copy.deepcopy(spec_all["weights_base"] if base is None else base)
    rows, designs = [], {}
    for g_band in spec_all["sweep"]["W1.g_band"]:
        for g_low in spec_all["sweep"]["W2.g_low"]:
            p = copy.deepcopy(base)
            p["W1"]["g_band"], p["W2"]["g_low"] = g_band, g_low
            try:
                dz = mixed_sensitivity_design(G, p, reduced_order=controller_order, strict=False,
                                              **synth_kw)
            except (RuntimeError, ValueError) as err:
                rows.append(dict(g_band=g_band, g_low=g_low, gamma=np.nan, stable=False,
                                 error=str(err)))
                continue
            designs[(g_band, g_low)] = dz
            rows.append(dict(g_band=g_band, g_low=g_low, gamma=dz.result.gamma,
                             **spec_metrics(G, dz.F, f_hz, spec)))
    ok = [r for r in rows if r["stable"]]
    if not ok:
        raise RuntimeError("no swept design stabilises the design model")
    meets = [r for r in ok if r["s_band_max_db"] <= spec["s_band_db"]]
    chosen = (min(meets, key=lambda r: r["sf_low_max_db"]) if meets
              else min(ok, key=lambda r: r["s_band_max_db"]))
    return dict(rows=rows, designs=designs, chosen=chosen,
                design=designs[(chosen["g_band"], chosen["g_low"])], meets_band=bool(meets))
