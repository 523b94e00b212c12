"""The engine model beside the paper's: its structure, Table 1 and the model-updating fit (the
flexible subframe's visibility in the two outputs, Figs. 3-4, and its FE convergence are in
:mod:`~avi_helpers.report.engine.flexibility`).

Each function here is one step of the engine's comparison with the paper (Sec. 2 and
Appendix A): it computes what the step compares, records the reproduced numbers and the
verdicts on the paper in a :class:`~avi_helpers.report.values.ValueBook`, and returns a
:class:`Section`, the text lines and Markdown tables to show, in order, together with the
data later steps use (``section["pair"]``). The computations themselves live in the
modules below (:mod:`~avi_helpers.subjects.engine.classify`, :mod:`~avi_helpers.subjects.engine.updating`,
:mod:`~avi_helpers.subjects.engine.analysis`); these functions only assemble and compare them.
"""

import numpy as np

from avi_helpers.paths import paper_number
from avi_helpers.report.engine.paper_checks import table1_statements
from avi_helpers.report.section import Section, markdown_table
from avi_helpers.subjects.engine import load_table1
from avi_helpers.subjects.engine.classify import (
    eigenmode_table,
    mode_participation,
    structure_counts,
)
from avi_helpers.subjects.engine.updating import evaluate, table_groups

__all__ = [
    "Section",
    "markdown_table",
    "record_missing",
    "STRUCTURE_KEYS",
    "parameter_status",
    "model_summary",
    "equilibrium_table",
    "mode_list",
    "table1_comparison",
    "table1_consistency",
    "structure_targets",
]

#: Values of the engine's mode structure against Table 1 (recorded empty on a model file).
STRUCTURE_KEYS = (
    "engine_rb_freqs_hz",
    "engine_rb_max_rel_err",
    "subframe_rb_freqs_hz",
    "subframe_flex_modes_in_200_1000_hz",
    "torque_rod_states",
    "torque_rod_axial_mode_hz",
    "static_equilibrium_residual",
)


def record_missing(vb, keys, source, note="engine model only"):
    """Record each of ``keys`` as empty (a value that needs the engine, on a model file)."""
    for key in keys:
        vb.add(key, None, source=source, note=note)


def _fmt(x, p=1):
    return "" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{p}f}"


def _sci(x):
    return "" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.2e}"


def parameter_status(params):
    """How many leaves of the parameter file carry each status (the model-updating block aside).

    A leaf is a dict with ``value``, ``unit`` and ``status``; returns ``{status: count}``.
    """
    counts = {}

    def walk(t):
        if isinstance(t, dict) and "value" in t and "unit" in t and "status" in t:
            counts[t["status"]] = counts.get(t["status"], 0) + 1
        elif isinstance(t, dict):
            for v in t.values():
                walk(v)

    walk({k: v for k, v in params.items() if k != "model_updating"})
    return counts


def model_summary(subj, params, vb):
    """Sec. 2's model sizes: the FE subframe, the flexible and rigid models (or the file's model).

    Records ``n_states_full`` and ``n_states_rigid`` (the paper's 84 and 36 on the engine).
    """
    sec = Section()
    if not subj.is_engine:
        sec.text(subj.describe())
        sec.text(f"passive stage: k = {subj.system.k:.4g} N/m, c = {subj.system.c:.4g} N s/m")
        vb.add("n_states_full", subj.n_states, source="model file")
        vb.add(
            "n_states_rigid",
            None,
            source="model file",
            note="a model file has no rigid-subframe variant",
        )
        return sec
    flex, rigid = subj.engine_model, subj.rigid_engine_model
    fe = flex.basis.fe
    sec.text(
        "parameter leaves by status: "
        + ", ".join(f"{n} {st}" for st, n in parameter_status(params).items())
    )
    sec.text(
        f"subframe FE: {len(fe.nodes)} nodes, {fe.n_dof} DOFs, {len(fe.elem_nodes)} beam elements, "
        f"mass {fe.mass():.1f} kg"
    )
    sec.text(
        f"flexible model: {flex.n_dof} DOFs, {flex.n_states} states; rigid: {rigid.n_dof} DOFs, "
        f"{rigid.n_states} states"
    )
    vb.add("n_states_full", flex.n_states, paper=paper_number("n_states_full"), source="Sec. 2")
    vb.add(
        "n_states_rigid", rigid.n_states, paper=paper_number("n_states_rigid"), source="Sec. 4.2"
    )
    return sec


