"""Notebook 05's steps on Sec. 4.2 (eqs. (43)-(47), Fig. 14): notebook 04's design on the model
of the run, the relative model error Delta of eq. (43) and its parts, the lowest BST order at
which Delta stays within the paper's 28 %, eq. (44) with its premise and Fig. 14, the margins
and what (44) means for one Delta, and eq. (47) with S0 against S. Each function does the one
step its section of the notebook names, records its values and verdicts in the notebook's
:class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.section.Section` to show, whose data later steps read; the paper's
claims are checked (an AssertionError when they fail) only in the paper's configuration. The
studies beyond the paper are in :mod:`avi_helpers.report.robustness_studies`.
"""

import time

import numpy as np

from avi_helpers import design as dsn
from avi_helpers import robust_performance as rp
from avi_helpers import robustness as rob
from avi_helpers import search as srch
from avi_helpers.lti import freqresp
from avi_helpers.margins import loop_margins
from avi_helpers.paths import paper_number
from avi_helpers.realization import zeros
from avi_helpers.report import design_report as report
from avi_helpers.report import practice as pr
from avi_helpers.report import robustness_figures as rfig
from avi_helpers.report import sec4_checks as sec4
from avi_helpers.report import workflow as wf
from avi_helpers.report.plotting import db
from avi_helpers.report.section import Section

__all__ = [
    "design_params",
    "notebook_04_design",
    "delta_of_eq43",
    "lowest_bst_order",
    "eq44_and_fig14",
    "margins_and_eq44",
    "eq47_degradation",
    "computing_times",
]


def _at(x):
    """A frequency of a grid that includes DC (``0``) as text."""
    return "DC" if x == 0 else f"{x:.3g} Hz"


def design_params(
    spec_all, design_model_order, controller_order, v_zeta_factor, n_freq, quick, full_search
):
    """The parameters of notebook 04's design procedure for this run: the orders, V's damping and
    the grid of the parameters cell, the gamma-iteration's factor and tolerance from the
    specification's ``synthesis`` block, and the search scope ``quick`` / ``full_search`` select
    (a :class:`~avi_helpers.report.workflow.DesignParams`)."""
    syn = spec_all["synthesis"]
    return wf.DesignParams(
        design_model_order=design_model_order,
        controller_order=controller_order,
        v_zeta_factor=v_zeta_factor,
        gamma_factor=syn["gamma_factor"],
        gamma_rtol=syn["rtol"],
        n_freq=n_freq,
        scope=wf.scope_key(quick, full_search),
    )


