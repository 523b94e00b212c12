"""Model updating: a bounded least-squares fit of the engine model's physical parameters to Table 1.

Table 1 of the paper lists the 43 poles of its 84-state model (natural frequency, damping
ratio and mode character). The fit adjusts the physical parameters listed in the
``model_updating`` block of ``data/engine_parameters.json`` (masses, inertias, bushing
stiffnesses and damping, beam sections, lumped masses and one modal damping ratio per
flexible subframe mode), each within physical bounds stated there with their reason, to
minimise the sum of squares of

* ``w_f[g] log(f_r / f_r^T1)`` for each of the 43 entries (``f = |lambda| / 2 pi``; for the
  two real poles ``|Re|``), ``g`` its group;
* ``w_z[g] (zeta_r - zeta_r^T1)`` for each complex entry (the damping ratio, eq. (48));
* the Sec. 3.4 targets: ``w_34 log(||H_Sigma2||_inf / 0.3193)`` and
  ``w_34 log(bound (38) / 1.323)`` for the modal truncation to the modes paired with the
  paper's dominant set {3, 5, 7, 41} (peak values on a fixed 0.4 % log grid, 1-3000 Hz), and
  a ranking term: for each member ``m`` of that set and each complex mode ``c`` outside it,
  ``w_rank max(0, log(e_S / e_S-m+c) + margin)``, which vanishes when swapping ``m`` for ``c``
  makes the modal-truncation error ``e`` larger by at least the margin;
* a prior ``w_prior log(p / p_nominal)`` per parameter, which keeps the problem well posed.

**Pairing.** Every pole of the model is classified from its energies
(:mod:`avi_helpers.engine.classify`) and put in a group: ``real`` (real poles), ``E``
(engine), ``TR`` (torque-rod, complex) or ``SF`` (subframe, rigid and flexible together:
the rigid/flexible split is blurred by mixed modes, Table 1's modes 10-11 carry both labels).
Inside each group the poles are paired with Table 1's entries of the same group by
frequency rank: the assignment that minimises the group's weighted squared frequency and
damping residuals (for frequencies alone and groups of equal size, the rank order; the
damping term decides between near-equal frequencies, as Table 1's modes 21-22 at 379.5 and
379.2 Hz). Table 1 entries left over (a group of the model holding fewer modes) are paired
with the model's left-over poles the same way. The pairing is recomputed
at every evaluation of the cost and held fixed (poles tracked) inside each Jacobian; each
change is recorded in the fit report. A change of a mode's classified group makes the cost
jump, which can stop a round of the optimiser early; it is then restarted from its end point.

The optimiser is :func:`scipy.optimize.least_squares` (trust-region reflective, bounds)
in the logarithms of the parameters. :func:`calibrate` runs it from the nominal start and
from the documented alternative starts of the parameter file and keeps the lowest cost.
``python -m avi_helpers.engine.updating`` (``make calibrate``) reruns that whole fit and
rewrites the parameter file and the fit report ``data/engine_fit_report.json``.
"""

import copy
import json
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as so

from ..paths import DATA_DIR, paper_number
from . import PARAMETERS_FILE, build_engine_model, load_parameters, load_table1, plain

__all__ = ["FIT_REPORT_FILE", "GROUPS", "FitParameter", "fit_parameters", "apply_parameters",
           "table_groups", "model_poles", "pair_modes", "Evaluation", "evaluate",
           "residual_vector", "fit", "FitResult", "calibrate", "write_fit", "load_fit_report",
           "group_statistics", "main"]

FIT_REPORT_FILE = DATA_DIR / "engine_fit_report.json"

#: Pairing groups (see the module docstring).
GROUPS = ("real", "E", "TR", "SF")


# --------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------