def equilibrium_table(flex):
    """The static equilibrium: Newton's convergence and, per progressive element, its deflection,
    initial stiffness ``k0`` and tangent stiffness at the static point (Fig. 2)."""
    eq = flex.equilibrium
    sec = Section(equilibrium=eq)
    sec.text(f"Newton: {eq.iterations} iterations, relative force residual {eq.residual:.2e}")
    rows = []
    for nm in ("RHS", "LHS", "B1"):
        b = flex.assembly.bushings[nm]
        rows.append(
            [
                nm,
                ", ".join(f"{1e3 * d:.2f}" for d in eq.deflections[nm][:3]),
                ", ".join(f"{k / 1e3:.0f}" for k in b.k0[:3]),
                ", ".join(f"{k / 1e3:.0f}" for k in eq.tangent[nm][:3]),
            ]
        )
    sec.table(
        [
            "element",
            "static deflection x, y, z (mm)",
            "k0 x, y, z (kN/m)",
            "tangent x, y, z (kN/m)",
        ],
        rows,
    )
    sec.text(
        f"passive stage: k = {flex.system.k:.4g} N/m (tangent of B1 axially), c = {flex.system.c:.4g} N s/m"
    )
    return sec


def mode_list(mf, system, f_max, max_rows=60):
    """The eigenmodes of a model file, Table 1's columns without the engine's mode characters.

    ``ours`` (the data) has one row per mode of the modal form ``mf``; the table lists those
    up to ``f_max`` Hz, at most ``max_rows``.
    """
    a_r = mode_participation(mf, system.k, system.c)
    ours = [
        {
            "id": r + 1,
            "f0_hz": mf.f_hz[r],
            "re_hz": p.real / (2 * np.pi),
            "im_hz": p.imag / (2 * np.pi),
            "damping_pct": 100 * float(mf.zeta[r]),
            "participation": float(a_r[r]),
            "character": "",
        }
        for r, p in enumerate(mf.poles)
    ]
    shown = [o for o in ours if o["f0_hz"] <= f_max][:max_rows]
    sec = Section(ours=ours)
    sec.table(
        ["ID", "f0 (Hz)", "Re, Im (Hz)", "damping %", "a_r (1/kg)"],
        [
            [
                o["id"],
                _fmt(o["f0_hz"]),
                f"{o['re_hz']:.1f}, ±{o['im_hz']:.1f}",
                _fmt(o["damping_pct"]),
                _sci(o["participation"]),
            ]
            for o in shown
        ],
    )
    sec.text(
        f"{len(ours)} modes, {len(shown)} listed (natural frequency up to {f_max:g} Hz, at most {max_rows})"
    )
    return sec


#: Table 1 rows the paper discusses: eq. (37)'s modes and Table 1's 3-7, Fig. 9's 10-12.
DISCUSSED_MODES = (3, 4, 5, 6, 7, 10, 11, 12, 41)


def _rows_to_show(paper, ev, n_worst=3):
    keep = {i for i, p in enumerate(paper) if p["id"] in DISCUSSED_MODES}
    worst = np.argsort(-np.abs(np.nan_to_num(ev.rel_err)))[:n_worst]
    return sorted(keep | {int(i) for i in worst})


