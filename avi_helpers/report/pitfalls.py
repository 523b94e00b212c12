"""Notebook 02's steps on the system of the run (Sec. 3.3, Figs. 5-6, eqs. (31) and (33)):
its HSVs and modes, which mode each balanced state belongs to, Figs. 5-6, the errors and
bounds of the reductions, the shift of the retained mode, the alternative reading of eq. (27)
and the survey behind "in general, similar". Each function does the one step its section of
the notebook names, records its values and verdicts in the notebook's
:class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.section.Section` to show, whose data later steps read. The reading
of eq. (27) and the Gramians are in :mod:`avi_helpers.report.eq27_reading`.
"""

import numpy as np

from avi_helpers.realization import ModalForm
from avi_helpers.reduction import hinf_norm
from avi_helpers.report import theory_verdicts as tv
from avi_helpers.report.modal_vs_balanced import truncation_survey
from avi_helpers.report.plotting import bode_axes, freq_grid, legend_best_corner, plot_db, subplots
from avi_helpers.report.section import Section
from avi_helpers.report.two_dof import hsv_fast, is_configuration, two_dof_reductions
from avi_helpers.subjects.examples import EQ27_READING

#: "Similar" errors (Sec. 3.3, "in general, similar") read as within this factor of each other.
SIMILAR_FACTOR = 1.5

__all__ = [
    "SIMILAR_FACTOR",
    "this_system",
    "hsv_owners",
    "figs_5_6",
    "errors_and_bounds",
    "retained_mode_shift",
    "alternative_reading",
    "similar_in_general",
]


def this_system(values, params, hsv_paper):
    """The system of this run (eq. (27) with the parameters of the notebook): its HSVs beside
    eq. (30) where it is the paper's system, its modes and its reductions. Data: ``red`` (the
    :class:`~avi_helpers.report.two_dof.TwoDofReductions`), ``paper_config``."""
    paper_config = is_configuration(params, EQ27_READING)
    red = two_dof_reductions(params)
    sec = Section(red=red, paper_config=paper_config)
    sec.text(
        "the paper's system (eq. (27) with m2 = 1)"
        if paper_config
        else f"not the paper's system: {params}"
    )
    rows = [["this run"] + [f"{x:.4f}" for x in red.hsv]]
    if paper_config:
        rows.insert(0, ["paper, eq. (30)"] + [f"{x:.4f}" for x in hsv_paper])
    sec.table(["", "γ₁", "γ₂", "γ₃", "γ₄"], rows)
    for i in range(4):
        values.add(
            f"hsv_{i + 1}",
            red.hsv[i],
            paper=hsv_paper[i] if paper_config else None,
            unit="-",
            source="Eq. (30)",
        )
    if red.mf is not None:
        sec.text(
            f"modes: natural frequency {np.round(red.mf.f_hz * 2 * np.pi, 4)} rad/s, damping "
            f"{np.round(red.mf.zeta, 5)}"
        )
    for note in red.notes:
        sec.text(f"note: {note}")
    return sec


def hsv_owners(values, red, paper_config):
    """Which mode each balanced state belongs to, and each mode's peak gain; on the paper's
    system the verdict on interleaved HSVs. Data: ``owner`` (zero-based mode per balanced
    state, or None) and ``gains``."""
    if red.share is None:
        sec = Section(owner=None, gains=None)
        sec.text("balanced states not assigned to modes for these parameters (see the notes above)")
        return sec
    mf, hsv = red.mf, red.hsv
    owner = red.share.argmax(axis=1)
    gains = [hinf_norm(mf.mode(r)) for r in range(mf.n_modes)]
    sec = Section(owner=owner, gains=gains)
    sec.table(
        ["balanced state", "HSV"] + [f"share in mode {r + 1}" for r in range(red.share.shape[1])],
        [
            [f"γ{i + 1}", f"{hsv[i]:.4f}"] + [f"{x:.3f}" for x in red.share[i]]
            for i in range(len(hsv))
        ],
    )
    sec.text(
        f"peak gain of each mode: {np.round(gains, 3)}; natural frequencies (rad/s): "
        f"{np.round(2 * np.pi * mf.f_hz, 3)}"
    )
    values.add(
        "hsv_owner_mode",
        (owner + 1).tolist(),
        unit="mode no.",
        source="Sec. 3.3",
        note="mode owning each balanced state, gamma_1..gamma_4",
    )
    if paper_config and owner.tolist() == [0, 1, 1, 0]:
        values.verdict(
            "sec33_interleaved_hsvs",
            "Two adjacent HSVs can correspond to two different modes; a system with "
            "similar gains at two separate eigenfrequencies seems to be such a situation.",
            "Sec. 3.3, after Fig. 6",
            "confirmed",
            f"balanced states gamma_1..gamma_4 lie {red.share[0, 0]:.0%}, {red.share[1, 1]:.0%}, "
            f"{red.share[2, 1]:.0%}, {red.share[3, 0]:.0%} in modes 1, 2, 2, 1; the modes' peak "
            f"gains are {gains[0]:.2f} and {gains[1]:.2f} at {2 * np.pi * mf.f_hz[0]:.3f} and "
            f"{2 * np.pi * mf.f_hz[1]:.3f} rad/s.",
            basis="paper data",
        )
    return sec


