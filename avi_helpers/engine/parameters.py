"""The engine model's parameter file (``data/engine_parameters.json``) and the paper's Table 1
(``data/table1.csv``): reading them, plain copies of the parameter tree, setting a leaf by
its path, and the leaves the model updating fits (the ``model_updating`` block), mapped to
and from the fit's vector of log-parameters.
"""

import copy
import json
from dataclasses import dataclass

import numpy as np

from ..paths import DATA_DIR

__all__ = ["PARAMETERS_FILE", "TABLE1_FILE", "load_table1", "load_parameters", "plain",
           "set_value", "parameter_leaf", "FitParameter", "fit_parameters", "apply_parameters",
           "current_value"]

PARAMETERS_FILE = DATA_DIR / "engine_parameters.json"

TABLE1_FILE = DATA_DIR / "table1.csv"



def load_table1():
    """The paper's Table 1 from ``data/table1.csv`` as a list of dicts.

    Numeric columns become floats (``None`` where the paper prints "-"); ``id`` an int.
    """
    import csv
    with open(TABLE1_FILE) as fh:
        rows = list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))
    out = []
    for r in rows:
        d = {"id": int(r["id"]), "character": r["character"]}
        for k in ("f0_hz", "re_hz", "im_hz", "damping_pct", "participation"):
            d[k] = float(r[k]) if r[k].strip() else None
        out.append(d)
    return out



def load_parameters(path=None):
    """Load the documented parameter tree (each leaf ``{value, unit, meaning, status}``).

    Parameters
    ----------
    path : str or Path, optional
        Default ``data/engine_parameters.json``.
    """
    with open(PARAMETERS_FILE if path is None else path) as fh:
        return json.load(fh)



def plain(tree):
    """Strip the documentation: replace every ``{value, unit, ...}`` leaf by its value."""
    if isinstance(tree, dict):
        if "value" in tree and "unit" in tree:
            return copy.deepcopy(tree["value"])
        return {k: plain(v) for k, v in tree.items() if k not in ("about", "meaning")}
    return copy.deepcopy(tree)



def set_value(params, path, value):
    """Return a copy of ``params`` with the leaf at ``path`` set.

    ``path`` is dotted: ``"bushings.B1.k.0"`` sets entry 0 of B1's stiffness vector,
    ``"subframe.zeta_flex"`` a scalar, ``"bushings.B1.point"`` a whole vector.
    """
    p = copy.deepcopy(params)
    keys = path.split(".")
    node = p
    for i, k in enumerate(keys):
        if k.isdigit():
            raise ValueError(f"parameter path {path!r}: index {k} must follow a leaf")
        if k not in node:
            raise ValueError(f"unknown parameter {'.'.join(keys[:i + 1])!r}")
        node = node[k]
        if isinstance(node, dict) and "value" in node and "unit" in node:
            rest = keys[i + 1:]
            if not rest:
                node["value"] = copy.deepcopy(value)
            elif len(rest) == 1 and rest[0].isdigit():
                node["value"][int(rest[0])] = value
            else:
                raise ValueError(f"parameter path {path!r} goes below a leaf")
            return p
    raise ValueError(f"parameter path {path!r} does not end at a leaf")



@dataclass
class FitParameter:
    """One fitted physical parameter.

    Attributes
    ----------
    name : str
    targets : list of dict
        Each ``{"path": dotted leaf path, "index": [keys into the leaf's value],
        "nominal": the entry's nominal value}``; every entry is set to ``nominal * x /
        x_nominal`` (so tied entries keep their ratios).
    nominal, fitted : float
        The parameter's nominal start and its fitted value.
    bounds : (float, float)
    unit, meaning, reason : str
        Unit, what it is, why the bounds.
    """

    name: str
    targets: list
    nominal: float
    bounds: tuple
    unit: str = ""
    meaning: str = ""
    reason: str = ""
    fitted: float = None

    def __post_init__(self):
        lo, hi = (float(b) for b in self.bounds)
        self.bounds = (lo, hi)
        if not (0 < lo <= self.nominal <= hi):
            raise ValueError(f"model_updating parameter {self.name!r}: need 0 < lower <= nominal "
                             f"<= upper, got bounds {self.bounds} and nominal {self.nominal}")
        if not self.targets:
            raise ValueError(f"model_updating parameter {self.name!r} has no targets")



def fit_parameters(params):
    """The fitted parameters listed in ``params["model_updating"]["parameters"]``.

    Returns
    -------
    list of FitParameter
    """
    try:
        block = params["model_updating"]["parameters"]
    except KeyError:
        raise ValueError("the parameter tree has no model_updating.parameters block") from None
    out = []
    for e in block:
        try:
            out.append(FitParameter(e["name"], e["targets"], float(e["nominal"]), tuple(e["bounds"]),
                                    e.get("unit", ""), e.get("meaning", ""), e.get("reason", ""),
                                    None if e.get("fitted") is None else float(e["fitted"])))
        except KeyError as err:
            raise ValueError(f"model_updating parameter {e.get('name', e)!r}: missing "
                             f"{err.args[0]!r}") from None
    names = [p.name for p in out]
    if len(set(names)) != len(names):
        raise ValueError("model_updating parameter names must be unique")
    return out



def parameter_leaf(tree, path):
    node = tree
    for k in path.split("."):
        if not isinstance(node, dict) or k not in node:
            raise ValueError(f"model_updating target {path!r}: no such parameter")
        node = node[k]
    if not (isinstance(node, dict) and "value" in node):
        raise ValueError(f"model_updating target {path!r} is not a leaf")
    return node



def apply_parameters(params, fitp, x):
    """A copy of ``params`` with parameter values ``x`` (physical units) written into their leaves."""
    p = copy.deepcopy(params)
    for fp, val in zip(fitp, np.asarray(x, float)):
        for t in fp.targets:
            leaf = parameter_leaf(p, t["path"])
            new = float(t["nominal"]) * float(val) / fp.nominal
            idx = list(t.get("index", []))
            if not idx:
                leaf["value"] = new
                continue
            node = leaf["value"]
            for k in idx[:-1]:
                node = node[k]
            node[idx[-1]] = new
    return p



def current_value(params, fp):
    t = fp.targets[0]
    node = parameter_leaf(params, t["path"])["value"]
    for k in t.get("index", []):
        node = node[k]
    return float(node) * fp.nominal / float(t["nominal"])