def notebook_04_design(values, subject, spec_all, params, sample_rate_hz):
    """Notebook 04's design on ``subject`` from the same inputs (``paper_design`` and the
    fixed-order design of ``practice``), and the controller analysed below: the fixed-order one,
    else the truncated, else the full H-infinity controller with V; in the paper's configuration
    every controller must stabilise the design model.

    Data: ``subject``, ``engine``, ``spec_all``, ``spec`` (the (40) of the file), ``paper_spec``,
    ``band``, ``params``, ``paper_config``, ``G0`` (the complete model), ``G_rigid`` (None for a
    model file), ``G`` (the design model), ``G_bt`` (the classical truncation), ``dm_name``,
    ``outcome`` (the :class:`~avi_helpers.report.workflow.DesignOutcome`), ``prac`` (the
    :class:`~avi_helpers.report.practice.PracticalOutcome`), ``ctrl`` (the controllers by
    ``(V, "full" | "reduced")``), ``F`` (the controller analysed), ``F_full``, ``F_bt`` (the
    truncated one with V, or None) and ``seconds`` (the time of the design)."""
    engine = subject.is_engine
    values.add("model", subject.name, source="model_path", note=subject.describe())
    # the "true" plant (complete model); the rigid-subframe model (None for a model file)
    G0, G_rigid = subject.plants["force_flex"], subject.plants["force_rigid"]
    # the paper's design: its claims are asserted
    paper_config = wf.is_paper_design(subject, params, spec_all)
    t0 = time.perf_counter()
    design = wf.paper_design(subject, params, spec_all)  # notebook 04's procedure, same inputs
    t_design = time.perf_counter() - t0
    dsg, wv = design.design, design.with_without_v
    ctrl = (
        wv["controllers"] if wv else {("with V", "full"): dsg.result.F, ("with V", "reduced"): None}
    )
    F_full = ctrl[("with V", "full")]
    # notebook 04's fixed-order design
    prac = pr.practical_design(
        subject, params, spec_all, design, sample_rate_hz=sample_rate_hz, stored=paper_config
    )
    F_bt = ctrl[("with V", "reduced")]  # the paper's procedure: the truncated full controller
    # the 12th-order controller delivered (fixed-order; else as the paper)
    F = prac.F or F_bt or F_full
    spec = wf.spec_40(spec_all)
    sec = Section(
        subject=subject,
        engine=engine,
        spec_all=spec_all,
        spec=spec,
        paper_spec=wf.paper_spec_40(),  # the paper's (40): the numbers set beside ours
        band=spec["band_hz"],
        params=params,
        paper_config=paper_config,
        G0=G0,
        G_rigid=G_rigid,
        G=design.G,
        G_bt=design.G_bt,
        dm_name="BST" if design.bst else "classical BT",
        outcome=design,
        prac=prac,
        ctrl=ctrl,
        F=F,
        F_full=F_full,
        F_bt=F_bt,
        seconds=t_design,
    )
    sec.text(subject.describe())
    for n_ in design.notes + (wv["notes"] if wv else []):
        sec.text(f"note: {n_}")
    sec.text(
        f"design model {design.G.nstates} states (from {subject.design_source_label}); gamma "
        f"{dsg.result.gamma:.4f}; controllers: "
        + ", ".join(f"{a} {b} {c.nstates}" for (a, b), c in ctrl.items() if c is not None)
        + f"; designed in {t_design:.1f} s"
    )
    sec.text(
        f"the {F.nstates}-state controller analysed below: "
        + (
            "the fixed-order design of notebook 04"
            if prac.F is not None
            else "no fixed-order one on this model"
        )
    )
    if paper_config and not all(
        rob.is_closed_loop_stable(design.G, c) for c in ctrl.values() if c is not None
    ):
        raise AssertionError("a controller is unstable on the design model")
    return sec


