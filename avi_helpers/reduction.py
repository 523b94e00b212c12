"""Model reduction and norms: Gramians, Hankel singular values, balanced and modal truncation,
their error bounds (eqs. (22)-(25), (28)-(33), (38)), and balanced stochastic truncation
(a relative-error reduction). The H-infinity norm (eq. (32)) lives in :mod:`avi_helpers.norms`
and is re-exported here.

Every reduced model is verified before it is returned: it must be stable and its true
H-infinity error, computed with a proper norm algorithm, must respect the a-priori bound.
"""

from dataclasses import dataclass, field
import warnings

import control
import numpy as np
import scipy.linalg as sla

from .norms import hinf_norm, linf_norm, require_stable
from .realization import ModalForm, is_stable, working_realization

__all__ = ["hinf_norm", "gramians", "hankel_singular_values", "balanced_realization",
           "balanced_truncation", "BalancedTruncation", "modal_truncation", "ModalTruncation",
           "modal_sum_bound", "require_stable", "sdof_modal_ss", "sdof_gramians_closed_form",
           "sdof_hsv_closed_form", "balanced_state_modes"]


def gramians(sys):
    """Controllability and observability Gramians ``(W_c, W_o)`` of a stable system.

    Solves ``A W_c + W_c A^T + B B^T = 0`` and ``A^T W_o + W_o A + C^T C = 0``.
    """
    require_stable(sys)
    A, B, C = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    return 0.5 * (Wc + Wc.T), 0.5 * (Wo + Wo.T)


def _sqrt_factor(W):
    """A factor L with W = L L^T for a symmetric PSD W (eigen-based, robust to rank loss)."""
    ev, U = np.linalg.eigh(W)
    ev = np.clip(ev, 0.0, None)
    return U * np.sqrt(ev)


def hankel_singular_values(sys):
    """Hankel singular values, descending: ``sqrt(eig(W_c W_o))`` computed as the singular values
    of ``L_o^T L_c`` (real and non-negative by construction).

    HSVs are realisation-invariant, so the Gramians are solved where the Lyapunov equations
    are well conditioned: in the real modal form when the system is SISO and diagonalisable
    (for a model from :func:`~avi_helpers.realization.first_order_ss`, built in its scaled
    modal coordinates), else on the balanced ``A``; in both cases after a diagonal scaling
    that equalises the diagonals of the two Gramians.
    """
    A, B, C, D, _ = _gramian_realization(sys)
    _, _, (Lc, Lo) = _scaled_gramian_factors(A, B, C)
    return np.linalg.svd(Lo.T @ Lc, compute_uv=False)


def _gramian_realization(sys):
    """``(A, B, C, D, T)`` of a realisation of ``sys`` (``x_sys = T x``) in which Gramians are
    accurate: the real modal form of a SISO diagonalisable system, else the working
    realisation of :func:`~avi_helpers.realization.working_realization`."""
    require_stable(sys)
    if sys.ninputs == 1 and sys.noutputs == 1 and sys.nstates > 0:
        try:
            mf = ModalForm(sys)
            A, B, C, D = (np.asarray(m, dtype=float) for m in (mf.sys.A, mf.sys.B, mf.sys.C,
                                                                mf.sys.D))
            return A, B, C, D, np.asarray(mf.T)
        except (ValueError, RuntimeError):
            pass
    (A, B, C, D), T = working_realization(sys, with_transform=True)
    return A, B, C, D, T


