"""The flexible subframe's visibility in the two outputs of the engine model (Sec. 2, Figs. 3-4)
and the Craig-Bampton model's convergence to the complete FE subframe.

Fig. 3's claim that the total-force transfer function ``H_1`` tends to 1 above 10-20 Hz
(:func:`force_tends_to_one`); Fig. 4's claim that subframe flexibility is more pronounced in
the acceleration than in the total force (:func:`flex_vs_rigid`, and the same measure with B1
moved and the passive stage's damping changed, :func:`flex_rigid_sweep_table`); and the FE
convergence check (:func:`fe_convergence`). Each function is one step of notebook 03, as in
:mod:`~avi_helpers.report.engine.comparison`: it records the reproduced numbers and the
verdicts in a :class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.engine.comparison.Section`.
"""

import numpy as np

from avi_helpers.cache import cached
from avi_helpers.frequency import db, freq_grid
from avi_helpers.report.engine.comparison import Section, record_missing
from avi_helpers.subjects.engine import build_engine_model
from avi_helpers.subjects.engine.analysis import flex_rigid_sweep, frf, max_rel_diff
from avi_helpers.subjects.model_io import load_model, reduction_error

__all__ = [
    "force_tends_to_one",
    "FLEX_KEYS",
    "flex_vs_rigid",
    "flex_rigid_sweep_table",
    "fe_convergence",
    "FIG4_SENTENCE",
    "file_reduction_check",
]

#: What Fig. 4's numbers say, filled in from the values (:meth:`ValueBook.say`).
FIG4_SENTENCE = (
    "On our model the flexibility changes the force output by at most "
    "{flex_rel_diff_force_max:.3f} of its size over the band, and the acceleration output "
    "by {flex_rel_diff_accel_max:.2f}: {flex_rel_diff_ratio:.0f} times more (a 'clear' "
    "difference is read as a factor of at least {much_smaller:g})."
)


def force_tends_to_one(f, H1, vb, much_smaller, engine=True):
    """Fig. 3's claim: the total-force transfer function ``H_1`` tends to 1 above 10-20 Hz.

    Data: ``median`` (median ``|H_1|`` over 20-1000 Hz). Records the verdict
    ``fig3_force_tends_to_one`` on the engine.
    """
    sel = (f >= 20) & (f <= 1000)
    med = float(np.median(np.abs(H1[sel])))
    sec = Section(median=med)
    top = np.abs(db(H1[f >= 20])).max()
    sec.text(
        f"median |H_1| over 20-1000 Hz: {med:.3f};  max |20 log10 |H_1|| above 20 Hz: {top:.1f} dB"
    )
    if engine:
        vb.verdict(
            "fig3_force_tends_to_one",
            "The transfer function to total force tends to 1 above 10-20 Hz.",
            "Sec. 2, Fig. 3",
            "agrees on our model" if abs(med - 1) < 1 / much_smaller else "differs on our model",
            f"Fig. 3 is not in the text; on our fitted model the median |H_1| over 20-1000 Hz is "
            f"{med:.3f} (tending to 1 read as within 1/much_smaller = {1 / much_smaller:g} of it)",
            basis="our model",
        )
    return sec


FLEX_KEYS = ("flex_rel_diff_force_max", "flex_rel_diff_accel_max")


def flex_vs_rigid(rigid, f, H1f, H2f, band, vb, much_smaller):
    """Fig. 4's claim: subframe flexibility is more pronounced in the acceleration than in the
    total force, measured as the largest relative flexible-vs-rigid difference over ``band``.

    Data: ``H1r``, ``H2r`` (the rigid subframe's responses on ``f``), ``force``, ``accel``
    (the two differences). Records :data:`FLEX_KEYS`, ``flex_rel_diff_ratio`` and the verdict
    ``fig4_flexibility_visible_in_accel``.
    """
    H1r, H2r = frf(rigid.system, f, "force"), frf(rigid.system, f, "accel")
    dF, fF = max_rel_diff(H1f, H1r, f, band)
    dA, fA = max_rel_diff(H2f, H2r, f, band)
    sec = Section(H1r=H1r, H2r=H2r, force=dF, accel=dA)
    vb.add(
        "flex_rel_diff_force_max",
        dF,
        source="Fig. 4",
        note=f"max over {band[0]:.0f}-{band[1]:.0f} Hz of |H_flex - H_rigid|/|H_flex|, at {fF:.0f} Hz",
    )
    vb.add(
        "flex_rel_diff_accel_max",
        dA,
        source="Fig. 4",
        note=f"same for acceleration, at {fA:.0f} Hz",
    )
    vb.add(
        "flex_rel_diff_ratio",
        dA / dF,
        source="Fig. 4",
        note=f"acceleration / force; a 'clear' difference read as >= much_smaller = {much_smaller:g}",
    )
    sec.text(
        f"largest relative flexible-vs-rigid difference over {band[0]:.0f}-{band[1]:.0f} Hz: "
        f"force {dF:.3f} (at {fF:.0f} Hz), acceleration {dA:.2f} (at {fA:.0f} Hz); ratio {dA / dF:.1f}"
    )
    for fac in sorted({5.0, 10.0, 20.0, much_smaller}):
        sec.text(
            f"  a 'clear' difference read as a factor {fac:g}: {'holds' if dA >= fac * dF else 'fails'}"
        )
    vb.verdict(
        "fig4_flexibility_visible_in_accel",
        "Subframe flexibility is more pronounced in the acceleration than in the total-force transfer "
        "function, and the difference in coupling is clear.",
        "Sec. 2, Figs. 3-4",
        "agrees on our model" if dA >= much_smaller * dF else "differs on our model",
        f"Figs. 3-4 are not in the text; on our fitted model the largest relative flexible-vs-rigid "
        f"difference is {dA:.2f} for acceleration and {dF:.3f} for force (ratio {dA / dF:.1f}; 'clear' "
        f"read as a ratio of at least much_smaller = {much_smaller:g})",
        basis="our model",
    )
    return sec


