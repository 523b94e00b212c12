"""The fixed prose of the story notebooks states no result of ours.

A markdown cell is the same in every configuration; a number it states that one of our
computations produces can only be right in the configuration it was written for (with
``m2 = 10``, another specification or a model file it contradicts the notebook's own values).
Results are said by sentences generated from the values. This test reads every number of
every markdown cell and accepts it only when it is not a result: a reference (equation,
section, figure, table, notebook, study), a number the paper prints (``data/paper_numbers.json``, Table 1, as printed or
rounded), a parameter of the engine model (``data/engine_parameters.json``),
a number of the specification (``data/design_spec.json``) or of the margins asked for, a
default of the notebook's parameters cell, a setting of a method the notebook calls (read from
the code, so that prose and code cannot drift apart), a small integer of an enumeration or
formula, or one of the few constants listed below with the fact that fixes them. Numbers in
code spans are parameter settings.
"""

import ast
import inspect
import json
import re
from pathlib import Path

import pytest

from avi_helpers import structured
from avi_helpers.report import modal_checks, pitfalls, sdof_theory
from avi_helpers.subjects.engine import classify, identifiability, load_table1

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = [
    "01_modal_theory",
    "02_truncation_pitfalls",
    "03_engine_model",
    "04_controller_design",
    "05_robustness",
]


def _default(fn, name):
    return inspect.signature(fn).parameters[name].default


#: Settings of the methods a notebook calls, which its prose names (read from the code).
SETTINGS = {
    "01_modal_theory": lambda: [
        1 - _default(modal_checks.minor_modes_under_perturbation, "spread"),
        1 + _default(modal_checks.minor_modes_under_perturbation, "spread"),
        *sdof_theory.EPS_RANGE,
    ],
    "02_truncation_pitfalls": lambda: [pitfalls.SIMILAR_FACTOR],
    "03_engine_model": lambda: [
        100 * _default(classify.mode_energies, "single_member"),
        _default(identifiability.identifiability, "corr_limit"),
    ],
}

#: Numbers fixed by a fact, not by a computation of ours.
CONSTANTS = {
    0.83: "the balanced disk margin that guarantees 45 degrees: 2 tan(22.5 deg) = 0.828",
    100.0: "the factor of a percentage (100 |Delta|, 100 / |T|)",
    2000.0: "the evaluation grid's upper end (2 kHz)",
    2.0: "a second order, a square",
}

REFERENCE = re.compile(
    r"(?:eqs?\.|Eqs?\.|Secs?\.|Figs?\.|Tables?|[Nn]otebooks?|App\.|Remarks?|[Ss]tud(?:y|ies)|"
    r"Appendix|[Mm]odes?|rows?)\s*\(?\d+(?:\.\d+)*[a-z]?\)?(?:\s*(?:,|–|-|and|to|or)\s*\(?\d+(?:\.\d+)*[a-z]?\)?)*"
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
    """Each number as printed in prose: itself, in kHz, in percent."""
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


def _allowed(stem, nb):
    """Numbers that must match exactly, and the paper's data, which prose may round."""
    paper = json.loads((ROOT / "data" / "paper_numbers.json").read_text())
    spec = json.loads((ROOT / "data" / "design_spec.json").read_text())
    engine = json.loads((ROOT / "data" / "engine_parameters.json").read_text())
    sig = inspect.signature(structured.margin_tradeoff).parameters  # the margins asked for
    asked = [sig["gm_db"].default, sig["pm_deg"].default]
    settings = SETTINGS.get(stem, list)()
    exact = list(_leaves(spec)) + list(_leaves(engine)) + _defaults(nb) + asked + settings
    table1 = [v for r in load_table1() for k, v in r.items() if k != "id" and v is not None]
    rounded = _scaled(list(_leaves(paper)) + [float(v) for v in table1 if not isinstance(v, str)])
    return _scaled(exact) | set(CONSTANTS), rounded


def _is_allowed(x, printed, allowed):
    """``x`` (as ``printed``) is an exact number of ``allowed[0]`` or one of the paper's
    ``allowed[1]`` rounded to the digits printed."""
    exact, rounded = allowed
    if any(abs(x - a) <= 1e-9 * max(1.0, abs(a)) for a in exact):
        return True
    half = 0.5 * 10.0 ** -(len(printed.split(".")[1]) if "." in printed else 0)
    return any(abs(x - a) <= half * (1 + 1e-9) for a in rounded)


def _prose_numbers(text):
    """The numbers of a markdown cell outside references, equation numbers, code spans and
    LaTeX exponents and subscripts, with their context."""
    text = re.sub(r"`[^`]*`", " ", text)
    text = REFERENCE.sub(" ", text)
    text = EQ_NUMBER.sub(" ", text)
    text = re.sub(r"\d+(?:st|nd|rd|th)\b", lambda m: m.group()[:-2], text)  # 12th -> 12
    for m in NUMBER.finditer(text):
        ctx = text[max(0, m.start() - 50) : m.end() + 30].replace("\n", " ")
        yield float(m.group(1)), m.group(1), ctx


@pytest.mark.parametrize("stem", NOTEBOOKS)
def test_fixed_prose_states_no_result_of_ours(stem):
    nb = json.loads((ROOT / "notebooks" / f"{stem}.ipynb").read_text())
    allowed = _allowed(stem, nb)
    found = []
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "markdown":
            continue
        for x, printed, ctx in _prose_numbers("".join(cell["source"])):
            if x <= 4 and x == int(x):  # enumerations, exponents, orders of a formula
                continue
            if not _is_allowed(x, printed, allowed):
                found.append(f"cell {i}: {x:g} in '...{ctx}...'")
    assert not found, "numbers in fixed prose that no reference, paper, specification or " + (
        "parameter fixes (say them from the values instead):\n" + "\n".join(found)
    )


def test_the_check_finds_a_result_written_into_prose():
    """The check is not vacuous: a number of ours in a sentence is caught, a reference, a
    specification number and Table 1 rounded as printed are not."""
    nb = json.loads((ROOT / "notebooks" / "04_controller_design.ipynb").read_text())
    allowed = _allowed("04_controller_design", nb)
    text = (
        "As eq. (41) and Fig. 12 show, the worst |S| over 30–200 Hz is -20.55 dB; Table 1's "
        "rod mode lies at 1.42 kHz, ours at 1424 Hz."
    )
    got = [
        x
        for x, printed, _ in _prose_numbers(text)
        if not (x <= 4 and x == int(x)) and not _is_allowed(x, printed, allowed)
    ]
    assert got == [20.55, 1424.0]
