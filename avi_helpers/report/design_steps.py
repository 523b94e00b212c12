"""Notebook 04's steps up to the synthesis kept (Sec. 4 and 4.1): the design procedure, the two
design models and their zeros, the levels of the weights, the verified search for (40), the
γ-iteration of the design kept and python-control's cross-check of it. Each function does the
one step its section of the notebook names, records its values in the notebook's
:class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.section.Section` to show, whose data later steps read. The steps
after the synthesis (the fixed-order controller, margins, export, Bode's integral, ``V``,
the verdicts) are in :mod:`avi_helpers.report.design_delivery`.
"""

import time
import warnings

import control
import numpy as np

from avi_helpers import design as dsn
from avi_helpers.lti import freqresp, lft
from avi_helpers.paths import paper_number
from avi_helpers.realization import is_stable
from avi_helpers.reduction import hinf_norm
from avi_helpers.report import design_figures as dfig
from avi_helpers.report import design_report as report
from avi_helpers.report import workflow as wf
from avi_helpers.report.section import Section, condensed_table

__all__ = [
    "design_procedure",
    "design_model_zeros",
    "design_models_figure",
    "weight_levels",
    "order_search",
    "tradeoff_figure",
    "synthesis_kept",
    "hinfsyn_cross_check",
]

#: Rows the order-search table shows before the rest is folded away.
MAX_ROWS = 12


def design_procedure(values, subj, params, spec_all):
    """The design of this run (:func:`~avi_helpers.report.workflow.paper_design`: design
    models, weights, the verified search, with and without ``V``), timed. Data: ``design``
    (the :class:`~avi_helpers.report.workflow.DesignOutcome`), ``paper_config`` (the
    paper's design: its claims are asserted), ``t_design`` (s)."""
    engine = subj.is_engine
    values.add("model", subj.name, source="model_path", note=subj.describe())
    paper_config = wf.is_paper_design(subj, params, spec_all)
    t0 = time.perf_counter()
    design = wf.paper_design(subj, params, spec_all)
    t_design = time.perf_counter() - t0
    sec = Section(design=design, paper_config=paper_config, t_design=t_design)
    G_src, G_flex = subj.design_source, subj.plants["force_flex"]
    sec.text(
        f"complete model {G_flex.nstates} states; design source {G_src.nstates} states"
        if engine
        else subj.describe()
    )
    sec.text(
        f"design model reduced from {subj.design_source_label}; the whole design procedure took "
        f"{t_design:.1f} s"
    )
    for note in design.notes:
        sec.text(f"note: {note}")
    bst, info_bt = design.bst, design.info_bt
    sec.text(
        (
            f"BST to {design.G.nstates} states: relative error {100 * bst.error:.1f} % (bound "
            f"{100 * bst.bound:.1f} %); "
            if bst
            else ""
        )
        + f"classical BT: ||G_src - G_bt||_inf = {info_bt['error']:.4f} (bound (33) "
        f"{info_bt['bound']:.4f})"
    )
    return sec