def delta_of_eq43(values, design, dc_f_min_hz):
    """Delta of eq. (43) with the design model and with the classical truncation, over the grid
    of this notebook and down to ``dc_f_min_hz`` and DC, the flexibility alone, and which sign of
    the printed formula satisfies (43); the verdicts on the sign and on the 28 %.

    Data: ``f`` (the evaluation grid, Hz, refined at the lightly damped poles and zeros of G,
    G_bt and G0), ``w`` (rad/s), ``delta`` and ``delta_bt`` (on ``f``) and ``f_dc`` (the grid
    down to ``dc_f_min_hz``)."""
    G0, G, G_bt, G_rigid = design["G0"], design["G"], design["G_bt"], design["G_rigid"]
    dm_name = design["dm_name"]
    ev = design["spec_all"]["evaluation"]
    f = srch.evaluation_grid(ev["f_min_hz"], ev["f_max_hz"], design["params"].n_freq, (G, G_bt, G0))
    w = 2 * np.pi * f
    delta = rob.relative_error(G0, G, w)
    delta_bt = rob.relative_error(G0, G_bt, w)
    d_flex = rob.relative_error(G0, G_rigid, w) if G_rigid is not None else np.zeros_like(delta)
    # the grid down to dc_f_min_hz, and DC itself
    f_dc = np.unique(np.r_[np.geomspace(dc_f_min_hz, ev["f_min_hz"], 200), f])
    fd, delta_dc = rp.delta_with_dc(G0, G, f_dc)
    fb, delta_bt_dc = rp.delta_with_dc(G0, G_bt, f_dc)
    i_max, i_bt = int(np.argmax(np.abs(delta_dc))), int(np.argmax(np.abs(delta_bt_dc)))
    delta_max_pct, delta_max_freq = 100 * abs(delta_dc[i_max]), fd[i_max]
    sec = Section(f=f, w=w, delta=delta, delta_bt=delta_bt, f_dc=f_dc)
    paper = (
        f" (paper: about {paper_number('sec42_delta_max_pct'):g} %)"
        if design["paper_config"]
        else ""
    )  # the paper's number beside ours only in the paper's configuration
    sec.text(
        f"max |Delta| ({dm_name} design model) over {dc_f_min_hz:g} Hz - {f[-1]:g} Hz and DC = "
        f"{delta_max_pct:.1f} % at {_at(delta_max_freq)}{paper}; on the evaluation grid alone "
        f"{100 * np.abs(delta).max():.1f} %"
    )
    j_bt = int(np.argmax(np.abs(delta_bt)))
    sec.text(
        f"max |Delta_bt| (classical BT) = {100 * abs(delta_bt_dc[i_bt]):.1f} % at "
        f"{_at(fb[i_bt])}; on the evaluation grid alone {100 * np.abs(delta_bt).max():.1f} % at "
        f"{f[j_bt]:.2f} Hz" + (" (its lower end)" if j_bt == 0 else "")
    )
    if G_rigid is not None:
        sec.text(
            f"flexibility alone: max |Delta_flex| = {100 * np.abs(d_flex).max():.1f} % at "
            f"{f[np.argmax(np.abs(d_flex))]:.1f} Hz"
        )
    g0, g = freqresp(G0, w), freqresp(G, w)
    err_ours = np.abs((1 + delta) * g - g0).max() / np.abs(g0).max()
    err_printed = np.abs((1 + (1 - g0 / g)) * g - g0).max() / np.abs(g0).max()
    sec.text(
        f"eq. (43) with Delta = G0/G - 1: max |(1 + Delta) G - G0| / max|G0| = {err_ours:.1e}; "
        f"with the printed 1 - G0/G: {err_printed:.3f}"
    )
    values.add(
        "delta_max_pct",
        delta_max_pct,
        paper=paper_number("sec42_delta_max_pct"),
        unit="%",
        source="Sec. 4.2, Fig. 14",
        note=f"max of 100 |G0/G - 1| over {dc_f_min_hz:g} Hz-{f[-1]:g} Hz and DC (analytic), "
        f"{dm_name} design model",
    )
    values.add(
        "delta_max_freq_hz",
        delta_max_freq,
        unit="Hz",
        source="Fig. 14",
        note="the paper does not say where (0: at DC)",
    )
    values.add(
        "delta_classical_bt_max_pct",
        100 * abs(delta_bt_dc[i_bt]),
        paper=paper_number("sec42_delta_max_pct"),
        unit="%",
        source="Sec. 4.2",
        note=f"the same with the paper's classical balanced truncation, at {_at(fb[i_bt])} (grid "
        "including DC)",
    )
    if G_rigid is not None:
        values.add(
            "delta_flex_max_pct",
            100 * np.abs(d_flex).max(),
            unit="%",
            source="eq. (43)",
            note="flexibility alone, G0 against the 36-state rigid model",
        )
        values.verdict(
            "delta_sign",
            "Delta = 1 - (1 + H_1D^ss)/G",
            "Sec. 4.2 (against eq. (43))",
            "misprint" if err_ours < 1e-9 < err_printed else "confirmed",
            f"with (1 + H_1D^ss) = G0, eq. (43) (Delta_u = 0) holds to {err_ours:.1e} with Delta = "
            f"G0/G - 1 and misses by {err_printed:.3f} "
            "(relative to max|G0|) with the printed sign; |Delta|, all that (44)-(47) use, is the "
            "same",
            reading="Delta = (1 + H_1D^ss)/G - 1",
        )
        small = delta_max_pct <= 30
        values.verdict(
            "delta_28pct",
            "Neglecting flexibility (and reducing 36 to 8 states) gives a small relative model "
            "error, at most about 28 %",
            "Sec. 4.2",
            "agrees on our model" if small else "differs on our model",
            f"max |Delta| {delta_max_pct:.1f} % at {delta_max_freq:.1f} Hz with the {dm_name} "
            "design model; with the paper's classical "
            f"balanced truncation {100 * abs(delta_bt_dc[i_bt]):.0f} % at {_at(fb[i_bt])} (its "
            f"rightmost zero at Re {zeros(G_bt).real.max():+.3g} rad/s, "
            "notebook 04); flexibility alone " + f"{100 * np.abs(d_flex).max():.1f} %",
        )
    return sec