def table1_comparison(flex, mf, params, vb, n_flex=24):
    """Table 1 beside our modes, paired by group and frequency rank as the fit pairs them.

    Data: ``ours`` (:func:`~avi_helpers.subjects.engine.classify.eigenmode_table`), ``paper`` (Table 1),
    ``ev`` (the fit's :class:`~avi_helpers.subjects.engine.updating.Evaluation` at ``params``),
    ``pair`` (our mode, as an index of ``mf``, paired with each Table 1 row) and ``sub`` (each
    row's sub-group). Records the verdict ``table1_state_count``.
    """
    ours, paper = eigenmode_table(flex, mf), load_table1()
    ev = evaluate(params)  # the fit's comparison with Table 1 at these parameters
    sec = Section(ours=ours, paper=paper, ev=ev)
    if n_flex != 24:
        sec.text(
            "note: the fit and its pairing are those of the 84-state model (24 flexible "
            f"modes); with n_flex = {n_flex} "
            "each Table 1 entry is set beside the nearest pole of this model"
        )
    to_mf = [int(np.argmin(np.abs(mf.poles - p))) for p in ev.poles]
    pair = [to_mf[j] for j in ev.pairing]
    _, sub = table_groups(paper)
    sec.data.update(pair=pair, sub=sub)
    rows = []
    for i, p in enumerate(paper):
        o = ours[pair[i]]
        f_p = p["f0_hz"] if p["im_hz"] else abs(p["re_hz"])
        rows.append(
            [
                p["id"],
                p["character"],
                o["id"],
                o["character"],
                _fmt(f_p),
                _fmt(o["f0_hz"]),
                f"{100 * ev.rel_err[i]:+.1f}",
                _fmt(p["damping_pct"]) if p["im_hz"] else "(real)",
                _fmt(o["damping_pct"]),
                f"{ev.dzeta_pts[i]:+.1f}" if p["im_hz"] else "",
                _fmt(p["participation"]),
                _fmt(ev.factor[i], 2),
                "" if np.isnan(ev.factor_log10_err[i]) else f"{ev.factor_log10_err[i]:+.2f}",
            ]
        )
    sec.table(
        [
            "T1 ID",
            "paper character",
            "our mode",
            "our character",
            "paper f0 (Hz)",
            "ours f0 (Hz)",
            "error %",
            "paper eps %",
            "ours eps %",
            "diff. (points)",
            "paper factor",
            "ours (same reading)",
            "log10 ratio",
        ],
        rows,
        keep=_rows_to_show(paper, ev),
        summary="the modes the paper discusses (eq. (37)'s dominant set, Table 1's 3-7 and Fig. 9's "
        "10-12) and the three largest frequency errors",
    )
    sec.text(
        f"factors: Table 1's column read as |phi^T q| of mass-normalised modes; ours is sqrt(a_r / s) with "
        f"a_r = (x^T q)^2 / mu (eq. (17)) and one global scale s = {ev.factor_scale:.3g} 1/kg"
    )
    same = sum(
        p["character"].split(",")[0][:6] == ours[pair[i]]["character"].split(",")[0][:6]
        for i, p in enumerate(paper)
    )
    sec.text(
        f"{same} of {len(paper)} pairs have the same first character (body and RB vs flexible); "
        f"the rest are subframe modes whose RB/GF/LF label differs"
    )
    n_c, n_r = sum(1 for p in paper if p["im_hz"]), sum(1 for p in paper if not p["im_hz"])
    vb.verdict(
        "table1_state_count",
        "Table 1 lists the eigenmodes of the 84-state model (Sec. 2: 6 + 6 + 6 + 24 DOFs).",
        "Sec. 2, Table 1",
        "confirmed",
        f"Table 1 has {n_c} complex pairs and {n_r} real poles: {2 * n_c + n_r} states; 6 + 6 "
        "+ 6 + 24 = 42 DOFs, 84 states",
    )
    return sec


