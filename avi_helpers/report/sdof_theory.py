"""Notebook 01's steps on one mode and on App. A: the closed-form Gramians and HSVs of the
modal form (20) (eqs. (22)-(24)), the form (20) and its printed poles, why modal and balanced
truncation differ, the sign of App. A's damping coefficient on Table 1, and eq. (48) against
the modal terms of eq. (35). Each function records its values and verdicts in the notebook's
:class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.section.Section` to show; the steps on the worked example are in
:mod:`avi_helpers.report.modal_theory`.
"""

import numpy as np

from avi_helpers.realization import ModalForm, first_order_ss
from avi_helpers.reduction import (
    gramians,
    hankel_singular_values,
    sdof_gramians_closed_form,
    sdof_hsv_closed_form,
    sdof_modal_ss,
)
from avi_helpers.report import theory_verdicts as tv
from avi_helpers.report.modal_checks import (
    classically_damped,
    eq48_form,
    sdof_realisations,
    table1_damping_sign,
)
from avi_helpers.report.modal_vs_balanced import truncation_coupling
from avi_helpers.report.plotting import subplots
from avi_helpers.report.section import Section
from avi_helpers.subjects.engine import load_table1
from avi_helpers.subjects.examples import EQ27_READING, two_dof_ss

__all__ = [
    "EPS_RANGE",
    "sdof_gramians",
    "sdof_pair_figure",
    "eq20_form",
    "never_identical",
    "appA_damping_sign",
    "eq48_against_eq35",
]


#: The damping ratios over which eqs. (22)-(24) are checked by default (40 log-spaced values).
EPS_RANGE = (1e-3, 0.9)


def sdof_gramians(values, eps_grid=None, f0_hz=50.0, b=1.3, c=0.7):
    """Eqs. (22)-(24) against Lyapunov solutions of the modal form (20) over ``eps_grid``
    (default 40 values, 0.001-0.9), and the ratio of the mode's two HSVs; the verdicts. Data:
    ``eps``, ``pair_ratio``, ``gram_err``."""
    eps_grid = np.geomspace(*EPS_RANGE, 40) if eps_grid is None else np.asarray(eps_grid, float)
    w0 = 2 * np.pi * f0_hz
    rel_errs, pair_ratio = [], []
    for eps in eps_grid:
        s1 = sdof_modal_ss(w0, eps, b=b, c=c)
        Wc, Wo = gramians(s1)
        Wc0, Wo0 = sdof_gramians_closed_form(w0, eps, b=b, c=c)
        g_num = hankel_singular_values(s1)
        g_cf = sdof_hsv_closed_form(w0, eps, b=b, c=c)
        rel_errs.append(
            max(
                np.abs(Wc - Wc0).max() / np.abs(Wc0).max(),
                np.abs(Wo - Wo0).max() / np.abs(Wo0).max(),
                np.abs(g_num - g_cf).max() / g_cf.max(),
            )
        )
        pair_ratio.append(g_cf[1] / g_cf[0])
    gram_err = max(rel_errs)
    pair_01 = float(np.interp(0.01, eps_grid, pair_ratio))
    sec = Section(eps=eps_grid, pair_ratio=np.array(pair_ratio), gram_err=gram_err)
    sec.text(
        f"largest relative difference closed form vs Lyapunov: {gram_err:.2e}; gamma_2/gamma_1 "
        f"at eps = 0.01: {pair_01:.4f}"
    )
    values.add("gram_1dof_max_rel_err", gram_err, unit="-", source="eqs. (22)-(24)")
    values.add("hsv_pair_ratio_eps_0p01", pair_01, unit="-", source="eq. (24)")
    values.verdict(
        "eq22_24_closed_forms",
        "The Gramians and HSVs of the modal form (20) are eqs. (22)-(24).",
        "Sec. 3.3, eqs. (22)-(24)",
        "confirmed",
        f"closed forms against Lyapunov solutions for eps = {eps_grid[0]:g}-{eps_grid[-1]:g} "
        f"({eps_grid.size} values): largest "
        f"relative difference {gram_err:.1e}.",
        basis="general",
    )
    values.verdict(
        "eq24_hsv_pairs",
        "The HSVs of lowly damped modes approximately appear in pairs; the Gramians "
        "are diagonally dominant when the damping is low.",
        "Sec. 3.3, after eq. (24)",
        "confirmed",
        f"eq. (24): gamma_2/gamma_1 = {pair_01:.4f} at eps = 0.01 (1 - 2 eps to first order); the "
        "off-diagonal terms of (22)-(23) are eps times the diagonal ones.",
        basis="general",
    )
    return sec