def figs_5_6(red):
    """Figs. 5 and 6: the true system, modal truncation and each balanced truncation, on a
    grid refined at the poles. Returns ``(figures, f, responses)``: ``figures`` maps a file
    name to its figure (none when the system has no modal form), ``f`` the grid (Hz) and
    ``responses`` the frequency responses by reduction (``"modal"``, ``"bt34"``, ``"bt23"``)."""
    wn = np.abs(np.linalg.eigvals(np.asarray(red.g.A)))
    f = freq_grid(
        wn.min() / (2 * np.pi) / 8, 4 * wn.max() / (2 * np.pi), 6000, refine=wn / (2 * np.pi)
    )
    w = 2 * np.pi * f
    resp = {
        k: ModalForm(getattr(red, k).sys).frf(w)
        for k in ("modal", "bt34", "bt23")
        if getattr(red, k) is not None and getattr(red, k).sys.nstates
    }
    figures = {}
    if red.mf is None:
        return figures, f, resp
    H = ModalForm(red.g).frf(w)
    for fig_no, key, label in (
        (5, "bt34", "balanced truncation of γ₃, γ₄"),
        (6, "bt23", "balanced truncation of γ₂, γ₃"),
    ):
        fig, ax = subplots()
        bode_axes(ax, title=f"Fig. {fig_no}: gains of the 2-DOF system of eq. (26)")
        plot_db(ax, f, H, "true system", 0)
        if "modal" in resp:
            plot_db(ax, f, resp["modal"], "modal truncation", 1)
        if key in resp:
            plot_db(ax, f, resp[key], label, 2)
        legend_best_corner(ax)
        figures[f"fig0{fig_no}_modal_vs_balanced_{key}"] = fig
    return figures, f, resp


def errors_and_bounds(values, red, paper_config):
    """The H-infinity error of each reduction beside its bound ((38) for modal truncation,
    (33) for balanced truncation), modal truncation's error computed twice (on the removed
    block and as ``||G - G_r||`` on eq. (26)'s own realisation), and the verdicts on (31) and
    (33)."""
    sec = Section()
    rows = []
    for key, name, eq in (
        ("modal", "modal truncation", "eq. 38"),
        ("bt34", "balanced, γ₃ γ₄ eliminated", "eq. 33"),
        ("bt23", "balanced, γ₂ γ₃ eliminated", "eq. 33"),
    ):
        r = getattr(red, key)
        if r is not None:
            rows.append(
                [name, f"{r.error:.4f}", f"{r.bound:.4f} ({eq})", f"{r.bound / r.error:.2f}"]
            )
    sec.table(["reduction", "‖G − G_r‖∞", "bound", "bound / error"], rows)
    for key, ek, bk, src in (
        ("modal", "err_modal_hinf", None, "Eq. (31), Fig. 5"),
        ("bt34", "err_bt_34_hinf", "bound_bt_34", "Eq. (33), Fig. 5"),
        ("bt23", "err_bt_23_hinf", "bound_bt_23", "Eq. (33), Fig. 6"),
    ):
        r = getattr(red, key)
        values.add(ek, r.error if r is not None else None, unit="-", source=src)
        if bk:
            values.add(bk, r.bound if r is not None else None, unit="-", source="Eq. (33)")
    values.add(
        "hsigma2_hinf",
        red.modal_check,
        unit="-",
        source="Eq. (31)",
        note="H-inf norm of G - G_r on the realisation of eq. (26)",
    )
    if red.modal is not None:
        # two realisations, two norm computations
        np.testing.assert_allclose(red.modal_check, red.modal.error, rtol=1e-7)
        if paper_config:
            values.verdict(
                "eq31_modal_error",
                "The error of modal truncation is exactly the H-inf norm of the removed "
                "modes, ||G - G_r|| = ||H_Sigma2||.",
                "Sec. 3.3, eq. (31)",
                "confirmed",
                f"||h_2^ss|| = {red.modal.error:.6f} on the modal block; ||G - G_r|| = "
                f"{red.modal_check:.6f} with G in the realisation of eq. (26); the sum of the "
                f"removed modes' norms, bound (38), is {red.modal.bound:.6f} (one mode removed: "
                "equal), in general an upper bound by the triangle inequality.",
                basis="general",
            )
    bts = [
        (nm, r)
        for nm, r in (("gamma_3 gamma_4", red.bt34), ("gamma_2 gamma_3", red.bt23))
        if r is not None
    ]
    if bts:
        tv.eq33_bound(values, bts)
    return sec


