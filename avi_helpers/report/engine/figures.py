"""The figures of the engine notebook (Figs. 2-4 and 7-10, and the fit to Table 1), one
function per figure, each returning the figure (save it with
:func:`~avi_helpers.report.plotting.save_figure`).

Bode magnitudes are in dB against frequency in Hz on log axes, as in the paper. Legends sit
below the axes, outside the data, when curves span the whole band, and in a corner the data
leave empty otherwise; two-panel figures are stacked at a single panel's width, so that
their text shows as large as a single panel's.
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FuncFormatter

from avi_helpers.report.plotting import bode_axes, mark_band, plot_db
from avi_helpers.subjects.engine.bushings import progressive_force, progressive_tangent

__all__ = [
    "GROUP_COLORS",
    "legend_below",
    "mount_static_curves",
    "table1_fit",
    "open_loop",
    "flex_minus_rigid",
    "flex_relative_change",
    "dominant_modes",
    "modal_vs_balanced",
    "subframe_rb_directions",
    "poles_zeros",
]

#: One distinct colour per Table 1 group (colour-blind-safe, from Okabe and Ito's palette).
GROUP_COLORS = ["#000000", "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9"]


def legend_below(ax, ncol=None, **kw):
    """A legend centred below ``ax``, outside the data (``ncol`` defaults to the entries, up to 3)."""
    n = len(ax.get_legend_handles_labels()[0])
    kw = {
        "loc": "upper center",
        "bbox_to_anchor": (0.5, -0.16),
        "ncol": ncol or min(max(n, 1), 3),
        "frameon": False,
    } | kw
    return ax.legend(**kw)


def mount_static_curves(bushing, deflections, name="RHS", span=0.015):
    """Fig. 2: a progressive mount's static curves ``F = k0 d (1 + (d/dc)^2)`` in x, y, z, with
    the static point of each direction and the tangent there.

    Parameters
    ----------
    bushing : Bushing
        The mount (its ``k0`` and ``dc`` per direction).
    deflections : array_like
        Its static deflections (m), at least x, y, z.
    """
    fig, ax = plt.subplots()
    d = np.linspace(-span, span, 301)
    for i, (lab, ls) in enumerate(zip("xyz", ["-", "--", "-."])):
        ax.plot(
            1e3 * d,
            progressive_force(d, bushing.k0[i], bushing.dc[i]) / 1e3,
            ls,
            label=f"{lab}-direction",
        )
    for i in range(3):
        d0 = deflections[i]
        f0 = progressive_force(d0, bushing.k0[i], bushing.dc[i])
        kt = progressive_tangent(d0, bushing.k0[i], bushing.dc[i])
        dd = np.linspace(d0 - 0.004, d0 + 0.004, 3)
        ax.plot(
            1e3 * dd,
            (f0 + kt * (dd - d0)) / 1e3,
            ":",
            color="0.4",
            lw=1,
            label="tangent" if i == 0 else None,
        )
        ax.plot(
            1e3 * d0,
            f0 / 1e3,
            "o",
            color="0.2",
            ms=4,
            label="static equilibrium" if i == 0 else None,
        )
    ax.set_xlabel("Deflection (mm)")
    ax.set_ylabel("Static force (kN)")
    ax.set_title(f"Fig. 2 (ours): {name} mount static curves")
    ax.legend(loc="upper left")  # the curves rise from lower left to upper right
    return fig


def table1_fit(paper, ev, ev0, sub, groups):
    """Our frequency and damping of every Table 1 entry against Table 1's, nominal start (x) and
    fitted (o), one colour per group; frequency above, damping below.

    ``ev``, ``ev0`` are the fit's evaluations (fitted, nominal), ``sub`` each row's group and
    ``groups`` the groups in legend order.
    """
    if len(groups) > len(GROUP_COLORS):
        raise ValueError(f"{len(groups)} groups for {len(GROUP_COLORS)} distinct colours")
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.0, 8.0))
    tf = np.array([p["f0_hz"] if p["im_hz"] else abs(p["re_hz"]) for p in paper])
    tz = np.array([p["damping_pct"] if p["im_hz"] else np.nan for p in paper])
    fl = np.array([2, 2e4])
    ax1.loglog(fl, fl, "k-", lw=0.8)
    ax1.fill_between(fl, 0.95 * fl, 1.05 * fl, color="0.85", label="±5 %")
    has_z = ~np.isnan(tz)
    zs = np.concatenate([tz[has_z], (tz + ev0.dzeta_pts)[has_z], (tz + ev.dzeta_pts)[has_z]])
    zs = zs[np.isfinite(zs) & (zs > 0)]  # every damping drawn (x and y), so that none is cut off
    z_lo, z_hi = (zs.min() / 1.25, zs.max() * 1.25) if zs.size else (0.8, 120.0)
    zl = np.geomspace(z_lo, z_hi, 60)
    ax2.plot(zl, zl, "k-", lw=0.8)
    ax2.fill_between(zl, np.maximum(zl - 1, 0.5), zl + 1, color="0.85", label="±1 point")
    for g, c in zip(groups, GROUP_COLORS):
        s_ = [i for i, x in enumerate(sub) if x == g]
        ax1.plot(tf[s_], tf[s_] * (1 + ev0.rel_err[s_]), "x", color=c, ms=5, alpha=0.6)
        ax1.plot(tf[s_], tf[s_] * (1 + ev.rel_err[s_]), "o", color=c, ms=5, label=g)
        s_ = [i for i in s_ if not np.isnan(tz[i])]
        ax2.plot(tz[s_], tz[s_] + ev0.dzeta_pts[s_], "x", color=c, ms=5, alpha=0.6)
        ax2.plot(tz[s_], tz[s_] + ev.dzeta_pts[s_], "o", color=c, ms=5, label=g if s_ else None)
    ax1.set_xlabel("Table 1 natural frequency (Hz)")
    ax1.set_ylabel("ours (Hz)")
    ax1.set_title("Frequency per mode (x: nominal start, o: fitted)")
    ax1.legend(loc="upper left", title="Table 1 group")  # above the diagonal: empty
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlim(z_lo, z_hi)
    ax2.set_ylim(z_lo, z_hi)
    ax2.set_xlabel("Table 1 damping (%)")
    ax2.set_ylabel("ours (%)")
    n_off = int(np.sum(has_z)) * 2 - int(
        np.sum((tz + ev0.dzeta_pts)[has_z] > 0) + np.sum((tz + ev.dzeta_pts)[has_z] > 0)
    )  # a damping of ours at or below zero has no place on a log axis: said in the title
    ax2.set_title(
        "Damping per mode (x: nominal start, o: fitted)"
        + (f"; {n_off} at or below 0 % not drawn" if n_off else "")
    )
    ax2.legend(loc="upper left", title="Table 1 group")
    return fig


def open_loop(f, H1, H2, tag="engine", subframe=True):
    """Fig. 3: actuator force to total transmitted force ``H_1`` (solid) and to acceleration
    ``H_2`` (dashed)."""
    fig, ax = plt.subplots()
    bode_axes(
        ax,
        f"Fig. 3 ({tag}): actuator force to total force and to acceleration",
        ylabel="Magnitude (dB re 1 N/N and re 1 m/s²/N)",
    )
    plot_db(ax, f, H1, "total transmitted force $H_1$ (N/N)", 0)
    plot_db(ax, f, H2, ("subframe " if subframe else "") + "acceleration $H_2$ (m/s²/N)", 1)
    legend_below(ax)
    return fig


def flex_minus_rigid(f, dH1, dH2):
    """Fig. 4: ``|H_flex - H_rigid|`` for the force (solid) and the acceleration (dashed)."""
    fig, ax = plt.subplots()
    bode_axes(
        ax,
        r"Fig. 4 (ours): $|H_{\rm flex} - H_{\rm rigid}|$",
        ylabel="Magnitude (dB re 1 N/N and re 1 m/s²/N)",
    )
    plot_db(ax, f, dH1, "force (N/N)", 0)
    plot_db(ax, f, dH2, "acceleration (m/s²/N)", 1)
    legend_below(ax)
    return fig


def flex_relative_change(f, H1f, H1r, H2f, H2r, band):
    """The finding of Figs. 3-4 on one scale: how much the subframe's flexibility changes each
    output relative to its own size, ``100 |H_flex - H_rigid| / |H_flex|`` (%), for the force
    (solid) and the acceleration (dashed); the band of the comparison is marked. The paper's
    Fig. 4 shows the absolute differences, in the two outputs' own units (N/N and m/s^2/N),
    which one axis cannot compare."""
    fig, ax = plt.subplots()
    rel_f = 100 * np.abs(np.asarray(H1f) - H1r) / np.abs(H1f)
    rel_a = 100 * np.abs(np.asarray(H2f) - H2r) / np.abs(H2f)
    ax.loglog(f, rel_f, "-", color="k", label="total transmitted force")
    ax.loglog(f, rel_a, "--", color="tab:blue", label="subframe acceleration")
    ax.axhline(100.0, color="0.5", lw=0.8, ls=":")
    mark_band(ax, *band)
    ax.set_xlabel("Frequency (Hz)")
    ax.set_ylabel("100 |H_flex − H_rigid| / |H_flex| (%)")
    ax.set_title("Flexible vs rigid subframe: the change relative to each output")
    legend_below(ax)
    return fig


def dominant_modes(f, H1D, HS1, HS2, tag="engine"):
    """Fig. 7: ``|H_1D^ss|``, ``|1 + H_Sigma1|`` and the neglected part ``|H_Sigma2|``."""
    fig, ax = plt.subplots()
    bode_axes(ax, f"Fig. 7 ({tag}): the dominant modes and the rest")
    plot_db(ax, f, H1D, r"$|H_{1D}^{ss}|$", 0)
    plot_db(ax, f, 1 + HS1, r"$|1 + H_{\Sigma 1}|$", 1)
    plot_db(ax, f, HS2, r"$|H_{\Sigma 2}|$", 2)
    legend_below(ax)
    return fig


def modal_vs_balanced(f, H1D, HS1, GD, n_states, tag="engine", n_balanced=None):
    """Fig. 8: ``|H_1D|``, the modal truncation ``|H_Sigma1|`` and the balanced ``|G_D|``
    (``n_balanced`` states, when that differs from the modal truncation's ``n_states``)."""
    fig, ax = plt.subplots()
    states = (
        f"{n_states} states"
        if n_balanced in (None, n_states)
        else f"{n_states} states (balanced: {n_balanced})"
    )
    bode_axes(ax, f"Fig. 8 ({tag}): modal against balanced truncation, {states}")
    plot_db(ax, f, H1D, r"$|H_{1D}|$", 0)
    plot_db(ax, f, HS1, r"$|H_{\Sigma 1}|$ (modal)", 1)
    plot_db(ax, f, GD, r"$|G_D|$ (balanced)", 2)
    legend_below(ax)
    return fig


def subframe_rb_directions(f, T, modes, labels, f_range=(20.0, 400.0)):
    """Fig. 9: the modal contributions ``|h_r^ss|`` of ``modes`` (rows of ``T``) over ``f_range``."""
    fig, ax = plt.subplots()
    bode_axes(ax, "Fig. 9 (ours): the partners of Table 1's modes 10-12")
    f = np.asarray(f)
    sel = (f >= f_range[0]) & (f <= f_range[1])
    for j, (r, lab) in enumerate(zip(modes, labels)):
        plot_db(ax, f[sel], T[r][sel], lab, j)
    ax.set_xlim(*f_range)
    ax.xaxis.set_major_formatter(
        FuncFormatter(lambda x, _: f"{x:g}")
    )  # plain Hz on a short log axis
    ax.xaxis.set_minor_formatter(
        FuncFormatter(lambda x, _: f"{x:g}" if f"{x:g}"[0] in "25" else "")
    )
    legend_below(ax, ncol=1)
    return fig


def poles_zeros(poles, zeros_force, zeros_accel, band=(200.0, 1000.0), tag="engine"):
    """Fig. 10: the poles with damped frequency in ``band`` (Hz) and the zeros of the force and
    acceleration transfer functions in the same range of Im, in Hz."""
    fig, ax = plt.subplots(figsize=(7, 5))
    for z, m, c, lab in (
        (poles, "x", "k", "poles"),
        (zeros_force, "o", "tab:blue", "zeros, force"),
        (zeros_accel, "s", "tab:red", "zeros, acceleration"),
    ):
        z = np.asarray(z)
        kw = {} if m == "x" else {"mfc": "none"}
        ax.plot(
            z.real / (2 * np.pi), z.imag / (2 * np.pi), m, color=c, label=f"{lab} ({z.size})", **kw
        )
    ax.set_xlabel(r"Re$\,/\,2\pi$ (Hz)")
    ax.set_ylabel(r"Im$\,/\,2\pi$ (Hz)")
    ax.set_title(f"Fig. 10 ({tag}): poles and zeros with Im/2π in {band[0]:.0f}-{band[1]:.0f} Hz")
    legend_below(ax, ncol=3)
    return fig
