"""The H-infinity norm of eq. (32), certified, and the frequency response it is searched on.

:func:`hinf_norm` finds the peak of ``sigma_max(G(i w))`` on an accurate frequency response
(the structure's own FRF for a model of a structure), refines every candidate peak, and
certifies the result with the Hamiltonian eigenvalue test at ``gamma (1 + tol)``.
"""

import control
import numpy as np
import scipy.linalg as sla

from .realization import (block_eig, frequency_response_function, is_stable,
                          second_order_source, working_realization)

__all__ = ["hinf_norm", "require_stable", "FrequencyEvaluator"]


def require_stable(sys, what="system"):
    """Raise ``ValueError`` if ``sys`` has a pole with non-negative real part."""
    if not isinstance(sys, control.StateSpace):
        raise ValueError(f"{what} must be a control.StateSpace, got {type(sys).__name__}")
    A = np.asarray(sys.A, dtype=float)
    if A.size and not np.all(np.isfinite(A)):
        raise ValueError(f"{what} has NaN or inf in its A matrix")
    if not is_stable(sys):
        pmax = np.linalg.eigvals(A).real.max()
        raise ValueError(f"{what} is not stable (largest pole real part {pmax:.4g}); "
                         "the H-infinity norm and Gramians need a stable system")


def hinf_norm(sys, tol=1e-10, return_freq=False):
    """H-infinity norm, eq. (32): ``sup_w sigma_max(G(i w))`` of a stable system.

    The peak is searched on an accurate frequency response (a model of a structure from its
    M, C, K, see :func:`~avi_helpers.realization.frequency_response`; any other one balanced
    and diagonalised, or solved per frequency if nearly defective): at zero frequency, at
    every pole's natural and damped frequency and on a +/- 4 half-bandwidth comb around it,
    on a log grid, and at infinity (``sigma_max(D)``); each local maximum within 10 % of the
    largest is refined by Brent's method. The candidate ``gamma`` is then tested with the
    Hamiltonian matrix of the level set ``sigma_max(G(i w)) = gamma (1 + tol)`` (Boyd-Balakrishnan /
    Bruinsma-Steinbuch): the frequencies of its (numerically) imaginary eigenvalues and the
    midpoints between them are searched too, until no frequency raises the value by more
    than ``tol`` relative. The returned value is attained at the returned frequency (a lower
    bound up to the round-off of the frequency response); slycot's ``ab13dd`` (behind
    ``control.linfnorm``) is not used: it under-estimated lightly damped peaks by up to 3e-3
    relative and over-estimated an error system at its round-off level.

    Parameters
    ----------
    sys : control.StateSpace
        Stable system (an unstable one is refused: its L-inf norm is not an H-inf norm).
    tol : float
        Relative accuracy of the norm (at least 1e-14).
    return_freq : bool
        Also return the frequency (rad/s) of the peak (``inf`` if the supremum is
        ``sigma_max(D)``, approached at infinite frequency).
    """
    require_stable(sys)
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be positive, got {tol!r}")
    tol = max(float(tol), 1e-14)
    D = np.asarray(sys.D, dtype=float)
    d_norm = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if sys.nstates == 0:
        return (d_norm, 0.0) if return_freq else d_norm
    ev = FrequencyEvaluator(sys)
    val, wpk = ev.peak(tol)
    if d_norm >= val:
        val, wpk = d_norm, np.inf
    return (val, wpk) if return_freq else val


