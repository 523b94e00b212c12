"""The figures of notebook 05 (Sec. 4.2, Fig. 14, and the three studies), one function per figure.

As in :mod:`avi_helpers.report.design_figures`: each function draws the numbers it is given and
returns the figure; panels are stacked so that a figure is as wide as a single-panel one and
its text displays at the same size; legends sit below their axes or in an empty corner.
"""

import matplotlib.pyplot as plt
import numpy as np

from avi_helpers.lti import freqresp
from avi_helpers.report.design_figures import legend_below
from avi_helpers.report.plotting import LINESTYLES, bode_axes, db, mark_band, plot_db
from avi_helpers.robustness import band_label

__all__ = [
    "fig14_figure",
    "degradation_figure",
    "monte_carlo_figure",
    "robust_figure",
    "sensor_figure",
    "run_up_figure",
]


def fig14_figure(
    f_hz,
    t_design,
    margin_pct,
    delta,
    delta_bt,
    band,
    title,
    paper_delta_pct=None,
    n_states=None,
    dm_name="BST",
):
    """Fig. 14: ``100/|T|`` (dash-dotted), ``100 |Delta|`` (solid), what remains for
    ``Delta_u`` (dashed) and the classical truncation's ``|Delta_bt|`` (dotted), in per cent.

    ``n_states`` is ``(complete, design)`` for the legend; ``paper_delta_pct`` draws the paper's
    printed maximum of ``|Delta|`` when given.
    """
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    bode_axes(ax, title=title, ylabel="relative perturbation (%)")
    ax.plot(f_hz, 100 / np.abs(t_design), "-.", label=r"$100\,/\,|T|$ (design model)")
    ax.plot(
        f_hz, np.where(margin_pct > 0, margin_pct, np.nan), "--", label=r"$100\,(1/|T| - |\Delta|)$"
    )
    n = f", {n_states[0]} vs {n_states[1]} states" if n_states else ""
    ax.plot(f_hz, 100 * np.abs(delta), "-", label=rf"$100\,|\Delta|${n} ({dm_name})")
    ax.plot(
        f_hz,
        100 * np.abs(delta_bt),
        ":",
        color="0.5",
        lw=1.2,
        label=r"$100\,|\Delta_{\rm bt}|$, classical BT",
    )
    if paper_delta_pct is not None:
        ax.axhline(
            paper_delta_pct,
            color="tab:green",
            lw=0.8,
            ls=":",
            label=rf"paper: max $|\Delta| \approx$ {paper_delta_pct:g} %",
        )
    ax.set_yscale("log")
    ax.set_ylim(0.1, 1e5)
    mark_band(ax, *band)
    legend_below(ax)
    return fig


def degradation_figure(f_hz, S0, S, dz, delta, t_design, band, n_states):
    """Fig. 12 again (``S0`` against ``S``, top) and eq. (47) (``|delta z|``, ``|Delta|`` and
    ``|T|``, bottom); ``n_states`` is ``(complete, design)``."""
    fig, axs = plt.subplots(2, 1, figsize=(7.0, 8.0))
    ax = bode_axes(
        axs[0], title="Fig. 12 again: S with the design model and with the complete model"
    )
    plot_db(ax, f_hz, S0, rf"$S_0$, complete {n_states[0]}-state model", style=0)
    plot_db(ax, f_hz, S, rf"$S$, {n_states[1]}-state design model", style=1)
    mark_band(ax, *band)
    ax.set_ylim(-45, 15)
    ax.legend(loc="lower left")
    ax = bode_axes(axs[1], title="Eq. (47): relative output error and relative model error")
    plot_db(ax, f_hz, dz, r"$|\delta z| = |S_0 \Delta G F|$", style=0)
    plot_db(ax, f_hz, delta, r"$|\Delta|$", style=1)
    plot_db(ax, f_hz, t_design, r"$|T|$ (design model)", style=2, color="tab:red")
    mark_band(ax, *band)
    ax.set_ylim(-80, 20)
    ax.legend(loc="lower left")
    return fig