def lowest_bst_order(values, design, eq43, bst_order_max):
    """Delta's largest magnitude (grid down to ``dc_f_min_hz`` and DC) for each balanced
    stochastic truncation of the rigid-subframe model of orders 1 to ``bst_order_max``; for the
    lowest order within the paper's 28 %, notebook 04's design repeated on it and its (40) on the
    complete model. Data: ``sweep`` (``(order, max |Delta|, where, model)`` per order; None
    without a relative-error reduction) and ``order`` (the lowest order within 28 %, or None)."""
    bst_orders = list(range(1, int(bst_order_max) + 1))
    outcome, G0, f = design["outcome"], design["G0"], eq43["f"]
    if outcome.bst is None:
        sec = Section(sweep=None, order=None)
        sec.text("no relative-error reduction of this model: the BST sweep is skipped")
        return sec
    sweep = rp.bst_delta_sweep(design["subject"].design_source, G0, bst_orders, eq43["f_dc"])
    limit = paper_number("sec42_delta_max_pct")
    o28 = next((r for r in sweep if np.isfinite(r[1]) and 100 * r[1] <= limit), None)
    sec = Section(sweep=sweep, order=o28[0] if o28 else None)
    sec.table(
        ["BST order", "max \\|Δ\\| (%)", "at (Hz, 0 = DC)"],
        [[o, f"{100 * m:.1f}", f"{fm:.3g}"] for o, m, fm, _ in sweep if np.isfinite(m)],
    )
    if o28:
        d28 = dsn.elliptic_design(o28[3], outcome.weight_params, **outcome.synth_kw)
        m28 = rob.spec_metrics(G0, d28.result.F, f, design["spec"])
        sec.text(
            f"order {o28[0]}: full H∞ controller {d28.result.F.nstates} states, gamma_opt "
            f"{d28.result.gamma_opt:.4f}; on the complete model worst |S| "
            f"{m28['s_band_max_db']:.2f} dB, |S F| {m28['sf_low_max_db']:.2f} dB, outside "
            f"{m28['s_outband_max_abs_db']:.2f} dB"
            if m28["stable"]
            else f"order {o28[0]}: its full H∞ controller does not stabilise the complete model"
        )
    values.add(
        "delta_min_bst_order_28pct",
        o28[0] if o28 else None,
        paper=paper_number("sec4_design_model_order"),
        unit="states",
        source="Sec. 4.2",
        note=f"lowest BST order in {bst_orders[0]}-{bst_orders[-1]} with max |Delta| (grid and "
        f"DC) at most {paper_number('sec42_delta_max_pct'):g} %"
        + (f": {100 * o28[1]:.1f} %" if o28 else ""),
    )
    return sec