def _scaled_gramian_factors(A, B, C):
    """Gramian factors after the diagonal scaling ``x = S x'`` that makes ``diag(W_c) =
    diag(W_o)``; returns ``(S, (A', B', C'), (L_c, L_o))`` in the scaled coordinates."""
    n = A.shape[0]
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    dc, do = np.abs(np.diag(Wc)), np.abs(np.diag(Wo))
    S = np.ones(n)
    ok = (dc > 0) & (do > 0)
    S[ok] = (dc[ok] / do[ok]) ** 0.25
    As, Bs, Cs = A * (1.0 / S)[:, None] * S[None, :], B / S[:, None], C * S[None, :]
    Wc = sla.solve_continuous_lyapunov(As, -Bs @ Bs.T)
    Wo = sla.solve_continuous_lyapunov(As.T, -Cs.T @ Cs)
    Wc, Wo = 0.5 * (Wc + Wc.T), 0.5 * (Wo + Wo.T)
    return S, (As, Bs, Cs), (_sqrt_factor(Wc), _sqrt_factor(Wo))


def _balance_once(A, B, C, keep=None):
    """One square-root balancing step on the states ``keep`` (default all): returns
    ``(hsv, T, Tinv)`` with ``x = T x_b`` (``T`` has ``len(keep)`` columns)."""
    S, (As, Bs, Cs), (Lc, Lo) = _scaled_gramian_factors(A, B, C)
    U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
    n = A.shape[0]
    hsv = hsv[:n]
    keep = np.arange(n) if keep is None else keep
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        si = 1.0 / np.sqrt(hsv[keep])
        T = (Lc @ Vt[keep].T * si) * S[:, None]
        Tinv = ((U[:, keep] * si).T @ Lo.T) / S[None, :]
    return hsv, T, Tinv


def balanced_realization(sys, rtol=1e-12):
    """Square-root balanced realisation of a stable, minimal system.

    The Gramians are solved in an accurate realisation (see :func:`hankel_singular_values`);
    a second balancing step on the result removes most of the first step's round-off.

    Returns
    -------
    sysb : control.StateSpace
        Balanced realisation: both Gramians equal ``diag(hsv)``.
    hsv : ndarray
        Hankel singular values, descending.
    T, Tinv : ndarray
        ``x_balanced = Tinv x``, ``x = T x_balanced``.

    Raises
    ------
    ValueError
        If the system is unstable or not minimal (an HSV below ``rtol * hsv[0]``).
    """
    A, B, C, D, T0 = _gramian_realization(sys)
    n = sys.nstates
    hsv, T1, T1i = _balance_once(A, B, C)
    if n and hsv[-1] <= rtol * hsv[0]:
        nmin = int(np.sum(hsv > rtol * hsv[0]))
        raise ValueError(f"system is not minimal: {n} states but only {nmin} Hankel singular "
                         f"values above {rtol:g} x the largest; take a minimal realisation first")
    A1, B1, C1 = T1i @ A @ T1, T1i @ B, C @ T1
    hsv2, T2, T2i = _balance_once(A1, B1, C1)
    if n and hsv2[-1] > rtol * hsv2[0]:
        T1, T1i, hsv = T1 @ T2, T2i @ T1i, hsv2
    T = T0 @ T1
    Tinv = T1i @ np.linalg.inv(T0)
    sysb = control.ss(T1i @ A @ T1, T1i @ B, C @ T1, D)
    return sysb, hsv, T, Tinv


@dataclass
class BalancedTruncation:
    """A verified balanced truncation.

    Attributes
    ----------
    sys : control.StateSpace
        The reduced model (balanced coordinates, same D).
    hsv : ndarray
        All Hankel singular values of the original system, descending.
    kept, eliminated : ndarray
        Zero-based indices of the kept and eliminated balanced states.
    bound : float
        The a-priori bound ``2 * sum(hsv[eliminated])`` of eq. (33).
    error : float
        The true ``||G - G_r||_inf``.
    """

    sys: control.StateSpace
    hsv: np.ndarray
    kept: np.ndarray
    eliminated: np.ndarray
    bound: float
    error: float = field(default=np.nan)


def _index_set(idx, n, what):
    idx = np.atleast_1d(np.asarray(idx))
    if idx.size and not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"{what} must be integer state indices, got {idx.tolist()}")
    idx = idx.astype(int)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise ValueError(f"{what} {idx.tolist()} out of range 0..{n - 1}")
    if np.unique(idx).size != idx.size:
        raise ValueError(f"{what} {idx.tolist()} has repeated entries")
    return np.sort(idx)


