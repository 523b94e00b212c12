"""What one step of a notebook shows: lines of text and Markdown tables, in order, with the
data later steps need (the notebooks' report helpers return one per step)."""

import textwrap

__all__ = ["Section", "markdown_table", "condensed_table"]


class Section:
    """What one step of a notebook shows (text lines and Markdown tables, in order) and its data.

    ``section[name]`` reads the data a later step needs; :meth:`show` prints the text and
    displays the tables (as Markdown in a notebook, as plain text elsewhere).
    """

    def __init__(self, **data):
        self.items = []
        self.data = dict(data)

    def text(self, line, width=100):
        """Append a line of text, wrapped at ``width`` characters between words (a long
        printed line would otherwise be broken mid-word by the notebook's output area)."""
        wrapped = textwrap.fill(
            str(line), width, break_long_words=False, break_on_hyphens=False, subsequent_indent="  "
        )
        self.items.append(("text", wrapped))

    def table(self, header, rows, keep=None, summary=None):
        """Append a Markdown table with the column titles ``header`` and the row cells ``rows``.

        ``keep`` (row indices) shows only those rows, in table order, with the whole table
        folded below them under ``summary`` (what the rows shown are); all rows when ``keep``
        covers them."""
        rows = list(rows)
        keep = sorted(set(keep)) if keep is not None else None
        if keep is None or len(keep) >= len(rows):
            self.items.append(("markdown", markdown_table(header, rows)))
            return
        if not summary:
            raise ValueError("a table shown in part needs a summary of the rows it shows")
        shown = markdown_table(header, [rows[i] for i in keep])
        self.items.append(
            (
                "markdown",
                condensed_table(
                    shown,
                    markdown_table(header, rows),
                    f"{len(keep)} of {len(rows)} rows: {summary}",
                ),
            )
        )

    def markdown(self, text):
        """Append Markdown as it is (a table made elsewhere, a sentence with formatting)."""
        self.items.append(("markdown", str(text)))

    def __getitem__(self, name):
        return self.data[name]

    def __repr__(self):
        return "\n".join(s for _, s in self.items)

    def show(self):
        """Print the text and display the tables in order; returns None."""
        try:
            from IPython.display import Markdown, display
        except ImportError:  # outside IPython: plain text
            display, Markdown = print, str
        for kind, s in self.items:
            if kind == "text":
                print(s)
            else:
                display(Markdown(s))
        return None


def markdown_table(header, rows):
    """A Markdown table: ``header`` the column titles, ``rows`` sequences of cell strings."""
    header = list(header)
    for r in rows:
        if len(r) != len(header):
            raise ValueError(f"a table row has {len(r)} cells for {len(header)} columns: {r!r}")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def condensed_table(shown, full, summary):
    """Markdown for a long table: the rows a reader needs (``shown``, a Markdown table), and
    the whole table ``full`` folded below it under ``summary`` (an HTML ``details`` element,
    which JupyterLab and the HTML pages open on a click)."""
    return (
        f"{shown}\n\n<details><summary>{summary}; the whole table</summary>\n\n{full}\n\n</details>"
    )