def monte_carlo_figure(mc, summary, spec, spread, n_params):
    """Study 1: the distribution of the worst in-band ``|S0|`` over the stable loops (top) and
    of the largest closed-loop pole real part (bottom), one curve per controller."""
    fig, axs = plt.subplots(2, 1, figsize=(7.0, 8.5))
    ax = axs[0]
    for j, nm in enumerate(mc.controllers):
        x = np.sort(mc.s_band_max_db[mc.stable[:, j], j])
        ax.step(
            x,
            np.arange(1, x.size + 1) / mc.n,
            where="post",
            ls=LINESTYLES[j % 4],
            label=f"{nm}: {100 * summary[nm]['stable_frac']:.1f} % stable",
        )
    ax.axvline(
        spec["s_band_db"],
        color="tab:purple",
        lw=1,
        label=f"(40): {spec['s_band_db']:g} dB".replace("-", "−"),
    )
    ax.set_xlabel(f"worst |S₀| over {band_label(spec)} (dB)")
    ax.set_ylabel("fraction of all plants (stable loops only)")
    ax.set_title(f"Study 1: {mc.n} plants, ±{100 * spread:.0f} % on {n_params} parameters")
    legend_below(ax)
    ax = axs[1]
    for j, nm in enumerate(mc.controllers):
        ax.hist(
            mc.max_real_pole[:, j], bins=40, histtype="step", lw=1.3, ls=LINESTYLES[j % 4], label=nm
        )
    ax.axvline(0, color="tab:purple", lw=1)
    ax.set_xlabel("largest real part of the closed-loop poles (rad/s)")
    ax.set_ylabel("plants")
    ax.set_title("Closed-loop stability (right of the purple line: unstable)")
    legend_below(ax)
    return fig


def robust_figure(results, spec):
    """Study 1: per family (a panel each), the distribution of the worst in-band ``|S0|`` over
    all plants (an unstable loop counts as +inf), one curve per controller, with the bound of
    (40). ``results``: ``{family: RobustResult}``."""
    fig, axs = plt.subplots(len(results), 1, figsize=(7.0, 4.2 * len(results)), squeeze=False)
    for ax, (fam, r) in zip(axs[:, 0], results.items()):
        for j, nm in enumerate(r.controllers):
            x = r.arrays["s_band_db"][:, j].astype(float)
            st = np.array([v is True for v in r.arrays["stable"][:, j]])
            x = np.sort(np.where(st, x, np.inf))
            ax.step(x, np.arange(1, x.size + 1) / r.n, where="post", ls=LINESTYLES[j % 4], label=nm)
        ax.axvline(
            spec["s_band_db"],
            color="0.5",  # grey, as the bounds of (40) in Figs. 12-13: apart from every curve
            lw=2.5,
            alpha=0.6,
            label=f"(40): {spec['s_band_db']:g} dB".replace("-", "−"),
        )
        ax.set_xlabel(f"worst |S₀| over {band_label(spec)} (dB)")
        ax.set_ylabel("fraction of the plants")
        ax.set_title(f"Study 1, {fam}: {r.n} plants")
        legend_below(ax)
    return fig


def sensor_figure(f_hz, open_loops, best_loops, band):
    """Study 2: the open loops of both sensors (top) and ``|S0|`` of each search's best
    design (bottom).

    Parameters
    ----------
    open_loops : list of (label, system, style, colour)
    best_loops : list of (label, S0 response, colour)
    """
    w = 2 * np.pi * np.asarray(f_hz)
    fig, axs = plt.subplots(2, 1, figsize=(7.0, 8.0))
    ax = bode_axes(axs[0], title="Open loop: force and scaled acceleration")
    for lab, sys, style, col in open_loops:
        plot_db(ax, f_hz, freqresp(sys, w), lab, style=style, color=col)
    mark_band(ax, *band)
    legend_below(ax)
    ax = bode_axes(axs[1], title="S₀ on the complete model: the best design of each search")
    for lab, s0, col in best_loops:
        plot_db(ax, f_hz, s0, lab, style=0, color=col)
    mark_band(ax, *band)
    ax.set_ylim(-45, 20)
    ax.legend(loc="lower left")
    return fig


