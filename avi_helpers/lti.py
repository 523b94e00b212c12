"""The LTI layer: building state-space systems from matrices, reading them back, and the
interconnections (series, parallel, negation, lower LFT, stable/unstable split) and the
frequency response that the design and robustness layers use.

Everything above the mechanical layers (weights, design, robustness) builds its state-space
systems through :func:`state_space` (python-control's ``ss``, with its deprecation notices
silenced and every matrix at least 2-D) and reads them through :func:`matrices` (float
copies of A, B, C, D), so that one place decides how systems are made.
"""

import warnings

import control
import numpy as np
import scipy.linalg as sla

__all__ = ["state_space", "matrices", "as_siso", "series", "parallel", "negate", "lft",
           "stable_unstable_split", "freqresp"]


def state_space(A, B, C, D):
    """``control.StateSpace`` of the four matrices (scalars and 1-D arrays promoted to 2-D)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return control.ss(np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C), np.atleast_2d(D))


def matrices(sys):
    """``(A, B, C, D)`` of a state-space system as 2-D float arrays (copies)."""
    return tuple(np.array(m, dtype=float, ndmin=2) for m in (sys.A, sys.B, sys.C, sys.D))


def as_siso(sys, what):
    """A SISO ``StateSpace`` of a number, transfer function or state-space system, checked finite;
    ``what`` names the argument in the error raised for anything else."""
    if isinstance(sys, (int, float, np.integer, np.floating)) and not isinstance(sys, bool):
        if not np.isfinite(sys):
            raise ValueError(f"{what} must be finite, got {sys}")
        return state_space(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[float(sys)]])
    if isinstance(sys, control.TransferFunction):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise ValueError(f"{what} must be a number, control.TransferFunction or StateSpace, "
                         f"got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"{what} must be SISO, got {sys.noutputs} outputs x {sys.ninputs} inputs")
    for name, m in zip("ABCD", matrices(sys)):
        if m.size and not np.all(np.isfinite(m)):
            raise ValueError(f"{what} has NaN or inf in its {name} matrix")
    return sys


def series(a, b):
    """``a * b`` for SISO state-space systems (b first, then a), without python-control."""
    Aa, Ba, Ca, Da = matrices(a)
    Ab, Bb, Cb, Db = matrices(b)
    na, nb = Aa.shape[0], Ab.shape[0]
    A = np.block([[Ab, np.zeros((nb, na))], [Ba @ Cb, Aa]])
    B = np.vstack([Bb, Ba @ Db])
    C = np.hstack([Da @ Cb, Ca])
    return state_space(A, B, C, Da @ Db)


def parallel(a, b):
    """``a + b`` for SISO state-space systems (block-diagonal states)."""
    Aa, Ba, Ca, Da = matrices(a)
    Ab, Bb, Cb, Db = matrices(b)
    return state_space(sla.block_diag(Aa, Ab), np.vstack([Ba, Bb]), np.hstack([Ca, Cb]), Da + Db)


def negate(K):
    """``-K`` (output matrices negated)."""
    A, B, C, D = matrices(K)
    return state_space(A, B, -C, -D)


def lft(P, K, nu=1, ny=1):
    """Lower linear fractional transformation: ``P`` (inputs ``[w, u]``, outputs ``[z, y]``)
    closed with ``u = K y``. Formed here from the matrices (no python-control interconnect).
    """
    A, B, C, D = matrices(P)
    Ak, Bk, Ck, Dk = matrices(K)
    nw, nz = B.shape[1] - nu, C.shape[0] - ny
    n, nk = A.shape[0], Ak.shape[0]
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    R = np.eye(nu) - Dk @ D22
    if np.linalg.cond(R) > 1e12:
        raise ValueError("the loop is ill-posed: I - D_K D22 is singular")
    Ri = np.linalg.inv(R)
    # u = Ri (Dk C2 x + Ck xk + Dk D21 w);  y = C2 x + D21 w + D22 u
    Ux, Uk, Uw = Ri @ Dk @ C2, Ri @ Ck, Ri @ Dk @ D21
    Yx, Yk, Yw = C2 + D22 @ Ux, D22 @ Uk, D21 + D22 @ Uw
    Acl = np.block([[A + B2 @ Ux, B2 @ Uk], [Bk @ Yx, Ak + Bk @ Yk]])
    Bcl = np.vstack([B1 + B2 @ Uw, Bk @ Yw])
    Ccl = np.hstack([C1 + D12 @ Ux, D12 @ Uk])
    Dcl = D11 + D12 @ Uw
    if nk == 0:
        Acl, Bcl, Ccl = Acl[:n, :n], Bcl[:n], Ccl[:, :n]
    return state_space(Acl, Bcl, Ccl, Dcl)


def stable_unstable_split(sys, margin=0.0):
    """Split ``sys = sys_s + sys_u`` with ``sys_s`` stable (poles with real part ``< -margin``)
    and ``sys_u`` holding the rest (no feedthrough). Ordered real Schur form plus a Sylvester
    equation decoupling the two blocks."""
    A, B, C, D = matrices(sys)
    n = A.shape[0]
    if n == 0:
        return sys, state_space(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.0]])
    T_, Z, k = sla.schur(A, output="real", sort=lambda re, im: re < -margin)
    A11, A12, A22 = T_[:k, :k], T_[:k, k:], T_[k:, k:]
    X = sla.solve_sylvester(A11, -A22, -A12) if 0 < k < n else np.zeros((k, n - k))
    Tb = np.eye(n)
    Tb[:k, k:] = X
    T = Z @ Tb
    Ti = np.linalg.solve(Tb, Z.T)
    At, Bt, Ct = Ti @ A @ T, Ti @ B, C @ T
    s = state_space(At[:k, :k], Bt[:k], Ct[:, :k], D)
    u = state_space(At[k:, k:], Bt[k:], Ct[:, k:], np.zeros_like(D))
    return s, u


def freqresp(sys, w_rad):
    """Complex frequency response of a SISO system on ``w_rad`` (rad/s).

    Evaluated by slycot ``tb05ad`` (Hessenberg form, one solve per frequency), which stays
    accurate when ``A`` is nearly defective, as closed loops with pole/zero cancellations and
    H-infinity controllers often are; a diagonalisation would lose digits there.
    """
    sys = as_siso(sys, "system")
    w = np.asarray(w_rad, dtype=float)
    if not np.all(np.isfinite(w)):
        raise ValueError("frequencies contain NaN or inf")
    if sys.nstates == 0:
        return np.full(w.shape, float(np.asarray(sys.D)[0, 0]), dtype=complex)
    if sys.nstates > 64:
        # large structural models (a user's plate, the full engine model): tb05ad reduces A to
        # Hessenberg form at every frequency, O(n^3) each; one eigendecomposition serves all
        # frequencies (with its own fallback when the eigenvectors are ill-conditioned)
        from .realization import frequency_response
        return frequency_response(sys, w.ravel()).reshape(w.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = sys.horner(1j * w.ravel())
    return np.asarray(h)[0, 0].reshape(w.shape)