def eq44_and_fig14(values, design, eq43):
    """Whether Delta is stable (the premise of (44)) with the design model and with the classical
    truncation, conditions (44) and (46) for the controller analysed and for the full one, and
    Fig. 14; in the paper's configuration the premise, (44) and the loop with the complete model
    must hold. Data: ``figure`` (Fig. 14), ``stab`` (the decision on Delta's stability by design
    model), ``rs`` and ``rs_full`` (:func:`~avi_helpers.robustness.robust_stability` of the two
    controllers) and ``i_min`` (the grid index of the smallest margin of (46))."""
    G0, G, F, F_full = design["G0"], design["G"], design["F"], design["F_full"]
    f, w, dm_name = eq43["f"], eq43["w"], design["dm_name"]
    stab = {}
    for nm, Gd in (("design model", G), ("classical BT", design["G_bt"])):
        stab[nm] = rob.delta_stability(G0, Gd)  # stable, not stable or undecidable, with its margin
    rs = rob.robust_stability(G0, G, F, w)
    rs_full = rob.robust_stability(G0, G, F_full, w)
    margin = rs["margin_pct"]
    fig = rfig.fig14_figure(
        f,
        rs["t"],
        margin,
        eq43["delta"],
        eq43["delta_bt"],
        design["band"],
        f"Fig. 14 ({design['subject'].tag}): relative perturbations (%), {F.nstates}-state "
        "controller",
        paper_delta_pct=paper_number("sec42_delta_max_pct") if design["engine"] else None,
        n_states=(G0.nstates, G.nstates),
        dm_name=dm_name,
    )
    i_m = int(np.argmin(margin))
    sec = Section(figure=fig, stab=stab, rs=rs, rs_full=rs_full, i_min=i_m)
    for nm, st in stab.items():
        sec.text(
            f"Delta for the {nm if nm != 'design model' else dm_name + ' design model'}: "
            f"{st.describe()} (-max Re pole, rad/s)"
        )
    sec.table(
        [
            "controller",
            "(44): ‖Δ T‖∞",
            "< 1",
            "(46): min 100 (1/\\|T\\| − \\|Δ\\|) (%)",
            "> 0",
            "loop with the complete model stable",
        ],
        [
            [
                nm,
                f"{r['delta_t_norm']:.4f}",
                r["eq44"],
                f"{r['margin_min_pct']:.1f}",
                r["eq46"],
                r["closed_loop_stable_true"],
            ]
            for nm, r in ((f"{F.nstates}-state", rs), (f"full {F_full.nstates}-state", rs_full))
        ],
    )
    values.add(
        "delta_stable_bst",
        stab["design model"].value,
        unit="",
        source="eq. (44) premise",
        note=f"Delta = G^-1 G0 - 1 stable with the design model ({dm_name}): "
        f"{stab['design model'].describe()}",
    )
    values.add(
        "delta_stable_classical_bt",
        stab["classical BT"].value,
        unit="",
        source="eq. (44) premise",
        note=f"the same with the classical BT design model: {stab['classical BT'].describe()}",
    )
    values.add(
        "robust_margin_min_pct",
        rs["margin_min_pct"],
        unit="%",
        source="eq. (46), Fig. 14",
        note=f"min of 100 (1/|T| - |Delta|), at {f[i_m]:.1f} Hz",
    )
    values.add(
        "delta_t_hinf",
        rs["delta_t_norm"],
        unit="-",
        source="eq. (44)",
        note=f"||Delta T||_inf, {F.nstates}-state controller",
    )
    values.add(
        "delta_t_hinf_full",
        rs_full["delta_t_norm"],
        unit="-",
        source="eq. (44)",
        note=f"full {F_full.nstates}-state controller",
    )
    values.add(
        "robustly_stable",
        bool(rs["eq44"] and stab["design model"].answer),
        paper=True,
        unit="",
        source="eq. (44)",
        note="premise (Delta stable) and ||Delta T||_inf < 1",
    )
    # the paper's claim, on its application, under the premise of (44)
    if design["paper_config"] and not (
        stab["design model"].answer and rs["eq44"] and rs["closed_loop_stable_true"]
    ):
        raise AssertionError("the paper's loop is not robustly stable by (44) under its premise")
    return sec