def flex_rigid_sweep_table(params, flex, mf, ys, dampings, band, much_smaller, n_freq=1500):
    """Fig. 4's measure with B1 moved across the rear cross member (``ys``, m) and the passive
    stage's damping set to each of ``dampings`` (N s/m); nothing is refitted.

    Data: ``ratio`` (acceleration / force difference, one row per position).
    """
    fd = mf.f_damped_hz
    f_sw = freq_grid(
        band[0], band[1], n_freq, refine=fd[(fd > band[0]) & (fd < band[1])], refine_n=40
    )
    sec = Section()
    sec.text(
        f"passive stage loss factor w c / k: {2 * np.pi * 5 * flex.system.c / flex.system.k:.3f} at 5 Hz, "
        f"{2 * np.pi * 100 * flex.system.c / flex.system.k:.2f} at 100 Hz"
    )
    sw = flex_rigid_sweep(params, ys, dampings, f_sw, band)
    ratio = sw["accel"] / sw["force"]
    sec.table(
        ["B1 at y (m)"] + [f"c = {c:.0f} N s/m: force, accel, ratio" for c in dampings],
        [
            [f"{y:+.2f}"]
            + [
                f"{sw['force'][i, j]:.3f}, {sw['accel'][i, j]:.2f}, {ratio[i, j]:.1f}"
                for j in range(len(dampings))
            ]
            for i, y in enumerate(ys)
        ],
    )
    sec.text(
        f"acceleration/force ratio over the sweep: {ratio.min():.1f} to {ratio.max():.1f}; "
        f"at least much_smaller = {much_smaller:g} in {np.sum(ratio >= much_smaller)} of {ratio.size} cases"
    )
    sec.data["ratio"] = ratio
    return sec


def fe_convergence(params, flex, n_flex, band, vb, n_freq=3000):
    """The Craig-Bampton model with ``n_flex`` flexible modes against the complete FE subframe,
    and a variant whose last flexible mode is replaced by the actuator's residual attachment mode.

    Data: ``force``, ``accel`` (largest relative errors over ``band``), ``median_accel`` and
    ``median_accel_attachment`` (median acceleration errors of the two variants). Records
    ``conv_force_max_rel_err``, ``conv_accel_max_rel_err`` and ``conv_first_truncated_mode_hz``.
    The numbers are cached (:mod:`avi_helpers.cache`), keyed by the parameters, ``n_flex``,
    the band, the grid and ``flex``'s matrices: the complete FE model takes about 2 s.
    """
    m = flex.system
    inputs = {
        "params": params,
        "n_flex": int(n_flex),
        "band": [float(b) for b in band],
        "n_freq": int(n_freq),
        "flex": [m.M, m.C, m.K, m.q, m.v, float(m.k), float(m.c)],
    }
    keys = (
        "cF",
        "fcF",
        "cA",
        "fcA",
        "aF",
        "aA",
        "faA",
        "medA",
        "medA_att",
        "cA800",
        "fcA800",
        "ref_n_dof",
        "ref_n_states",
        "f_trunc",
    )
    r = cached(
        "fe_convergence",
        inputs,
        lambda: _convergence_numbers(params, flex, n_flex, band, n_freq),
        check=lambda r: isinstance(r, dict) and set(r) == set(keys),
    )
    sec = Section(
        force=r["cF"], accel=r["cA"], median_accel=r["medA"], median_accel_attachment=r["medA_att"]
    )
    n_s, n_m = flex.n_states, n_flex
    sec.text(f"reference: {r['ref_n_dof']} DOFs ({r['ref_n_states']} states)")
    sec.text(
        f"{n_s} states, Craig-Bampton {n_m} modes: force {r['cF']:.4f} (at {r['fcF']:.0f} Hz), accel {r['cA']:.3f} "
        f"(at {r['fcA']:.0f} Hz), median accel {r['medA']:.4f}"
    )
    sec.text(
        f"{n_s} states, Craig-Bampton {n_m} modes, acceleration over {band[0]:.0f}-800 Hz only: {r['cA800']:.3f} "
        f"(at {r['fcA800']:.0f} Hz)"
    )
    sec.text(
        f"{n_s} states, {n_m - 1} modes + attachment:  force {r['aF']:.4f}, accel "
        f"{r['aA']:.3f} (at {r['faA']:.0f} Hz), "
        f"median accel {r['medA_att']:.4f}"
    )
    sec.text(
        f"largest acceleration error at {r['fcA']:.0f} Hz; band edge {band[1]:.0f} Hz; first "
        "truncated flexible mode of the "
        f"free subframe (mode {n_flex + 1}) at {r['f_trunc']:.1f} Hz"
    )
    vb.add(
        "conv_force_max_rel_err",
        r["cF"],
        source="convergence check",
        note=f"84 vs {r['ref_n_states']} states, {band[0]:.0f}-{band[1]:.0f} Hz",
    )
    vb.add(
        "conv_accel_max_rel_err",
        r["cA"],
        source="convergence check",
        note=f"at {r['fcA']:.0f} Hz; with a residual attachment mode instead of mode 24: {r['aA']:.3f}",
    )
    vb.add(
        "conv_first_truncated_mode_hz",
        r["f_trunc"],
        unit="Hz",
        source="convergence check",
        note="free subframe's first flexible mode not kept",
    )
    return sec


