"""Which modes dominate the total-force transfer function, and what leaving the rest out costs
(Sec. 3.4, Figs. 7-10), on the engine or on a model file; the four numbers of Sec. 3.4 (the
truncation errors and their bounds, Fig. 8) are in :mod:`~avi_helpers.report.engine.truncation_errors`.

Each function is one step of Sec. 3.4: it computes from the modal form, records the
reproduced numbers (beside the paper's on the engine) and the verdicts in a
:class:`~avi_helpers.report.values.ValueBook`, and returns a :class:`~avi_helpers.report.engine.comparison.Section`
with the text and tables to show and the data later steps use. On a model file (``table``
None) the steps run the same computation and record no paper number and no verdict.
"""

import numpy as np

from avi_helpers.modal import truncation_conditions
from avi_helpers.paths import paper_number
from avi_helpers.realization import zeros
from avi_helpers.report.engine.comparison import Section
from avi_helpers.subjects.engine import plain
from avi_helpers.subjects.engine.analysis import (
    dominant_sweep,
    feasible_order,
    mode_direction,
    pole_zero_cancellation,
    select_dominant_modes,
)

__all__ = [
    "DAMPING_GROUPS",
    "dominant_set",
    "fail_bands",
    "truncation_condition_bands",
    "damping_variants",
    "subframe_rb_directions",
    "pole_zero_study",
    "sec34_text_readings",
    "TRUNCATION_KEYS",
    "FIG9_SENTENCE",
]

#: What Fig. 9's numbers say, filled in from the values (:meth:`ValueBook.say`).
FIG9_SENTENCE = (
    "Our partners of the paper's modes 10-12, subframe rigid-body modes of nearly the same "
    "frequency, differ by a factor {fig9_peak_ratio:.0f} in their largest contribution; "
    "Table 1's own rows give {fig9_table1_peak_ratio:.0f}."
)

#: The values of the truncation steps (:func:`dominant_set`, :func:`truncation_condition_bands`,
#: :func:`~avi_helpers.report.engine.truncation_errors.sec34_numbers`) on any model; recorded
#: empty on a model of a single mode, which leaves nothing to truncate.
TRUNCATION_KEYS = (
    "dominant_modes",
    "n_reduced_used",
    "eq14_fail_bands_hz",
    "err_bt8_hinf",
    "err_modal_hinf",
    "modal_sum_bound",
    "bt_bound",
)

#: The damping groups of the dominant-set study: name -> parameter paths (``plain`` tree).
DAMPING_GROUPS = {
    "B1 axial (passive stage)": ["bushings.B1.c.0"],
    "B2 axial": ["bushings.B2.c.0"],
    "engine mounts": ["bushings.RHS.c", "bushings.LHS.c"],
    "subframe bushings": [f"bushings.B{j}.c" for j in (3, 4, 5, 6)],
    "subframe modal damping": ["subframe.zeta_flex"],
}


