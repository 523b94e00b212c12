"""The engine model against Table 1: the model's poles, their groups (real, engine, torque-rod,
subframe) and their pairing with Table 1's entries, and the evaluation of the model updating's
residuals and the Sec. 3.4 targets (see :mod:`avi_helpers.engine.updating` for the fit).
"""

from dataclasses import dataclass, field

import numpy as np

from ..paths import paper_number
from ..realization import first_order_ss
from .classify import mode_energies
from .model import build_engine_model
from .parameters import apply_parameters, current_value, fit_parameters, load_table1, plain

__all__ = ["GROUPS", "table_groups", "model_poles", "pair_modes", "Evaluation", "evaluate",
           "group_statistics"]

#: Pairing groups (see the module docstring).
GROUPS = ("real", "E", "TR", "SF")



def table_groups(rows):
    """Group (``GROUPS``) and sub-group of each Table 1 row.

    The sub-groups are those of the fit's targets: ``"TR-real"`` (real poles), ``"E"``,
    ``"TR"`` (complex torque-rod modes), ``"SF-RB"`` (first label RB), ``"SF-flex"``.
    """
    g, sub = [], []
    for r in rows:
        ch = r["character"]
        if not r["im_hz"]:
            g.append("real"); sub.append("TR-real")
        elif ch.startswith("(E;"):
            g.append("E"); sub.append("E")
        elif ch.startswith("(TR;"):
            g.append("TR"); sub.append("TR")
        else:
            g.append("SF"); sub.append("SF-RB" if ch.startswith("(SF;RB)") else "SF-flex")
    return g, sub



def model_poles(system):
    """Poles (``Im >= 0``), per-mode residues and first-order data of the total-force plant.

    Returns
    -------
    poles : (m,) complex ndarray
        Sorted by ``Im`` (real poles first, by magnitude), as Table 1.
    residues : (m,) complex ndarray
        ``R_r`` of ``h_r(s) = R_r / (s - p_r) + conj(R_r) / (s - conj p_r)`` (complex) or
        ``R_r / (s - p_r)`` (real): the modal terms of ``H_1D``, eq. (35).
    """
    ss = first_order_ss(system, "force")
    A, B, C = np.asarray(ss.A), np.asarray(ss.B).ravel(), np.asarray(ss.C).ravel()
    lam, V = np.linalg.eig(A)
    res = (C @ V) * np.linalg.solve(V, B)
    tol = 1e-9 * np.abs(lam).max()
    keep = np.where(lam.imag > tol)[0].tolist() + np.where(np.abs(lam.imag) <= tol)[0].tolist()
    p = lam[keep]
    r = res[keep]
    real = np.abs(p.imag) <= tol
    p = np.where(real, p.real + 0j, p)
    r = np.where(real, r.real + 0j, r)
    order = np.lexsort((np.abs(p), np.where(real, 0.0, p.imag)))
    return p[order], r[order]



def _freq(p):
    return np.where(np.abs(p.imag) > 0, np.abs(p), np.abs(p.real)) / (2 * np.pi)



def pair_modes(table_f, table_g, model_f, model_g, table_z=None, model_z=None, weights=None):
    """Pair Table 1 entries with model poles by group, then by frequency rank (see module docstring).

    Inside each group the assignment minimises the sum of the squared weighted residuals
    ``(w_f log(f / f_T1))^2 + (w_z (zeta - zeta_T1))^2`` (damping only where both ``table_z``
    and ``model_z`` are given and the entry is complex); with frequencies alone and groups
    of equal size that is the frequency rank order. Choosing the pairing that minimises the
    residual makes the fit's cost a continuous function of the parameters.

    Parameters
    ----------
    table_f, model_f : array_like
        Natural frequencies (Hz).
    table_g, model_g : list of str
        Groups (:data:`GROUPS`).
    table_z, model_z : array_like, optional
        Damping ratios (``nan`` for Table 1's real poles).
    weights : dict, optional
        ``{"frequency": {group: w}, "damping": {group: w}}`` (default all 1).

    Returns
    -------
    ndarray of int
        For each Table 1 entry the index of its model pole (-1 if the model has fewer poles).
    """
    from scipy.optimize import linear_sum_assignment
    table_f, model_f = np.asarray(table_f, float), np.asarray(model_f, float)
    wf = {g: 1.0 for g in GROUPS} if weights is None else weights["frequency"]
    wz = {g: 1.0 for g in GROUPS} if weights is None else weights["damping"]

    def cost(ti, mi, g):
        c = (wf.get(g, 1.0) * (np.log(model_f[mi])[None, :] - np.log(table_f[ti])[:, None])) ** 2
        if table_z is not None and model_z is not None:
            dz = np.asarray(model_z, float)[mi][None, :] - np.asarray(table_z, float)[ti][:, None]
            c = c + np.where(np.isnan(dz), 0.0, (wz.get(g, 1.0) * np.nan_to_num(dz)) ** 2)
        return c

    out = np.full(len(table_f), -1)
    used = np.zeros(len(model_f), bool)
    for g in GROUPS:
        ti = [i for i, x in enumerate(table_g) if x == g]
        mi = [j for j, x in enumerate(model_g) if x == g]
        if not ti or not mi:
            continue
        r, c = linear_sum_assignment(cost(ti, mi, g))
        for a, b in zip(r, c):
            out[ti[a]] = mi[b]
            used[mi[b]] = True
    ti = np.where(out < 0)[0]
    mi = np.where(~used)[0]
    if ti.size and mi.size:
        r, c = linear_sum_assignment(cost(ti, mi, "SF"))
        out[ti[r]] = mi[c]
    return out



