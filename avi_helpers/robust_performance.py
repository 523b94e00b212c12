"""Robust performance over families of plants: what the loops deliver, plant by plant, not only
whether they stay stable.

Two families of perturbed complete models:

* a family of a subject's own (for the engine, :class:`avi_helpers.subjects.parametric_family.BushingFamily`:
  every stiffness and damping entry of every mount and bushing times an independent uniform
  factor, the plants rebuilt through the engine model), with the interface of
  :class:`ModalFamily` (``n_params``, ``describe``, ``sample``, ``plant``, ``response``);
* :class:`ModalFamily`: a family that discriminates between controllers -- the loop gain times
  a uniform factor in ``[1 - gain, 1 + gain]`` (actuator and sensor gain), and the natural
  frequency and damping of the plant's lowest lightly damped modes (the poles ``V`` of eq.
  (42) sits on) times independent factors, uniform in ``[1 - freq, 1 + freq]`` and
  log-uniform in ``damping``. The modes are changed in the plant's diagonal form, their
  residues kept.

For each plant and controller (:func:`evaluate`): closed-loop stability
(:func:`avi_helpers.decisions.stability_decision` on the closed-loop eigenvalues), the worst
in-band ``|S0|``, the peak of ``|S0|`` and the deviation of ``|S0|`` from 1 outside the
evaluation's transitions on a wide grid, the worst ``|S0 F|`` below the limit of (40), and the
classical and disk margins read from the grid (:func:`avi_helpers.margins.grid_margins`).
:func:`summary` gives percentiles and the share of plants meeting (40).
"""

import time
from dataclasses import dataclass, field

import numpy as np

from avi_helpers.decisions import stability_decision
from avi_helpers.lti import as_siso, freqresp, matrices, state_space
from avi_helpers.margins import closed_loop_a, grid_margins
from avi_helpers.parallel import parallel_map

__all__ = [
    "ModalFamily",
    "RobustResult",
    "evaluate",
    "robust_monte_carlo",
    "summary",
    "gain_movement",
    "dc_gain",
    "delta_with_dc",
    "bst_delta_sweep",
]