def dominant_set(mf, w, n_reduced, n_candidates, vb, table=None, tag="engine"):
    """The dominant set ``H_Sigma1`` chosen by minimising ``max |H_Sigma2|`` (eq. (31)) among the
    leading modes, with the eq. (14) criterion beside it, orders clipped to what ``mf`` allows.

    ``table`` is the :func:`~avi_helpers.report.engine.comparison.table1_comparison` section on the
    engine (our modes, Table 1 and their pairing), None on a model file. Data: ``n_red``,
    ``n_cand`` (the orders used), ``keep``, ``ranking``, ``T`` (per-mode ``h_r^ss`` on ``w``),
    ``H1D``, ``HS1``, ``HS2``,
    ``peak``, ``clip_note``. Records ``dominant_modes``, ``n_reduced_used`` and, on the engine,
    the Table 1 partners, the members' peaks and the verdict ``eq37_dominant_set``.
    """
    sec = Section()
    n_red, n_cand, clip_note = feasible_order(mf, w, n_reduced, n_candidates)
    if clip_note:
        sec.text(f"note: {clip_note}")
    keep, ranking, score = select_dominant_modes(
        mf, w, n_states=n_red, criterion="eq31", n_candidates=n_cand
    )
    keep14, _, score14 = select_dominant_modes(
        mf, w, n_states=n_red, criterion="eq14", n_candidates=n_cand
    )
    sec.text(
        f"set minimising max |H_S2| (eq. 31): {[r + 1 for r in keep]} (max {score:.3e}); "
        f"set minimising max |H_S2|/|1+H_S1| (eq. 14): {[r + 1 for r in keep14]} (max {score14:.3e})"
    )
    T = mf.frf(w, per_mode=True)
    H1D = T.sum(axis=0)
    HS1 = T[keep].sum(axis=0)
    peak = np.abs(T).max(axis=1)
    sec.data.update(
        n_red=n_red,
        n_cand=n_cand,
        keep=keep,
        ranking=ranking,
        T=T,
        H1D=H1D,
        HS1=HS1,
        HS2=H1D - HS1,
        peak=peak,
        clip_note=clip_note,
    )
    if table is not None:
        ours, paper, pair = table["ours"], table["paper"], table["pair"]
        paper_set = paper_number("eq37_dominant_modes")
        t1_of = {m: paper[i]["id"] for i, m in enumerate(pair)}  # our mode -> its Table 1 partner
        ours_t1 = sorted(t1_of.get(r, 0) for r in keep)
        sec.table(
            [
                "our mode",
                "Table 1 partner",
                "character",
                "f0 (Hz)",
                "damping %",
                "peak contribution max abs(h_r)",
            ],
            [
                [
                    r + 1,
                    t1_of.get(r, "-"),
                    ours[r]["character"],
                    f"{ours[r]['f0_hz']:.1f}",
                    f"{100 * mf.zeta[r]:.2f}",
                    f"{peak[r]:.3e}",
                ]
                for r in keep
            ],
        )
        sec.text(
            "ranking by individual peak contribution (Table 1 partner): "
            + "; ".join(f"{r + 1} ({t1_of.get(r, '-')}): {peak[r]:.2e}" for r in ranking[:8])
        )
        vb.add(
            "dominant_modes",
            [f"{r + 1} {ours[r]['character']}" for r in keep],
            paper=[f"{i} {paper[i - 1]['character']}" for i in paper_set],
            source="eq. (37)",
        )
        vb.add(
            "dominant_modes_table1_partners",
            ours_t1,
            paper=list(paper_set),
            source="eq. (37)",
            note="the Table 1 entries paired with our dominant modes",
        )
        vb.add(
            "dominant_mode_peaks",
            [float(peak[r]) for r in keep],
            source="eq. (17)",
            note="max |h_r^ss| of each member",
        )
        vb.verdict(
            "eq37_dominant_set",
            "Modes 3, 5, 7 and 41 dominate H_1D^ss; an 8-state H_Sigma1 of them suffices.",
            "Sec. 3.4, eq. (37)",
            "confirmed" if ours_t1 == list(paper_set) else "differs on our model",
            f"predicted by our model fitted to Table 1 alone (frequencies, damping, factor column; no Sec. 3.4 "
            f"number): the {n_red}-state set minimising max |H_S2| is our modes {[r + 1 for r in keep]}, "
            f"paired with Table 1's {ours_t1}",
        )
    else:
        sec.text(
            f"dominant modes of {tag}: "
            + str(
                [
                    f"{r + 1} ({mf.f_hz[r]:.1f} Hz, {100 * mf.zeta[r]:.1f} %, peak {peak[r]:.2e})"
                    for r in keep
                ]
            )
        )
        sec.text(
            "ranking by individual peak contribution: "
            + "; ".join(f"{r + 1} ({mf.f_hz[r]:.1f} Hz)" for r in ranking[:8])
        )
        vb.add(
            "dominant_modes",
            [f"{r + 1} ({mf.f_hz[r]:.1f} Hz)" for r in keep],
            source="eq. (37)",
            note="mode number and natural frequency",
        )
    vb.add("n_reduced_used", n_red, source="parameter", note=clip_note or "as requested")
    return sec


