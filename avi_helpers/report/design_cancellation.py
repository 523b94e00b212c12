"""Notebook 04's last steps (Sec. 4.1, eq. (42), Fig. 11): the controllers designed with the
weight ``V`` and with ``V = 1``, full and reduced, judged by how close their zeros come to the
lightly damped poles on the scale of those poles' damping; the verdicts on Sec. 4.1 that the
paper's data or our design settle; Fig. 11's inverse weights. Each function records its values
and verdicts in the notebook's :class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.section.Section` (or the figure) to show.
"""

import numpy as np

from avi_helpers import design as dsn
from avi_helpers import robustness as rob
from avi_helpers.paths import paper_number
from avi_helpers.report import design_figures as dfig
from avi_helpers.report import design_report as report
from avi_helpers.report import sec4_checks as sec4
from avi_helpers.report.inputs import load_table1
from avi_helpers.report.section import Section

__all__ = ["with_without_v", "with_without_v_figure", "sec41_verdicts", "fig11_weights"]


def with_without_v(values, design):
    """The controllers with ``V`` and with ``V = 1``, full and reduced: how close each
    controller's zeros come to the poles of ``V`` on the scale of their damping, where the
    zeros of ``M`` sit in the closed loop, the controller with ``V`` as a separate block, and
    the verdict on eq. (42). Data: ``reports`` (the cancellation reports), ``controllers``,
    ``held`` (the full controllers show the cancellation ``V`` avoids; None when not
    judged), ``reading`` (Markdown, or None), ``F_without_v`` (the full controller with
    ``V = 1``)."""
    G, V, dsg = design.G, design.V, design.design
    res, order = dsg.result, design.params.controller_order
    wv = design.with_without_v
    dsg_nov = wv["designs"]["without V"] if wv else dsg
    ctrl = design.controllers()  # with V: the design of Figs. 12-13 itself
    vpoles = V.poles if design.has_v else np.zeros(0)
    rep = {
        k: rob.cancellation_report(Fc, G, vpoles)
        for k, Fc in ctrl.items()
        if Fc is not None and vpoles.size
    }
    sec = Section(
        reports=rep, controllers=ctrl, held=None, reading=None, F_without_v=dsg_nov.result.F
    )
    for note in wv["notes"] if wv else ["V = 1 on this model: no comparison"]:
        sec.text(f"note: {note}")
    sec.markdown(report.cancellation_table(rep, ctrl, vpoles))
    sec.text(f"gamma_opt with V {res.gamma_opt:.4f}, without V {dsg_nov.result.gamma_opt:.4f}")
    for lab in ("with", "without"):
        for kind in ("full", "reduced"):
            r = rep.get((f"{lab} V", kind))
            values.add(
                f"cancel_dist_rel_re_{lab}_v_{kind}",
                r["min_rel_re"] if r else None,
                unit="-",
                source="Sec. 4.1, eq. (42)",
                note="min over the poles of V of (distance to the nearest controller zero) / "
                "|Re p|"
                + (
                    f"; {ctrl[(lab + ' V', kind)].nstates}-state controller"
                    if r
                    else "; not available"
                ),
            )
    cl_poles = np.linalg.eigvals(np.asarray(res.closed_loop.A))
    m_dist = (
        np.array([np.min(np.abs(cl_poles - q)) for q in V.zeros]) if design.has_v else np.zeros(0)
    )
    if design.has_v:
        P_sep = dsn.generalized_plant(G, dsg.W1, dsg.W2, V, v_on_plant_states=False)
        n_hidden = dsn.minimal_controller(dsn.synthesize(P_sep, **design.synth_kw).F)[1]
        sec.text(
            "distance of each zero of M to the nearest closed-loop pole (rad/s): "
            + np.array2string(m_dist, precision=3)
        )
        sec.text(
            f"V realised as a separate block: the controller has {n_hidden} hidden modes (removed "
            "by a minimal realisation)"
        )
        values.add(
            "m_zero_cl_pole_dist_max",
            float(m_dist.max()),
            unit="rad/s",
            source="Sec. 4.1",
            note="largest distance from a zero of M to the nearest closed-loop pole",
        )
        values.add("hidden_modes_v_separate", n_hidden, unit="states", source="Sec. 4.1")
    values.add("gamma_opt_without_v", dsg_nov.result.gamma_opt, unit="-", source="eq. (41)")
    rf, rn = rep.get(("with V", "full")), rep.get(("without V", "full"))
    if not (rf and rn):
        return sec
    held = bool(
        rn["min_rel_re"] < 1e-3
        and rf["min_rel_re"] > 0.1
        and m_dist.max() < 1e-3 * np.abs(V.zeros).min()
    )
    sec.data["held"] = held
    rr, rnr = rep.get(("with V", "reduced")), rep.get(("without V", "reduced"))
    reduced = (
        f"{rr['min_rel_re']:.2g} |Re p| with V and {rnr['min_rel_re']:.2g} |Re p| with V = 1"
        + (
            ", so neither reduced controller cancels them"
            if min(rr["min_rel_re"], rnr["min_rel_re"]) > 1
            else ""
        )
        if rr and rnr
        else "not available"
    )
    values.verdict(
        "v_avoids_cancellation",
        "With V = M D^-1 (poles of V on plant poles) the controller does not cancel those poles, "
        "and closed-loop poles land on the zeros of M",
        "Sec. 4.1, eq. (42)",
        "agrees on our model" if held else "differs on our model",
        f"full controllers: nearest zero at {rf['min_rel_re']:.2g} |Re p| with V, "
        f"{rn['min_rel_re']:.2g} |Re p| with V = 1; zeros of M within {m_dist.max():.2g} rad/s "
        f"of closed-loop poles. After reduction to {order} states: " + reduced,
    )
    sec.data["reading"] = report.cancellation_reading(rf, rn, rr, rnr, order)
    return sec


