"""Reproduced numbers side by side with the paper's: the per-notebook values JSON and the comparison table.

Each notebook collects its key numbers in a :class:`ValueBook` and saves them as
``values/NN_name.json`` (``{key: {"paper", "reproduced", "unit", "source", "note"}}``).
:func:`comparison_rows` gathers every notebook's values into one table, written by the
runner as ``comparison.csv`` and ``summary.md``.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["ValueBook", "rel_diff", "comparison_rows", "write_comparison", "markdown_table"]


def _plain(x):
    """Convert numpy scalars/arrays to JSON-ready Python values; refuse NaN silently turning into text."""
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x)
    if isinstance(x, np.ndarray):
        return [_plain(v) for v in x.tolist()]
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (int, str)) or x is None:
        return x
    if isinstance(x, complex):
        raise ValueError("complex values cannot be stored; store real and imaginary parts")
    raise ValueError(f"cannot store a value of type {type(x).__name__}")


def rel_diff(paper, reproduced):
    """``(reproduced - paper) / |paper|`` for two numbers, else ``None``."""
    if isinstance(paper, bool) or isinstance(reproduced, bool):
        return None
    if not isinstance(paper, (int, float)) or not isinstance(reproduced, (int, float)):
        return None
    if paper == 0 or not math.isfinite(paper) or not math.isfinite(reproduced):
        return None
    return (reproduced - paper) / abs(paper)


class ValueBook:
    """The reproduced numbers of one notebook.

    Parameters
    ----------
    notebook : str
        The notebook's stem, e.g. ``"02_truncation_pitfalls"``.
    compare : bool
        False when the notebook runs on a model other than the paper's (a user's model
        file): every ``paper=`` number is then dropped, so that the comparison table does
        not set a number of the paper's engine beside one of another structure.
    """

    def __init__(self, notebook, compare=True):
        self.notebook = notebook
        self.compare = bool(compare)
        self.values = {}

    def add(self, key, reproduced, paper=None, unit="", source="", note=""):
        """Record ``key``; ``paper`` is the paper's number (or ``None`` if it prints none).

        Returns ``reproduced`` so that the call can sit inside an expression.
        """
        if key in self.values:
            raise ValueError(f"value {key!r} recorded twice")
        if not self.compare:
            paper = None
        self.values[key] = {"paper": _plain(paper), "reproduced": _plain(reproduced),
                            "unit": unit, "source": source, "note": note}
        return reproduced

    def save(self, values_dir):
        """Write ``values_dir / f"{notebook}.json"`` and return its path."""
        path = Path(values_dir) / f"{self.notebook}.json"
        path.write_text(json.dumps(self.values, indent=1, allow_nan=True) + "\n")
        return path

    def rows(self):
        """The book as comparison rows (dicts with the ``comparison.csv`` columns)."""
        return [_row(self.notebook, k, v) for k, v in self.values.items()]

    def table(self):
        """A Markdown side-by-side table for display in the notebook."""
        return markdown_table(self.rows(), with_notebook=False)

    def _repr_markdown_(self):
        return self.table()


def _row(notebook, key, v):
    return {"notebook": notebook, "key": key, "paper": v["paper"], "reproduced": v["reproduced"],
            "rel_diff": rel_diff(v["paper"], v["reproduced"]), "unit": v["unit"],
            "source": v["source"], "note": v.get("note", "")}


def comparison_rows(values_dir):
    """Rows for every ``*.json`` in ``values_dir``, notebooks in name order."""
    rows = []
    for path in sorted(Path(values_dir).glob("*.json")):
        for k, v in json.loads(path.read_text()).items():
            rows.append(_row(path.stem, k, v))
    return rows


def _fmt(x):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.4g}"
    if isinstance(x, list):
        inner = ", ".join(_fmt(v) for v in x[:8])
        return f"[{inner}{', ...' if len(x) > 8 else ''}]"
    return str(x)


def markdown_table(rows, with_notebook=True):
    """Format comparison rows as a Markdown table (paper, reproduced, difference)."""
    head = (["notebook"] if with_notebook else []) + ["key", "paper", "reproduced", "diff", "unit",
                                                      "source", "note"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        d = "-" if r["rel_diff"] is None else f"{100 * r['rel_diff']:+.1f} %"
        cells = ([r["notebook"]] if with_notebook else []) + [
            f"`{r['key']}`", _fmt(r["paper"]), _fmt(r["reproduced"]), d, r["unit"], r["source"],
            r.get("note", "")]
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def write_comparison(values_dir, out_dir):
    """Write ``comparison.csv`` and ``summary.md`` into ``out_dir``; return the rows."""
    rows = comparison_rows(values_dir)
    out_dir = Path(out_dir)
    cols = ["notebook", "key", "paper", "reproduced", "rel_diff", "unit", "source"]
    with open(out_dir / "comparison.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        wr.writeheader()
        for r in rows:
            wr.writerow({c: (json.dumps(r[c]) if isinstance(r[c], list) else r[c]) for c in cols})
    (out_dir / "summary.md").write_text(
        "# Reproduced values side by side with the paper\n\n" + markdown_table(rows))
    return rows