def fail_bands(f, mask):
    """The frequency intervals (``"lo-hi"`` in Hz, 4 significant digits) where ``mask`` is False;
    ``["none"]`` when it holds everywhere."""
    f, mask = np.asarray(f), np.asarray(mask, bool)
    if f.shape != mask.shape:
        raise ValueError(f"f and mask differ in shape: {f.shape} and {mask.shape}")
    bad = np.flatnonzero(~mask)
    if bad.size == 0:
        return ["none"]
    starts = bad[np.r_[True, np.diff(bad) > 1]]
    ends = bad[np.r_[np.diff(bad) > 1, True]]
    return [f"{f[i]:.4g}-{f[j]:.4g}" for i, j in zip(starts, ends)]


def truncation_condition_bands(f, dom, much_smaller, vb, engine=True):
    """Conditions (14) and (15) for the dominant set ``dom`` (:func:`dominant_set`), with
    "<<" read as several factors and as ``much_smaller``; where (14) fails.

    Records ``eq14_fail_bands_hz`` and, on the engine, the verdict ``eq14_dominant_set``.
    """
    HS1, HS2, H1D = dom["HS1"], dom["HS2"], dom["H1D"]
    sec = Section()
    fails14 = {}
    for fac in sorted({5.0, 10.0, 20.0, much_smaller}):
        cond = truncation_conditions(HS1, HS2, fac)
        fails14[fac] = fail_bands(f, cond["eq14"])
        sec.text(
            f"'<<' as factor {fac:g}: (14) fails in {', '.join(fails14[fac][:6])} Hz; "
            f"(15) holds above 20 Hz on {100 * cond['eq15'][f > 20].mean():.0f} % of the grid"
        )
    c14 = np.abs(HS2) / np.abs(1 + HS1)
    i14 = int(np.argmax(c14))
    sec.text(
        f"max |H_S2|/|1+H_S1| = {c14.max():.3e} at {f[i14]:.1f} Hz (|H_1| there {np.abs(1 + H1D[i14]):.3e})"
    )
    vb.add(
        "eq14_fail_bands_hz",
        fails14[much_smaller],
        unit="Hz",
        source="eq. (14)",
        note=f"'<<' read as factor {much_smaller:g}",
    )
    if engine:
        ok5 = bool(np.all(truncation_conditions(HS1, HS2, much_smaller)["eq14"][f > 5]))
        vb.verdict(
            "eq14_dominant_set",
            "With H_Sigma1 of the dominant modes, conditions (14) and (15) show that the other "
            "modes do not significantly affect the open-loop transfer function.",
            "Sec. 3.4",
            "confirmed" if ok5 else "differs on our model",
            f"on our fitted model, '<<' read as a factor {much_smaller:g}: (14) fails in "
            f"{', '.join(fails14[much_smaller][:6])} Hz; factors 5 / 20: {', '.join(fails14[5.0][:3])} / "
            f"{', '.join(fails14[20.0][:3])} Hz",
        )
    return sec


def _get(tree, path):
    node = tree
    for k in path.split("."):
        node = node[int(k)] if k.isdigit() else node[k]
    return node