class FrequencyEvaluator:
    """sigma_max(G(i w)) of a stable system on an accurate realisation, and its peak search."""

    def __init__(self, sys):
        A, B, C, D = working_realization(sys)
        self.A, self.B, self.C, self.D = A, B, C, D
        # a model of a structure is evaluated by its own (exact, mode-by-mode) FRF
        self.structured = second_order_source(sys) is not None
        self.frf = frequency_response_function(sys) if self.structured else None
        self.n = A.shape[0]
        lam, V = block_eig(A)
        self.lam = lam
        self.modal = bool(np.isfinite(np.linalg.cond(V)) and np.linalg.cond(V) < 1e8)
        if self.modal:
            self.CV = C @ V
            self.VB = np.linalg.solve(V, B)
        else:
            self.H, self.Q = sla.hessenberg(A, calc_q=True)
            self.QB, self.CQ = self.Q.T @ B, C @ self.Q

    def response(self, w):
        """``G(i w)`` for a 1-D array ``w``, shape ``(len(w), p, m)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if self.structured:
            return self.frf(w)[:, None, None]
        if self.modal:
            r = 1.0 / (1j * w[:, None] - self.lam[None, :])              # (nw, n)
            return np.einsum("pk,wk,km->wpm", self.CV, r, self.VB) + self.D[None]
        eye = np.eye(self.n)
        return np.array([self.CQ @ np.linalg.solve(1j * wi * eye - self.H, self.QB)
                         for wi in w]) + self.D[None]

    def sigma(self, w):
        G = self.response(w)
        if G.shape[1] == 1 and G.shape[2] == 1:
            return np.abs(G[:, 0, 0])
        return np.linalg.svd(G, compute_uv=False)[:, 0]

    def _refine(self, wl, wc, wh):
        """Brent's maximisation of sigma on [wl, wh] around the grid maximum wc."""
        from scipy.optimize import minimize_scalar

        f_c = float(self.sigma([wc])[0])
        if wh <= wl:
            return f_c, wc
        res = minimize_scalar(lambda x: -float(self.sigma([x])[0]), bounds=(wl, wh),
                              method="bounded",
                              options=dict(xatol=max(1e-13 * wh, 1e-300), maxiter=200))
        f_r = -float(res.fun)
        return (f_r, float(res.x)) if f_r > f_c else (f_c, wc)

    def _search(self, grid):
        """Refine every local maximum of sigma on ``grid`` within 10 % of the best value (the
        combs sample an isolated resonance to 3 %; the Hamiltonian test catches the rest)."""
        grid = np.unique(grid[np.isfinite(grid) & (grid >= 0)])
        vals = self.sigma(grid)
        best_i = int(np.argmax(vals))
        best = (float(vals[best_i]), float(grid[best_i]))
        n = grid.size
        for i in range(n):
            left = vals[i - 1] if i > 0 else -np.inf
            right = vals[i + 1] if i < n - 1 else -np.inf
            if vals[i] >= left and vals[i] >= right and vals[i] >= 0.9 * best[0]:
                wl = grid[i - 1] if i > 0 else grid[i]
                wh = grid[i + 1] if i < n - 1 else grid[i]
                cand = self._refine(wl, grid[i], wh)
                if cand[0] > best[0]:
                    best = cand
        return best

    def _hamiltonian_freqs(self, gamma):
        """Frequencies where sigma_max(G(i w)) = gamma: the imaginary eigenvalues of the
        Hamiltonian matrix (with a loose test for 'imaginary': a false one only costs an
        evaluation)."""
        A, B, C, D = self.A, self.B, self.C, self.D
        m, p = B.shape[1], C.shape[0]
        R = gamma**2 * np.eye(m) - D.T @ D
        S = gamma**2 * np.eye(p) - D @ D.T
        try:
            Ri = np.linalg.inv(R)
            Si = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            return np.zeros(0)
        Ah = A + B @ Ri @ D.T @ C
        H = np.block([[Ah, gamma * B @ Ri @ B.T], [-gamma * C.T @ Si @ C, -Ah.T]])
        mu = np.linalg.eigvals(H)
        scale = max(np.abs(mu).max(), 1e-300)
        on_axis = np.abs(mu.real) <= 1e-6 * np.maximum(np.abs(mu), 1e-8 * scale)
        return np.unique(np.abs(mu[on_axis].imag))

    def peak(self, tol):
        lam = self.lam
        mag, wd, hb = np.abs(lam), np.abs(lam.imag), np.abs(lam.real)
        pos = mag[mag > 0]
        lo = pos.min() if pos.size else 1.0
        hi = pos.max() if pos.size else 1.0
        comb = (wd[:, None] + hb[:, None] * np.linspace(-4, 4, 17)[None, :]).ravel()
        grid = np.concatenate([[0.0], mag, wd, comb,
                               np.geomspace(lo / 100, hi * 100,
                                            max(50, int(20 * np.log10(1e4 * hi / lo))))])
        best = self._search(grid)
        for _ in range(30):
            gamma = best[0] * (1 + tol)
            wx = self._hamiltonian_freqs(gamma) if gamma > 0 else np.zeros(0)
            if wx.size == 0:
                break
            mids = 0.5 * (wx[1:] + wx[:-1]) if wx.size > 1 else np.zeros(0)
            cand = self._search(np.concatenate([wx, mids, wx * (1 - 1e-6), wx * (1 + 1e-6),
                                                [best[1]]]))
            if cand[0] <= best[0] * (1 + tol):
                break
            best = cand
        return best
