"""One figure style for every notebook: Bode magnitudes in dB against frequency in Hz on log axes.

Figures are saved through :func:`save_figure` with names tied to the paper's figure
numbers (``fig05_modal_vs_balanced.png``).
"""

from pathlib import Path

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["use_style", "db", "freq_grid", "bode_axes", "plot_db", "mark_band", "save_figure",
           "LINESTYLES"]

#: The paper's line styles in caption order: solid, dashed, dash-dotted, dotted.
LINESTYLES = ["-", "--", "-.", ":"]


def use_style():
    """Apply the project's matplotlib style (call once in each notebook's setup cell)."""
    mpl.rcParams.update({
        "figure.figsize": (7.0, 4.0), "figure.dpi": 100, "savefig.dpi": 150,
        "axes.grid": True, "grid.alpha": 0.35, "axes.grid.which": "both",
        "axes.prop_cycle": mpl.cycler(color=["k", "tab:blue", "tab:red", "tab:green"]),
        "lines.linewidth": 1.3, "font.size": 10, "legend.fontsize": 9,
        "legend.framealpha": 0.9, "savefig.bbox": "tight", "figure.constrained_layout.use": True,
    })


def db(x):
    """``20 log10 |x|`` (``-inf`` for exact zeros)."""
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.abs(x))


def freq_grid(f_min=1.0, f_max=2e3, n=4000, refine=None, refine_width=0.05, refine_n=200):
    """A log-spaced frequency grid in Hz, optionally refined around resonance frequencies.

    Parameters
    ----------
    f_min, f_max : float
        Band in Hz.
    n : int
        Number of log-spaced points.
    refine : array_like, optional
        Frequencies (Hz) around which ``refine_n`` extra points are placed within
        ``+/- refine_width`` relative, so that lightly damped peaks are resolved.

    Returns
    -------
    f : ndarray
        Sorted unique frequencies in Hz.
    """
    if not (0 < f_min < f_max):
        raise ValueError(f"need 0 < f_min < f_max, got {f_min}, {f_max}")
    f = [np.geomspace(f_min, f_max, int(n))]
    for fr in np.atleast_1d(refine if refine is not None else []):
        if f_min <= fr <= f_max:
            f.append(np.linspace(fr * (1 - refine_width), fr * (1 + refine_width), refine_n))
    f = np.unique(np.concatenate(f))
    return f[(f >= f_min) & (f <= f_max)]


def bode_axes(ax=None, title=None, ylabel="Magnitude (dB)"):
    """A log-frequency axis labelled in Hz with a dB magnitude label."""
    if ax is None:
        _, ax = plt.subplots()
    ax.set_xscale("log")
    ax.set_xlabel("Frequency (Hz)")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    return ax


def plot_db(ax, f_hz, h, label=None, style=0, **kw):
    """Plot ``20 log10 |h|`` against ``f_hz``; ``style`` indexes :data:`LINESTYLES`."""
    ls = LINESTYLES[style] if isinstance(style, int) else style
    return ax.plot(f_hz, db(h), ls, label=label, **kw)


def mark_band(ax, f_lo, f_hi, **kw):
    """Draw the two vertical lines of a frequency band (e.g. the 30-200 Hz regulation band)."""
    kw = {"color": "0.4", "lw": 0.9, "ls": ":"} | kw
    for f in (f_lo, f_hi):
        ax.axvline(f, **kw)


def save_figure(fig, figures_dir, name):
    """Save ``fig`` as ``figures_dir/name.png`` (``name`` like ``"fig05_modal_vs_balanced"``)."""
    if not name.startswith("fig") or Path(name).suffix:
        raise ValueError(f"figure names look like 'figNN_what' without extension, got {name!r}")
    path = Path(figures_dir) / f"{name}.png"
    fig.savefig(path)
    return path