def with_without_v_figure(design, v_step, spec):
    """The poles and zeros near the poles of ``V`` and ``|S|`` with and without ``V``
    (fig_s11); None when ``V = 1``."""
    if not design.has_v:
        return None
    G, res = design.G, design.design.result
    w = 2 * np.pi * design.f_hz
    rep, ctrl = v_step["reports"], v_step["controllers"]
    return dfig.with_without_v_figure(
        G,
        design.V,
        rep,
        {k: ctrl[k].nstates for k in rep},
        design.f_hz,
        rob.sensitivities(G, res.F, w)[0],
        rob.sensitivities(G, v_step["F_without_v"], w)[0],
        spec["band_hz"],
    )


def sec41_verdicts(values, subj, design, v_step, spec):
    """The verdicts on Sec. 4.1 that the paper's data or our design settle: the sign of
    eq. (42)'s polynomial D, the least damped pole of the design model (Table 1's mode 7),
    the design model of Sec. 3.4 as a design model, and what ``V`` does to the loop."""
    G, V, f = design.G, design.V, design.f_hz
    pn = V.poles if design.has_v else np.zeros(0)
    printed_roots = (
        np.concatenate([np.roots([1.0, 2 * p.real, abs(p) ** 2]) for p in pn])
        if pn.size
        else np.zeros(0)
    )
    values.verdict(
        "eq42_an_sign",
        "D(s) = (s^2 + 2 s a_n + a_n^2 + b_n^2)... with p_n = a_n +- i b_n, so that the zeros of D "
        "are the chosen poles",
        "Eq. (42)",
        "misprint",
        f"with the poles of V (Re p_n = {', '.join(f'{p.real:.3f}' for p in pn)} rad/s, a_n < 0 "
        "for stable poles) the printed polynomial has its roots at Re = "
        f"{', '.join(f'{r.real:+.3f}' for r in printed_roots[::2])} rad/s, the mirror images of "
        "p_n",
        reading="D(s) = s^2 - 2 s a_n + a_n^2 + b_n^2 (equivalently a_n read as |Re p_n|): its "
        "roots are p_n",
    )
    lam = np.linalg.eigvals(np.asarray(G.A))
    lam = lam[lam.imag > 0]
    zmin = -lam.real / np.abs(lam)
    i7 = int(np.argmin(zmin))
    t1 = [r for r in load_table1() if r["f0_hz"]]
    near = min(t1, key=lambda r: abs(r["f0_hz"] - abs(lam[i7]) / 2 / np.pi))
    dom37 = [r for r in t1 if r["id"] in (3, 5, 7, 41)]  # eq. (37)'s modes, Sec. 3.4
    least = min(dom37, key=lambda r: r["damping_pct"])
    ok7 = (
        least["id"] == 7
        and abs(least["damping_pct"] - paper_number("sec41_min_design_damping_pct")) <= 0.05
    )
    values.verdict(
        "mode7_least_damped",
        "The minimum damping of the design-model poles is about 1.4 %, mode 7 of Table 1",
        "Sec. 4.1",
        "confirmed" if ok7 else "error",
        "Table 1's modes of eq. (37), the design model of Sec. 3.4: "
        + ", ".join(f"mode {r['id']} {r['damping_pct']} %" for r in dom37)
        + f"; the least damped is mode {least['id']}. On our model, the least damped pole of our "
        f"{G.nstates}-state design model: {100 * zmin[i7]:.2f} % at "
        f"{abs(lam[i7]) / 2 / np.pi:.2f} Hz (nearest Table 1 mode by frequency: "
        f"{near['id']}, {near['f0_hz']} Hz, {near['damping_pct']} %)",
        basis="paper data",
        reading="" if ok7 else "Table 1's damping of the modes of eq. (37)",
    )
    values.add(
        "design_model_min_damping_pct",
        100 * zmin[i7],
        paper=paper_number("sec41_min_design_damping_pct"),
        unit="%",
        source="Sec. 4.1, Table 1 mode 7",
        note=f"at {abs(lam[i7]) / 2 / np.pi:.2f} Hz",
    )
    G_flex = subj.plants["force_flex"]
    dmr = sec4.design_model_reading(
        values, load_table1(), G_flex, G, f, design.params.design_model_order
    )
    values.add(
        "delta_max_pct_sec34_design_model",
        dmr["delta_sec34_pct"],
        unit="%",
        source="Sec. 4, Sec. 3.4",
        note="max |Delta| with the balanced truncation of the flexible H_1D as design model",
    )
    if design.has_v:
        ctrl = v_step["controllers"]
        sec4.v_characteristics(
            values, G, G_flex, ctrl[("with V", "full")], ctrl[("without V", "full")], f, spec
        )


def fig11_weights(subj, design, spec_all, spec):
    """Fig. 11: the inverse weights of the design kept (with ``V``), which times the design
    γ bound ``|S|`` and ``|S F|``."""
    dsg, w = design.design, 2 * np.pi * design.f_hz
    eps, Vs = spec_all["fig11_eps"], ([design.V.sys] if design.has_v else [])
    inv1 = dsn.inverse_weight(w, [dsg.W1] + Vs, eps)
    inv2 = dsn.inverse_weight(w, [dsg.W2] + Vs, eps)
    title = "Fig. 11: inverse weights (elliptic band edges)" + (
        "" if subj.is_engine else f", {subj.tag}"
    )
    return dfig.weights_figure(design.f_hz, inv1, inv2, dsg.result.gamma, spec, title)