def design_model_zeros(values, subj, design):
    """The zeros of the complete model, the design source and both reductions, with the
    relative error of each against the complete model (one table). Data: ``rows`` (the
    :func:`~avi_helpers.report.design_report.zero_summary` rows), ``src``, ``bt``, ``bst``
    (those of the design source and the two reductions) and ``reading`` (a Markdown sentence
    on these numbers)."""
    G, G_bt, bst, f = design.G, design.G_bt, design.bst, design.f_hz
    G_src, G_flex = subj.design_source, subj.plants["force_flex"]
    rows = (
        [report.zero_summary(f"complete model ({G_flex.nstates} states)", G_flex, G_flex, f)]
        if subj.is_engine
        else []
    )
    rows += [
        report.zero_summary(f"design source ({G_src.nstates} states)", G_src, G_flex, f),
        report.zero_summary(f"classical BT ({G_bt.nstates})", G_bt, G_flex, f),
        report.zero_summary(
            f"{'BST' if bst else 'classical BT'} ({G.nstates}), the design model", G, G_flex, f
        ),
    ]
    r_src, r_bt, r_bst = rows[-3:]
    reading = (
        "**On these numbers.** "
        + "; ".join(report.zero_sentence(r, r_src, f[0]) for r in (r_bt, r_bst))
        + "."
    )
    sec = Section(rows=rows, src=r_src, bt=r_bt, bst=r_bst, reading=reading)
    sec.markdown(report.zero_table(rows))
    values.add(
        "design_model_order",
        G.nstates,
        paper=paper_number("sec4_design_model_order"),
        unit="states",
        source="Sec. 4",
    )
    values.add(
        "design_model_min_phase",
        r_bst["mp"],
        unit="",
        source="Sec. 4",
        note="every zero of the BST design model in the left half plane",
    )
    values.add(
        "design_model_classical_bt_min_phase",
        r_bt["mp"],
        unit="",
        source="Sec. 4",
        note="the same for the paper's classical balanced truncation",
    )
    values.add("design_model_bt_rightmost_zero_re", r_bt["re_max"], unit="rad/s", source="Sec. 4")
    values.add(
        "design_model_relative_error_pct",
        100 * bst.error if bst else None,
        unit="%",
        source="BST",
        note=f"||G_src^-1 (G_src - G)||_inf; a-priori bound {100 * bst.bound:.1f} %"
        if bst
        else "no relative-error reduction of this model",
    )
    values.add(
        "design_model_error_rigid_hinf",
        design.info_bt["error"],
        unit="-",
        source="Sec. 4, eq. (33)",
        note="||G_src - G_bt||_inf of the classical balanced truncation",
    )
    return sec


def design_models_figure(subj, design, zeros_step, spec):
    """The design models beside the complete model (magnitudes) and their relative errors,
    labelled with the largest error and where it is (fig_s08)."""
    G, G_bt, f = design.G, design.G_bt, design.f_hz
    G_flex = subj.plants["force_flex"]
    curves = [(f"complete model ({G_flex.nstates} states)", G_flex)]
    if subj.is_engine:
        curves.append(("rigid-subframe model", subj.plants["force_rigid"]))
    curves += [(f"classical BT ({G_bt.nstates})", G_bt), (f"BST ({G.nstates}), design model", G)]
    r_bt, r_bst = zeros_step["bt"], zeros_step["bst"]
    rel = [
        (f"classical BT: max {r_bt['d_max']:.0f} % at {r_bt['d_f']:.2f} Hz", r_bt["delta"]),
        (f"BST: max {r_bst['d_max']:.0f} % at {r_bst['d_f']:.2f} Hz", r_bst["delta"]),
    ]
    title = "Design models and the complete model" + ("" if subj.is_engine else f" ({subj.tag})")
    return dfig.design_models_figure(f, curves, rel, spec["band_hz"], title)


def _abs_at(sys, w):
    """|sys(i w)| of a system, or |sys| of a constant (V = 1)."""
    return abs(sys) if isinstance(sys, float) else float(np.abs(freqresp(sys, [w])[0]))


def _hz_zeta(poles):
    return "; ".join(f"{abs(p) / 2 / np.pi:.3f} Hz, ζ {-p.real / abs(p):.4f}" for p in poles)