def balanced_truncation(sys, order=None, eliminate=None, tol=1e-10, rtol=1e-12):
    """Balanced truncation to ``order`` states, or eliminating a chosen set of balanced states.

    Parameters
    ----------
    sys : control.StateSpace
        Stable system; it need not be minimal as long as every kept balanced state has an
        HSV above ``rtol`` times the largest (square-root method on the kept states).
    order : int, optional
        Keep the ``order`` states with the largest HSVs (the classical procedure).
    eliminate : sequence of int, optional
        Zero-based indices (in descending-HSV order) of the balanced states to eliminate,
        e.g. ``[1, 2]`` for ``gamma_2, gamma_3`` of eq. (30). Give either ``order`` or
        ``eliminate``.
    tol : float
        Tolerance of the H-infinity norm used to verify the result.
    rtol : float
        Kept HSVs must exceed ``rtol * hsv[0]``.

    Returns
    -------
    BalancedTruncation
        Verified: the reduced model is stable and ``error <= bound``.
    """
    n = sys.nstates
    if (order is None) == (eliminate is None):
        raise ValueError("give exactly one of order or eliminate")
    if order is not None:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise ValueError(f"order must be an integer, got {order!r}")
        if not 0 <= order <= n:
            raise ValueError(f"order {order} out of range 0..{n} (the system has {n} states)")
        eliminate = np.arange(order, n)
    eliminated = _index_set(eliminate, n, "eliminate")
    kept = np.setdiff1d(np.arange(n), eliminated)
    A, B, C, D, _ = _gramian_realization(sys)
    S, (As, Bs, Cs), (Lc, Lo) = _scaled_gramian_factors(A, B, C)
    U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
    hsv = hsv[:n]
    tiny = kept[hsv[kept] <= rtol * hsv[0]]
    if tiny.size:
        nmin = int(np.sum(hsv > rtol * hsv[0]))
        raise ValueError(f"cannot keep balanced state(s) {tiny.tolist()}: their HSVs are below "
                         f"{rtol:g} x the largest (the system is numerically of order {nmin})")
    # square-root method on the kept states only: valid for non-minimal systems too
    si = 1.0 / np.sqrt(hsv[kept])
    T = Lc @ Vt[kept].T * si
    Tinv = (U[:, kept] * si).T @ Lo.T
    red = control.ss(Tinv @ As @ T, Tinv @ Bs, Cs @ T, D)
    bound = 2.0 * float(hsv[eliminated].sum())
    if not is_stable(red):
        raise RuntimeError("balanced truncation returned an unstable model (equal HSVs split "
                           "between kept and eliminated states?)")
    if not eliminated.size:
        return BalancedTruncation(red, hsv, kept, eliminated, bound, 0.0)
    err = hinf_norm(_difference(control.ss(As, Bs, Cs, D), red), tol=tol)
    slack = _hsv_accuracy(As, Bs, Cs, Lc, Lo, hsv, eliminated) + 2 * tol * max(err, bound)
    if err > bound + slack:
        raise RuntimeError(f"balanced truncation error {err:.6g} exceeds its bound {bound:.6g} "
                           f"by more than the computation's accuracy {slack:.3g}")
    return BalancedTruncation(red, hsv, kept, eliminated, bound, err)