def table1_consistency(vb, paper=None, much_smaller=10.0):
    """Table 1's own consistency: damping against the rounded Re, Im (eq. (48)), sorting, units;
    and the statements of Sec. 3.4 that Table 1 settles alone
    (:func:`~avi_helpers.report.engine.paper_checks.table1_statements`).

    Records the verdicts ``table1_damping_rounding``, ``table1_sorting``,
    ``table1_real_pole_damping``, ``table1_factor_unit`` and those of
    :mod:`~avi_helpers.report.engine.paper_checks`.
    """
    paper = load_table1() if paper is None else paper
    cplx = [p for p in paper if p["im_hz"]]
    eps_lo, eps_hi = [], []
    for p in cplx:  # every Re, Im printed to 0.1 Hz: the damping each pair allows
        re = np.abs(p["re_hz"]) + np.array([-0.05, 0.05])
        im = p["im_hz"] + np.array([-0.05, 0.05])
        e = [r / np.hypot(r, i) for r in re for i in im]
        eps_lo.append(100 * min(e))
        eps_hi.append(100 * max(e))
    ok = [lo - 0.05 <= p["damping_pct"] <= hi + 0.05 for p, lo, hi in zip(cplx, eps_lo, eps_hi)]
    m3 = next(i for i, p in enumerate(cplx) if p["id"] == 3)
    im_sorted = all(a["im_hz"] <= b["im_hz"] for a, b in zip(paper, paper[1:]))
    f0_mono = all(a["f0_hz"] <= b["f0_hz"] for a, b in zip(cplx, cplx[1:]))
    real = [p for p in paper if not p["im_hz"]]
    sec = Section(consistent=sum(ok), n_complex=len(cplx))
    sec.text(
        f"damping implied by the rounded Re, Im: {sum(ok)} of {len(cplx)} complex rows consistent; "
        f"mode 3: {eps_lo[m3]:.1f}-{eps_hi[m3]:.1f} % allowed, 6.0 % printed"
    )
    sec.text(
        f"rows sorted by Im: {im_sorted}; natural frequency f0 monotone: {f0_mono} (heavily damped modes make it jump)"
    )
    sec.text(
        "real poles: "
        + "; ".join(
            f"mode {p['id']} at Re/2π {p['re_hz']:g} Hz, damping printed {p['damping_pct']:g} %"
            for p in real
        )
        + " - eq. (48): eps = -Re / |lambda| = 1 for a real pole, i.e. 100 %"
    )
    vb.verdict(
        "table1_damping_rounding",
        "Table 1's damping ratios go with its Re and Im columns (eq. (48)).",
        "Table 1",
        "confirmed" if all(ok) else "misprint",
        f"{sum(ok)} of {len(cplx)} complex rows lie within the damping their Re, Im rounded to 0.1 Hz allow "
        f"(mode 3: {eps_lo[m3]:.1f}-{eps_hi[m3]:.1f} %, printed 6.0 %)",
        reading="" if all(ok) else "the rows outside the interval",
    )
    vb.verdict(
        "table1_sorting",
        "Table 1 is sorted on the damped natural frequencies.",
        "Appendix A, Table 1",
        "confirmed" if im_sorted else "misprint",
        f"Im column non-decreasing: {im_sorted}; the f0 column is not monotone "
        f"({not f0_mono}), as sorting by Im gives for heavily damped modes",
        reading="" if im_sorted else "rows out of order",
    )
    vb.verdict(
        "table1_real_pole_damping",
        "The real poles 1-2 have damping 1.0 %.",
        "Table 1, rows 1-2",
        "misprint",
        "eq. (48) gives eps = -Re(lambda)/|lambda| = 1 for a real pole, i.e. 100 %; every "
        "other row of the column is in per cent",
        reading="eps = 1.0 (100 %), printed in the per-cent column as 1.0",
    )
    vb.verdict(
        "table1_factor_unit",
        "The factor |x_r^T q / mu_r| has the unit (kg m)^-1.",
        "Table 1, last column",
        "confirmed",
        "x_r in m, q dimensionless, mu_r = x_r^T M x_r in kg m^2: m / (kg m^2) = (kg m)^-1; for the modes "
        "mass-normalised to mu_r = 1 kg m^2 (the reading of the column that gives eq. (37)'s set, verdict "
        "table1_factor_reading) the number is |phi_r^T q| and its square eq. (17)'s (x^T q)^2 / mu",
    )
    table1_statements(paper, vb, much_smaller)
    return sec