@dataclass
class FitParameter:
    """One fitted physical parameter.

    Attributes
    ----------
    name : str
    targets : list of dict
        Each ``{"path": dotted leaf path, "index": [keys into the leaf's value],
        "nominal": the entry's nominal value}``; every entry is set to ``nominal * x /
        x_nominal`` (so tied entries keep their ratios).
    nominal, fitted : float
        The parameter's nominal start and its fitted value.
    bounds : (float, float)
    unit, meaning, reason : str
        Unit, what it is, why the bounds.
    """

    name: str
    targets: list
    nominal: float
    bounds: tuple
    unit: str = ""
    meaning: str = ""
    reason: str = ""
    fitted: float = None

    def __post_init__(self):
        lo, hi = (float(b) for b in self.bounds)
        self.bounds = (lo, hi)
        if not (0 < lo <= self.nominal <= hi):
            raise ValueError(f"model_updating parameter {self.name!r}: need 0 < lower <= nominal "
                             f"<= upper, got bounds {self.bounds} and nominal {self.nominal}")
        if not self.targets:
            raise ValueError(f"model_updating parameter {self.name!r} has no targets")


def fit_parameters(params):
    """The fitted parameters listed in ``params["model_updating"]["parameters"]``.

    Returns
    -------
    list of FitParameter
    """
    try:
        block = params["model_updating"]["parameters"]
    except KeyError:
        raise ValueError("the parameter tree has no model_updating.parameters block") from None
    out = []
    for e in block:
        try:
            out.append(FitParameter(e["name"], e["targets"], float(e["nominal"]), tuple(e["bounds"]),
                                    e.get("unit", ""), e.get("meaning", ""), e.get("reason", ""),
                                    None if e.get("fitted") is None else float(e["fitted"])))
        except KeyError as err:
            raise ValueError(f"model_updating parameter {e.get('name', e)!r}: missing "
                             f"{err.args[0]!r}") from None
    names = [p.name for p in out]
    if len(set(names)) != len(names):
        raise ValueError("model_updating parameter names must be unique")
    return out


def _leaf(tree, path):
    node = tree
    for k in path.split("."):
        if not isinstance(node, dict) or k not in node:
            raise ValueError(f"model_updating target {path!r}: no such parameter")
        node = node[k]
    if not (isinstance(node, dict) and "value" in node):
        raise ValueError(f"model_updating target {path!r} is not a leaf")
    return node


def apply_parameters(params, fitp, x):
    """A copy of ``params`` with parameter values ``x`` (physical units) written into their leaves."""
    p = copy.deepcopy(params)
    for fp, val in zip(fitp, np.asarray(x, float)):
        for t in fp.targets:
            leaf = _leaf(p, t["path"])
            new = float(t["nominal"]) * float(val) / fp.nominal
            idx = list(t.get("index", []))
            if not idx:
                leaf["value"] = new
                continue
            node = leaf["value"]
            for k in idx[:-1]:
                node = node[k]
            node[idx[-1]] = new
    return p


# --------------------------------------------------------------------------------------
# poles, pairing, residuals
# --------------------------------------------------------------------------------------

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
    from ..realization import first_order_ss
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
    from .classify import mode_energies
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
        x = np.array([_current_value(params, fp) for fp in fitp])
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


def _current_value(params, fp):
    t = fp.targets[0]
    node = _leaf(params, t["path"])["value"]
    for k in t.get("index", []):
        node = node[k]
    return float(node) * fp.nominal / float(t["nominal"])


def residual_vector(params, x=None):
    """The weighted residual vector of :func:`evaluate` (parameters of ``params`` or ``x``)."""
    fitp = fit_parameters(params)
    return evaluate(params, fitp, x).residual


# --------------------------------------------------------------------------------------
# the fit
# --------------------------------------------------------------------------------------

