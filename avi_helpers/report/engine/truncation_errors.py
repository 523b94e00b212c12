"""The four numbers of Sec. 3.4: the modal and balanced truncation errors of the engine's
total-force transfer function and their bounds (33) and (38), each error checked independently
against the unreduced plant on a dense grid, with Fig. 8's conformity of ``|H_Sigma1|`` and
``|G_D|``, on the engine or on a model file.

:func:`sec34_numbers` is one step of Sec. 3.4 as the steps of
:mod:`~avi_helpers.report.engine.dominance`: it takes the dominant set of
:func:`~avi_helpers.report.engine.dominance.dominant_set`, records the reproduced numbers (beside
the paper's on the engine) and the verdicts in a :class:`~avi_helpers.report.values.ValueBook`,
and returns a :class:`~avi_helpers.report.engine.comparison.Section`.
"""

import numpy as np

from avi_helpers.frequency import freq_grid
from avi_helpers.paths import paper_number
from avi_helpers.realization import frequency_response
from avi_helpers.reduction import balanced_reduction, modal_truncation
from avi_helpers.report.engine.comparison import Section

__all__ = ["sec34_numbers", "CHECK_REFINE_POINTS"]

#: Refinement points of the dense grid on which Sec. 3.4's errors are checked against the
#: unreduced plant, shared among its resonances (at most 400 and at least 40 each).
CHECK_REFINE_POINTS = 20000


def _pole_text(ps):
    return ", ".join(
        f"{abs(p) / 2 / np.pi:.1f} Hz ({-100 * p.real / abs(p):.1f} %)" for p in sorted(ps, key=abs)
    )