def structure_targets(t1, equilibrium, vb):
    """Our mode structure beside Table 1's: engine and subframe rigid-body modes, flexible
    subframe modes, the torque-rod's states and its dominant axial mode near 1.4 kHz.

    Data: ``f_eng`` (our engine RB frequencies), ``tr_states``, ``tr_dom`` (our dominant rod
    mode) and ``largest`` (its factor is the largest of all). Records the values of
    :data:`STRUCTURE_KEYS` and the verdict ``table1_mode41_largest_factor``.
    """
    ours, paper = t1["ours"], t1["paper"]
    S_o, S_p = structure_counts(ours), structure_counts(paper)
    f_eng, f_eng_paper = np.array(S_o["engine_rb"]), np.array(S_p["engine_rb"])
    rel = f_eng / f_eng_paper - 1 if f_eng.size == f_eng_paper.size else np.array([np.inf])
    vb.add(
        "engine_rb_freqs_hz",
        f_eng.round(3),
        paper=f_eng_paper.tolist(),
        unit="Hz",
        source="Table 1, modes 3-8",
        note="fitted model",
    )
    vb.add(
        "engine_rb_max_rel_err",
        float(np.abs(rel).max()),
        paper=None,
        source="Table 1, modes 3-8",
        note="sorted engine modes against Table 1's 3-8",
    )
    tr = [r for r in ours if r["character"].startswith("(TR;")]
    tr_khz = [r for r in tr if 1000 <= r["f0_hz"] <= 2000]
    tr_dom = max(tr_khz, key=lambda r: r["participation"]) if tr_khz else None
    sec = Section(f_eng=f_eng, tr_states=S_o["tr_states"], tr_dom=tr_dom)
    sec.text(
        "engine RB modes (Hz): "
        + ", ".join(f"{x:.2f}" for x in f_eng)
        + "; paper: "
        + ", ".join(f"{x:g}" for x in f_eng_paper)
        + "; relative error: "
        + ", ".join(f"{x:+.3f}" for x in rel)
    )
    sec.text(
        "subframe RB modes (Hz): "
        + ", ".join(f"{x:.1f}" for x in S_o["sf_rb"])
        + "; paper: "
        + ", ".join(f"{x:g}" for x in S_p["sf_rb"])
    )
    sec.text(
        f"subframe flexible modes: {len(S_o['sf_flex'])} in {min(S_o['sf_flex']):.0f}-{max(S_o['sf_flex']):.0f} Hz "
        f"(paper {len(S_p['sf_flex'])} in {min(S_p['sf_flex']):.0f}-{max(S_p['sf_flex']):.0f} Hz)"
    )
    sec.text(
        "torque-rod modes (Hz): "
        + ", ".join(f"{float(r['f0_hz']):.1f}" for r in tr)
        + f"; states: {S_o['tr_states']}"
    )
    vb.add(
        "subframe_rb_freqs_hz",
        np.round(S_o["sf_rb"], 2),
        paper=S_p["sf_rb"],
        unit="Hz",
        source="Table 1, modes 10-15",
    )
    vb.add(
        "subframe_flex_modes_in_200_1000_hz",
        sum(200 < f_ < 1000 for f_ in S_o["sf_flex"]),
        paper=sum(200 < f_ < 1000 for f_ in S_p["sf_flex"]),
        source="Table 1",
    )
    vb.add("torque_rod_states", S_o["tr_states"], paper=S_p["tr_states"], source="Table 1")
    if tr_dom is None:
        sec.text("no torque-rod mode between 1 and 2 kHz")
        vb.add(
            "torque_rod_axial_mode_hz",
            None,
            paper=paper[40]["f0_hz"],
            unit="Hz",
            source="Table 1, mode 41",
            note="no torque-rod mode between 1 and 2 kHz",
        )
        largest = False
    else:
        sec.text(
            f"dominant torque-rod mode: {tr_dom['f0_hz']:.1f} Hz, a_r = {tr_dom['participation']:.3e} 1/kg "
            f"(paper mode 41: 1420.7 Hz, the largest factor of Table 1)"
        )
        vb.add(
            "torque_rod_axial_mode_hz",
            float(tr_dom["f0_hz"]),
            paper=paper[40]["f0_hz"],
            unit="Hz",
            source="Table 1, mode 41",
        )
        largest = tr_dom["participation"] == max(
            r["participation"] for r in ours if not np.isnan(r["participation"])
        )
    vb.add(
        "static_equilibrium_residual",
        equilibrium.residual,
        source="Newton solution",
        note="relative force residual",
    )
    found = (
        (
            f"our {tr_dom['f0_hz']:.1f} Hz rod mode has a_r = {tr_dom['participation']:.3e} 1/kg, "
            f"{'the largest' if largest else 'not the largest'} of our modes"
        )
        if tr_dom
        else "our model has no torque-rod mode between 1 and 2 kHz"
    )
    fac = [(r["participation"], r["id"]) for r in paper if r["participation"] is not None]
    (f1, i1), (f2, i2) = sorted(fac, reverse=True)[:2]
    vb.verdict(
        "table1_mode41_largest_factor",
        "The torque-rod mode 41 (1420.7 Hz) has the largest factor |x^T q / mu| of Table 1.",
        "Table 1",
        "confirmed" if i1 == 41 else "error",
        f"Table 1's largest factor is mode {i1}'s, {f1:g}, against {f2:g} (mode {i2}) next; on our model "
        f"{found}",
        basis="paper data",
        reading="" if i1 == 41 else "the column as printed",
    )
    sec.data["largest"] = largest
    return sec