@dataclass
class FitResult:
    """Outcome of :func:`fit`.

    Attributes
    ----------
    params : dict
        The parameter tree with the fitted values in place (leaf status ``"fitted"``) and
        the ``model_updating`` block's ``fitted`` entries filled in.
    x, x0 : ndarray
        Fitted and start values of the free parameters (physical units).
    cost0, cost : float
        ``0.5 |r|^2`` at the start and at the end.
    nfev, njev : int
        Cost evaluations and Jacobian evaluations (each Jacobian builds the model once per
        free parameter).
    seconds : float
        Wall time.
    status : int
    message : str
        The optimiser's exit reason.
    pairing_changes : list of dict
        Each change of the pairing between consecutive cost evaluations.
    evaluation : Evaluation
        At the fitted values.
    free : list of str
        Names of the parameters that were free.
    starts : list of dict
        Filled by :func:`calibrate`: the outcome of every start.
    """

    params: dict
    x: np.ndarray
    x0: np.ndarray
    cost0: float
    cost: float
    nfev: int
    njev: int
    seconds: float
    status: int
    message: str
    pairing_changes: list
    evaluation: Evaluation
    free: list
    starts: list = field(default_factory=list)


def fit(params=None, start="nominal", free=None, max_nfev=None, ftol=1e-6, xtol=1e-6,
        max_rounds=8, restart_gain=1e-3, verbose=0, table=None):
    """Fit the model's physical parameters to Table 1 (bounded least squares).

    Parameters
    ----------
    params : dict, optional
        Documented parameter tree (default :func:`~avi_helpers.engine.load_parameters`).
    start : {"nominal", "current"} or array_like
        Start values: the nominal values of the ``model_updating`` block, the values in
        ``params``, or explicit values (physical units, one per parameter).
    free : list of str, optional
        Names of the parameters to fit (default all); the others stay at their start values.
    max_nfev : int, optional
        Cost-evaluation budget (``None``: the optimiser's default).
    ftol, xtol : float
        Tolerances of :func:`scipy.optimize.least_squares`.
    max_rounds, restart_gain : int, float
        The optimiser is restarted from its end point (a fresh trust region: the pairing
        can change between evaluations, which makes the cost piecewise smooth and can
        shrink the trust region early) until a round lowers the cost by less than
        ``restart_gain`` of it, or ``max_rounds`` rounds.
    verbose : int
    table : list of dict, optional
        Table 1 rows (default the paper's).

    Returns
    -------
    FitResult
    """
    t0 = time.perf_counter()
    params = load_parameters() if params is None else params
    fitp = fit_parameters(params)
    names = [fp.name for fp in fitp]
    if isinstance(start, str):
        if start == "nominal":
            x0 = np.array([fp.nominal for fp in fitp])
        elif start == "current":
            x0 = np.array([_current_value(params, fp) for fp in fitp])
        else:
            raise ValueError(f"start must be 'nominal', 'current' or values, got {start!r}")
    else:
        x0 = np.asarray(start, float)
        if x0.shape != (len(fitp),):
            raise ValueError(f"start must have {len(fitp)} values, got shape {x0.shape}")
    lo = np.array([fp.bounds[0] for fp in fitp])
    hi = np.array([fp.bounds[1] for fp in fitp])
    if np.any(x0 < lo) or np.any(x0 > hi):
        bad = [n for n, a, l, h in zip(names, x0, lo, hi) if not l <= a <= h]
        raise ValueError(f"start values outside their bounds: {bad}")
    free = names if free is None else list(free)
    unknown = sorted(set(free) - set(names))
    if unknown:
        raise ValueError(f"unknown free parameters {unknown}; known: {names}")
    fi = np.array([names.index(n) for n in free])
    table = load_table1() if table is None else table
    state = {"pair": None, "changes": [], "nfev": 0, "njev": 0}

    def full(z):
        x = x0.copy()
        x[fi] = x0[fi] * np.exp(z)
        return x

    def fun(z):
        ev = evaluate(params, fitp, full(z), table=table)
        state["nfev"] += 1
        if state["pair"] is not None and not np.array_equal(ev.pairing, state["pair"]):
            state["changes"].append({"evaluation": state["nfev"], "table_ids": [
                int(i + 1) for i in np.where(ev.pairing != state["pair"])[0]]})
        state["pair"] = ev.pairing
        return ev.residual

    def jac(z):
        state["njev"] += 1
        x = full(z)
        ev0 = evaluate(params, fitp, x, table=table)
        base = (ev0.poles, ev0.pairing)
        J = np.empty((ev0.residual.size, len(fi)))
        h = 1e-4
        for k in range(len(fi)):
            zk = z.copy()
            step = h if zk[k] + h <= zlo_hi[1][k] else -h
            zk[k] += step
            J[:, k] = (evaluate(params, fitp, full(zk), pairing=base, table=table).residual
                       - ev0.residual) / step
        return J

    zlo_hi = (np.log(lo[fi] / x0[fi]), np.log(hi[fi] / x0[fi]))
    z0 = np.zeros(len(fi))
    rounds, res = 0, None
    r0 = fun(z0)
    cost0 = 0.5 * float(r0 @ r0)
    z, cost = z0, cost0
    while True:
        budget = None if max_nfev is None else max_nfev - state["nfev"]
        if budget is not None and budget < 2:
            break
        res = so.least_squares(fun, z, jac=jac, bounds=zlo_hi, method="trf", x_scale=1.0,
                               ftol=ftol, xtol=xtol, max_nfev=budget, verbose=verbose)
        rounds += 1
        gain = cost - res.cost
        if res.cost < cost:
            z, cost = res.x, res.cost
        if gain <= restart_gain * cost or rounds >= max_rounds:
            break
    x = full(z)
    x = np.clip(x, lo, hi)
    ev = evaluate(params, fitp, x, table=table)
    out = apply_parameters(params, fitp, x)
    for fp, val, e in zip(fitp, x, out["model_updating"]["parameters"]):
        e["fitted"] = float(val)
        for t in fp.targets:
            leaf = _leaf(out, t["path"])
            leaf["status"] = "fitted"
    return FitResult(out, x, x0, cost0, ev.cost, state["nfev"], state["njev"],
                     time.perf_counter() - t0, 0 if res is None else int(res.status),
                     "no budget left" if res is None else f"{res.message} (round {rounds})",
                     state["changes"], ev, free)


