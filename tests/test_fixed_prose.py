"""The fixed prose of notebooks 04 and 05 states no result of ours.

A markdown cell is the same in every configuration; a number it states that one of our
computations produces can only be right in the configuration it was written for (with
``m2 = 10``, another specification or a model file it contradicts the notebook's own values).
Results are said by sentences generated from the values. This test reads every number of
every markdown cell and accepts it only when it is not a result: a reference (equation,
section, figure, table, notebook, study), a number the paper prints (``data/paper_numbers.json``),
a number of the specification (``data/design_spec.json``) or of the margins asked for, a
default of the notebook's parameters cell, a small integer of an enumeration or formula, or one of the few constants
listed below with the fact that fixes them. Numbers in code spans are parameter settings.
"""

import ast
import inspect
import json
import re
from pathlib import Path

import pytest

from avi_helpers import structured

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ["04_controller_design", "05_robustness"]

#: Numbers fixed by a fact, not by a computation of ours.
CONSTANTS = {
    0.83: "the balanced disk margin that guarantees 45 degrees: 2 tan(22.5 deg) = 0.828",
    100.0: "the factor of a percentage (100 |Delta|, 100 / |T|)",
    2000.0: "the evaluation grid's upper end (2 kHz)",
    2.0: "a second order, a square",
}

REFERENCE = re.compile(
    r"(?:eqs?\.|Eqs?\.|Secs?\.|Figs?\.|Tables?|[Nn]otebooks?|App\.|Remarks?|[Ss]tud(?:y|ies)|"
    r"Appendix)\s*\(?\d+(?:\.\d+)*[a-z]?\)?(?:\s*(?:,|–|-|and|to|or)\s*\(?\d+(?:\.\d+)*[a-z]?\)?)*"
)
EQ_NUMBER = re.compile(r"\(\d{2}\)")  # (40), (43)-(47): equation numbers
NUMBER = re.compile(r"(?<![\w.^_{])(\d+(?:\.\d+)?)(?![\w.]*\})")


def _leaves(tree):
    if isinstance(tree, dict):
        for v in tree.values():
            yield from _leaves(v)
    elif isinstance(tree, list):
        for v in tree:
            yield from _leaves(v)
    elif isinstance(tree, (int, float)) and not isinstance(tree, bool):
        yield float(tree)


def _scaled(xs):
    """Each number as printed in prose: itself, in kHz, in percent, in dB of a ratio."""
    out = set()
    for x in xs:
        out |= {x, x / 1e3, 100 * x, round(x, 6)}
    return out


def _defaults(nb):
    params = next(c for c in nb["cells"] if "parameters" in c["metadata"].get("tags", []))
    out = []
    for node in ast.parse("".join(params["source"])).body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
            v = node.value.value
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out.append(float(v))
    return out


def _allowed(nb):
    paper = json.loads((ROOT / "data" / "paper_numbers.json").read_text())
    spec = json.loads((ROOT / "data" / "design_spec.json").read_text())
    sig = inspect.signature(structured.margin_tradeoff).parameters  # the margins asked for
    asked = [sig["gm_db"].default, sig["pm_deg"].default]
    return _scaled(list(_leaves(paper)) + list(_leaves(spec)) + _defaults(nb) + asked) | set(
        CONSTANTS
    )


def _prose_numbers(text):
    """The numbers of a markdown cell outside references, equation numbers, code spans and
    LaTeX exponents and subscripts, with their context."""
    text = re.sub(r"`[^`]*`", " ", text)
    text = REFERENCE.sub(" ", text)
    text = EQ_NUMBER.sub(" ", text)
    text = re.sub(r"\d+(?:st|nd|rd|th)\b", lambda m: m.group()[:-2], text)  # 12th -> 12
    for m in NUMBER.finditer(text):
        yield float(m.group(1)), text[max(0, m.start() - 50) : m.end() + 30].replace("\n", " ")


@pytest.mark.parametrize("stem", NOTEBOOKS)
def test_fixed_prose_states_no_result_of_ours(stem):
    nb = json.loads((ROOT / "notebooks" / f"{stem}.ipynb").read_text())
    allowed = _allowed(nb)
    found = []
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "markdown":
            continue
        for x, ctx in _prose_numbers("".join(cell["source"])):
            if x <= 4 and x == int(x):  # enumerations, exponents, orders of a formula
                continue
            if not any(abs(x - a) <= 1e-9 * max(1.0, abs(a)) for a in allowed):
                found.append(f"cell {i}: {x:g} in '...{ctx}...'")
    assert not found, "numbers in fixed prose that no reference, paper, specification or " + (
        "parameter fixes (say them from the values instead):\n" + "\n".join(found)
    )


def test_the_check_finds_a_result_written_into_prose():
    """The check is not vacuous: a number of ours in a sentence is caught, a reference and a
    specification number are not."""
    nb = json.loads((ROOT / "notebooks" / "04_controller_design.ipynb").read_text())
    allowed = _allowed(nb)
    text = "As eq. (41) and Fig. 12 show, the worst |S| over 30–200 Hz is -20.55 dB."
    got = [x for x, _ in _prose_numbers(text) if x not in allowed and not (x <= 4 and x == int(x))]
    assert got == [20.55]
