"""Notebook 04's steps from the controller delivered on (Sec. 4.1, Figs. 11-13): the
fixed-order controller that meets (40), Figs. 12-13, the paper's own procedure beside it,
the margins of every delivered loop and what (40) costs in margin, the controllers taken away
(export and the sampled-loop check), where Bode's integral puts the positive area, the
controllers with and without ``V``, the verdicts on Sec. 4.1 and Fig. 11. Each function does
the one step its section of the notebook names, records its values and verdicts in the
notebook's :class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.section.Section` (or the figures) to show, whose data later steps
read. The steps before are in :mod:`avi_helpers.report.design_steps`; the controllers with and
without ``V``, the verdicts on Sec. 4.1 and Fig. 11 in
:mod:`avi_helpers.report.design_cancellation`.
"""

import time

import numpy as np

from avi_helpers import design as dsn
from avi_helpers import export as xp
from avi_helpers import robustness as rob
from avi_helpers import search as srch
from avi_helpers.margins import loop_margins
from avi_helpers.report import design_figures as dfig
from avi_helpers.report import design_report as report
from avi_helpers.report import practice as pr
from avi_helpers.report import workflow as wf
from avi_helpers.report.plotting import db
from avi_helpers.report.section import Section

__all__ = [
    "fixed_order_design",
    "figs_12_13",
    "paper_procedure_12",
    "delivered_margins",
    "margin_tradeoff",
    "export_delivered",
    "bode_area",
]


def _title(subj, text):
    return text if subj.is_engine else f"{text} ({subj.tag})"


def fixed_order_design(values, subj, params, spec_all, design, sample_rate_hz, paper_config):
    """The practitioner's design: fixed-order controllers to (40), orders searched downward
    from ``controller_order`` (:func:`~avi_helpers.report.practice.practical_design`; the
    design of record in the paper's configuration, checked again), a table per order and the
    lowest order meeting (40). Data: ``prac`` (the
    :class:`~avi_helpers.report.practice.PracticalOutcome`), ``c12`` (the check of the
    ``controller_order`` result, or None), ``met12``, ``t_prac`` (s)."""
    spec = wf.spec_40(spec_all)
    paper_spec = wf.paper_spec_40()
    order = params.controller_order
    t0 = time.perf_counter()
    prac = pr.practical_design(
        subj, params, spec_all, design, sample_rate_hz=sample_rate_hz, stored=paper_config
    )
    t_prac = time.perf_counter() - t0
    low, c12 = prac.lowest, (prac.row["check"] if prac.row else None)
    met12 = bool(c12 and c12["met"])
    sec = Section(prac=prac, c12=c12, met12=met12, t_prac=t_prac)
    sec.markdown(report.order_search_table(prac.search, spec))
    sec.text(f"search scope ({params.scope}): {prac.scope_text}; {t_prac:.1f} s")
    for note in prac.notes:
        sec.text(f"note: {note}")
    sec.text(
        "lowest order meeting (40) in full on both models, in the family searched: "
        f"{low['order'] if low else 'none'}"
    )
    m12 = {m: c12[m] for m in ("design", "full")} if c12 else {}

    def num(m, k):
        return m12[m][k] if c12 and m12[m].get("stable") is True else None

    values.add(
        "spec40_met_full_12",
        met12,
        unit="",
        source="(40)",
        note=f"{order}-state fixed-order controller: all three parts of (40) on the design and "
        "the complete model (decided, margin 1e-6 dB)",
    )
    for k, pv in (
        ("s_band_max_db", paper_spec["s_band_db"]),
        ("sf_low_max_db", paper_spec["sf_low_db"]),
        ("s_outband_max_dev_db", None),
        ("s_peak_db", None),
    ):
        for m, tag in (("full", "full_12"), ("design", "design_12")):
            values.add(
                f"{k}_{tag}",
                num(m, k),
                paper=pv,
                unit="dB",
                source="(40), Figs. 12-13",
                note=f"{order}-state fixed-order controller, "
                f"{'complete' if m == 'full' else 'design'} model",
            )
    values.add(
        "s_outband_max_dev_db_12",
        num("full", "s_outband_max_dev_db"),
        unit="dB",
        source="(40)",
        note=f"largest |20 log|S|| below {spec['outband_hz'][0]:g} and above "
        f"{spec['outband_hz'][1]:g} Hz, complete model (at most {spec['outband_dev_db']:g})",
    )
    values.add(
        "fixed_order_min_order",
        low["order"] if low else None,
        unit="states",
        source="(40)",
        note="lowest order meeting (40) in full on both models, in the family searched",
    )
    values.add(
        "fixed_order_search_scope", f"{params.scope}: {prac.scope_text}", unit="", source="(40)"
    )
    sec.data["num"] = num
    return sec