def _hsv_accuracy(A, B, C, Lc, Lo, hsv, idx):
    """An estimate of the error of ``2 sum(hsv[idx])`` from the Lyapunov residuals of the
    computed Gramians: ``||dW|| <= ||R|| / sep`` with ``sep = 2 min |Re lambda|`` (exact for
    normal ``A``; nearly so in the modal form), and ``d sigma_k <= (||dWc|| ||Wo|| +
    ||Wc|| ||dWo||) / (2 sigma_k)``."""
    Wc, Wo = Lc @ Lc.T, Lo @ Lo.T
    Rc = A @ Wc + Wc @ A.T + B @ B.T
    Ro = A.T @ Wo + Wo @ A + C.T @ C
    sep = 2 * np.abs(np.linalg.eigvals(A).real).min()
    dWc, dWo = np.linalg.norm(Rc, 2) / sep, np.linalg.norm(Ro, 2) / sep
    nWc, nWo = np.linalg.norm(Wc, 2), np.linalg.norm(Wo, 2)
    sig = np.maximum(hsv[idx], 1e-300)
    return float(2 * np.sum(np.minimum((dWc * nWo + nWc * dWo) / (2 * sig),
                                       np.sqrt(dWc * nWo + nWc * dWo))))


def _difference(g1, g2):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return control.ss(g1) - control.ss(g2)


@dataclass
class ModalTruncation:
    """A verified modal truncation (eq. (31)).

    Attributes
    ----------
    sys : control.StateSpace
        The kept modes plus D.
    kept, removed : ndarray
        Zero-based mode indices of the :class:`ModalForm`.
    error : float
        ``||G - G_r||_inf = ||H_Sigma2||_inf``, eq. (31), computed on the removed modes.
    bound : float
        ``sum_r ||h_r^ss||_inf`` over the removed modes, eq. (38).
    """

    sys: control.StateSpace
    kept: np.ndarray
    removed: np.ndarray
    error: float
    bound: float


def modal_sum_bound(mf, modes, tol=1e-10):
    """``sum ||h_r^ss||_inf`` over ``modes`` of a :class:`ModalForm`, the bound of eq. (38)."""
    return float(sum(hinf_norm(mf.mode(r), tol=tol) for r in np.atleast_1d(modes)))


def modal_truncation(mf, keep, tol=1e-10):
    """Keep the modes ``keep`` of the :class:`ModalForm` ``mf`` (and D); verify eq. (31).

    Returns
    -------
    ModalTruncation
    """
    if not isinstance(mf, ModalForm):
        raise ValueError(f"expected a ModalForm, got {type(mf).__name__}")
    keep = mf._check_modes(keep)
    removed = np.setdiff1d(np.arange(mf.n_modes), keep)
    red = mf.truncate(keep)
    rest = mf.truncate(removed, with_d=False)
    err = hinf_norm(rest, tol=tol) if removed.size else 0.0
    bound = modal_sum_bound(mf, removed, tol=tol) if removed.size else 0.0
    if err > bound * (1 + 1e-8) + 1e-14:
        raise RuntimeError(f"modal truncation error {err:.6g} exceeds the modal-sum bound {bound:.6g}")
    return ModalTruncation(red, keep, removed, err, bound)


def sdof_modal_ss(omega0, eps, b=1.0, c=1.0):
    """The 1-DOF system in the modal form of eq. (20): ``A = [[-w0 eps, w0 sqrt(1-eps^2)],
    [-w0 sqrt(1-eps^2), -w0 eps]]``, ``B = [b, 0]^T``, ``C = [0, c]``."""
    if not (omega0 > 0 and 0 < eps < 1):
        raise ValueError(f"need omega0 > 0 and 0 < eps < 1, got omega0={omega0}, eps={eps}")
    wd = omega0 * np.sqrt(1 - eps**2)
    A = np.array([[-omega0 * eps, wd], [-wd, -omega0 * eps]])
    return control.ss(A, [[b], [0.0]], [[0.0, c]], 0.0)


def sdof_gramians_closed_form(omega0, eps, b=1.0, c=1.0):
    """Closed-form Gramians ``(W_c, W_o)`` of eq. (20), eqs. (22)-(23)."""
    r = np.sqrt(1 - eps**2)
    Wc = b**2 / (4 * omega0) * np.array([[(eps**2 + 1) / eps, -r], [-r, (1 - eps**2) / eps]])
    Wo = c**2 / (4 * omega0) * np.array([[(1 - eps**2) / eps, -r], [-r, (eps**2 + 1) / eps]])
    return Wc, Wo