def sec34_numbers(mf, G_force, dom, w, vb, much_smaller, engine=True):
    """The four numbers of Sec. 3.4: the modal and balanced truncation errors and bounds (38)
    and (33), with an independent check of both errors on a dense grid of the unreduced plant.

    Data: ``modal`` (:func:`~avi_helpers.reduction.modal_truncation`), ``balanced``
    (:func:`~avi_helpers.reduction.balanced_reduction`), ``GD`` (the balanced model's
    response on ``w``), ``grid_modal``, ``grid_balanced`` (the grid maxima of the direct FRF
    differences), ``grid_floor`` (their round-off level, ``1e-9 max |H_1D|``) and, on the engine,
    ``order_ok`` (bound (33) > bound (38) > both errors).
    Records ``err_bt8_hinf``, ``err_modal_hinf``, ``modal_sum_bound``, ``bt_bound`` and, on
    the engine, ``sec34_max_rel_diff`` and the verdicts ``sec34_bound_ordering``,
    ``sec34_errors_similar`` and ``sec34_numbers``.
    """
    keep, n_red = dom["keep"], dom["n_red"]
    mt = modal_truncation(mf, keep)
    br = balanced_reduction(mf, order=n_red)
    sec = Section(modal=mt, balanced=br, GD=frequency_response(br["sys"], w))
    if br["note"]:
        sec.text(f"note: {br['note']}")
    pGD = np.linalg.eigvals(np.asarray(br["sys"].A))
    sec.text(f"poles of H_S1: {_pole_text(mf.poles[keep])}")
    sec.text(f"poles of G_D:  {_pole_text(pGD[pGD.imag >= 0])}")
    sec.text(
        "largest Hankel singular values of H_1D: " + ", ".join(f"{x:.3e}" for x in br["hsv"][:12])
    )
    vb.add("err_bt8_hinf", br["error"], paper=paper_number("sec34_err_bt8_hinf"), source="Sec. 3.4")
    vb.add(
        "err_modal_hinf",
        mt.error,
        paper=paper_number("sec34_err_modal_hinf"),
        source="Sec. 3.4, eq. (31)",
    )
    vb.add(
        "modal_sum_bound", mt.bound, paper=paper_number("eq38_modal_sum_bound"), source="eq. (38)"
    )
    vb.add("bt_bound", br["bound"], paper=paper_number("eq33_bt_bound"), source="eq. (33)")
    # independent check: the errors against the direct frequency response of the unreduced plant,
    # on a grid from DC past every pole, refined around each resonance (400 points each, fewer
    # for a model of more than 50 resonances: about 20000 refinement points in all)
    fp = mf.f_hz[mf.f_hz > 0]
    res = mf.f_damped_hz[mf.f_damped_hz > 0]
    w_c = np.concatenate(
        [
            [0.0],
            2
            * np.pi
            * freq_grid(
                fp.min() / 10,
                fp.max() * 10,
                3000,
                refine=res,
                refine_n=int(min(400, max(40, CHECK_REFINE_POINTS // max(res.size, 1)))),
            ),
        ]
    )
    H1D_direct = frequency_response(G_force, w_c) - 1.0  # eq. (8): H_1 = 1 + H_1D
    sec.data["grid_modal"] = e_m = np.abs(H1D_direct - mf.frf(w_c, modes=keep, with_d=False)).max()
    sec.data["grid_balanced"] = e_b = np.abs(H1D_direct - frequency_response(br["sys"], w_c)).max()
    # round-off of the direct responses: the grid maxima cannot be checked below it
    sec.data["grid_floor"] = floor = 1e-9 * np.abs(H1D_direct).max()
    sec.text(
        f"modal error: H-inf {mt.error:.4e}, grid max of the direct FRF difference {e_m:.4e}; "
        f"balanced: {br['error']:.4e} vs {e_b:.4e}"
    )
    if max(mt.error, br["error"]) < floor:
        sec.text(
            f"note: both errors are at round-off level (below 1e-9 x max |H_1D| = {floor:.2e}): "
            "the modes left out hardly reach the actuator, and the bounds cannot be compared "
            "with errors this small"
        )

    def over(bound, err):
        return (
            f"{bound / err:.2f}"
            if err > 0
            else "undefined (the error is 0: the modes left out are not seen at all)"
        )

    ratios = (
        f"bound (38) / modal error = {over(mt.bound, mt.error)}; "
        f"bound (33) / balanced error = {over(br['bound'], br['error'])}"
    )
    if not engine:
        sec.text(ratios)
        return sec
    sec.text(
        ratios
        + f" (paper {paper_number('eq38_modal_sum_bound') / paper_number('sec34_err_modal_hinf'):.2f} and "
        f"{paper_number('eq33_bt_bound') / paper_number('sec34_err_bt8_hinf'):.2f})"
    )
    order_ok = br["bound"] > mt.bound > max(mt.error, br["error"])
    close = abs(br["error"] - mt.error) < mt.error / much_smaller
    sec.data["order_ok"] = order_ok
    within = {
        k: abs(v / paper_number(p) - 1)
        for k, v, p in (
            ("err_bt8_hinf", br["error"], "sec34_err_bt8_hinf"),
            ("err_modal_hinf", mt.error, "sec34_err_modal_hinf"),
            ("modal_sum_bound", mt.bound, "eq38_modal_sum_bound"),
            ("bt_bound", br["bound"], "eq33_bt_bound"),
        )
    }
    sec.text(
        f"relative difference from the paper's four numbers: { ({k: f'{100 * v:.1f} %' for k, v in within.items()}) }"
        " - target: each within 25 %"
    )
    vb.add(
        "sec34_max_rel_diff",
        max(within.values()),
        source="Sec. 3.4",
        note="largest of the four; target <= 0.25",
    )
    p_b33, p_b38 = paper_number("eq33_bt_bound"), paper_number("eq38_modal_sum_bound")
    p_eb, p_em = paper_number("sec34_err_bt8_hinf"), paper_number("sec34_err_modal_hinf")
    paper_order = p_b33 > p_b38 > max(p_em, p_eb)
    vb.verdict(
        "sec34_bound_ordering",
        "Bound (33) (1.8745) is more conservative than bound (38) (1.323), both above the "
        "errors 0.3098 and 0.3193.",
        "Sec. 3.4",
        "confirmed" if paper_order else "error",
        f"the printed numbers: {p_b33} > {p_b38} > {p_em} > {p_eb} holds: {paper_order}; bound (33) is "
        f"{p_b33 / p_eb:.2f} x its error, (38) {p_b38 / p_em:.2f} x its. On our fitted model: bound (33) "
        f"{br['bound']:.4f} > bound (38) {mt.bound:.4f} > errors {mt.error:.4f} (modal), "
        f"{br['error']:.4f} (balanced): {order_ok}",
        basis="paper data",
        reading="" if paper_order else "the four numbers as printed",
    )
    paper_close = abs(p_eb - p_em) < p_em / much_smaller
    vb.verdict(
        "sec34_errors_similar",
        "Balanced (0.3098) and modal (0.3193) truncation to 8 states have nearly the same error.",
        "Sec. 3.4",
        "confirmed" if paper_close else "error",
        f"the printed errors {p_eb} and {p_em} are {100 * abs(p_eb / p_em - 1):.1f} % apart (nearly the same "
        f"read as within 1/much_smaller = {1 / much_smaller:g}); on our fitted model {br['error']:.4f} and "
        f"{mt.error:.4f} ({100 * abs(br['error'] / mt.error - 1):.1f} % apart: "
        f"{'nearly the same' if close else 'not nearly the same'})",
        basis="paper data",
        reading="" if paper_close else "the two errors as printed",
    )
    # Fig. 8: |H_Sigma1| against |G_D| over the check grid, relative to the peak of |H_1D|
    conform = float(
        np.abs(
            np.abs(mf.frf(w_c, modes=keep, with_d=False))
            - np.abs(frequency_response(br["sys"], w_c))
        ).max()
        / np.abs(H1D_direct).max()
    )
    vb.add(
        "fig8_conformity",
        conform,
        source="Sec. 3.4, Fig. 8",
        note="max over the check grid of ||H_Sigma1| - |G_D|| / max |H_1D|",
    )
    vb.verdict(
        "fig8_conformity",
        "The conformity between |H_Sigma1| and |G_D| is very high.",
        "Sec. 3.4, Fig. 8",
        "agrees on our model" if conform < 1 / much_smaller else "differs on our model",
        f"Fig. 8 is not in the text; on our fitted model the two magnitudes differ by at most {100 * conform:.1f} % "
        f"of the peak of |H_1D| ('very high' read as within 1/much_smaller = {1 / much_smaller:g} of it)",
        basis="our model",
    )
    vb.verdict(
        "sec34_numbers",
        "The four numbers 0.3098, 0.3193, 1.323, 1.8745.",
        "Sec. 3.4, eq. (38)",
        "unverifiable",
        "the paper's model is not available; ours, fitted to Table 1 alone (frequencies, damping and factor "
        f"column; the fit never sees these numbers), predicts {br['error']:.4f}, {mt.error:.4f}, {mt.bound:.4f}, "
        f"{br['bound']:.4f} (largest difference {100 * max(within.values()):.0f} %)",
    )
    return sec