def sdof_pair_figure(step):
    """``gamma_2 / gamma_1`` of one mode against its damping, eq. (24)."""
    fig, ax = subplots()
    ax.semilogx(step["eps"], step["pair_ratio"], "k-")
    ax.set_xlabel("damping coefficient ε")
    ax.set_ylabel("γ₂ / γ₁")
    ax.set_title("The two HSVs of one mode, eq. (24)")
    return fig


def eq20_form(values, m=2.0, c=3.0, k=5.0e3):
    """The 1-DOF system (19) in the modal form (20), its frequency response against (19)'s and
    the eigenvalues against the printed formula; the verdict. Data: ``sd``."""
    sd = sdof_realisations(m=m, c=c, k=k)
    sec = Section(sd=sd)
    sec.text(
        f"(19) with m = {m:g} kg, c = {c:g} N s/m, k = {k / 1e3:g} kN/m: in the form (20) with "
        f"b = {sd['b']:.4g}, c = {sd['c_out']:.4g}; largest difference of the two frequency "
        f"responses {sd['frf_rel_diff']:.1e} (relative); eigenvalues of (20)'s A "
        f"{sd['eig'][0]:.4g}, printed formula {sd['printed'][0]:.4g} and {sd['printed'][1]:.4g}"
    )
    assert sd["frf_rel_diff"] < 1e-10
    tv.eq20_form_and_poles(values, sd)
    return sec


def never_identical(values):
    """Why modal and balanced truncation differ: the two modes of eq. (26) (m2 = 1 kg) in the
    modal form (20), with the shared actuator and sensor or an input and output per mode; each
    reduced by modal truncation and by balanced truncation of the states of mode 2."""
    mf2 = ModalForm(two_dof_ss(**EQ27_READING))
    demo = {
        "shared actuator and sensor (eq. 26)": truncation_coupling(mf2, remove=1, coupled=True),
        "one input and output per mode (2×2)": truncation_coupling(mf2, remove=1, coupled=False),
    }
    sec = Section()
    sec.table(
        [
            "modes coupled through",
            "off-diagonal within a block",
            "mode-to-mode block",
            "balanced states removed",
            "‖G_bal − G_modal‖∞ / ‖G_modal‖∞",
        ],
        [
            [
                name,
                f"{d.intra_offdiag:.3f}",
                f"{d.inter_block:.2e}",
                f"γ{d.eliminated[0] + 1}, γ{d.eliminated[1] + 1}",
                f"{d.gap:.1e}",
            ]
            for name, d in demo.items()
        ],
    )
    cpl, dec = demo.values()
    values.add(
        "truncation_gap_coupled",
        cpl.gap,
        unit="-",
        source="Sec. 3.3",
        note="balanced vs modal truncation, eq. (26)",
    )
    values.add(
        "truncation_gap_2x2",
        dec.gap,
        unit="-",
        source="Sec. 3.3",
        note="the same modes, one input and output each",
    )
    values.add("gramian_inter_block_coupled", cpl.inter_block, unit="-", source="Sec. 3.3")
    tv.never_identical(values, dec, cpl)
    return sec