def calibrate(params=None, verbose=0, table=None):
    """The whole model-updating fit: from the nominal start and from each documented alternative start.

    The cost has local minima (the pairing by group and rank is discrete, and the engine's
    mode shapes reorder with the mount stiffnesses), so the fit is run from the nominal
    values and from each start listed in ``model_updating.alternative_starts`` (each a few
    parameters changed from nominal, with the reason); the result with the lowest cost is
    returned, with every start's outcome in ``result.starts``.

    Returns
    -------
    FitResult
        The best fit; its ``starts`` attribute lists ``{"name", "changes", "cost", "nfev",
        "seconds", "message"}`` for every start, its ``seconds`` the wall time of all of them.
    """
    t0 = time.perf_counter()
    params = load_parameters() if params is None else params
    fitp = fit_parameters(params)
    names = [fp.name for fp in fitp]
    x_nom = np.array([fp.nominal for fp in fitp])
    starts = [{"name": "nominal", "changes": {}}]
    for st in params["model_updating"].get("alternative_starts", []):
        starts.append({"name": st["name"], "changes": dict(st["values"])})
    best, log = None, []
    for st in starts:
        x0 = x_nom.copy()
        for k, v in st["changes"].items():
            if k not in names:
                raise ValueError(f"alternative start {st['name']!r}: unknown parameter {k!r}")
            x0[names.index(k)] = float(v)
        res = fit(params, start=x0, verbose=verbose, table=table)
        log.append({"name": st["name"], "changes": st["changes"], "cost_start": res.cost0,
                    "cost": res.cost, "nfev": res.nfev, "njev": res.njev,
                    "seconds": res.seconds, "message": res.message})
        if best is None or res.cost < best.cost:
            best = res
    best.starts = log
    best.seconds = time.perf_counter() - t0
    return best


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