def retained_mode_shift(values, red, f, resp, paper_config):
    """ "The frequency of the retained mode is slightly shifted" (Sec. 3.3): the pole pair of
    the gamma_2 gamma_3 model against the nearest mode and where its error peaks; on the
    paper's system the verdicts on Figs. 5 and 6."""
    sec = Section()
    if red.bt23_shift_rel is not None:
        sec.text(
            f"gamma_2 gamma_3 model: pole pair at {2 * np.pi * red.bt23_pole_hz:.4f} rad/s, "
            f"{100 * red.bt23_shift_rel:+.2f} % from mode {red.bt23_nearest_mode + 1}; "
            f"its error peaks at {2 * np.pi * red.bt23_err_peak_hz:.4f} rad/s, nearest mode "
            f"{red.bt23_err_peak_mode + 1}"
        )
    peak_shift = None
    if red.bt23_shift_rel is not None and "bt23" in resp and "modal" in resp:
        peak_shift = f[np.argmax(np.abs(resp["bt23"]))] / f[np.argmax(np.abs(resp["modal"]))] - 1
    values.add(
        "bt23_peak_shift_rel",
        peak_shift,
        unit="-",
        source="Fig. 6",
        note="gain peak of the gamma_2 gamma_3 model vs modal truncation",
    )
    values.add(
        "bt23_pole_shift_rel",
        red.bt23_shift_rel,
        unit="-",
        source="Fig. 6",
        note="its pole pair vs the nearest mode",
    )
    values.add(
        "bt23_err_peak_mode",
        None if red.bt23_err_peak_mode is None else red.bt23_err_peak_mode + 1,
        unit="mode no.",
        source="Fig. 6",
        note="mode nearest to the peak of the error G - G_r",
    )
    if paper_config:
        poles34 = np.linalg.eigvals(np.asarray(red.bt34.sys.A))
        values.verdict(
            "fig5_bt34_poor",
            "Balanced truncation of the states of gamma_3 and gamma_4 matches the true "
            "system very poorly.",
            "Sec. 3.3, Fig. 5",
            "confirmed",
            f"error {red.bt34.error:.2f} (bound (33) {red.bt34.bound:.2f}) against "
            f"{red.modal.error:.2f} for modal truncation; the reduced model's poles are real "
            f"({', '.join(f'{p.real:.2e}' for p in poles34)} rad/s): no resonance is kept.",
            basis="paper data",
        )
        values.verdict(
            "fig6_bt23_improved",
            "Eliminating the states of gamma_2 and gamma_3 instead considerably improves "
            "the result, though the frequency of the retained mode is slightly shifted.",
            "Sec. 3.3, Fig. 6",
            "confirmed",
            f"error {red.bt23.error:.2f} (modal truncation {red.modal.error:.2f}, gamma_3 gamma_4 "
            f"{red.bt34.error:.2f}); the retained pole pair sits {100 * red.bt23_shift_rel:+.1f} % "
            f"from mode 1 and the error peaks near mode {red.bt23_err_peak_mode + 1} "
            f"({2 * np.pi * red.bt23_err_peak_hz:.3f} rad/s).",
            basis="paper data",
        )
    return sec