def _model_groups(model, poles):
    chars = [e.character for e in mode_energies(model, poles)]
    g = []
    for p, ch in zip(poles, chars):
        if p.imag == 0:
            g.append("real")
        elif ch.startswith("(E;"):
            g.append("E")
        elif ch.startswith("(TR;"):
            g.append("TR")
        else:
            g.append("SF")
    return g, chars



def _grid(f_min=1.0, f_max=3000.0, ratio=1.004):
    """Fixed log grid (rad/s) for the fit's peak values: spacing 0.4 %, a fifth of the
    half-power bandwidth of a 1 % damped mode, and independent of the parameters (so that the
    cost is a continuous function of them)."""
    n = int(np.ceil(np.log(f_max / f_min) / np.log(ratio))) + 1
    return 2 * np.pi * np.geomspace(f_min, f_max, n)



def _terms(poles, residues, w):
    s = 1j * w[None, :]
    p, r = poles[:, None], residues[:, None]
    t = r / (s - p)
    cplx = (poles.imag > 0)[:, None]
    return np.where(cplx, t + np.conj(r) / (s - np.conj(p)), t)



@dataclass
class Evaluation:
    """One evaluation of the model against Table 1.

    Attributes
    ----------
    poles : complex ndarray
        The model's poles (``Im >= 0``) sorted as Table 1.
    f_hz, zeta : ndarray
        Natural frequency (``|Re|`` for real poles) and damping ratio of each pole.
    groups, characters : list of str
        Pairing group and Table 1 style character of each pole.
    pairing : ndarray of int
        Model pole index of each Table 1 entry.
    rel_err : ndarray
        ``f_model / f_T1 - 1`` per Table 1 entry.
    dzeta_pts : ndarray
        ``100 (zeta_model - zeta_T1)`` per Table 1 entry (nan for the real poles).
    sec34 : dict
        ``err_modal`` (``max |H_Sigma2|`` on the fit's grid), ``bound38`` and ``dominant``
        (the model poles paired with the paper's dominant set, zero-based).
    residual : ndarray
        The weighted residual vector (see the module docstring).
    parts : dict
        Slices of ``residual``: ``"freq"``, ``"damping"``, ``"sec34"``, ``"rank"``, ``"prior"``.
    """

    poles: np.ndarray
    f_hz: np.ndarray
    zeta: np.ndarray
    groups: list
    characters: list
    pairing: np.ndarray
    rel_err: np.ndarray
    dzeta_pts: np.ndarray
    sec34: dict
    residual: np.ndarray
    parts: dict = field(default_factory=dict)

    @property
    def cost(self):
        """``0.5 * sum(residual^2)``, the quantity :func:`scipy.optimize.least_squares` minimises."""
        return 0.5 * float(self.residual @ self.residual)



def _weights(params):
    w = plain(params["model_updating"]["weights"])
    need = ("frequency", "damping", "sec34", "rank", "rank_margin", "prior")
    miss = [k for k in need if k not in w]
    if miss:
        raise ValueError(f"model_updating.weights lacks {miss}")
    return w



def _sec34(poles, residues, pairing, w_grid, paper_set, margin):
    T = _terms(poles, residues, w_grid)
    total = T.sum(axis=0)
    S = sorted({int(pairing[i - 1]) for i in paper_set})
    hs2 = total - T[S].sum(axis=0)
    e_S = float(np.abs(hs2).max())
    peaks = np.abs(T).max(axis=1)
    cplx = poles.imag > 0
    others = [j for j in range(len(poles)) if j not in S and cplx[j]]
    hinge = np.zeros((len(paper_set), max(len(poles) - len(paper_set), 0)))
    for a, m in enumerate(S):
        if not cplx[m]:
            continue
        e_swap = np.abs(hs2[None, :] + T[m][None, :] - T[others]).max(axis=1)
        hinge[a, :len(others)] = np.maximum(0.0, np.log(e_S / e_swap) + margin)
    bound = float(peaks[[j for j in range(len(poles)) if j not in S]].sum())
    return {"err_modal": e_S, "bound38": bound, "dominant": S, "peaks": peaks,
            "hinge": hinge.ravel()}



