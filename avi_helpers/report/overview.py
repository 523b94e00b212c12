"""The overview notebook (``00_overview``): where each part of the paper is reproduced, every
figure of the paper beside ours, the verdicts by status, the headline numbers and what to try.

Everything here is read from a finished run's output folder (``values/*.json`` and
``figures/``) and from ``data/`` (the paper's figure captions, ``paper_figures.json``; the
headline's keys, ``headline.json``): nothing is computed again and no number is written
down by hand. A run that lacks a notebook's values says so instead of showing stale or
invented numbers.
"""

import base64
import collections
import html
import io
import json
import re
from pathlib import Path

from avi_helpers.paths import DATA_DIR
from avi_helpers.report.comparison_table import load_values
from avi_helpers.report.values import VERDICT_STATUSES

__all__ = [
    "RunResults",
    "read_run",
    "find_run",
    "paper_figures",
    "key_figure",
    "figure_rows",
    "figure_table_html",
    "figure_links_prefix",
    "page_dir",
    "verdict_counts_markdown",
    "headline_markdown",
    "sections_markdown",
    "WHAT_TO_TRY",
    "what_to_try_markdown",
    "overview_html",
]

#: The notebooks of the story, in order, with the paper's sections each covers.
SECTIONS = (
    ("01_modal_theory", "Sec. 3.1-3.3, App. A", "modal theory of the open loop"),
    ("02_truncation_pitfalls", "Sec. 3.3", "modal against balanced truncation, eq. (27)"),
    ("03_engine_model", "Sec. 2, 3.4, App. A, Table 1", "the engine model and its modes"),
    ("04_controller_design", "Sec. 4, 4.1", "mixed-sensitivity design to (40)"),
    ("05_robustness", "Sec. 4.2", "robustness to the neglected flexibility"),
)

#: What a reader can change, how, and what to look at. Each notebook ends with its own list.
WHAT_TO_TRY = (
    (
        "Eq. (27) as printed",
        'notebook 02 with `m2 = 10` (`make reproduce ARGS="-n 02 -p m2 10"`)',
        "the HSV table: both modes move to 1 rad/s and the HSVs (16.8, 16.6, 4.4, 4.0) no "
        "longer match eq. (30); the reading m2 = 1 is the one that makes them agree",
    ),
    (
        "Fewer subframe modes",
        "notebook 03 with `n_flex = 12`",
        "Fig. 4 and the convergence check: how much the force and the acceleration outputs "
        "move when half the flexible modes are left out",
    ),
    (
        "More or less damping",
        "notebook 03 with other `damping_factors`",
        "the damping study: which dominant modes of eq. (37) stay",
    ),
    (
        "The weight V",
        "notebook 04 with another `v_zeta_factor`",
        "the low-frequency poles and zeros (fig_s11) and the cancellation distances: how close "
        "the full controller's zeros come to the lowest poles",
    ),
    (
        "A wider parameter spread",
        "notebook 05 with `mc_spread = 0.3`",
        "the Monte Carlo table: the share of plants that still meet (40)",
    ),
    (
        "Your own structure",
        "notebooks 03-05 with `model_path` set to a model file",
        "the same analysis, design and robustness checks on your model; the engine-only "
        "parts say that they are skipped, and no paper number is set beside yours",
    ),
)


class RunResults:
    """What a run's output folder holds: ``values`` (notebook -> its values file, as
    :func:`~avi_helpers.report.comparison_table.load_values` reads it), ``figures`` (file names of the
    PNGs), ``root`` and ``missing`` (story notebooks with no values file)."""

    def __init__(self, root, values, figures):
        self.root = Path(root)
        self.values = values
        self.figures = figures
        self.missing = [nb for nb, _, _ in SECTIONS if nb not in values]

    def describe(self):
        done = len(SECTIONS) - len(self.missing)
        s = f"{self.root}: {done} of {len(SECTIONS)} notebooks' results, {len(self.figures)} figures"
        if self.missing:
            s += f"; missing: {', '.join(self.missing)} (run `make reproduce` first)"
        return s


def read_run(root):
    """The results of the run written under ``root`` (the notebooks' ``output_dir``)."""
    root = Path(root)
    values = {}
    for p in sorted((root / "values").glob("[0-9][0-9]_*.json")):
        if p.stem.startswith("00_"):
            continue
        values[p.stem] = load_values(p)
    figs = sorted(p.name for p in (root / "figures").glob("fig*.png"))
    return RunResults(root, values, figs)