def _convergence_numbers(params, flex, n_flex, band, n_freq):
    """The numbers of :func:`fe_convergence` (plain floats and ints)."""
    ref = build_engine_model(params, "flexible", n_flex=None, method="exact")
    f_c = freq_grid(band[0], band[1], n_freq)
    Hr_F, Hr_A = frf(ref.system, f_c, "force"), frf(ref.system, f_c, "accel")
    H_A = frf(flex.system, f_c, "accel")
    cF, fcF = max_rel_diff(Hr_F, frf(flex.system, f_c, "force"), f_c, band)
    cA, fcA = max_rel_diff(Hr_A, H_A, f_c, band)
    att = build_engine_model(params, "flexible", n_flex=n_flex, residual="actuator")
    H_A_att = frf(att.system, f_c, "accel")
    aF, _ = max_rel_diff(Hr_F, frf(att.system, f_c, "force"), f_c, band)
    aA, faA = max_rel_diff(Hr_A, H_A_att, f_c, band)
    cA800, fcA800 = max_rel_diff(Hr_A, H_A, f_c, (band[0], 800.0))
    f_trunc = (
        ref.basis.omega_flex[n_flex] / (2 * np.pi) if ref.basis.omega_flex.size > n_flex else np.nan
    )
    out = dict(
        cF=cF,
        fcF=fcF,
        cA=cA,
        fcA=fcA,
        aF=aF,
        aA=aA,
        faA=faA,
        medA=np.median(np.abs(H_A - Hr_A) / np.abs(Hr_A)),
        medA_att=np.median(np.abs(H_A_att - Hr_A) / np.abs(Hr_A)),
        cA800=cA800,
        fcA800=fcA800,
        f_trunc=f_trunc,
    )
    out = {k: float(v) for k, v in out.items()}
    out.update(ref_n_dof=int(ref.n_dof), ref_n_states=int(ref.n_states))
    return out


def file_reduction_check(subj, band, vb):
    """The convergence check of a model file: a modally reduced file against the same file
    with twice the modes (or all of them) over ``band``; a file analysed as it is has no
    truncation to check, and its values are recorded as missing with the reason."""
    sec = Section()
    lm = subj.loaded
    if not lm.reduced:
        sec.text(
            f"Skipped on {subj.tag}: the FE convergence check needs the engine's beam model; the "
            "file's model is analysed as it is (not reduced), so there is no truncation to check."
        )
        record_missing(
            vb,
            ("conv_force_max_rel_err", "conv_accel_max_rel_err"),
            source="convergence check",
            note="model not reduced",
        )
        return sec
    sec.text(
        f"Skipped on {subj.tag}: the FE convergence check rebuilds the engine's subframe from its "
        "beam model; the modal reduction of the file is checked instead."
    )
    ref = load_model(
        lm.source, n_modes=2 * lm.n_modes if 2 * lm.n_modes < lm.n_dof_original else None
    )
    ce = reduction_error(lm, ref, freq_grid(band[0], band[1], 3000))
    sec.text(
        f"{lm.n_modes} modes against {ref.n_modes} ({ref.system.n} DOFs) over "
        f"{band[0]:.0f}-{band[1]:.0f} Hz: force {ce['force']['max_rel']:.4f} (at "
        f"{ce['force']['f_at_max_hz']:.0f} Hz), accel {ce['accel']['max_rel']:.3f} (at "
        f"{ce['accel']['f_at_max_hz']:.0f} Hz), median accel {ce['accel']['median_rel']:.4f}"
    )
    vb.add(
        "conv_force_max_rel_err",
        ce["force"]["max_rel"],
        source="convergence check",
        note=f"{lm.n_modes} vs {ref.n_modes} modes, {band[0]:.0f}-{band[1]:.0f} Hz",
    )
    vb.add(
        "conv_accel_max_rel_err",
        ce["accel"]["max_rel"],
        source="convergence check",
        note=f"at {ce['accel']['f_at_max_hz']:.0f} Hz; {lm.n_modes} vs {ref.n_modes} modes",
    )
    return sec
