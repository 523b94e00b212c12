"""Notebook 05's studies beyond the paper: robust performance of every delivered controller over
two families of perturbed plants (mounts and bushings; the loop gain and the lowest modes) and
the verdict on V, acceleration against force feedback with the same design effort, and an
engine run-up simulated in time. Each function does the one step its section of the notebook
names, records its values and verdicts in the notebook's
:class:`~avi_helpers.report.values.ValueBook` and returns a
:class:`~avi_helpers.report.section.Section` to show, with the study's figure in its data (None
when the study cannot run on the model, which the Section's text says). The steps take the
Sections of :mod:`avi_helpers.report.robustness_steps` they build on (the design of notebook
04, the grid and Delta of eq. (43), ``S0`` of eq. (47)).
"""

import time

import numpy as np

from avi_helpers import design as dsn
from avi_helpers import robust_performance as rp
from avi_helpers import robustness as rob
from avi_helpers import search as srch
from avi_helpers import simulation as sim
from avi_helpers.lti import freqresp
from avi_helpers.report import design_report as report
from avi_helpers.report import robustness_figures as rfig
from avi_helpers.report import workflow as wf
from avi_helpers.report.section import Section
from avi_helpers.subjects.parametric_family import BushingFamily

__all__ = [
    "robust_performance",
    "v_and_robustness",
    "sensor_search",
    "force_or_acceleration",
    "run_up",
]

#: What study 2 prints when the model is not the engine (the tests look for it).
ENGINE_ONLY = "skipped: this study needs the engine model (its rigid-subframe variant)"


def robust_performance(
    values, design, spread, n_plants, modal_spreads, n_modal, seed, n_band=200, n_wide=800
):
    """Study 1: every delivered controller (full and truncated H-infinity with and without V,
    the fixed-order ones of notebook 04) on ``n_plants`` plants with every mount and bushing
    entry times U[1 - spread, 1 + spread] and on ``n_modal`` plants of the discriminating family
    (``modal_spreads``: the loop gain's spread, the two lowest modes' frequency spread and the
    range of the factors on their damping); how far each family moves ``|G0|`` in the band, the
    summary table, the values and fig_s13. Each plant's loops are judged on ``n_wide``
    log-spaced points over 1 Hz - 2 kHz and ``n_band`` over the band of (40). Engine model and
    a design with V only.

    Data: ``summary`` (by family, :func:`~avi_helpers.robust_performance.summary` by
    controller), ``results`` (by family, the :class:`~avi_helpers.robust_performance.RobustResult`),
    ``figure`` and ``seconds``; all None when skipped."""
    wv, ctrl, prac = design["outcome"].with_without_v, design["ctrl"], design["prac"]
    spec = design["spec"]
    if not (design["engine"] and wv):
        sec = Section(summary=None, results=None, figure=None, seconds=None)
        sec.text(
            "skipped: this study needs the engine model (its mount and bushing parameters) and a "
            "design with V"
        )
        return sec
    t0 = time.perf_counter()
    mc_ctrls = {
        f"{a}, {'full' if b == 'full' else 'truncated'}": c
        for (a, b), c in ctrl.items()
        if c is not None
    }
    if prac.F is not None:
        mc_ctrls[f"fixed order, {prac.F.nstates}"] = prac.F
    bc = prac.tradeoff["best_classical"] if prac.tradeoff else None
    if bc is not None:  # notebook 04's design with 6 dB and 45 deg
        mc_ctrls[f"fixed order, {bc['F'].nstates}, 6 dB / 45°"] = bc["F"]
    gain_spread, freq_spread, damping = modal_spreads
    fams = {
        f"mounts and bushings ±{100 * spread:.0f} %": BushingFamily(spread),
        "loop gain and lowest modes": rp.ModalFamily(
            design["G0"], 2, gain_spread, freq_spread, damping
        ),
    }
    nmc = {k: (n_plants if k.startswith("mounts") else n_modal) for k in fams}
    mcs = {
        k: rp.robust_monte_carlo(fam, mc_ctrls, nmc[k], seed, spec, n_freq=n_wide, n_band=n_band)
        for k, fam in fams.items()
    }
    summ = {k: rp.summary(r, spec, spec["outband_dev_db"]) for k, r in mcs.items()}
    t_mc = time.perf_counter() - t0
    _record_monte_carlo(values, mcs, summ, prac, design["params"].controller_order)
    fig = rfig.robust_figure(mcs, spec)
    sec = Section(summary=summ, results=mcs, figure=fig, seconds=t_mc)
    for k, r in mcs.items():
        mv = rp.gain_movement(r)
        sec.text(
            f"{k} ({r.description}): {r.n} plants; largest in-band change of |G0| median "
            f"{mv[50]:.2f} dB, 95th percentile {mv[95]:.2f} dB, max {mv[100]:.2f} dB"
        )
    sec.markdown(report.robust_table(summ))
    sec.text(
        f"{sum(r.n for r in mcs.values())} plants x {len(mc_ctrls)} controllers in {t_mc:.1f} s"
    )
    return sec