def weight_levels(values, design, spec, spec_all):
    """How high the weights times ``V`` reach where (40) binds: the shelf family over its
    grid and the elliptic weights at the low-frequency limit and the band's lower edge, and
    where ``V``'s poles and ``M``'s zeros lie."""
    W1, W2, V = design.W1, design.W2, design.V
    Vsys = V.sys if design.has_v else 1.0
    band = spec["band_hz"]
    w10, w30 = 2 * np.pi * spec["sf_low_f_hz"], 2 * np.pi * band[0]
    shelf = []
    for g_low in spec_all["sweep"]["W2.g_low"]:
        b2 = dict(spec_all["weights_base"]["W2"], g_low=g_low)
        W2_s = dsn.band_weight(
            *(b2[k] for k in ("f_lo_hz", "f_hi_hz", "g_low", "g_band", "g_high", "order"))
        )
        shelf.append(_abs_at(W2_s, w10) * _abs_at(Vsys, w10))
    w2v = _abs_at(W2, w10) * _abs_at(Vsys, w10)
    sec = Section(shelf=shelf)
    sec.text(
        f"shelf family (W2.g_low over {spec_all['sweep']['W2.g_low']}): |W2 V| at 10 Hz between "
        f"{min(shelf):.2f} and {max(shelf):.2f}; (40) needs at least 10 gamma there"
    )
    sec.text(
        f"elliptic family: |W2 V| at {spec['sf_low_f_hz']:g} Hz = {w2v:.2f}, |W1 V| at "
        f"{band[0]:g} Hz = {_abs_at(W1, w30) * _abs_at(Vsys, w30):.2f}; W1 {W1.nstates} states, "
        f"W2 {W2.nstates} states"
    )
    if design.has_v:
        sec.text(f"poles of V: {_hz_zeta(V.poles)}; zeros of M: {_hz_zeta(V.zeros)}")
    values.add(
        "shelf_w2v_10hz_max",
        max(shelf),
        unit="-",
        source="(40)",
        note="largest |W2 V| at 10 Hz over the shelf family's grid",
    )
    values.add(
        "elliptic_w2v_10hz",
        w2v,
        unit="-",
        source="(40)",
        note=f"|W2 V| at {spec['sf_low_f_hz']:g} Hz, elliptic weights",
    )
    return sec


def _rows_to_show(rows, controller_order, max_rows=MAX_ROWS):
    """The rows of one search run a reader needs: where stability or (40) changes, the
    paper's order, the best of each part, the lowest meeting (40) and the full controller;
    all rows when there are at most ``max_rows``."""
    if len(rows) <= max_rows:
        return list(rows)

    def key(r, k):
        m = r["full"]
        return m[k] if r["stable_full"] and m is not None and m.get("stable") else np.inf

    keep = {0, len(rows) - 1}
    for i in range(1, len(rows)):
        a, b = rows[i - 1], rows[i]
        if (a["stable_full"], a["met_full"], a.get("parts_full")) != (
            b["stable_full"],
            b["met_full"],
            b.get("parts_full"),
        ):
            keep.add(i)
    keep |= {i for i, r in enumerate(rows) if r["order"] == controller_order}
    for k in ("s_band_max_db", "sf_low_max_db", "s_outband_max_abs_db"):
        i = min(range(len(rows)), key=lambda j: key(rows[j], k))
        if np.isfinite(key(rows[i], k)):
            keep.add(i)
    return [rows[i] for i in sorted(keep)]