class ModalFamily:
    """Loop gain and the lowest modes of ``G0`` perturbed (see the module docstring).

    Parameters
    ----------
    G0 : control.StateSpace
        The complete model.
    n_modes : int
        How many of the lowest-frequency complex pole pairs (damping below ``max_damping``).
    gain, freq : float
        Half-widths of the uniform factors on the loop gain and on the modes' frequencies.
    damping : (float, float)
        Range of the log-uniform factors on the modes' damping ratios.
    """

    def __init__(self, G0, n_modes=2, gain=0.3, freq=0.1, damping=(0.25, 2.0), max_damping=0.3):
        G0 = as_siso(G0, "G0")
        A, B, C, D = matrices(G0)
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) > 1e10:
            raise ValueError("the plant's eigenvectors are too ill-conditioned for its modal form")
        self.lam = lam
        self.res = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
        self.d = float(D[0, 0])
        up = np.flatnonzero(
            (lam.imag > 1e-9 * np.abs(lam)) & (-lam.real / np.abs(lam) < max_damping)
        )
        if up.size < n_modes:
            raise ValueError(f"the plant has {up.size} lightly damped pole pairs; {n_modes} asked")
        self.modes = up[np.argsort(np.abs(lam[up]))[:n_modes]]
        self.n_modes, self.gain, self.freq = int(n_modes), float(gain), float(freq)
        self.damping = (float(damping[0]), float(damping[1]))
        if not (
            0 <= self.gain < 1 and 0 <= self.freq < 1 and 0 < self.damping[0] <= self.damping[1]
        ):
            raise ValueError("gain and freq must lie in [0, 1), damping must be 0 < lo <= hi")
        self.n_params = 1 + 2 * self.n_modes

    def describe(self):
        m = ", ".join(
            f"{abs(self.lam[i]) / 2 / np.pi:.2f} Hz ({100 * -self.lam[i].real / abs(self.lam[i]):.1f} %)"
            for i in self.modes
        )
        return (
            f"loop gain x U[{1 - self.gain:g}, {1 + self.gain:g}]; modes {m}: frequency x "
            f"U[{1 - self.freq:g}, {1 + self.freq:g}], damping x log-U[{self.damping[0]:g}, {self.damping[1]:g}]"
        )

    def sample(self, n, seed=0):
        rng = np.random.default_rng(seed)
        k = 1 + self.gain * rng.uniform(-1, 1, (n, 1))
        fr = 1 + self.freq * rng.uniform(-1, 1, (n, self.n_modes))
        lo, hi = np.log(self.damping[0]), np.log(self.damping[1])
        dm = np.exp(rng.uniform(lo, hi, (n, self.n_modes)))
        return np.hstack([k, fr, dm])

    def poles(self, factors):
        f = np.asarray(factors, float)
        lam = self.lam.copy()
        for j, i in enumerate(self.modes):
            wn, z = abs(lam[i]), -lam[i].real / abs(lam[i])
            wn, z = wn * f[1 + j], min(z * f[1 + self.n_modes + j], 0.999)
            new = wn * (-z + 1j * np.sqrt(1 - z * z))
            conj = np.argmin(np.abs(lam - np.conj(lam[i])))
            lam[i], lam[conj] = new, np.conj(new)
        return lam

    def response(self, factors, w):
        lam = self.poles(factors)
        s = 1j * np.asarray(w, float)
        h = self.d + (self.res[None, :] / (s[:, None] - lam[None, :])).sum(axis=1)
        return float(factors[0]) * h

    def plant(self, factors, w):
        """The perturbed plant and its response on ``w``."""
        return self.rebuild(factors), self.response(factors, w)

    def rebuild(self, factors):
        """A real block-diagonal realisation of the perturbed plant."""
        lam, r = self.poles(factors), self.res
        k = float(factors[0])
        blocks_a, bb, cc = [], [], []
        used = np.zeros(lam.size, bool)
        for i in range(lam.size):
            if used[i]:
                continue
            used[i] = True
            if abs(lam[i].imag) <= 1e-9 * max(abs(lam[i]), 1.0):
                blocks_a.append(np.array([[lam[i].real]]))
                bb.append([1.0])
                cc.append([r[i].real])
                continue
            j = int(np.argmin(np.where(used, np.inf, np.abs(lam - np.conj(lam[i])))))
            used[j] = True
            q = lam[i] if lam[i].imag > 0 else lam[j]
            rq = r[i] if lam[i].imag > 0 else r[j]
            sg, om = q.real, q.imag
            c2 = 2 * rq.real
            c1 = (c2 * sg - 2 * (rq * np.conj(q)).real) / om
            blocks_a.append(np.array([[sg, om], [-om, sg]]))
            bb.append([0.0, 1.0])
            cc.append([c1, c2])
        from scipy.linalg import block_diag

        A = block_diag(*blocks_a)
        B = np.concatenate(bb)[:, None]
        C = k * np.concatenate(cc)[None, :]
        return state_space(A, B, C, [[k * self.d]])


@dataclass
class RobustResult:
    """Per plant (rows) and controller (columns): ``stable`` (True/False/None), ``s_band_db``,
    ``s_peak_db``, ``sf_low_db``, ``out_dev_db``, ``gm_low_db``, ``gm_high_db``, ``pm_deg``,
    ``disk_alpha``; per plant ``g_band_move_db`` (largest in-band change of ``|G0|`` against the
    nominal plant, dB)."""

    controllers: list
    factors: np.ndarray
    arrays: dict
    g_band_move_db: np.ndarray
    description: str
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def n(self):
        return self.factors.shape[0]


_KEYS = (
    "s_band_db",
    "s_peak_db",
    "sf_low_db",
    "out_dev_db",
    "gm_low_db",
    "gm_high_db",
    "pm_deg",
    "disk_alpha",
)