def _record_monte_carlo(values, mcs, summ, prac, controller_order):
    """Study 1's values: per family the shares and percentiles of each controller."""
    bk, mk = list(summ)
    sb, sm = summ[bk], summ[mk]
    for v_ in ("with", "without"):
        for o, nm in (("full", f"{v_} V, full"), ("reduced", f"{v_} V, truncated")):
            values.add(
                f"mc_stable_frac_{v_}_v_{o}",
                sb[nm]["stable_share"] if nm in sb else None,
                unit="-",
                source="study 1",
                note=f"{mcs[bk].n} plants, {bk}",
            )
        nm = f"{v_} V, truncated"
        for key, fam, s_ in (("", bk, sb), ("_modal", mk, sm)):
            values.add(
                f"mc_share_meeting_40_{v_}_v_12{key}",
                s_[nm]["share_40"] if nm in s_ else None,
                unit="-",
                source="study 1",
                note=f"share of plants meeting all of (40), {controller_order}-state truncated H∞ "
                f"controller {v_} V, {fam}",
            )
            values.add(
                f"mc_peak_s0_p95_db_{v_}_v_12{key}",
                s_[nm]["s_peak_db_p95"] if nm in s_ else None,
                unit="dB",
                source="study 1",
                note=f"95th percentile of the peak |S0|, {controller_order}-state truncated H∞ "
                f"controller {v_} V, {fam}",
            )
    fo_ = f"fixed order, {prac.F.nstates}" if prac.F is not None else None
    for key, fam, s_ in (("", bk, sb), ("_modal", mk, sm)):
        for k, src in (
            ("share_meeting_40", "share_40"),
            ("share_band", "share_band"),
            ("peak_s0_p95_db", "s_peak_db_p95"),
            ("stable_frac", "stable_share"),
        ):
            values.add(
                f"mc_{k}_fixed_12{key}",
                s_[fo_][src] if fo_ else None,
                unit="dB" if "db" in k else "-",
                source="study 1",
                note=f"fixed-order {controller_order}-state controller, {fam}",
            )
        values.add(
            f"mc_g_move_db_p95{key}",
            rp.gain_movement(mcs[fam])[95],
            unit="dB",
            source="study 1",
            note=f"95th percentile of the largest in-band change of |G0|, {fam}",
        )
        bm = next((k for k in s_ if k.endswith("6 dB / 45°")), None)
        for k, src in (("stable_frac", "stable_share"), ("s_band_p95_db", "s_band_db_p95")):
            values.add(
                f"mc_{k}_fixed_12_margins{key}",
                s_[bm][src] if bm else None,
                unit="dB" if "db" in k else "-",
                source="study 1",
                note=f"the fixed-order design with 6 dB / 45 deg of notebook 04, {fam}",
            )
    values.add("mc_n", mcs[bk].n, unit="plants", source="study 1")