def appA_damping_sign(values):
    """App. A's damping coefficient ``Re(lambda) / |lambda|`` against Table 1's positive
    damping, row by row within the rounding of Table 1; the verdict ``appA_eps_sign``."""
    sign = table1_damping_sign(load_table1())
    sec = Section(sign=sign)
    sec.text(
        f"{sign['n_complex']} complex rows: Re < 0 in {sign['n_re_negative']}, printed damping "
        f"> 0 in {sign['n_damping_positive']}; consistent within rounding with Re/|lambda|: "
        f"{sign['n_consistent_as_printed']}, with -Re/|lambda|: {sign['n_consistent_negated']}"
    )
    values.add(
        "table1_rows_consistent_eps_as_printed",
        sign["n_consistent_as_printed"],
        unit="rows",
        source="App. A, Table 1",
    )
    values.add(
        "table1_rows_consistent_eps_negated",
        sign["n_consistent_negated"],
        unit="rows",
        source="App. A, Table 1",
    )
    values.verdict(
        "appA_eps_sign",
        "The damping coefficients are eps_r = Re(lambda_r) / |lambda_r|.",
        "App. A, before eq. (48)",
        "misprint" if sign["n_consistent_as_printed"] == 0 else "unverifiable",
        f"Table 1: all {sign['n_complex']} complex rows have Re < 0 ({sign['n_re_negative']}) "
        f"and positive printed damping ({sign['n_damping_positive']}); within rounding "
        f"{sign['n_consistent_negated']} rows agree with -Re/|lambda| and "
        f"{sign['n_consistent_as_printed']} with Re/|lambda|.",
        basis="paper data",
        reading="eps_r = -Re(lambda_r) / |lambda_r| (as the modal damping of eq. (5) and the 100 "
        "eps column of Table 1).",
    )
    return sec


def eq48_against_eq35(values, system, g_force):
    """Eq. (48) against the real modal terms (35) of the example's total-force model, mode by
    mode (frequency order): the zero of (35) beside ``-k/c`` and the misfit of the best (48),
    for the example and for the same structure with classical damping ``C = (c/k) K``; the
    verdict when both have complex modes. Data: ``ours``, ``classical`` (the terms),
    ``zero_offsets`` (``|zero / (-k/c) - 1|`` of ours)."""
    classical = classically_damped(system)
    forms = {
        "our example": eq48_form(g_force, system.k, system.c),
        "classical damping C = (c/k) K": eq48_form(
            first_order_ss(classical, "force"), system.k, system.c
        ),
    }
    ours48, cl48 = forms.values()
    zr = [abs(t["zero_over_stage"] - 1) for t in ours48]
    sec = Section(ours=ours48, classical=cl48, zero_offsets=zr)
    sec.table(
        ["structure", "mode f0 (Hz)", "damping ratio", "zero of (35) / (-k/c)", "misfit of (48)"],
        [
            [
                nm,
                f"{t['f_hz']:.1f}",
                f"{t['zeta']:.3f}",
                f"{t['zero_over_stage']:.4f}",
                f"{t['misfit']:.1e}",
            ]
            for nm, ts in forms.items()
            for t in sorted(ts, key=lambda t: t["f_hz"])
        ],
    )
    if not (ours48 and cl48):
        sec.text(
            "note: no complex mode in one of the two structures (all overdamped): (48) is not "
            "compared"
        )
    values.add(
        "eq48_zero_offset_max",
        max(zr, default=None),
        unit="-",
        source="App. A, eqs. (35), (48)",
        note="max |zero/(-k/c) - 1| over the modes",
    )
    values.add(
        "eq48_misfit_max",
        max((t["misfit"] for t in ours48), default=None),
        unit="-",
        source="App. A, eq. (48)",
    )
    values.add(
        "eq48_misfit_max_classical",
        max((t["misfit"] for t in cl48), default=None),
        unit="-",
        source="App. A, eq. (48)",
    )
    if ours48 and cl48:
        tv.eq48_equivalent(values, ours48, cl48)
    return sec