def margins_and_eq44(values, design, eq43, eq44):
    """The margins of the controller analysed on the design and on the complete model (and of
    the truncated one, when it is another), the constant Delta at which (44) stops holding
    against the one at which the loop goes unstable, and on the engine the verdicts on (44)'s
    premise and on Fig. 14's margins. Data: ``margins`` (by model, the
    :func:`~avi_helpers.margins.loop_margins` dicts)."""
    G0, G, F, F_bt = design["G0"], design["G"], design["F"], design["F_bt"]
    f, stab, rs, i_m = eq43["f"], eq44["stab"], eq44["rs"], eq44["i_min"]
    dm_name, t_d = design["dm_name"], rs["t"]
    mg = {nm: loop_margins(P, F, f).as_dict() for nm, P in (("design", G), ("complete", G0))}
    rows = [(f"{F.nstates}-state", k, v) for k, v in mg.items()]
    if F_bt is not None and F_bt is not F:
        rows.append(
            (f"{F_bt.nstates}-state truncation", "complete", loop_margins(G0, F_bt, f).as_dict())
        )
    sec = Section(margins=mg)
    sec.markdown(report.margins_table(rows))
    c_star = 1.0 / np.abs(t_d).max()  # the constant Delta at which (44) stops holding
    c_up = mg["design"]["gm_high"] - 1.0  # the constant Delta at which the loop goes unstable
    sec.text(
        f"constant Delta: (44) holds up to {c_star:.3f}; the loop stays stable up to {c_up:.3f} "
        f"(upper gain margin of the design loop) and down to {mg['design']['gm_low'] - 1.0:+.3f}"
    )
    if not design["engine"]:
        return sec
    values.verdict(
        "eq44_premise",
        "(44) is necessary and sufficient for closed-loop stability, assuming stable perturbations "
        "Delta and Delta_u",
        "Sec. 4.2, eq. (44)",
        "imprecise",
        "read over all stable Delta of a given size (the small-gain theorem) it is necessary and "
        "sufficient; read for one given Delta "
        "it is only sufficient (in general: with G F = 2/(s+1), T = 2/(s+3) and ||T||_inf = 2/3, "
        "the constant Delta = 2 gives "
        "||Delta T||_inf = 4/3 > 1, yet the loop 6/(s+1) is stable; on our loop a constant Delta "
        f"of {c_star:.3f} already breaks (44) (||Delta T||_inf = 1) while the loop "
        f"stays stable up to {c_up:.3f}. Here Delta is {stab['design model'].label} with the "
        f"{dm_name} design model and "
        f"||Delta T||_inf = {rs['delta_t_norm']:.3f}, the loop with the complete model "
        f"{'stable' if rs['closed_loop_stable_true'] else 'unstable'}: "
        "(44) holds for it, which shows sufficiency only; the paper's evidence (one Delta that "
        "satisfies (44)) tests neither direction. With the "
        "classical truncation Delta is "
        + (
            "stable"
            if stab["classical BT"].answer
            else stab["classical BT"].label
            + " (the design model has right-half-plane zeros), outside the premise"
        ),
        reading="necessary and sufficient over the set of all stable Delta with |Delta(i w)| below "
        "a given bound; sufficient for one given Delta",
        basis="general",
    )
    mc_ = mg["complete"]
    excellent = -mc_["gm_low_db"] >= 6 and mc_["gm_high_db"] >= 6 and mc_["pm_deg"] >= 45
    values.verdict(
        "fig14_margins",
        "The relative model error does not significantly alter the excellent stability margins "
        "(Fig. 14)",
        "Sec. 4.2, Fig. 14",
        "agrees on our model" if rs["eq46"] and excellent else "differs on our model",
        "read as what Delta leaves of the margin 1/|T| (eq. (46)): min over the grid of 100 "
        f"(1/|T| - |Delta|) = {rs['margin_min_pct']:.1f} % at "
        f"{f[i_m]:.1f} Hz, smallest 100/|T| = {100 / np.abs(t_d).max():.1f} %: Delta "
        f"{'does not erode it much' if rs['eq46'] else 'exhausts it'}. Read as the "
        f"margins themselves ({F.nstates}-state controller, complete model): gain margins "
        f"{mc_['gm_low_db']:.1f} / +{mc_['gm_high_db']:.1f} dB, phase margin "
        f"{mc_['pm_deg']:.0f} deg, disk margin {mc_['disk_alpha']:.2f} (+-{mc_['disk_gm_db']:.1f} "
        f"dB, +-{mc_['disk_pm_deg']:.0f} deg at once): "
        f"{'excellent' if excellent else 'not excellent (practice asks for 6 dB and 45 deg)'}",
        reading="'excellent margins' as classical margins of at least 6 dB and 45 deg; 'not "
        "significantly altered' as 1/|T| - |Delta| > 0",
    )
    values.add(
        "gain_margin_low_db_full_loop",
        mc_["gm_low_db"],
        unit="dB",
        source="Fig. 14",
        note=f"{F.nstates}-state controller, complete model",
    )
    values.add(
        "disk_margin_full_loop",
        mc_["disk_alpha"],
        unit="-",
        source="Fig. 14",
        note=f"{F.nstates}-state controller, complete model",
    )
    return sec