def v_and_robustness(values, design, mc):
    """Study 1's reading: for each family, the truncated controllers with and without V on
    robust performance (in-band ``|S0|``, (40) in full, peak ``|S0|``, stable share), and the
    verdict on V and robustness (nothing when study 1 was skipped). Data: ``helps`` (V does
    better on both measures in every family; None when skipped)."""
    summ = mc["summary"]
    if summ is None:
        return Section(helps=None)
    spec, controller_order = design["spec"], design["params"].controller_order

    def rd(s_, v_):
        return s_.get(f"{v_} V, truncated")

    txt = []
    for fam, s_ in summ.items():
        a, b = rd(s_, "with"), rd(s_, "without")
        if a and b:
            txt.append(
                f"{fam}: in-band |S0| <= {spec['s_band_db']:g} dB on {100 * a['share_band']:.0f} % "
                f"of the plants with V against {100 * b['share_band']:.0f} % without, "
                f"(40) in full on {100 * a['share_40']:.0f} % / {100 * b['share_40']:.0f} %, peak "
                f"|S0| 95th percentile {a['s_peak_db_p95']:.1f} / {b['s_peak_db_p95']:.1f} dB, "
                f"stable {100 * a['stable_share']:.0f} % / {100 * b['stable_share']:.0f} %"
            )
    helps = all(
        rd(s_, "with")["share_band"] > rd(s_, "without")["share_band"]
        and rd(s_, "with")["s_peak_db_p95"] < rd(s_, "without")["s_peak_db_p95"]
        for s_ in summ.values()
        if rd(s_, "with") and rd(s_, "without")
    )
    sec = Section(helps=helps)
    sec.markdown("**Robust performance, on these numbers.** " + "; ".join(txt) + ".")
    values.verdict(
        "v_improves_robustness",
        "Avoiding the cancellation of the two lowest modes (V of eq. (42)) considerably improved "
        "the closed-loop "
        "characteristics and increases robustness to parametric uncertainty",
        "Sec. 4.1, Sec. 5",
        "agrees on our model" if helps else "differs on our model",
        f"read on robust performance of the {controller_order}-state truncated controllers (the "
        "paper's procedure): "
        + "; ".join(txt)
        + ". Read on the stable share alone the families do not tell the controllers apart. "
        "Notebook 04 measures how close each controller's "
        "zeros come to the two modes: after truncation neither cancels them, so the mechanism is "
        "not the cancellation itself",
        reading="robustness as the share of perturbed plants on which the loop still performs "
        "(in-band |S0|, peak |S0|), not only stays stable",
    )
    return sec


def sensor_search(design, eq43, accel_ref_hz):
    """Study 2's search: for each sensor and design-model kind the orders and ``W2`` roll-offs
    of the specification's sensor search (the acceleration scaled to force units at
    ``accel_ref_hz``), each designed with the elliptic weights of the force design and judged
    on the complete model; the table and the scope searched. Engine model only.

    Data: ``sens`` (:func:`~avi_helpers.search.sensor_search`'s result), ``scope`` (the scope
    as text), ``accel_rigid`` and ``accel_flex`` (the scaled acceleration plants) and
    ``seconds``; all None when skipped."""
    if not design["engine"]:
        sec = Section(sens=None, scope=None, accel_rigid=None, accel_flex=None, seconds=None)
        sec.text(ENGINE_ONLY)
        return sec
    params, outcome = design["params"], design["outcome"]
    t0 = time.perf_counter()
    scope = design["spec_all"]["searches"]["sensors"][params.scope]
    # loops, roll-offs, scaled acceleration plants
    study = wf.sensor_cases(design["subject"].plants, scope, accel_ref_hz)
    g_ref = study["g_ref"]
    ep_s = dict(outcome.weight_params, V={"n_modes": 2, "zeta_factor": params.v_zeta_factor})
    # the same bisection tolerance for both sensors
    synth_s = dict(outcome.synth_kw, rtol=scope.get("gamma_rtol", outcome.synth_kw["rtol"]))
    sens = srch.sensor_search(
        study["cases"], ep_s, study["rolloffs"], eq43["f"], design["spec"], synth_s
    )
    t_accel = time.perf_counter() - t0
    scope_s = srch.scope_text(sens["scope"]) + f"; gamma bisection rtol {synth_s['rtol']:g}"
    sec = Section(
        sens=sens,
        scope=scope_s,
        accel_rigid=study["accel_rigid"],
        accel_flex=study["accel_flex"],
        seconds=t_accel,
    )
    sec.markdown(report.sensor_table(sens["rows"]))
    sec.text(
        f"search scope ({params.scope}): {scope_s}; g_ref = {g_ref:.4g} (m/s^2)/N per N/N at "
        f"{accel_ref_hz:g} Hz"
    )
    sec.text(f"{len(sens['rows'])} designs in {t_accel:.1f} s")
    return sec


def _lab(r):
    return f"{r['order']} states, roll-off {report.roll_text(r['roll'])}"


def _desc(r):
    if r is None:
        return "none decided stable"
    return f"{r['kind']} {_lab(r)}: {r['full']['s_band_max_db']:.1f} dB"


def _usable(r):
    """A design that synthesised and whose loop with the complete model is decided stable."""
    return r["stable_full"] and "error" not in r


def _best(rows, kind):
    """The usable design of ``kind`` with the best worst in-band ``|S0|`` (None if none)."""
    return min(
        (r for r in rows if r["kind"] == kind and _usable(r)),
        key=lambda r: r["full"]["s_band_max_db"],
        default=None,
    )


