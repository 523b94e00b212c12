"""Checks of the statements of Sec. 3.1-3.2 on a mechanical system, each against a computation
that does not share its route: the feed-through of ``H_2`` (eq. (10)), conditions (14)-(16) and
their dependence on the factor read into "much smaller than", modes orthogonal to the actuator
(eq. (17)) against the controllability of the exact model, Remark 4's pole/zero cancellations
against the modal contributions, and the sign of the damping coefficient of App. A against
Table 1.
"""

import numpy as np

from . import modal
from .realization import ModalForm, first_order_ss, zeros

__all__ = ["h2_feedthrough", "log_band_fraction", "bands", "factor_ladder", "conditions_by_factor",
           "pbh_controllability", "zero_distance_decay_rates", "table1_damping_sign"]


def h2_feedthrough(system, md=None):
    """The high-frequency limit of ``H_2`` of eq. (10), computed two ways.

    Returns
    -------
    exact : float
        ``v^T M^-1 q``, the D term of the exact first-order model (a linear solve with M).
    modal_sum : float
        ``sum_r (x_r^T v)(x_r^T q) / mu_r`` from the undamped modes of eq. (4): the limit of
        the modal expansion (10) as ``w -> inf`` (each term ``-w^2 / (w0r^2 - w^2 + ...)``
        tends to 1).
    """
    md = modal.modal_data(system) if md is None else md
    exact = float(np.asarray(first_order_ss(system, "accel").D)[0, 0])
    return exact, float(np.sum(md.xv * md.xq / md.mu))