def order_search(values, design, spec, params, t_design):
    """The verified search for (40): each filter order, each controller order, judged on
    the design and the complete model (a table of the rows a reader needs, the whole table
    folded below it), its scope and its result. Data: ``best`` (the row of the lowest order
    meeting (40) on the complete model, or None), ``from_k`` (the order from which every
    order searched meets it, or None)."""
    s40, run, row_best = design.search, design.run, design.best_row
    best = s40["best"]
    sec = Section(best=best)
    shown = [
        dict(r, rows=_rows_to_show(r["rows"], params.controller_order)) if "rows" in r else r
        for r in s40["runs"]
    ]
    n_rows = sum(len(r.get("rows", [])) for r in s40["runs"])
    n_shown = sum(len(r.get("rows", [])) for r in shown)
    sec.markdown(
        condensed_table(
            report.spec40_table({"runs": shown}, spec),
            report.spec40_table(s40, spec),
            f"{n_shown} of {n_rows} controllers shown (where stability or (40) changes, order "
            f"{params.controller_order}, the best of each part, the full controller)",
        )
        if n_shown < n_rows
        else report.spec40_table(s40, spec)
    )
    sec.text(f"search scope ({params.scope}): {design.scope_text}")
    sec.text(f"{n_rows} controllers judged (the whole design procedure: {t_design:.1f} s)")
    if best:
        sec.text(
            "lowest controller order meeting (40) in full on the complete model, in the family "
            f"searched: {row_best['order']} (filter order {run['weight_order']})"
        )
    else:
        sec.text(
            "no controller of the family searched meets (40) in full on the complete model; the "
            "full controller is used below"
        )
    met_orders = [r["order"] for r in run["rows"] if r["met_full"]]
    from_k = next(
        (
            k
            for k in sorted(met_orders)
            if all(r["met_full"] for r in run["rows"] if r["order"] >= k)
        ),
        None,
    )
    sec.data["from_k"] = from_k
    if from_k:
        sec.text(
            f"filter order {run['weight_order']}: (40) met on the complete model at controller "
            f"orders {met_orders}; at every order searched from {from_k} on"
        )
    values.add(
        "spec40_met_full",
        bool(best),
        unit="",
        source="(40)",
        note="some controller of the family searched meets both parts of (40) on the complete "
        "model",
    )
    values.add(
        "spec40_min_controller_order",
        row_best["order"] if best else None,
        unit="states",
        source="(40)",
        note="lowest controller order meeting (40) in full on the complete model, in the family "
        "searched",
    )
    values.add(
        "spec40_all_orders_from",
        from_k,
        unit="states",
        source="(40)",
        note="smallest controller order from which every order searched meets (40) in full on "
        "the complete model",
    )
    values.add(
        "spec40_search_scope", f"{params.scope}: {design.scope_text}", unit="", source="(40)"
    )
    band, paper_spec = spec["band_hz"], wf.paper_spec_40()
    values.add(
        "s_band_max_db_full",
        row_best["full"]["s_band_max_db"] if row_best["stable_full"] else None,
        paper=paper_spec["s_band_db"],
        unit="dB",
        source="(40), Fig. 12",
        note=f"worst |S0| over {band[0]:g}-{band[1]:g} Hz, complete model, "
        f"{row_best['order']}-state controller",
    )
    values.add(
        "sf_low_max_db_full",
        row_best["full"]["sf_low_max_db"] if row_best["stable_full"] else None,
        paper=paper_spec["sf_low_db"],
        unit="dB",
        source="(40), Fig. 13",
        note=f"worst |S0 F| below {spec['sf_low_f_hz']:g} Hz, complete model, "
        f"{row_best['order']}-state controller",
    )
    return sec


def tradeoff_figure(design, spec, controller_order, subj):
    """(40) against controller order for the filter order of the design kept (fig_s09)."""
    run = design.run
    title = (
        f"Trade-off against controller order (elliptic weights, filter order "
        f"{run['weight_order']})" + ("" if subj.is_engine else f", {subj.tag}")
    )
    return dfig.tradeoff_figure(run["rows"], spec, controller_order, title)