def _reason(same, bf, a_cmp, a_flex):
    """What designing on the largest acceleration model decided stable gives, as the verdict
    on study 2 words it."""
    if same and bf and a_cmp:
        return (
            f"the same as the best reduced flexible design ({_desc(a_flex)}) and stays "
            f"{a_cmp['full']['s_band_max_db'] - bf['full']['s_band_max_db']:.1f} dB "
            "short of force feedback: the performance gap is a limit of the acceleration loop with "
            "these weights, not an effect of neglecting flexibility; "
            "what flexibility does (the paper's reason) is make the rigid acceleration model a "
            "poor design model (unstable or far worse on the complete model)"
        )
    if a_cmp is not None and a_cmp is a_flex:
        return "the best flexible design itself" + (
            f", {a_cmp['full']['s_band_max_db'] - bf['full']['s_band_max_db']:.1f} dB "
            "short of force feedback"
            if bf
            else ""
        )
    return "a different result from the reduced flexible designs: see the table"


def force_or_acceleration(values, design, eq43, sensors):
    """Study 2's reading: which rigid acceleration design models stabilise the complete model,
    the best worst in-band ``|S0|`` of each sensor, the best flexible acceleration design and the
    largest one decided stable, the values, the verdict on force against acceleration feedback
    and fig_s14 (the open loops and each search's best ``|S0|``). Engine model only. Data:
    ``figure`` (None when skipped)."""
    sens = sensors["sens"]
    if sens is None:
        sec = Section(figure=None)
        sec.text(ENGINE_ONLY)
        return sec
    G0, G_rigid, scope_s = design["G0"], design["G_rigid"], sensors["scope"]
    Ar, Af = sensors["accel_rigid"], sensors["accel_flex"]
    acc = [r for r in sens["rows"] if r["sensor"] == "acceleration"]
    rig_a = [r for r in acc if r["kind"] == "rigid"]
    rig_ok = [r for r in rig_a if r["stable_full"]]
    ba, bf = sens["best"]["acceleration"], sens["best"]["force"]
    rig_unstable = [r for r in rig_a if not r["stable_full"] and "error" not in r]
    lines = []
    lines.append(
        f"rigid acceleration design models stable on the complete model: {len(rig_ok)} of "
        f"{len(rig_a)} in the family searched "
        f"(stable: {'; '.join(_lab(r) for r in rig_ok) or 'none'}; unstable: "
        f"{'; '.join(_lab(r) for r in rig_unstable) or 'none'}; "
        f"synthesis failed: {'; '.join(_lab(r) for r in rig_a if 'error' in r) or 'none'})"
    )
    lines.append(f"best worst in-band |S0|, acceleration: {_desc(ba)}; force: {_desc(bf)}")
    values.add(
        "accel_rigid_stabilises",
        bool(rig_ok),
        unit="",
        source="study 2",
        note=f"{len(rig_ok)} of {len(rig_a)} rigid acceleration designs of the family searched "
        "stabilise the complete model",
    )
    values.add(
        "accel_search_scope", f"{design['params'].scope}: {scope_s}", unit="", source="study 2"
    )
    paper_s = design["paper_spec"]["s_band_db"]
    for key, r, sensor in (("accel", ba, "acceleration"), ("force", bf, "force")):
        values.add(
            f"{key}_best_s_band_max_db_full",
            r["full"]["s_band_max_db"] if r else None,
            paper=paper_s,
            unit="dB",
            source="study 2",
            note=f"best worst in-band |S0| of the {sensor} search, complete model"
            + (f" ({r['kind']} {r['order']})" if r else ""),
        )
    better = bool(bf and (ba is None or bf["full"]["s_band_max_db"] < ba["full"]["s_band_max_db"]))
    a_rig, a_flex = _best(acc, "rigid"), _best(acc, "flexible")
    flex_rows = [r for r in acc if r["kind"] == "flexible" and _usable(r)]
    # the largest design model whose loop is decided stable
    a_cmp = max(flex_rows, key=lambda r: (r["order"], -r["full"]["s_band_max_db"]), default=None)
    # loops whose stability the eigenvalues cannot decide: left out, and said so
    undecided = [r for r in acc if "error" not in r and not r.get("decided_full", True)]
    undecided_txt = "".join(
        f"; the loop of the {r['kind']} {_lab(r)} design cannot be decided stable from its "
        f"eigenvalues ({r['stability']}): left out"
        for r in undecided
    )
    same = (
        a_cmp is not None
        and a_flex is not None
        and a_cmp is not a_flex  # a larger design model than the best one, to compare with
        and abs(a_cmp["full"]["s_band_max_db"] - a_flex["full"]["s_band_max_db"]) < 1.0
    )
    values.add(
        "accel_flexible_best_s_band_max_db_full",
        a_flex["full"]["s_band_max_db"] if a_flex else None,
        unit="dB",
        source="study 2",
        note="best acceleration design on a flexible design model (up to the complete model "
        "itself), complete model" + (f" ({a_flex['order']} states)" if a_flex else ""),
    )
    cmp_note = (
        ", the minimal realisation of the complete model"
        if a_cmp and a_cmp["order"] == dsn.balanced_model(Af, Af.nstates)[1]
        else ""
    )
    values.verdict(
        "force_better_than_accel",
        "Force feedback constitutes a better choice compared to acceleration feedback with "
        "respect to feedback controller design",
        "Sec. 4",
        "agrees on our model" if better else "differs on our model",
        "same elliptic weight family and effort for both sensors: best worst in-band |S0| on the "
        f"complete model, force {_desc(bf)}, "
        f"acceleration {_desc(ba)}; rigid acceleration design models stabilise the complete model "
        f"in {len(rig_ok)} of {len(rig_a)} "
        f"cases ({sum('error' in r for r in rig_a)} syntheses failed; best rigid: {_desc(a_rig)}). "
        "Which of the paper's reasons the numbers "
        "support: designing on the largest acceleration model searched whose loop is decided "
        "stable "
        f"({_desc(a_cmp)}{cmp_note}) gives "
        + _reason(same, bf, a_cmp, a_flex)
        + f"{undecided_txt}. Scope: {scope_s}",
        reading="'better' as the best worst in-band |S0| on the complete model for the same "
        "design effort; the reason read from designs on rigid and flexible acceleration models",
    )
    opens = [
        (f"force, {G0.nstates} states", G0, 0, "k"),
        ("force, rigid", G_rigid, 1, "k"),
        (rf"acceleration / $g_{{\rm ref}}$, {Af.nstates} states", Af, 0, "tab:red"),
        (r"acceleration / $g_{\rm ref}$, rigid", Ar, 1, "tab:red"),
    ]
    bests = [
        (
            f"{r['sensor']} ({r['kind']} {r['order']})",
            rob.sensitivities(G0 if r["sensor"] == "force" else Af, r["F"], eq43["w"])[0],
            col,
        )
        for r, col in ((bf, "k"), (ba, "tab:red"))
        if r is not None
    ]
    sec = Section(figure=rfig.sensor_figure(eq43["f"], opens, bests, design["band"]))
    for line in lines:
        sec.text(line)
    return sec