def figs_12_13(subj, design, prac, spec, controller_order):
    """Figs. 12 and 13 like the paper's: the ``controller_order``-state controller on the
    design model (dashed) and the complete model (solid); below, the lowest order meeting (40)
    and the paper's procedure (the full controller balanced truncated). Returns
    ``{file name: figure}``."""
    G, G_flex, f = design.G, subj.plants["force_flex"], design.f_hz
    w = 2 * np.pi * f
    F12, F_low, F12_bt, F_best = prac.F, prac.F_lowest, design.F_reduced, design.F_best

    def curves(Fx, lab, col):
        if Fx is None:
            return []
        return [
            (f"{lab}, complete model", rob.sensitivities(G_flex, Fx, w), 0, col),
            (f"{lab}, design model", rob.sensitivities(G, Fx, w), 1, col),
        ]

    first = curves(F12, f"{controller_order}-state fixed-order", "k") or curves(
        F_best, f"{F_best.nstates}-state H∞", "k"
    )
    second = curves(
        F_low,
        f"{F_low.nstates}-state fixed-order (lowest meeting (40))" if F_low is not None else "",
        "k",
    )
    if F12_bt is not None:
        second += curves(
            F12_bt, f"{F12_bt.nstates}-state balanced truncation of the H∞ controller", "tab:blue"
        )[:1]
    figures = {}
    for name, k, ylim in (("S", 0, (-45, 15)), ("SF", 2, (-30, 25))):
        panels = [
            (
                _title(
                    subj,
                    f"Fig. {12 if name == 'S' else 13}: {'S' if name == 'S' else 'S F'}, the "
                    f"{controller_order}-state controller",
                ),
                [(a, h[k], s, c) for a, h, s, c in first],
            ),
            (
                _title(subj, "the lowest order meeting (40), and the paper's reduction"),
                [(a, h[k], s, c) for a, h, s, c in second],
            ),
        ]
        fig = dfig.sensitivity_panels(name, f, panels, spec, "", ylim)
        figures["fig12_sensitivity" if name == "S" else "fig13_sf"] = fig
    return figures


def paper_procedure_12(values, subj, design, fixed, spec, controller_order):
    """Whether the ``controller_order``-state controller stabilises the complete model (Fig.
    12), the paper's procedure (the full controller balanced truncated) on both models, and
    the verdict on "the closed-loop characteristics correspond well to the design
    specifications". Data: ``ok12`` (the fixed-order controller stabilises the complete
    model)."""
    G, G_flex, f = design.G, subj.plants["force_flex"], design.f_hz
    prac, c12, num = fixed["prac"], fixed["c12"], fixed["num"]
    F12, F12_bt, low = prac.F, design.F_reduced, prac.lowest
    m12d = rob.spec_metrics(G, F12_bt, f, spec) if F12_bt is not None else None
    m12f = rob.spec_metrics(G_flex, F12_bt, f, spec) if F12_bt is not None else None
    ok12 = F12 is not None and c12["full"]["stable"] is True
    values.add(
        "closed_loop_stable_full_12",
        ok12,
        paper=True,
        source="Fig. 12",
        note=f"{controller_order}-state fixed-order controller, complete model",
    )
    for k in ("s_band_max_db", "sf_low_max_db", "s_outband_max_abs_db", "s_peak_db"):
        values.add(
            f"{k}_full_bt12",
            m12f[k] if m12f and m12f["stable"] else None,
            unit="dB",
            source="(40), Figs. 12-13",
            note=f"{controller_order}-state balanced truncation of the full H∞ controller (the "
            "paper's procedure), complete model",
        )
    parts = srch.spec40_met(m12d, spec) if m12d else (False, False, False)
    if subj.is_engine and c12 is not None:
        met12 = fixed["met12"]
        procedure = (
            f"band / |S F| / outside {m12d['s_band_max_db']:.1f} / {m12d['sf_low_max_db']:.1f} / "
            f"{m12d['s_outband_max_abs_db']:.1f} dB on the design model, parts met {parts}"
            if m12d and m12d["stable"]
            else "no stable truncation"
        )
        values.verdict(
            "spec40_12th_order",
            "With the 12th-order controller 'the closed-loop characteristics correspond well to "
            "the design specifications' (40)",
            "Sec. 4.1, Figs. 12-13",
            "agrees on our model" if met12 else "differs on our model",
            "read as a 12th-order controller meeting (40): the fixed-order design meets all three "
            "parts on the design model "
            f"(|S| {num('design', 's_band_max_db'):.2f} dB, |S F| "
            f"{num('design', 'sf_low_max_db'):.2f} dB, |S| within "
            f"{num('design', 's_outband_max_dev_db'):.2f} dB of 1 outside) and on the complete "
            f"model ({num('full', 's_band_max_db'):.2f} / {num('full', 'sf_low_max_db'):.2f} / "
            f"{num('full', 's_outband_max_dev_db'):.2f} dB), peak |S| "
            f"{num('full', 's_peak_db'):.1f} dB: {'met' if met12 else 'not met'}. Read as the "
            "paper's procedure (balanced truncation of the full controller to 12 states): "
            + procedure
            + f". Lowest order meeting (40) in the family searched: "
            f"{low['order'] if low else 'none'} ({prac.scope_text})",
            reading="a 12th-order controller designed for (40) directly (fixed-order H∞), not a "
            "balanced truncation of the full-order one",
        )
    return Section(ok12=ok12)