def damping_variants(params, factors, f_hz, n_states, vb, n_candidates=10):
    """The dominant set rerun with each damping group of :data:`DAMPING_GROUPS` (and all of them
    together) scaled by each of ``factors``; nothing else changed, nothing refitted. The set
    has ``n_states`` states among the ``n_candidates`` leading modes (those of
    :func:`dominant_set`), clipped with a note where a variant allows fewer.

    Records ``dominant_set_damping_variants_unchanged``.
    """
    pv = plain(params)
    groups = dict(
        DAMPING_GROUPS, **{"all damping": [p_ for v in DAMPING_GROUPS.values() for p_ in v]}
    )
    scale = lambda v, fac: [x * fac for x in v] if isinstance(v, list) else v * fac
    labels, settings = ["fitted model"], [{}]
    for name, paths in groups.items():
        for fac in factors:
            labels.append(f"{name} x {fac:g}")
            settings.append({p_: scale(_get(pv, p_), fac) for p_ in paths})
    ds = dominant_sweep(params, settings, f_hz, n_states=n_states, n_candidates=n_candidates)
    sec = Section(variants=ds)
    for lab, d in zip(labels, ds):
        if d["note"]:
            sec.text(f"note ({lab}): {d['note']}")
    sec.table(
        [
            "damping changed",
            "dominant modes (ours: number, character, f0)",
            "error (31)",
            "bound (38)",
        ],
        [
            [
                lab,
                ", ".join(
                    f"{r + 1} {ch} {fr:.0f} Hz"
                    for r, ch, fr in zip(d["keep"], d["characters"], d["f_hz"])
                ),
                f"{d['error']:.3e}",
                f"{d['bound']:.3e}",
            ]
            for lab, d in zip(labels, ds)
        ],
    )
    same = sum(d["keep"] == ds[0]["keep"] for d in ds[1:])
    n_tr = sum(any(ch.startswith("(TR;") for ch in d["characters"]) for d in ds)
    sec.text(
        f"the dominant set is unchanged in {same} of {len(ds) - 1} damping variants; "
        f"{n_tr} of {len(ds)} sets contain a torque-rod mode (as the paper's mode 41)"
    )
    vb.add(
        "dominant_set_damping_variants_unchanged",
        same,
        source="eq. (37)",
        note=f"of {len(ds) - 1} variants, damping groups x {factors}",
    )
    return sec


def subframe_rb_directions(flex, mf, table, T, vb, much_smaller, rows=(9, 10, 11)):
    """Fig. 9: our partners of Table 1's modes 10-12 (``rows``, zero-based), their peak
    contributions and direction measures (:func:`~avi_helpers.subjects.engine.analysis.mode_direction`).

    Data: ``modes`` (our mode indices), ``labels`` (legend entries). Records
    ``fig9_peak_ratio`` and the verdict ``fig9_mode_direction``.
    """
    ours = table["ours"]
    modes = [table["pair"][i] for i in rows]
    peaks = [np.abs(T[r]).max() for r in modes]
    dirs = [mode_direction(flex, mf.poles[r]) for r in modes]
    labels = [
        f"$|h_{{{r + 1}}}^{{ss}}|$ (Table 1 mode {i + 1}), {ours[r]['f0_hz']:.1f} Hz"
        for i, r in zip(rows, modes)
    ]
    sec = Section(modes=modes, labels=labels)
    for r, pk, dr in zip(modes, peaks, dirs):
        sec.text(
            f"mode {r + 1} ({ours[r]['character']}): {ours[r]['f0_hz']:.1f} Hz, peak |h_r| = {pk:.2e}; alignment of "
            f"B1's motion with the actuator {dr['alignment']:.3f}, B1 motion / largest subframe motion "
            f"{dr['b1_motion']:.3f}, product {dr['factor']:.3e}"
        )
    fac = np.array([d["factor"] for d in dirs])
    spread = max(peaks) / min(peaks)
    ordered = list(np.argsort(peaks)) == list(np.argsort(fac))
    sec.text(
        f"peak ratio largest / smallest {spread:.1f}; peaks ordered as the direction measure: {ordered}"
    )
    vb.add(
        "fig9_peak_ratio",
        spread,
        source="Fig. 9",
        note="largest / smallest peak of the partners of modes 10-12",
    )
    # Table 1's own rows: eq. (17)'s peak with the factor column read as |phi_r^T q| of mass-normalised
    # modes (verdict table1_factor_reading), (x^T q)^2 / mu = F^2; the stage's |k + i w c| is
    # nearly the same at 80-87 Hz and cancels in the ratios
    t1 = [table["paper"][i] for i in rows]
    p17 = np.array(
        [
            r["participation"] ** 2 / (2 * r["damping_pct"] / 100 * (2 * np.pi * r["f0_hz"]) ** 2)
            for r in t1
        ]
    )
    p17 = p17 / p17.max()
    t1_spread = 1 / p17.min()
    t1_text = ", ".join(
        f"mode {r['id']} {r['f0_hz']} Hz, {r['damping_pct']} %, factor {r['participation']}"
        for r in t1
    )
    vb.add(
        "fig9_table1_peak_ratio",
        float(t1_spread),
        source="Table 1, modes 10-12, eq. (17)",
        note="largest / smallest eq. (17) peak from Table 1's own rows (factor read mass-normalised)",
    )
    vb.verdict(
        "fig9_mode_direction",
        "Modes 10-12, of similar frequency, differ in contribution because of their direction "
        "relative to the actuator.",
        "Sec. 3.4, Fig. 9",
        "confirmed" if t1_spread >= much_smaller else "error",
        f"Table 1: {t1_text}; eq. (17) peaks in the ratio "
        f"{' : '.join(f'{x:.2g}' for x in p17)}, set by the factor (the direction) far more than by "
        f"frequency or damping. On our model, our partners of modes 10-12: peak ratio {spread:.1f}, "
        f"ordered as |q^T phi| / max|u|: {ordered}",
        basis="paper data",
        reading="" if t1_spread >= much_smaller else "Table 1's rows 10-12 through eq. (17)",
    )
    return sec