def evaluate(params, fitp=None, x=None, pairing=None, table=None):
    """Build the model and compare it with Table 1.

    Parameters
    ----------
    params : dict
        Documented parameter tree (with a ``model_updating`` block).
    fitp, x : list of FitParameter, array_like, optional
        Parameter values to write into ``params`` first (default: evaluate ``params`` as is;
        the prior then uses each parameter's value in the tree).
    pairing : tuple, optional
        ``(base_poles, base_pairing)``: hold a pairing fixed (poles are tracked to the nearest
        base pole), as inside a Jacobian.
    table : list of dict, optional
        Table 1 (default :func:`~avi_helpers.engine.load_table1`).

    Returns
    -------
    Evaluation
    """
    from scipy.optimize import linear_sum_assignment
    fitp = fit_parameters(params) if fitp is None else fitp
    if x is None:
        x = np.array([current_value(params, fp) for fp in fitp])
    else:
        params = apply_parameters(params, fitp, x)
    x = np.asarray(x, float)
    w = _weights(params)
    table = load_table1() if table is None else table
    tg, _ = table_groups(table)
    tf = np.array([r["f0_hz"] if r["im_hz"] else abs(r["re_hz"]) for r in table])
    tz = np.array([r["damping_pct"] / 100 if r["im_hz"] else np.nan for r in table])
    model = build_engine_model(params)
    poles, residues = model_poles(model.system)
    f = _freq(poles)
    zeta = -poles.real / np.abs(poles)
    if pairing is None:
        groups, chars = _model_groups(model, poles)
        pair = pair_modes(tf, tg, f, groups, tz, zeta, w)
    else:
        base_poles, base_pair = pairing
        cost = np.abs(poles[None, :] - base_poles[:, None]) / np.abs(base_poles)[:, None]
        r, c = linear_sum_assignment(cost)
        track = np.full(len(base_poles), -1)
        track[r] = c
        pair = np.array([track[j] if j >= 0 else -1 for j in base_pair])
        groups, chars = [""] * len(poles), [""] * len(poles)
    if np.any(pair < 0):
        raise ValueError(f"the model has {len(poles)} poles with Im >= 0; Table 1 has {len(table)}")
    rel = f[pair] / tf - 1
    dz = 100 * (zeta[pair] - tz)
    wf = np.array([w["frequency"][g] for g in tg])
    wz = np.array([w["damping"][g] for g in tg])
    r_f = wf * np.log(f[pair] / tf)
    cplx = ~np.isnan(tz)
    r_z = (wz * (zeta[pair] - tz))[cplx]
    s34 = _sec34(poles, residues, pair, _grid(), paper_number("eq37_dominant_modes"),
                 float(w["rank_margin"]))
    r_34 = w["sec34"] * np.array([np.log(s34["err_modal"] / paper_number("sec34_err_modal_hinf")),
                                  np.log(s34["bound38"] / paper_number("eq38_modal_sum_bound"))])
    r_rank = w["rank"] * s34["hinge"]
    nom = np.array([fp.nominal for fp in fitp])
    r_p = w["prior"] * np.log(x / nom)
    pieces = [("freq", r_f), ("damping", r_z), ("sec34", r_34), ("rank", r_rank), ("prior", r_p)]
    parts, pos = {}, 0
    for nm, v in pieces:
        parts[nm] = slice(pos, pos + len(v))
        pos += len(v)
    return Evaluation(poles, f, zeta, groups, chars, pair, rel, dz, s34,
                      np.concatenate([v for _, v in pieces]), parts)



def group_statistics(ev, table=None):
    """Median and largest ``|f / f_T1 - 1|`` and largest ``|d zeta|`` (points) per sub-group.

    Returns
    -------
    dict
        Sub-group (``"TR-real"``, ``"E"``, ``"SF-RB"``, ``"SF-flex"``, ``"TR"``) ->
        ``{"n", "median_rel_err", "max_rel_err", "n_high", "median_damping_err_pts",
        "max_damping_err_pts"}``.
    """
    table = load_table1() if table is None else table
    _, sub = table_groups(table)
    out = {}
    for g in ("TR-real", "E", "SF-RB", "SF-flex", "TR"):
        idx = [i for i, s in enumerate(sub) if s == g]
        e = np.abs(ev.rel_err[idx])
        dz = np.abs(ev.dzeta_pts[idx])
        out[g] = {"n": len(idx), "median_rel_err": float(np.median(e)), "max_rel_err": float(e.max()),
                  "n_high": int(np.sum(ev.rel_err[idx] > 0)),
                  "median_damping_err_pts": float(np.nanmedian(dz)) if np.any(~np.isnan(dz)) else None,
                  "max_damping_err_pts": float(np.nanmax(dz)) if np.any(~np.isnan(dz)) else None}
    return out