def run_up(values, design, eq43, eq47, load_dof, fs, sweep, law):
    """Study 3: the loop with the controller analysed, closed around the complete model, under
    a run-up of the disturbance on ``load_dof`` (``sweep``: start and end frequency in Hz and
    the duration in s; ``law``: the amplitude at the reference frequency, that frequency and the
    exponent of the amplitude's growth), simulated at ``fs`` Hz with and without control; the
    in-band attenuation of the transmitted force against the one predicted from the frequency
    responses (they must agree within 0.5 dB when the responses have died out, and in the
    paper's configuration meet (40) within 3 dB), the actuator force, the values and fig_s15.

    Data: ``figure`` (None when the disturbance does not reach the transmitted force),
    ``attenuation_db`` (None then too) and ``seconds``."""
    subject, G0, F = design["subject"], design["G0"], design["F"]
    band, spec, f, w = design["band"], design["spec"], eq43["f"], eq43["w"]
    f_start, f_end, duration = sweep
    amplitude, f_ref, exponent = law
    t0 = time.perf_counter()
    b, load_on = sim.excitation_load(subject, load_dof)
    P = sim.disturbance_plant(subject.system, b)
    reach = sim.disturbance_reach(P, 2 * np.pi * np.geomspace(*band, 200))
    reaches = reach > 1e-9  # else the load excites nothing the actuator and the passive stage feel
    if not np.allclose(freqresp(P[0, 1], w[::50]), freqresp(G0, w[::50]), rtol=1e-8):
        raise AssertionError("u -> y_F must be the force plant")
    cl_t = sim.closed_loop_disturbance(P, F)
    ol_t = sim.closed_loop_disturbance(P, None)
    run = sim.simulate_run_up(
        [cl_t, ol_t],
        fs,
        f_start,
        f_end,
        duration,
        band_hz=band,
        amplitude=amplitude,
        f_ref=f_ref,
        exponent=exponent,
        fade=min(0.2, duration / 4),
    )
    sw, (y_cl, y_ol) = run.sweep, run.y
    t_sim = time.perf_counter() - t0
    fr, Yc = sim.amplitude_spectrum(y_cl[:, 0], fs)
    _, Yo = sim.amplitude_spectrum(y_ol[:, 0], fs)
    _, Uc = sim.amplitude_spectrum(y_cl[:, 2], fs)
    _, Dd = sim.amplitude_spectrum(sw.d, fs)
    lines = []
    lines.append(
        f"disturbance on {load_on}"
        + (
            ""
            if reaches
            else f": it does not reach the transmitted force (|y_F / d| at most {reach:.1e} of "
            "max(1, |G0|) over the band), so its attenuation is not defined"
        )
    )
    lines.append(
        f"{sw.t.size} samples at {fs:g} Hz ({run.tail:g} s of rest after the run-up), two loops "
        f"simulated in {t_sim:.1f} s"
    )
    if not run.settled:
        lines.append(
            f"the responses have not died out {run.tail:g} s after the run-up (the last "
            f"{sim.SETTLED_WINDOW_S:g} s hold {run.residual:.1e} of a record's energy in the "
            "band): lightly damped loops ring on past the record, so its spectra are not those "
            "of the frequency responses and their agreement below is not asserted"
        )
    att = att_pred = u_band = None
    if reaches:
        att = sim.band_energy_db(fr, Yc, *band, ref=Yo)
        # the same number from the frequency responses: |S0 H_d|^2 against |H_d|^2 weighted by
        # the excitation's spectrum
        Hc = sim.frf_matrices(cl_t, 2 * np.pi * fr[1:])
        Ho = sim.frf_matrices(ol_t, 2 * np.pi * fr[1:])
        att_pred = sim.band_energy_db(fr[1:], Hc[0] * Dd[1:], *band, ref=Ho[0] * Dd[1:])
        lines.append(
            f"in-band ({band[0]:g}-{band[1]:g} Hz) transmitted-force energy, controlled vs "
            f"uncontrolled: {att:.2f} dB (from the frequency responses: {att_pred:.2f} dB)"
        )
    lines.append(
        f"peak transmitted force: {np.abs(y_ol[:, 0]).max():.3g} N without, "
        f"{np.abs(y_cl[:, 0]).max():.3g} N with control; "
        f"peak actuator force {np.abs(y_cl[:, 2]).max():.3g} N"
    )
    if reaches:
        if not (abs(att - att_pred) < 0.5 or not run.settled):
            raise AssertionError("the simulation disagrees with the frequency responses")
        if not (att < spec["s_band_db"] + 3 or not design["paper_config"]):
            raise AssertionError("the run-up is not attenuated as (40) asks, within 3 dB")
        u_band = sim.band_energy_db(fr, Uc, *band, ref=Yo)
        lines.append(
            "in-band energy of the actuator force relative to the uncontrolled transmitted force: "
            f"{u_band:+.2f} dB"
        )
    values.add(
        "tf_attenuation_db",
        att,
        paper=design["paper_spec"]["s_band_db"],
        unit="dB",
        source="study 3",
        note="in-band energy of the transmitted force, controlled relative to uncontrolled, run-up "
        f"{f_start:g}-{f_end:g} Hz; "
        "paper value is the attenuation asked for in Sec. 4",
    )
    values.add(
        "tf_attenuation_pred_db",
        att_pred,
        unit="dB",
        source="study 3",
        note="the same from S0 and the spectra",
    )
    values.add(
        "tf_peak_actuator_force_n",
        float(np.abs(y_cl[:, 2]).max()),
        unit="N",
        source="study 3",
        note=f"for {amplitude:g} N m at {f_ref:g} Hz (scales linearly)",
    )
    values.add(
        "tf_actuator_band_db",
        u_band,
        unit="dB",
        source="study 3",
        note="in-band actuator-force energy relative to the uncontrolled transmitted force",
    )
    fig = None
    if reaches:
        spectra = dict(f=fr, open=Yo, closed=Yc, actuator=Uc, disturbance=Dd)
        fig = rfig.run_up_figure(sw.t, y_ol, y_cl, spectra, f, eq47["S0"], band)
    else:
        lines.append(
            "the run-up figure is not drawn: the disturbance does not reach the transmitted force"
        )
    sec = Section(figure=fig, attenuation_db=att, seconds=t_sim)
    for line in lines:
        sec.text(line)
    return sec