def evaluate(G, h, ctrls, f, masks):
    """The numbers of :class:`RobustResult` for one plant ``G`` (its response ``h`` on ``f``) and
    every controller of ``ctrls`` (``[(F, F's response on f)]``)."""
    Am = matrices(G)
    out = []
    for F, fr in ctrls:
        st = stability_decision(np.linalg.eigvals(closed_loop_a(G, F))).value
        row = dict(stable=st)
        if st is True:
            l = h * fr
            s = 1.0 / (1.0 + l)
            db = lambda x: float(20 * np.log10(np.abs(x).max()))
            row.update(
                s_band_db=db(s[masks["band"]]),
                s_peak_db=db(s),
                sf_low_db=db((s * fr)[masks["low"]]),
                out_dev_db=float(np.abs(20 * np.log10(np.abs(s[masks["out"]]))).max()),
            )
            gm = grid_margins(l, f)
            row.update({k: gm[k] for k in ("gm_low_db", "gm_high_db", "pm_deg", "disk_alpha")})
        else:
            row.update({k: np.nan for k in _KEYS})
        out.append(row)
    del Am
    return out


def robust_monte_carlo(
    family,
    controllers,
    n,
    seed,
    spec,
    f_min_hz=1.0,
    f_max_hz=2000.0,
    n_freq=800,
    workers=None,
    use_cache=True,
    n_band=200,
):
    """Every controller of ``controllers`` (``{name: F}``) on ``n`` plants of ``family``.

    The grid is ``n_freq`` log-spaced points over ``f_min_hz``-``f_max_hz`` plus the band of (40)
    resolved by at least ``n_band`` points; ``spec`` gives the band, the limit of ``|S F|`` and
    the out-of-band edges (``outband_hz``).
    """
    for name, k in (("n_freq", n_freq), ("n_band", n_band)):
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 2:
            raise ValueError(f"{name} must be an integer of at least 2, got {k!r}")
    names = list(controllers)
    lo, hi = spec["band_hz"]
    f = np.unique(
        np.concatenate(
            [np.geomspace(f_min_hz, f_max_hz, int(n_freq)), np.geomspace(lo, hi, int(n_band))]
        )
    )
    masks = dict(
        band=(f >= lo) & (f <= hi),
        low=f <= spec["sf_low_f_hz"],
        out=(f <= spec["outband_hz"][0]) | (f >= spec["outband_hz"][1]),
    )
    if not masks["low"].any() or not masks["out"].any():
        raise ValueError(
            "the Monte Carlo grid must reach below the |S F| limit and outside the band"
        )
    w = 2 * np.pi * f
    factors = family.sample(int(n), seed)
    nominal = family.response(np.ones(family.n_params), w)  # every factor 1: the nominal plant

    def run():
        t0 = time.perf_counter()
        ctrls = [(as_siso(controllers[k], k), freqresp(controllers[k], w)) for k in names]

        def one(i):
            G, h = family.plant(factors[i], w)
            move = float(
                np.abs(
                    20 * np.log10(np.abs(h[masks["band"]]) / np.abs(nominal[masks["band"]]))
                ).max()
            )
            return evaluate(G, h, ctrls, f, masks), move

        res = parallel_map(
            one, range(factors.shape[0]), workers=workers, desc="plants", unit="plant"
        )
        arrays = {k: np.full((factors.shape[0], len(names)), np.nan) for k in _KEYS}
        arrays["stable"] = np.empty((factors.shape[0], len(names)), object)
        for i, (rows, _) in enumerate(res):
            for j, r in enumerate(rows):
                for k, v in r.items():
                    arrays[k][i, j] = v
        return RobustResult(
            controllers=names,
            factors=factors,
            arrays=arrays,
            g_band_move_db=np.array([m for _, m in res]),
            description=family.describe(),
            seconds=time.perf_counter() - t0,
        )

    if not use_cache:
        return run()
    from avi_helpers.cache import cached

    inputs = dict(
        family=family.describe(),
        factors=factors,
        controllers=controllers,
        f=f,
        spec=spec,
        nominal=nominal,
    )
    return cached(
        "robust_monte_carlo",
        inputs,
        run,
        check=lambda r: isinstance(r, RobustResult) and r.controllers == names,
    )