def sdof_hsv_closed_form(omega0, eps, b=1.0, c=1.0):
    """Closed-form Hankel singular values ``(gamma_1, gamma_2)`` of eq. (20), eq. (24)."""
    pre = b**2 * c**2 * (1 - eps**2) / (16 * omega0**2 * eps**2)
    root = 2 * eps * np.sqrt(eps**2 + 1)
    return np.sqrt(pre * np.array([2 * eps**2 + 1 + root, 2 * eps**2 + 1 - root]))


def balanced_state_modes(sys, mf):
    """Which mode each balanced state belongs to: the share of each balanced state's direction
    in each mode's subspace of the modal form ``mf`` (Sec. 3.3, the interleaving pitfall).

    Returns
    -------
    share : (n_states, n_modes) ndarray
        Row ``i`` is balanced state ``i`` (descending HSV); rows sum to 1.
    """
    _, _, Tb, _ = balanced_realization(sys)
    Z = np.linalg.solve(np.asarray(mf.T), Tb)   # modal coordinates of each balanced direction
    # normalise modal coordinates by the modal form's own scale so that shares are comparable
    share = np.zeros((Z.shape[1], mf.n_modes))
    for r in range(mf.n_modes):
        share[:, r] = np.sum(Z[mf.states(r)] ** 2, axis=0)
    return share / share.sum(axis=1, keepdims=True)


# ----------------------------------------------------------------------------------------------
# Relative-error reduction: balanced stochastic truncation
# ----------------------------------------------------------------------------------------------

@dataclass
class StochasticTruncation:
    """A verified balanced stochastic truncation (a relative-error reduction).

    Attributes
    ----------
    sys : control.StateSpace
        The reduced model (same D).
    sigma : ndarray
        All stochastic (phase-matching) singular values of the original system, descending,
        each in ``[0, 1)``.
    order : int
        States kept.
    bound : float
        The a-priori relative-error bound ``prod_{i > r} (1 + sigma_i)/(1 - sigma_i) - 1`` on
        ``||G^-1 (G - G_r)||_inf``.
    error : float
        The true ``||G^-1 (G - G_r)||_inf`` (L-infinity norm if ``G`` has zeros in the right
        half plane).
    zeros : ndarray
        Zeros of the reduced model.
    zeros_full : ndarray
        Zeros of the original model.
    zero_match : ndarray
        For each zero of the reduced model, the distance (rad/s) to the nearest zero of the
        original model.
    minimum_phase : bool
        Every zero of the reduced model has a negative real part.
    full_minimum_phase : bool
        Every zero of the original model has a negative real part.
    """

    sys: control.StateSpace
    sigma: np.ndarray
    order: int
    bound: float
    error: float
    zeros: np.ndarray
    zeros_full: np.ndarray
    zero_match: np.ndarray
    minimum_phase: bool
    full_minimum_phase: bool


def _siso_zeros(sys):
    from .realization import zeros
    return zeros(sys)