def synthesis_kept(values, design, params):
    """The γ-iteration of the design kept: its bracket, its trials by outcome, the γ of the
    controller and its achieved norm, the controller's order and its minimal order."""
    dsg = design.design
    res = dsg.result
    reasons = {
        r: sum(h["reason"] == r for h in res.history)
        for r in dict.fromkeys(h["reason"] for h in res.history)
    }  # refusals by cause
    sec = Section()
    sec.text(
        f"gamma_opt in ({res.gamma_lower:.5f}, {res.gamma_opt:.5f}]  (rtol {res.rtol:g}; "
        f"{len(res.history)} trials); γ tried, by outcome: "
        + "; ".join(f"{r}: {n}" for r, n in reasons.items())
    )
    sec.text(
        f"controller designed at gamma = {res.gamma:.5f}; achieved ||.||_inf = "
        f"{res.gamma_achieved:.5f} (ab13dd, independent of the solver)"
    )
    sec.text(
        f"full controller: {res.order} states = G {design.G.nstates} + W1 {dsg.W1.nstates} + W2 "
        f"{dsg.W2.nstates} (V on G's states); minimal: "
        f"{dsn.minimal_controller(res.F)[0].nstates}"
    )
    if design.row_reduced is None:
        sec.text(
            f"note: the controller has at most {res.order} states; the order "
            f"{params.controller_order} was not below it and is not reduced"
        )
    values.add(
        "controller_order_full",
        res.order,
        unit="states",
        source="Sec. 4.1",
        note="the paper does not print it",
    )
    values.add(
        "controller_order_reduced",
        params.controller_order,
        paper=paper_number("sec4_controller_order"),
        unit="states",
        source="Sec. 4.1",
    )
    values.add(
        "gamma",
        res.gamma,
        unit="-",
        source="eq. (41)",
        note=f"design gamma = {params.gamma_factor:g} x gamma_opt; the paper prints no gamma",
    )
    values.add(
        "gamma_opt",
        res.gamma_opt,
        unit="-",
        source="eq. (41)",
        note=f"smallest verified gamma, rtol {res.rtol:g}",
    )
    values.add(
        "gamma_lower", res.gamma_lower, unit="-", source="eq. (41)", note="largest refused gamma"
    )
    values.add(
        "gamma_achieved",
        res.gamma_achieved,
        unit="-",
        source="eq. (41)",
        note="closed-loop H-inf norm of the full controller, ab13dd",
    )
    return sec


def hinfsyn_cross_check(values, design):
    """python-control's ``hinfsyn`` on the same generalized plant, verified as ours is: its
    reported γ, whether its loop is stable and the norm it achieves, and whether that agrees
    with our bracket; where it does not, which of the three conditions fails and by how much.
    Data: ``consistent``."""
    dsg = design.design
    res = dsg.result
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        K_pc, _, gamma_pc, _ = control.hinfsyn(dsg.P.sys, 1, 1)
    gamma_pc = float(gamma_pc)
    cl_pc = lft(dsg.P.sys, K_pc)
    pc_stable = is_stable(cl_pc)
    achieved = hinf_norm(cl_pc) if pc_stable else float("nan")
    attained = pc_stable and achieved <= gamma_pc * (1 + res.rtol)
    above_lower = pc_stable and achieved >= res.gamma_lower * (1 - res.rtol)
    consistent = bool(pc_stable and attained and above_lower)
    sec = Section(consistent=consistent)
    sec.text(
        f"hinfsyn: reported gamma {gamma_pc:.5f}, closed loop "
        f"{'stable' if pc_stable else 'UNSTABLE'}, achieved {achieved:.5f}; our bracket "
        f"({res.gamma_lower:.5f}, {res.gamma_opt:.5f}]: "
        f"{'consistent' if consistent else 'inconsistent'} to {res.rtol:g}"
    )
    why = []
    if not pc_stable:
        why.append("its controller does not stabilise the generalized plant")
    else:
        if not attained:
            why.append(
                f"its controller does not attain the gamma it reports (achieved "
                f"{100 * (achieved / gamma_pc - 1):+.2f} % above it)"
            )
        if gamma_pc < res.gamma_lower:
            why.append(
                f"the reported gamma lies below our largest refused gamma {res.gamma_lower:.5f}, "
                "where our verified iteration found no controller meeting it"
            )
        if not above_lower:
            why.append(
                "its achieved norm lies below our largest refused gamma: our bracket would be wrong"
            )
        elif achieved > res.gamma_opt:
            why.append(
                f"what it achieves ({achieved:.5f}) lies above our verified optimum, "
                f"{100 * (achieved / res.gamma_opt - 1):.2f} % higher"
            )
    if why:
        sec.text(
            "why: "
            + "; ".join(why)
            + ". hinfsyn is not used by the design; the design keeps the verified iteration"
        )
    values.add(
        "gamma_hinfsyn_reported",
        gamma_pc,
        unit="-",
        source="eq. (41)",
        note="python-control hinfsyn on the same plant, for comparison only",
    )
    values.add(
        "gamma_hinfsyn_achieved",
        achieved,
        unit="-",
        source="eq. (41)",
        note="its controller's closed-loop norm (nan if unstable)",
    )
    return sec