def find_run(output_dir="results"):
    """The run the overview reads: ``output_dir``'s results (:func:`read_run`); in JupyterLab,
    where ``results`` means ``results/lab``, the headless run's ``results/`` when the
    notebooks have not been run in Lab yet (the description says which folder it is)."""
    from avi_helpers.paths import RESULTS_DIR, output_dirs

    run = read_run(output_dirs(output_dir)[0])
    if not run.values and Path(output_dir) == Path("results") and run.root != RESULTS_DIR:
        headless = read_run(RESULTS_DIR)
        if headless.values:
            return headless
    return run


#: The figure that shows the finding: the flexibility's change of each output relative to its
#: own size (notebook 03), else our Fig. 4 (the absolute differences).
KEY_FIGURES = ("fig_s16_flex_relative_change", "fig04_flex_minus_rigid")


def key_figure(run):
    """The figure of the finding (flexibility moves the acceleration output far more than the
    force, relative to each output's size: :data:`KEY_FIGURES`), or None when the run has not
    drawn it."""
    for stem in KEY_FIGURES:
        if f"{stem}.png" in run.figures:
            return run.root / "figures" / f"{stem}.png"
    return None


def paper_figures():
    """The paper's figures: ``[{number, caption, section, notebook}]`` from ``data/``."""
    return json.loads((DATA_DIR / "paper_figures.json").read_text())["figures"]


def _paper_number(name):
    m = re.match(r"fig(\d\d)(?:[a-z])?_", name)
    return int(m.group(1)) if m and not name.startswith("fig_s") else None


def figure_rows(run):
    """``[(paper figure or None, its caption, notebook, [our figure files])]``: each paper
    figure with the files of ours that show it (``figNN_*``, ``figNNa_*``, ...), then every
    figure of ours that has no counterpart in the paper (``fig_sNN_*`` and the rest)."""
    rows, used = [], set()
    for f in paper_figures():
        ours = [n for n in run.figures if _paper_number(n) == f["number"]]
        used.update(ours)
        rows.append((f["number"], f["caption"], f["notebook"], ours))
    extra = [n for n in run.figures if n not in used]
    for n in extra:
        rows.append((None, "", "", [n]))
    return rows


#: Width (px) at which a thumbnail shows; it is drawn at twice that for sharp high-DPI screens.
THUMB_PX = 440


def _thumbnail(path, width_px=THUMB_PX):
    """A reduced PNG of the figure at ``path`` as a data URI (the overview stands alone: it
    shows in JupyterLab and in ``results/html/index.html`` alike), resampled with
    antialiasing at twice ``width_px`` so that its labels stay legible at that width."""
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    img = mpimg.imread(path)
    h, w = img.shape[:2]
    px = min(w, 2 * width_px)
    fig = plt.figure(figsize=(px / 100, px * h / w / 100), dpi=100, layout="none")
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(img, interpolation="antialiased", interpolation_stage="rgba")
    ax.set_axis_off()
    buf = io.BytesIO()
    with plt.rc_context({"savefig.bbox": "standard"}):  # the size asked for, whatever the style
        fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _figure_link(run, name, prefix, thumbnails):
    link = html.escape(prefix + name)
    img = (
        f'<img src="{_thumbnail(run.root / "figures" / name)}" width="{THUMB_PX}" alt="{name}">'
        if thumbnails
        else ""
    )
    return f'<a href="{link}">{img}<br><code>{html.escape(name)}</code></a>'


def figure_links_prefix(run, page_dir):
    """The relative path from a page in ``page_dir`` to the run's figures (with a trailing
    slash), so that a link opens the figure from the notebook in JupyterLab and from the HTML
    page alike."""
    import os

    rel = os.path.relpath(run.root / "figures", Path(page_dir).resolve())
    return Path(rel).as_posix().rstrip("/") + "/"


def page_dir(run):
    """Where the overview notebook is read: its own folder in a frontend a person works in
    (JupyterLab), else the run's executed copies (``notebooks/`` of the output folder, whose
    HTML pages in ``html/`` lie at the same depth), so that relative links open the figures
    in both."""
    from avi_helpers.progress import frontend_is_interactive

    return Path.cwd() if frontend_is_interactive() else run.root / "notebooks"