def pole_zero_study(
    G_force, G_accel, mf, ours, much_smaller, vb, engine=True, f_lo=200.0, f_hi=1000.0
):
    """Fig. 10 and Remark 4: for each complex pole with damped frequency in ``f_lo``-``f_hi`` Hz,
    the distance to the nearest zero of each transfer function in units of ``|Re p|``.

    Data: ``poles`` (those poles), ``zeros_force``, ``zeros_accel`` (the zeros in the same
    range of Im), ``dist_force``, ``dist_accel``. Records ``fig10_cancelled_force``,
    ``fig10_cancelled_accel`` and, on the engine, the verdict ``remark4_cancellation``.
    """

    def in_band(p):  # complex, damped frequency Im / 2 pi in [f_lo, f_hi]
        return (p.imag > 0) & (p.imag / (2 * np.pi) >= f_lo) & (p.imag / (2 * np.pi) <= f_hi)

    pF, _, bF = pole_zero_cancellation(G_force)
    pA, _, bA = pole_zero_cancellation(G_accel)
    sF, sA = in_band(pF), in_band(pA)
    pF, bF, bA = pF[sF], bF[sF], bA[sA]
    zF, zA = zeros(G_force), zeros(G_accel)
    sec = Section(
        poles=pF,
        zeros_force=zF[in_band(zF)],
        zeros_accel=zA[in_band(zA)],
        dist_force=bF,
        dist_accel=bA,
        band=(f_lo, f_hi),
    )
    thr = 1 / much_smaller
    rows = []
    for p, b1, b2 in zip(pF, bF, bA):
        r = int(np.argmin(np.abs(mf.poles - p)))
        rows.append(
            [
                f"{p.imag / 2 / np.pi:.1f}",
                f"{-100 * p.real / abs(p):.1f}",
                ours[r]["character"] or "-",
                f"{b1:.2e}",
                f"{b2:.2e}",
            ]
        )
    if rows:
        sec.table(
            [
                "pole Im/2π (Hz)",
                "damping %",
                "character",
                "force: distance / decay rate",
                "acceleration: distance / decay rate",
            ],
            rows,
            keep=np.r_[np.argsort(bF)[:6], np.argsort(bA)[:6]].tolist(),
            summary="the six poles nearest a cancelling zero in each output",
        )
    else:
        sec.text(f"no complex pole with Im/2π in {f_lo:g}-{f_hi:g} Hz")
    if pF.size:
        sec.text(
            f"poles: {pF.size}; distance to the nearest zero in units of |Re p|: force max {bF.max():.2e}, "
            f"median {np.median(bF):.2e}; acceleration max {bA.max():.2e}, median {np.median(bA):.2e}"
        )
    for fac in sorted({5.0, 10.0, 20.0, much_smaller}):
        sec.text(
            f"cancellation read as distance < |Re p| / {fac:g}: force {np.sum(bF < 1 / fac)} of {bF.size}, "
            f"acceleration {np.sum(bA < 1 / fac)} of {bA.size}"
        )
    vb.add(
        "fig10_cancelled_force",
        int(np.sum(bF < thr)),
        source="Fig. 10",
        note=f"of {bF.size} poles, distance < |Re p| / {much_smaller:g}",
    )
    vb.add(
        "fig10_cancelled_accel", int(np.sum(bA < thr)), source="Fig. 10", note=f"of {bA.size} poles"
    )
    sec.data["confirmed"] = None
    if engine and pF.size:
        conf = bool(np.all(bF < thr))
        sec.data["confirmed"] = conf
        band = f"{f_lo:g}-{f_hi:g} Hz"
        vb.verdict(
            "remark4_cancellation",
            f"Most poles (here those with Im/2pi in {band}) are approximately "
            "cancelled by zeros of the force transfer function.",
            "Sec. 3.4, Remark 4, Fig. 10",
            "agrees on our model" if conf else "differs on our model",
            f"on our fitted model, {np.sum(bF < thr)} of {bF.size} poles with Im/2pi in {band} have a force "
            f"zero within |Re p|/{much_smaller:g}",
            basis="our model",
        )
        n_unc = int(np.sum(bA >= thr))
        vb.verdict(
            "fig10_accel_not_cancelled",
            "The zeros of the acceleration transfer function do not, in general, "
            f"cancel the poles (here those with Im/2pi in {band}).",
            "Sec. 3.4, Fig. 10",
            "agrees on our model" if n_unc > bA.size / 2 else "differs on our model",
            f"on our fitted model, {bA.size - n_unc} of {bA.size} poles with Im/2pi in {band} have an "
            f"acceleration zero within |Re p|/{much_smaller:g} ({n_unc} not cancelled; 'in general' read as "
            "more than half)",
            basis="our model",
        )
    return sec