def delivered_margins(subj, design, prac, controller_order):
    """The classical, delay and disk margins of every delivered controller on the design
    and the complete model (one table). Data: ``margins`` (``(label, model) -> dict`` or
    None), ``fixed_label``, ``bt_label`` (the keys of the fixed-order controller and of the
    paper's truncation)."""
    F_low = prac.F_lowest
    fixed_label = f"{controller_order}-state fixed-order"
    bt_label = f"{controller_order}-state truncation of the H∞ controller"
    full = design.design.result.F
    delivered = {
        fixed_label: prac.F,
        f"{F_low.nstates if F_low is not None else '–'}-state fixed-order (lowest)": F_low,
        bt_label: design.F_reduced,
        f"full H∞ ({full.nstates} states)": full,
    }
    rows, mg = [], {}
    for lab, Fx in delivered.items():
        for mname, P in (("design", design.G), ("complete", subj.plants["force_flex"])):
            mg[(lab, mname)] = (
                loop_margins(P, Fx, design.f_hz).as_dict() if Fx is not None else None
            )
            rows.append((lab, mname, mg[(lab, mname)]))
    sec = Section(margins=mg, fixed_label=fixed_label, bt_label=bt_label)
    sec.markdown(report.margins_table(rows))
    return sec


def margin_tradeoff(values, prac, margins_step, spec, controller_order):
    """What (40) costs in margin, from the fixed-order result: the margins of the delivered
    loops as values, the largest disk margin with (40) held, and the best (40) with a disk
    margin required (the designs reaching 6 dB and 45° on both models marked)."""
    mg = margins_step["margins"]
    m_fo = mg[(margins_step["fixed_label"], "complete")]
    m_bt = mg[(margins_step["bt_label"], "complete")]
    for key, k in (
        ("gain_margin_low_db", "gm_low_db"),
        ("gain_margin_high_db", "gm_high_db"),
        ("phase_margin_deg", "pm_deg"),
        ("disk_margin", "disk_alpha"),
    ):
        unit = "dB" if "db" in key else ("deg" if "deg" in key else "-")
        for tag, m in (("12", m_fo), ("bt12", m_bt)):
            ok = m is not None and m["stable"] is True
            values.add(
                f"{key}_{tag}",
                m[k] if ok else None,
                unit=unit,
                source="margins",
                note=(
                    f"{controller_order}-state fixed-order controller"
                    if tag == "12"
                    else f"{controller_order}-state balanced truncation of the H∞ controller"
                )
                + ", complete model",
            )
    sec = Section()
    tr = prac.tradeoff
    if not tr:
        return sec
    md = tr["max_disk"]
    sec.text(
        "largest disk margin with (40) held: "
        + (
            f"{md['check']['full']['margins']['disk_alpha']:.3f} (complete model), (40) met: "
            f"{md['check']['met']}"
            if md
            else "none found"
        )
    )
    for r in tr["at_margin"]:
        cf = r["check"]["full"]
        if cf.get("stable") is not True:
            sec.text(
                f"disk margin >= {r['alpha']:.2f}: the design found is not stable on the "
                "complete model"
            )
            continue
        sec.text(
            f"disk margin >= {r['alpha']:.2f}: worst in-band |S| {cf['s_band_max_db']:.1f} dB, "
            f"|S F| {cf['sf_low_max_db']:.1f} dB, outside {cf['s_outband_max_dev_db']:.1f} dB; "
            f"gain margins {cf['margins']['gm_low_db']:.1f} / {cf['margins']['gm_high_db']:.1f} "
            f"dB, phase margin {cf['margins']['pm_deg']:.0f}°"
            + ("" if r["disk_reached"] else "; the required disk margin was not reached")
            + (" (6 dB / 45° on both models)" if r["classical_ok"] else "")
        )
    bc = tr["best_classical"]
    dm_ok = md is not None and md["check"]["met"]
    values.add(
        "disk_margin_max_with_40",
        md["check"]["full"]["margins"]["disk_alpha"] if dm_ok else None,
        unit="-",
        source="margins",
        note=f"largest balanced disk margin found with all of (40) held, {controller_order}-state "
        "fixed-order, complete model",
    )
    values.add(
        "spec40_best_at_6db_gm",
        bc["check"]["full"]["s_band_max_db"] if bc else None,
        paper=wf.paper_spec_40()["s_band_db"],
        unit="dB",
        source="margins",
        note=f"worst in-band |S0| of the best {controller_order}-state design with gain margins >= "
        "6 dB both ways and phase margin >= 45 deg on both models"
        + (
            f"; its |S F| below {spec['sf_low_f_hz']:g} Hz "
            f"{bc['check']['full']['sf_low_max_db']:.1f} dB"
            if bc
            else "; none in the family searched"
        ),
    )
    return sec