def _report(result, table):
    ev = result.evaluation
    _, sub = table_groups(table)
    rows = []
    for i, r in enumerate(table):
        j = int(ev.pairing[i])
        rows.append({"table_id": r["id"], "group": sub[i], "model_mode": j + 1,
                     "model_character": ev.characters[j],
                     "f_table_hz": r["f0_hz"] if r["im_hz"] else abs(r["re_hz"]),
                     "f_model_hz": float(ev.f_hz[j]), "rel_err": float(ev.rel_err[i]),
                     "damping_table_pct": r["damping_pct"] if r["im_hz"] else None,
                     "damping_model_pct": float(100 * ev.zeta[j]),
                     "damping_err_pts": None if np.isnan(ev.dzeta_pts[i]) else float(ev.dzeta_pts[i])})
    fitp = fit_parameters(result.params)
    at_bound = [fp.name for fp, v in zip(fitp, result.x)
                if v <= fp.bounds[0] * (1 + 1e-6) or v >= fp.bounds[1] * (1 - 1e-6)]
    return {"about": "Fit of the engine model to Table 1 (avi_helpers.engine.updating); rerun with "
                     "`make calibrate`.",
            "cost_start": result.cost0, "cost": result.cost, "nfev": result.nfev,
            "njev": result.njev, "model_builds": result.nfev + result.njev * (1 + len(result.free)),
            "seconds": result.seconds, "status": result.status, "message": result.message,
            "free": result.free, "at_bounds": at_bound, "starts": result.starts,
            "pairing_changes": result.pairing_changes,
            "residual": ev.residual.tolist(),
            "residual_parts": {k: [s.start, s.stop] for k, s in ev.parts.items()},
            "sec34_fit_grid": {"err_modal": ev.sec34["err_modal"], "bound38": ev.sec34["bound38"],
                               "dominant_model_modes": [d + 1 for d in ev.sec34["dominant"]]},
            "groups": group_statistics(ev, table), "modes": rows}


def write_fit(result, params_path=None, report_path=None, table=None):
    """Write the fitted parameter tree and the fit report (JSON)."""
    table = load_table1() if table is None else table
    params_path = PARAMETERS_FILE if params_path is None else params_path
    report_path = FIT_REPORT_FILE if report_path is None else report_path
    with open(params_path, "w") as fh:
        json.dump(result.params, fh, indent=1)
        fh.write("\n")
    with open(report_path, "w") as fh:
        json.dump(_report(result, table), fh, indent=1)
        fh.write("\n")


def load_fit_report(path=None):
    """The stored fit report (``data/engine_fit_report.json``)."""
    with open(FIT_REPORT_FILE if path is None else path) as fh:
        return json.load(fh)


def main(argv=None):
    """``python -m avi_helpers.engine.updating``: refit (nominal and alternative starts), rewrite both files."""
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-nfev", type=int, default=None, help="cost-evaluation budget")
    ap.add_argument("--dry-run", action="store_true", help="fit but write nothing")
    a = ap.parse_args(argv)
    if a.max_nfev is None:
        res = calibrate(load_parameters(), verbose=1)
        for st in res.starts:
            print(f"start {st['name']!r}: cost {st['cost_start']:.4g} -> {st['cost']:.4g}, {st['nfev']} evaluations, "
                  f"{st['seconds']:.0f} s; {st['message']}")
    else:
        res = fit(load_parameters(), start="nominal", max_nfev=a.max_nfev, verbose=1)
    print(f"best: cost {res.cost0:.4g} -> {res.cost:.4g}; {res.seconds:.0f} s in all")
    for g, s in group_statistics(res.evaluation).items():
        print(f"  {g:8s} median {100 * s['median_rel_err']:.1f} %, max {100 * s['max_rel_err']:.1f} %"
              + ("" if s["max_damping_err_pts"] is None else
                 f", damping max {s['max_damping_err_pts']:.2f} points"))
    if not a.dry_run:
        write_fit(res)
        print(f"wrote {PARAMETERS_FILE.name} and {FIT_REPORT_FILE.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