def sec34_text_readings(f, H1, dom, vb, engine=True):
    """The two slips of Sec. 3.4's text: ``H_1D^ss ~ 1 + H_Sigma1`` after eq. (37) (measured
    against ``H_1`` and ``H_1D`` above 20 Hz) and "in light of Remark 3" before Fig. 10.

    Records the verdicts ``sec34_h1d_typo`` and ``sec34_remark_reference`` on the engine.
    """
    hi = f > 20
    HS1, H1D = dom["HS1"], dom["H1D"]
    err_h1 = np.abs(np.abs(H1[hi]) - np.abs(1 + HS1[hi])) / np.abs(H1[hi])
    err_h1d = np.abs(np.abs(H1D[hi]) - np.abs(1 + HS1[hi])) / np.abs(1 + HS1[hi])
    sec = Section(err_h1=err_h1.max(), err_h1d=np.median(err_h1d))
    sec.text(
        f"above 20 Hz: | |H_1| - |1 + H_S1| | / |H_1| median {np.median(err_h1):.3e}, max {err_h1.max():.3e};  "
        f"| |H_1D| - |1 + H_S1| | / |1 + H_S1| median {np.median(err_h1d):.3f}"
    )
    if engine:
        vb.verdict(
            "sec34_h1d_typo",
            "Thus, H_1D^ss(iw) ~ 1 + H_Sigma1.",
            "Sec. 3.4, after eq. (37)",
            "misprint",
            "eq. (36) defines H_1^ss = 1 + H_1D^ss; on our model above 20 Hz |1 + H_S1| "
            "differs from |H_1| by a median "
            f"{100 * np.median(err_h1):.1f} % (at most {100 * err_h1.max():.0f} %), but from |H_1D| by a median "
            f"{100 * np.median(err_h1d):.0f} %",
            reading="H_1^ss(iw) ~ 1 + H_Sigma1",
        )
        vb.verdict(
            "sec34_remark_reference",
            "In light of Remark 3, insignificant modal contribution ... should appear as "
            "approximate pole/zero cancellations.",
            "Sec. 3.4, before Fig. 10",
            "misprint",
            "Remark 3 compares condition (18) of [5] with (16); Remark 4 is the one that derives the approximate "
            "pole/zero cancellations",
            reading="in light of Remark 4",
        )
    return sec