def relative_error_norm(G, Gr, tol=1e-10):
    """``||G^-1 (G - G_r)||_inf`` for SISO ``G`` with a non-zero feedthrough.

    ``G^-1 G_r - 1`` is formed as one state-space system from ``G^-1 = (A - B D^-1 C,
    B D^-1, -D^-1 C, D^-1)``. When ``G`` has right-half-plane zeros the system is unstable and
    the L-infinity norm (the peak over the imaginary axis, :func:`~avi_helpers.norms.linf_norm`,
    not slycot's ``ab13dd``) is returned.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (G.A, G.B, G.C, G.D))
    Ar, Br, Cr, Dr = (np.asarray(m, dtype=float) for m in (Gr.A, Gr.B, Gr.C, Gr.D))
    if D.shape != (1, 1) or Dr.shape != (1, 1):
        raise ValueError("relative_error_norm needs SISO systems")
    if abs(D[0, 0]) == 0:
        raise ValueError("G has zero feedthrough: G^-1 is improper, the relative error unbounded")
    di = 1.0 / D[0, 0]
    Ai, Bi, Ci, Di = A - B @ C * di, B * di, -C * di, np.array([[di]])
    n, nr = A.shape[0], Ar.shape[0]
    # G^-1 G_r : G_r first, then G^-1
    Ae = np.block([[Ar, np.zeros((nr, n))], [Bi @ Cr, Ai]])
    Be = np.vstack([Br, Bi @ Dr])
    Ce = np.hstack([Di @ Cr, Ci])
    De = Di @ Dr - 1.0
    E = control.ss(Ae, Be, Ce, De)
    if is_stable(E):
        return hinf_norm(E, tol=tol)
    return linf_norm(E, tol=tol)


def _well_conditioned(sys):
    """``sys`` in the realisation of :func:`_gramian_realization` (the real modal form where
    it exists), as a state-space system with the same transfer function."""
    A, B, C, D, _ = _gramian_realization(sys)
    return control.ss(A, B, C, D)


def _stochastic_balance(sys):
    """Zeros, the well-conditioned realisation, both stochastic Gramians, their factors and
    the SVD of ``L_o^T L_c`` (the stochastic singular values) of a checked system."""
    n = sys.nstates
    z_full = _siso_zeros(sys)
    on_axis = z_full[np.abs(z_full.real) <= 1e-9 * np.maximum(1.0, np.abs(z_full))]
    if on_axis.size:
        raise ValueError(f"the system has a zero on the imaginary axis ({on_axis[0]:.6g}): its "
                         "relative error is unbounded there and no stochastic balancing exists")
    work = _well_conditioned(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (work.A, work.B, work.C, work.D))
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wc = 0.5 * (Wc + Wc.T)
    Bw = Wc @ C.T + B @ D.T
    R = D @ D.T
    try:
        X = sla.solve_continuous_are(A, Bw, np.zeros_like(A), R, s=C.T)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise RuntimeError("the spectral-factor Riccati equation has no stabilising solution "
                           f"(a zero on the imaginary axis?): {err}") from None
    Q = -0.5 * (X + X.T)
    Acl = A - Bw @ np.linalg.solve(R, C - Bw.T @ Q)
    if n and np.linalg.eigvals(Acl).real.max() >= 0:
        raise RuntimeError("the spectral-factor Riccati solution is not stabilising")
    Lc, Lo = _sqrt_factor(Wc), _sqrt_factor(Q)
    U, sig, Vt = np.linalg.svd(Lo.T @ Lc)
    sig = sig[:n]
    if n and sig[0] >= 1.0:
        raise RuntimeError(f"largest stochastic singular value {sig[0]:.6g} is not below 1: "
                           "the Riccati solution is inaccurate")
    return z_full, work, Wc, Q, Lc, Lo, U, sig, Vt


def stochastic_singular_values(sys):
    """The stochastic (phase-matching) singular values of a stable SISO system with a non-zero
    feedthrough and no zeros on the imaginary axis, descending, each in ``[0, 1)``
    (the quantities :func:`stochastic_truncation` truncates)."""
    _check_stochastic_input(sys)
    return _stochastic_balance(sys)[7]


def _check_stochastic_input(sys):
    if not isinstance(sys, control.StateSpace):
        raise ValueError(f"system must be a control.StateSpace, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"stochastic truncation needs a SISO system, got {sys.noutputs}x{sys.ninputs}")
    require_stable(sys)
    D0 = float(np.asarray(sys.D)[0, 0])
    if D0 == 0.0 or not np.isfinite(D0):
        raise ValueError("stochastic truncation needs a non-zero feedthrough D (G^-1 proper)")


def stochastic_truncation(sys, order, tol=1e-10, rtol=1e-12):
    """Balanced stochastic truncation (BST, Desai-Pal / Green), a relative-error reduction.

    ``W_c`` is the controllability Gramian of ``G``; ``W_o`` the observability Gramian of the
    stable minimum-phase spectral factor ``W`` with ``W~ W = G G~``, the stabilising solution
    of ``A^T Q + Q A + (C - B_W^T Q)^T (D D^T)^-1 (C - B_W^T Q) = 0``, ``B_W = W_c C^T + B D^T``.
    The stochastic singular values ``sigma_i = sqrt(eig(W_c Q))`` lie in ``[0, 1)``; truncating
    the balanced states with the smallest gives a stable reduced model with

        ``||G^-1 (G - G_r)||_inf <= prod_{i > r} (1 + sigma_i)/(1 - sigma_i) - 1``

    and, when ``G`` is minimum-phase, a minimum-phase ``G_r`` (classical balanced truncation
    keeps neither property for the zeros: a lightly damped zero can cross the imaginary axis).

    Parameters
    ----------
    sys : control.StateSpace
        Stable SISO system with a non-zero feedthrough and no zeros on the imaginary axis.
    order : int
        States kept.
    tol : float
        Tolerance of the norm used to verify the result.
    rtol : float
        Kept stochastic singular values must exceed ``rtol`` times the largest.

    Returns
    -------
    StochasticTruncation
        Verified: stable, the true relative error within the bound, and (if the original is
        minimum-phase) minimum-phase; ``zero_match`` shows how far each zero moved.

    Raises
    ------
    ValueError
        On malformed input (not SISO, unstable, zero feedthrough, order out of range).
    RuntimeError
        If the Riccati equation has no stabilising solution (zeros on the imaginary axis) or
        the result fails a check.
    """
    _check_stochastic_input(sys)
    n = sys.nstates
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
        raise ValueError(f"order must be an integer, got {order!r}")
    if not 0 <= order <= n:
        raise ValueError(f"order {order} out of range 0..{n} (the system has {n} states)")
    z_full, work, Wc, Q, Lc, Lo, U, sig, Vt = _stochastic_balance(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (work.A, work.B, work.C, work.D))
    kept = np.arange(order)
    if order and sig[order - 1] <= rtol * sig[0]:
        nmin = int(np.sum(sig > rtol * sig[0]))
        raise ValueError(f"cannot keep {order} states: the system is numerically of order {nmin}")
    si = 1.0 / np.sqrt(sig[kept])
    T = Lc @ Vt[kept].T * si
    Tinv = (U[:, kept] * si).T @ Lo.T
    red = control.ss(Tinv @ A @ T, Tinv @ B, C @ T, D)
    if not is_stable(red):
        raise RuntimeError("stochastic truncation returned an unstable model")
    tail = sig[order:]
    bound = float(np.prod((1 + tail) / (1 - tail)) - 1.0)
    err = relative_error_norm(sys, red, tol=tol) if order < n else 0.0
    if err > bound * (1 + 1e-6) + 1e-10:
        raise RuntimeError(f"relative error {err:.6g} exceeds the stochastic-truncation bound "
                           f"{bound:.6g}")
    z_red = _siso_zeros(red)
    full_mp = bool(z_full.size == 0 or z_full.real.max() < 0)
    red_mp = bool(z_red.size == 0 or z_red.real.max() < 0)
    if full_mp and not red_mp:
        raise RuntimeError("stochastic truncation of a minimum-phase model returned a "
                           f"non-minimum-phase one (zero at {z_red[np.argmax(z_red.real)]:.6g})")
    match = (np.array([np.min(np.abs(z_full - z)) for z in z_red]) if z_full.size
             else np.full(z_red.shape, np.inf))
    return StochasticTruncation(red, sig, int(order), bound, float(err), z_red, z_full, match,
                                red_mp, full_mp)


__all__ += ["StochasticTruncation", "stochastic_truncation", "stochastic_singular_values",
            "relative_error_norm"]