def eq47_degradation(values, design, eq43, eq44):
    """Eq. (47) against ``S0/S - 1`` computed separately, the relative output error in the band
    beside Delta and ``|T|``, ``|S0|`` against ``|S|`` and the absolute output error ``S0 - S``,
    and on the engine the verdict on (47) and the checks of ``sec4_checks`` that rest on it.
    Data: ``figure`` (fig_s12: Fig. 12 again and eq. (47)), ``S0`` (the sensitivity with the
    complete model on the grid of :func:`delta_of_eq43`)."""
    G0, G, F, spec, band = design["G0"], design["G"], design["F"], design["spec"], design["band"]
    f, w, delta, t_d = eq43["f"], eq43["w"], eq43["delta"], eq44["rs"]["t"]
    S0, S_d, dz = rob.performance_degradation(G0, G, F, w)
    # relative to |S0/S|, the scale at which S0/S - 1 is rounded (not |delta z|, which can be tiny)
    identity = np.abs(dz - (S0 / S_d - 1)).max() / np.abs(S0 / S_d).max()
    inb = (f >= band[0]) & (f <= band[1])
    m_full = rob.spec_metrics(G0, F, f, spec)
    m_des = rob.spec_metrics(G, F, f, spec)
    fig = rfig.degradation_figure(f, S0, S_d, dz, delta, t_d, band, (G0.nstates, G.nstates))
    sec = Section(figure=fig, S0=S0)
    dz_band, d_band = 100 * np.abs(dz[inb]).max(), 100 * np.abs(delta[inb]).max()
    deg = np.abs(db(S0[inb]) - db(S_d[inb])).max()
    # absolute output error per unit disturbance, |z0 - z| / |w|
    abs_err = np.abs(S0[inb] - S_d[inb]).max()
    t_lo, t_hi = np.abs(t_d[inb]).min(), np.abs(t_d[inb]).max()
    sec.text(
        f"eq. (47) against S0/S - 1 computed separately: {identity:.1e} (relative to the largest "
        "|S0/S|)"
    )
    sec.text(
        f"in the band: max |delta z| {dz_band:.1f} %, max |Delta| {d_band:.1f} %, |T| between "
        f"{t_lo:.2f} and {t_hi:.2f}"
    )
    sec.text(
        f"largest in-band |20 log10 |S0| - 20 log10 |S||: {deg:.2f} dB; worst |S| over "
        f"{band[0]:g}-{band[1]:g} Hz: design model {m_des['s_band_max_db']:.2f} dB, "
        f"complete model {m_full['s_band_max_db']:.2f} dB; max in-band |S0 - S| = "
        f"{db(abs_err):.1f} dB of the disturbance"
    )
    values.add(
        "dz_band_max_pct",
        dz_band,
        unit="%",
        source="eq. (47)",
        note=f"largest relative output error over {band[0]:g}-{band[1]:g} Hz",
    )
    values.add(
        "s0_vs_s_band_max_db",
        deg,
        unit="dB",
        source="eq. (47), Fig. 12",
        note="largest in-band difference of |S0| and |S| in dB",
    )
    if not design["engine"]:
        return sec
    rel_ok, abs_ok = dz_band < 0.5 * d_band, abs_err < 10 ** (spec["s_band_db"] / 20)
    values.verdict(
        "eq47_reading",
        "By (47) the degradation of performance due to a model perturbation is minor where the "
        "sensitivity is low",
        "Sec. 4.2, eq. (47)",
        ("imprecise" if abs_ok else "differs on our model") if identity < 1e-6 else "error",
        f"eq. (47) agrees with S0/S - 1 to {identity:.1e}. Read as the relative error delta z it "
        f"{'holds' if rel_ok else 'does not hold'}: "
        f"in the band |delta z| reaches {dz_band:.1f} % against max |Delta| {d_band:.1f} % there "
        f"(|T| {t_lo:.2f}-"
        f"{t_hi:.2f}). Read as the absolute output error z0 - z = delta z S w it "
        f"{'holds' if abs_ok else 'does not hold'}: "
        f"max in-band |S0 - S| = {db(abs_err):.1f} dB of the disturbance (against the "
        f"{spec['s_band_db']:g} dB asked of |S|), "
        f"|S0| and |S| differ by at most {deg:.2f} dB in the band",
        reading="the absolute output error z0 - z = delta z S w (eq. (47) times S w), not the "
        "relative delta z",
        basis="general",
    )
    sec4.z0_reading(values)
    sec4.eq45_equivalence(values, G0, G, F, w, eq44["rs"]["delta_t_norm"])
    return sec


def computing_times(total_s, steps):
    """How long the notebook took (``total_s``) and its longest steps: ``steps`` maps a name to
    the Section of that step, whose ``seconds`` is None when it did not run. Data: none."""
    parts = {k: s["seconds"] for k, s in steps.items() if s["seconds"] is not None}
    sec = Section()
    sec.text(
        f"notebook computed in {total_s:.0f} s ("
        + ", ".join(f"{k} {v:.0f} s" for k, v in parts.items())
        + f", the rest {total_s - sum(parts.values()):.0f} s)"
    )
    return sec