def log_band_fraction(f, mask):
    """Share of the band ``[f.min(), f.max()]``, measured in log frequency, where ``mask`` holds.

    The grid may be refined anywhere (around resonances): each point counts with the
    log-frequency width it stands for, so the result does not depend on the refinement.
    """
    f = np.asarray(f, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if f.ndim != 1 or f.shape != mask.shape or f.size < 2 or np.any(np.diff(f) <= 0) or f[0] <= 0:
        raise ValueError("f must be positive and increasing, with one mask entry per point")
    lf = np.log(f)
    wgt = np.gradient(lf)
    return float(np.sum(wgt * mask) / np.sum(wgt))


def bands(f, mask):
    """The contiguous frequency ranges ``[(f_lo, f_hi), ...]`` where ``mask`` holds."""
    f = np.asarray(f, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if start is not None and (not m or i == mask.size - 1):
            stop = i if m else i - 1
            out.append((float(f[start]), float(f[stop])))
            start = None
    return out


def factor_ladder(much_smaller):
    """The factors read into "much smaller than" for the table of conditions (14)-(16):
    ``much_smaller / 2``, ``much_smaller`` and ``2 much_smaller``, without those that do not
    exceed 1 (``a << b`` read as ``factor a < b`` means nothing for a factor of 1 or less).

    Returns ``(factors, note)``: ``note`` says which were left out (None if none was).
    """
    x = float(much_smaller)
    if not (np.isfinite(x) and x > 1):
        raise ValueError(f"much_smaller must be a finite number above 1, got {much_smaller!r}")
    ladder = [x / 2, x, 2 * x]
    factors = [F for F in ladder if F > 1]
    dropped = [F for F in ladder if F <= 1]
    note = (None if not dropped else
            "left out of the table: factor " + ", ".join(f"{F:g}" for F in dropped)
            + " (a factor must exceed 1 to mean 'much smaller')")
    return factors, note


def conditions_by_factor(f, terms, peak, h1_exact, factors):
    """Conditions (14)-(16) read with each factor in ``factors`` for "much smaller than".

    For each factor ``F``, ``H_Sigma1`` holds the modes whose peak contribution (17) is at
    least ``1 / F`` (the modes that fail (16) on their own), ``H_Sigma2`` the rest.

    Parameters
    ----------
    f : (n_freq,) array
        Frequencies (Hz), increasing.
    terms : (n_modes, n_freq) array
        Modal terms ``h_r`` of eq. (11).
    peak : (n_modes,) array
        Peak contributions of eq. (17).
    h1_exact : (n_freq,) array
        The exact ``H_1`` (for the statement on ``|H_1|`` where (14) holds without (15)).
    factors : sequence of float

    Returns
    -------
    list of dict
        Per factor: ``factor``, ``sigma1`` (zero-based modes), ``eq14``, ``eq15``, ``eq16``
        (log-band fractions), ``eq14_fails`` (frequency ranges), ``only14`` (log-band
        fraction where (14) holds and (15) does not) and ``only14_h1_below_1`` (the part of
        that where ``|H_1| < 1``; NaN if (14) never holds alone).
    """
    out = []
    for F in factors:
        F = float(F)
        keep = modal.dominant_modes(peak, 1.0 / F)
        hs1, hs2 = modal.partial_sums(terms, keep)
        c = modal.truncation_conditions(hs1, hs2, F)
        only14 = c["eq14"] & ~c["eq15"]
        frac_only = log_band_fraction(f, only14)
        below = (log_band_fraction(f, only14 & (np.abs(h1_exact) < 1)) / frac_only
                 if frac_only > 0 else float("nan"))
        out.append({"factor": F, "sigma1": sorted(int(k) for k in keep),
                    "eq14": log_band_fraction(f, c["eq14"]), "eq15": log_band_fraction(f, c["eq15"]),
                    "eq16": log_band_fraction(f, c["eq16"]), "eq14_fails": bands(f, ~c["eq14"]),
                    "only14": frac_only, "only14_h1_below_1": below})
    return out


def pbh_controllability(sys, poles):
    """PBH test: how far each pole is from being uncontrollable from the input.

    Returns ``sigma_min([A - p I, b B / ||B||]) / b`` per pole with ``b = ||A||_2``: 0 for a
    mode the actuator cannot excite (its contribution to every output vanishes), of the
    order of the mode's damping-scaled coupling otherwise.
    """
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)
    nA = np.linalg.norm(A, 2)
    Bs = B * (nA / np.linalg.norm(B))
    eye = np.eye(A.shape[0])
    return np.array([np.linalg.svd(np.hstack([A - p * eye, Bs]), compute_uv=False)[-1] / nA
                     for p in np.atleast_1d(poles)])


def zero_distance_decay_rates(sys):
    """Remark 4 measured: for each oscillatory pole ``p`` of ``sys``, how close a zero sits, in decay rates.

    Returns
    -------
    poles : ndarray
        Upper-half-plane poles, sorted by ``Im``.
    distance : ndarray
        ``min_z |p - z| / |Re p|`` from the transmission zeros (slycot ``ab08nd``); below 1
        the zero lies inside the resonance's half-power band.
    contribution : ndarray
        ``|h_r^ss(i Im p)| / |H(i Im p) - h_r^ss(i Im p)|`` from the modal realisation: the
        mode's share of the response at its own frequency. To first order in it, a zero sits
        this many decay rates from the pole (``H = (s - z) / (s - p) x`` the rest).
    """
    mf = ModalForm(sys)
    z = zeros(sys)
    osc = np.flatnonzero(mf.poles.imag > 0)
    p = mf.poles[osc]
    w = p.imag
    h_r = np.array([mf.frf([wi], modes=[r], per_mode=True)[0, 0] for r, wi in zip(osc, w)])
    total = mf.frf(w)
    contribution = np.abs(h_r) / np.abs(total - h_r)
    if z.size == 0:
        return p, np.full(p.shape, np.inf), contribution
    distance = np.abs(p[:, None] - z[None, :]).min(axis=1) / np.abs(p.real)
    return p, distance, contribution


def table1_damping_sign(rows, digit=0.05):
    """The damping coefficient of App. A, ``eps = Re(lambda) / |lambda|`` as printed, against Table 1.

    For every complex row (``Im > 0``) the interval of ``100 Re / f0`` that Table 1's rounded
    ``Re`` and ``f0`` (``+/- digit`` Hz) allow is set beside the printed damping
    (``+/- digit`` %), once with the printed sign and once with ``-Re / |lambda|``.

    Parameters
    ----------
    rows : list of dict
        Table 1 rows with ``re_hz``, ``im_hz``, ``f0_hz``, ``damping_pct``
        (:func:`avi_helpers.engine.load_table1`).

    Returns
    -------
    dict
        ``n_complex``; ``n_re_negative``, ``n_damping_positive``; ``n_consistent_as_printed``
        and ``n_consistent_negated`` (rows whose printed damping lies in the interval).
    """
    cx = [r for r in rows if r["im_hz"] and r["im_hz"] > 0 and r["f0_hz"]]
    n_printed = n_neg = 0
    for r in cx:
        re, f0, d = r["re_hz"], r["f0_hz"], r["damping_pct"]
        lo = 100 * (abs(re) - digit) / (f0 + digit)
        hi = 100 * (abs(re) + digit) / (f0 - digit)
        for sign, counter in ((np.sign(re), "printed"), (-np.sign(re), "negated")):
            a, b = sorted((sign * lo, sign * hi))
            if a - digit <= d <= b + digit:
                if counter == "printed":
                    n_printed += 1
                else:
                    n_neg += 1
    return {"n_complex": len(cx), "n_re_negative": sum(r["re_hz"] < 0 for r in cx),
            "n_damping_positive": sum(r["damping_pct"] > 0 for r in cx),
            "n_consistent_as_printed": n_printed, "n_consistent_negated": n_neg}