def alternative_reading(values, alt, printed, hsv_paper, cmp_r, cmp_a, eps_printed, red=None):
    """The second-best single reading (``k2`` alone, ``alt``) beside the reading used
    (m2 = 1 kg): eqs. (28)-(30), the mode-2 damping, and what the gamma_2 gamma_3 model does.
    ``red`` is the reduction of the reading used, when the run already made it."""
    red_a = two_dof_reductions(alt)
    red_r = red if red is not None else two_dof_reductions(EQ27_READING)
    mf_r, mf_a = red_r.mf, red_a.mf
    sec = Section()

    def shift(r):
        return "" if r.bt23_shift_rel is None else f"{100 * r.bt23_shift_rel:+.2f} %"

    def peak(r):
        return "" if r.bt23_err_peak_mode is None else str(r.bt23_err_peak_mode + 1)

    sec.table(
        ["", "m₂ = 1 (used)", f"k₂ = {alt['k2']:.1f} (alternative)"],
        [
            [
                "eq. (30): max relative HSV difference",
                f"{np.abs(hsv_fast(EQ27_READING) / hsv_paper - 1).max():.1e}",
                f"{np.abs(hsv_fast(alt) / hsv_paper - 1).max():.1e}",
            ],
            [
                "eq. (28): max abs difference",
                f"{cmp_r.wc_max_abs_err:.1e}",
                f"{cmp_a.wc_max_abs_err:.2f}",
            ],
            [
                "eq. (29) after the factor",
                f"{cmp_r.wo_max_abs_err:.1e}",
                f"{cmp_a.wo_max_abs_err:.2f}",
            ],
            [
                f"mode-2 damping (printed blocks: {eps_printed[1]:.5f})",
                f"{mf_r.zeta[1]:.5f}",
                f"{mf_a.zeta[1]:.5f}",
            ],
            ["γ₂ γ₃ model: shift of the retained mode", shift(red_r), shift(red_a)],
            ["γ₂ γ₃ model: error peaks near mode", peak(red_r), peak(red_a)],
        ],
    )
    values.add(
        "alt_k2_best",
        alt["k2"],
        unit="N/m",
        source="Eq. (27)",
        note=f"k2 alone, m2 = 10 (printed k2 {printed['k2']:g}): a scan, not a reproduction",
    )
    values.add("alt_k2_hsv", hsv_fast(alt), paper=hsv_paper.tolist(), unit="-", source="Eq. (30)")
    values.add("alt_k2_gram_wc_max_abs_err", cmp_a.wc_max_abs_err, unit="-", source="Eq. (28)")
    values.add(
        "alt_k2_eps2",
        mf_a.zeta[1],
        paper=None,
        unit="-",
        source="Eq. (28)",
        note=f"printed blocks imply {eps_printed[1]:.5f}",
    )
    values.add("alt_k2_bt23_pole_shift_rel", red_a.bt23_shift_rel, unit="-", source="Fig. 6")
    values.add(
        "alt_k2_bt23_err_peak_mode",
        None if red_a.bt23_err_peak_mode is None else red_a.bt23_err_peak_mode + 1,
        unit="mode no.",
        source="Fig. 6",
    )
    return sec


def similar_in_general(values, n_systems, seed):
    """Sec. 3.3's "in general, similar" on a sample of lightly damped systems of our choosing
    (:func:`~avi_helpers.report.modal_vs_balanced.truncation_survey`), each reduced by modal
    and by balanced truncation; the verdict holds in the family sampled. Data: ``survey``."""
    survey = truncation_survey(n_systems, n_modes=6, n_keep=2, seed=seed)
    share = survey.within(SIMILAR_FACTOR)
    sec = Section(survey=survey)
    sec.text(
        f"{survey.scope}: balanced / modal error median {np.median(survey.ratio):.3f}, "
        f"range {survey.ratio.min():.2f}-{survey.ratio.max():.2f}; within a factor {SIMILAR_FACTOR:g}: "
        f"{share:.0%}, within 1.25: {survey.within(1.25):.0%}; balanced more than "
        f"twice worse: {np.mean(survey.ratio > 2):.0%}"
    )
    values.add(
        "survey_ratio_median",
        float(np.median(survey.ratio)),
        unit="-",
        source="Sec. 3.3",
        note=survey.scope,
    )
    values.add(
        "survey_within_1p5",
        share,
        unit="-",
        source="Sec. 3.3",
        note=f"share with the two errors within a factor {SIMILAR_FACTOR:g}",
    )
    tv.similar_in_general(values, survey)
    return sec