def export_delivered(values, subj, design, prac, spec, folder, sample_rate_hz, prewarp_hz=None):
    """Write the delivered controllers (and the design without the rise of ``W2``, which shows
    why it is there) to ``folder``, each checked as a DSP runs it, with a table of the checks.
    ``prewarp_hz`` None: the band's geometric centre. Data: ``exported``
    (:func:`~avi_helpers.export.export_controllers`' files), ``e12`` (the fixed-order
    controller's, or None), ``im12`` (its implementation check, or None)."""
    G, G_flex, band = design.G, subj.plants["force_flex"], spec["band_hz"]
    order = design.params.controller_order
    prewarp = prac.prewarp_hz if prewarp_hz is None else prewarp_hz
    d_nr = dsn.elliptic_design(
        G, dict(design.weight_params, W2_hf_gain=0.0), **design.synth_kw
    )  # W2 without its rise: no roll-off
    try:
        F_nr = dsn.reduce_controller(d_nr.result.F, order, d_nr.P).F
    except ValueError:
        F_nr = d_nr.result.F
    F12, F12_bt = prac.F, design.F_reduced
    labels = {
        f"controller_{Fx.nstates}_states{suf}": Fx
        for Fx, suf in (
            (F12, "_fixed_order"),
            (prac.F_lowest, "_fixed_order"),
            (F12_bt, "_truncated_hinf"),
            (design.F_best, "_hinf"),
            (F_nr, "_without_w2_rise"),
        )
        if Fx is not None
    }
    exported, notes = xp.export_controllers(
        labels,
        G_flex,
        folder,
        sample_rate_hz,
        prewarp,
        band,
        input_name="total force (measured)",
        output_name="actuator force",
        description=f"notebook 04, {subj.name}",
    )
    e12 = exported.get(f"controller_{F12.nstates}_states_fixed_order") if F12 is not None else None
    im12 = e12.meta["implementation"] if e12 else None
    sec = Section(exported=exported, e12=e12, im12=im12)
    for note in notes:
        sec.text(f"note: {note}")
    sec.text(
        f"sample rate {sample_rate_hz:g} Hz, Tustin prewarped at {prewarp:.1f} Hz; loops closed "
        "on the complete model with a zero-order hold and one sample of computation delay; "
        "files in controllers/ of the output folder"
    )
    sec.markdown(xp.summary_table(exported))
    values.add(
        "discrete_stable_one_sample_delay_12",
        im12["stable_causal"] if im12 else None,
        unit="",
        source="implementation",
        note=f"{order}-state fixed-order controller at {sample_rate_hz:g} Hz, one sample of "
        "computation delay, ZOH complete model"
        + (f" (largest |z| {im12['pole_radius_causal']:.6f})" if im12 else ""),
    )
    values.add(
        "implementable_12",
        e12.meta["implementable"] if e12 else None,
        unit="",
        source="implementation",
        note=f"also with {prac.fx['n_lags']} first-order lags at {prac.fx['lag_hz']:g} Hz, "
        "sampled and continuous",
    )
    values.add(
        "lowest_rate_hz_12",
        im12["lowest_rate_hz"] if im12 else None,
        unit="Hz",
        source="implementation",
        note="lowest scanned sample rate from which the delayed sampled loop is stable",
    )
    ebt = (
        exported.get(f"controller_{F12_bt.nstates}_states_truncated_hinf")
        if F12_bt is not None
        else None
    )
    values.add(
        "discrete_stable_one_sample_delay_bt12",
        ebt.meta["implementation"]["stable_causal"] if ebt else None,
        unit="",
        source="implementation",
        note=f"the {order}-state balanced truncation of the H∞ controller, the same check",
    )
    values.add(
        "discrete_s_band_max_db_full_12",
        e12.meta["verification"]["s_band_max_db_discrete"] if e12 else None,
        paper=wf.paper_spec_40()["s_band_db"],
        unit="dB",
        source="(40), Fig. 12",
        note=f"worst |S0| in the band, sampled loop of the {order}-state fixed-order controller",
    )
    enr = exported.get(f"controller_{F_nr.nstates}_states_without_w2_rise")
    values.add(
        "implementable_without_w2_rise",
        enr.meta["implementable"] if enr else None,
        unit="",
        source="implementation",
        note=f"the {F_nr.nstates}-state controller of the weights without the rise of W2 "
        f"(|G(inf) F(inf)| = {enr.meta['implementation']['high_frequency_loop_gain']:.2f})"
        if enr
        else "not written",
    )
    return sec


