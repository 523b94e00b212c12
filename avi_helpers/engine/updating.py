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

The parameters fitted are in :mod:`avi_helpers.engine.parameters`, the pairing and the
residuals in :mod:`avi_helpers.engine.evaluation`; their public names are also importable
from here.
"""

import json
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as so

from ..paths import DATA_DIR
from .evaluation import (GROUPS, Evaluation, evaluate, group_statistics, model_poles,
                         pair_modes, table_groups)
from .parameters import (PARAMETERS_FILE, FitParameter, apply_parameters, current_value,
                         fit_parameters, load_parameters, load_table1, parameter_leaf)

__all__ = ["FIT_REPORT_FILE", "GROUPS", "FitParameter", "fit_parameters", "apply_parameters",
           "table_groups", "model_poles", "pair_modes", "Evaluation", "evaluate",
           "residual_vector", "fit", "FitResult", "calibrate", "write_fit", "load_fit_report",
           "group_statistics", "main"]

FIT_REPORT_FILE = DATA_DIR / "engine_fit_report.json"



def residual_vector(params, x=None):
    """The weighted residual vector of :func:`evaluate` (parameters of ``params`` or ``x``)."""
    fitp = fit_parameters(params)
    return evaluate(params, fitp, x).residual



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
            x0 = np.array([current_value(params, fp) for fp in fitp])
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
            leaf = parameter_leaf(out, t["path"])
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