def run_up_figure(t, y_ol, y_cl, spectra, f_hz, S0, band):
    """Study 3: transmitted force and actuator force in time, their spectra, and the ratio
    of the spectra against ``|S0|``; four stacked panels.

    Parameters
    ----------
    t : ndarray
    y_ol, y_cl : ndarray
        Simulated outputs without and with control (column 0 the transmitted force, column 2
        the actuator force).
    spectra : dict
        ``f`` (Hz), ``open``, ``closed``, ``actuator``, ``disturbance`` amplitude spectra.
    """
    fig, axs = plt.subplots(4, 1, figsize=(7.0, 13.0))
    t_end, t_label = _time_shown(t, [y_ol[:, 0], y_cl[:, 0], y_cl[:, 2]])
    ax = axs[0]
    ax.plot(t, y_ol[:, 0], lw=0.5, color="k", label="no control")
    ax.plot(t, y_cl[:, 0], lw=0.5, color="tab:blue", label="with control")
    ax.set_xlabel(t_label)
    ax.set_ylabel("force (N)")
    ax.set_title("Run-up: total force transmitted to the subframe")
    ax.legend(loc="upper left")
    ax = axs[1]
    ax.plot(t, y_cl[:, 2], lw=0.5, color="tab:red", label="actuator force u")
    ax.plot(t, y_ol[:, 0], lw=0.5, color="k", alpha=0.4, label="transmitted force, no control")
    ax.set_xlabel(t_label)
    ax.set_ylabel("force (N)")
    ax.set_title("Actuator force")
    ax.legend(loc="upper left")
    for ax in axs[:2]:
        ax.set_xlim(t[0], t_end)
    fr = spectra["f"]
    sel = fr > 0
    Yo, Yc = spectra["open"], spectra["closed"]
    ax = bode_axes(axs[2], title="Spectra (whole record)", ylabel="|X(f)| (dB re 1 N s)")
    plot_db(ax, fr[sel], Yo[sel], "transmitted force, no control", style=0)
    plot_db(ax, fr[sel], Yc[sel], "transmitted force, with control", style=0, color="tab:blue")
    plot_db(ax, fr[sel], spectra["actuator"][sel], "actuator force", style=1, color="tab:red")
    mark_band(ax, *band)
    ax.set_xlim(5, 1000)
    ax.set_ylim(db(Yo[sel].max()) - 80, db(Yo[sel].max()) + 10)
    ax.legend(loc="lower right")
    ax = bode_axes(axs[3], title="Ratio of the spectra against |S₀|")
    d = spectra["disturbance"]
    exc = sel & (d > 1e-3 * d.max())  # where the run-up puts energy
    plot_db(ax, fr[exc], Yc[exc] / Yo[exc], r"$|Y_{\rm cl} / Y_{\rm ol}|$ (simulation)", style=0)
    plot_db(ax, f_hz, S0, r"$|S_0|$ (frequency response)", style=1, color="tab:blue")
    mark_band(ax, *band)
    ax.set_xlim(5, 1000)
    ax.set_ylim(-45, 15)
    ax.legend(loc="lower left")
    return fig


#: A signal below this fraction of the largest peak is not visible on a time panel.
QUIET = 1e-3


def _time_shown(t, signals):
    """Where the time panels end: a little after the last sample at which any of ``signals``
    exceeds :data:`QUIET` of their largest peak (the record's rest after the run-up, which the
    spectra need for the responses to die out, is otherwise a flat line); and the axis label,
    which says how much of the record is left out."""
    t = np.asarray(t)
    mag = np.max([np.abs(s) for s in signals], axis=0)
    loud = np.flatnonzero(mag > QUIET * mag.max()) if mag.max() > 0 else np.array([], int)
    if loud.size == 0:
        return t[-1], "time (s)"
    t_end = min(t[-1], t[0] + 1.05 * (t[loud[-1]] - t[0]))
    if t[-1] - t_end < 0.05 * (t[-1] - t[0]):
        return t[-1], "time (s)"
    return t_end, (
        f"time (s); the last {t[-1] - t_end:.3g} s of the record, below {100 * QUIET:g} % of the "
        "peak, not shown"
    )