def percentile(x, p):
    """The ``p``-th percentile of ``x`` (linear interpolation, as :func:`numpy.percentile`) that
    stays defined when ``x`` holds infinities (a loop whose ``|S0|`` is unbounded): a rank
    between a finite value and ``+inf`` is ``+inf`` (and one next to ``-inf`` is ``-inf``, an
    infinite gain margin below), not NaN. NaN for an empty ``x``; a NaN in
    ``x`` is an error (it would be a number that was never computed)."""
    x = np.sort(np.asarray(x, dtype=float).ravel())
    if x.size == 0:
        return float("nan")
    if np.isnan(x).any():
        raise ValueError("percentile of an array holding NaN (a value that was never computed)")
    if not 0 <= p <= 100:
        raise ValueError(f"percentile must lie in [0, 100], got {p}")
    r = p / 100 * (x.size - 1)
    lo, hi = int(np.floor(r)), int(np.ceil(r))
    if x[lo] == x[hi] or np.isinf(x[lo]):
        return float(x[lo])
    if np.isinf(x[hi]):
        return float(x[hi])
    return float(x[lo] + (x[hi] - x[lo]) * (r - lo))


def summary(res, spec, outband_dev_db=6.0, percentiles=(5, 50, 95)):
    """Per controller: stable share, percentiles of each number over the stable plants, the
    shares meeting the two bounds of (40) and all of (40) (out-of-band part within
    ``outband_dev_db``). Unstable and undecidable plants count as not meeting (40)."""
    out = {}
    for j, nm in enumerate(res.controllers):
        st = np.array([x is True for x in res.arrays["stable"][:, j]])
        a = {k: res.arrays[k][:, j] for k in _KEYS}
        bounds = st & (a["s_band_db"] <= spec["s_band_db"]) & (a["sf_low_db"] <= spec["sf_low_db"])
        row = dict(
            stable_share=float(st.mean()),
            share_bounds=float(bounds.mean()),
            share_40=float((bounds & (a["out_dev_db"] <= outband_dev_db)).mean()),
            share_band=float((st & (a["s_band_db"] <= spec["s_band_db"])).mean()),
        )
        for k in _KEYS:
            x = a[k][st]
            for p in percentiles:
                row[f"{k}_p{p}"] = percentile(x, p)
        out[nm] = row
    return out


def gain_movement(res, percentiles=(50, 95, 100)):
    """Percentiles of the largest in-band change of ``|G0|`` (dB) over the plants."""
    return {p: percentile(res.g_band_move_db, p) for p in percentiles}


def dc_gain(sys):
    """``G(0) = D - C A^-1 B`` (None when ``A`` is singular to working accuracy: a pole at
    ``s = 0``)."""
    A, B, C, D = matrices(as_siso(sys, "system"))
    if A.size == 0:
        return float(D[0, 0])
    if np.linalg.cond(A) > 1e13:
        return None
    return float(D[0, 0] - (C @ np.linalg.solve(A, B))[0, 0])


def delta_with_dc(G0, G, f_hz):
    """``Delta = G0/G - 1`` of eq. (43) on ``f_hz`` and, in front, at ``s = 0`` from the two DC
    gains (``f = 0`` in the returned grid); without the DC point when either gain is undefined
    or ``G(0) = 0``. Returns ``(f, delta)``."""
    f = np.asarray(f_hz, float)
    d = freqresp(G0, 2 * np.pi * f) / freqresp(G, 2 * np.pi * f) - 1.0
    g0, g = dc_gain(G0), dc_gain(G)
    if g0 is None or g is None or g == 0:
        return f, d
    return np.r_[0.0, f], np.r_[complex(g0 / g - 1.0), d]


def bst_delta_sweep(G_src, G0, orders, f_hz):
    """For each order, the balanced stochastic truncation of ``G_src`` and its largest
    ``|Delta|`` against ``G0`` over ``f_hz`` and DC (:func:`delta_with_dc`). Returns a list of
    ``(order, max |Delta|, frequency of the maximum (0: DC), model or None)``; orders the
    reduction refuses get ``nan``."""
    from avi_helpers.reduction import stochastic_truncation

    out = []
    for o in orders:
        try:
            Gr = stochastic_truncation(G_src, int(o)).sys
        except (ValueError, RuntimeError):
            out.append((int(o), np.nan, np.nan, None))
            continue
        fx, d = delta_with_dc(G0, Gr, f_hz)
        i = int(np.argmax(np.abs(d)))
        out.append((int(o), float(np.abs(d[i])), float(fx[i]), Gr))
    return out