def bode_area(values, subj, design, prac, spec):
    """Where the positive area of ln|S0| lies for the controller of Figs. 12-13 (region by
    region, with the integral's high-frequency term), fig_s10 and a sentence saying where it
    lies. Data: ``figure``, ``reading`` (Markdown)."""
    G_flex, f = subj.plants["force_flex"], design.f_hz
    F_a = prac.F if prac.F is not None else design.F_best  # the controller of Figs. 12-13
    S_f = rob.sensitivities(G_flex, F_a, 2 * np.pi * f)[0]
    DgDf = float(np.asarray(G_flex.D)[0, 0] * np.asarray(F_a.D)[0, 0])  # G(inf) F(inf)
    k_hf = (
        float(np.asarray(G_flex.D)[0, 0] * (np.asarray(F_a.C) @ np.asarray(F_a.B))[0, 0])
        if abs(DgDf) < 1e-12
        else np.inf
    )  # F(inf) = 0: relative degree one
    regions, areas, area_table, area_reading = report.sensitivity_areas(f, S_f, spec, DgDf)
    title = _title(
        subj, f"20 log|S₀|, {F_a.nstates}-state controller: where the positive area lies"
    )
    fig = dfig.bode_area_figure(f, S_f, spec["band_hz"], title)
    sec = Section(figure=fig, reading=area_reading)
    sec.markdown(area_table)
    sec.text(
        f"sum over the grid {sum(areas):+.1f} Hz·Np; |S| at {f[-1]:g} Hz: {db(S_f[-1]):+.1f} dB, "
        f"its limit 1/|1 + G(inf) F(inf)| = {-20 * np.log10(abs(1 + DgDf)) + 0.0:+.1f} dB"
        + (
            f"; the integral's right-hand side -G(inf) C_F B_F / 4 = {-k_hf / 4:+.1f} Hz·Np"
            if np.isfinite(k_hf)
            else ""
        )
    )
    band = spec["band_hz"]
    values.add(
        "lnS_area_10_30_hz",
        areas[1],
        unit="Hz Np",
        source="Bode integral",
        note=f"area of ln|S0| between {spec['sf_low_f_hz']:g} and {band[0]:g} Hz",
    )
    values.add(
        "lnS_area_band",
        areas[2],
        unit="Hz Np",
        source="Bode integral",
        note=f"area of ln|S0| over {band[0]:g}-{band[1]:g} Hz",
    )
    return sec