def figure_table_html(run, page_dir=".", thumbnails=True, per_row=2):
    """Every figure of the run, each linking to the full figure (relative to a page in
    ``page_dir``): a table of the paper's figures, each caption (the paper's) beside ours of
    the same content, then a gallery of our figures that have no counterpart in the paper,
    ``per_row`` to a row."""
    prefix = figure_links_prefix(run, page_dir)
    out = [
        "<table><tr><th>paper</th><th>caption (the paper's)</th><th>notebook</th><th>ours</th></tr>"
    ]
    extra = []
    for num, cap, nb, files in figure_rows(run):
        if num is None:
            extra += files
            continue
        cells = [_figure_link(run, n, prefix, thumbnails) for n in files]
        ours = "<br>".join(cells) if cells else "<i>not drawn by this project</i>"
        out.append(
            f"<tr><td>Fig. {num}</td><td>{html.escape(cap)}</td><td>{html.escape(nb)}</td>"
            f"<td>{ours}</td></tr>"
        )
    out.append("</table>")
    if extra:
        out.append(
            f"<p>{len(extra)} figures of ours with no counterpart in the paper (names "
            "<code>fig_sNN_*</code>):</p><table>"
        )
        for i in range(0, len(extra), per_row):
            cells = [
                f"<td>{_figure_link(run, n, prefix, thumbnails)}</td>"
                for n in extra[i : i + per_row]
            ]
            out.append("<tr>" + "".join(cells) + "</tr>")
        out.append("</table>")
    return "\n".join(out)


def verdict_counts_markdown(run):
    """A table of the verdicts on the paper by notebook and status, from the values files."""
    counts = {nb: collections.Counter() for nb in run.values}
    for nb, data in run.values.items():
        for v in data.get("verdicts", {}).values():
            counts[nb][v["status"]] += 1
    used = [s for s in VERDICT_STATUSES if any(c[s] for c in counts.values())]
    head = "| notebook | " + " | ".join(used) + " | all |"
    rows = [head, "|---" * (len(used) + 2) + "|"]
    total = collections.Counter()
    for nb, c in counts.items():
        total.update(c)
        rows.append(f"| {nb} | " + " | ".join(str(c[s]) for s in used) + f" | {sum(c.values())} |")
    rows.append(
        "| **all** | " + " | ".join(str(total[s]) for s in used) + f" | {sum(total.values())} |"
    )
    return "\n".join(rows)


def _fmt(x):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        return f"{x:.4g}"
    if isinstance(x, list):
        return ", ".join(_fmt(v) for v in x)
    return str(x)


def headline_markdown(run):
    """The headline table: the values that ``data/headline.json`` names, with the paper's
    number and ours read from the values files (a run away from the paper's configuration has
    no paper number there, and the row says so)."""
    spec = json.loads((DATA_DIR / "headline.json").read_text())["rows"]
    rows = ["| quantity | paper | ours | unit | notebook, key |", "|---|---|---|---|---|"]
    for r in spec:
        data = run.values.get(r["notebook"])
        v = (data or {}).get("values", {}).get(r["key"])
        if v is None:
            ours, paper, unit = "(not in this run)", "-", ""
        else:
            ours, paper, unit = _fmt(v.get("reproduced")), _fmt(v.get("paper")), v.get("unit") or ""
        label = r["label"].replace("|", "\\|")
        rows.append(f"| {label} | {paper} | {ours} | {unit} | {r['notebook']}, `{r['key']}` |")
    return "\n".join(rows)


def sections_markdown():
    """Which notebook reproduces which sections of the paper."""
    rows = ["| notebook | paper | topic |", "|---|---|---|"]
    rows += [f"| `{nb}` | {sec} | {topic} |" for nb, sec, topic in SECTIONS]
    return "\n".join(rows)


def what_to_try_markdown(items=WHAT_TO_TRY):
    """The changes worth trying, as a Markdown list."""
    return "\n".join(f"- **{a}**: {how}. Look at {effect}." for a, how, effect in items)


def overview_html(run, path):
    """Write the overview as a standalone page (``results/html/index.html``): the sections,
    links to each notebook's report, the figures beside the paper's captions, the verdict
    counts and the headline table."""
    import markdown2

    def md(text):
        return markdown2.markdown(text, extras=["tables"])

    links = "".join(
        f'<li><a href="{nb}.html">{nb}</a> (<a href="{nb}_report.html">report, code hidden</a>)'
        f" - {html.escape(sec)}: {html.escape(topic)}</li>"
        for nb, sec, topic in SECTIONS
    )
    body = (
        "<h1>avi-repro: overview of a run</h1>"
        f"<p>{html.escape(run.describe())}</p>"
        f"<h2>The notebooks</h2><ul>{links}</ul>"
        f"<h2>Verdicts on the paper</h2>{md(verdict_counts_markdown(run))}"
        f"<h2>Headline: paper against reproduction</h2>{md(headline_markdown(run))}"
        "<h2>Every figure of the paper beside ours</h2>"
        f"{figure_table_html(run, page_dir=Path(path).parent)}"
        f"<h2>What to try</h2>{md(what_to_try_markdown())}"
    )
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px;"
        "vertical-align:top}"
    )
    page = (
        '<!DOCTYPE html><html><head><meta charset="utf-8"><title>avi-repro overview</title>'
        f"<style>{style}</style></head><body>{body}</body></html>"
    )
    Path(path).write_text(page)
    return Path(path)
