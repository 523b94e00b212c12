"""The design procedure of Sec. 4 and 4.1 as one function, shared by notebooks 04 and 05.

:func:`paper_design` runs, in order:

1. the two design models of Sec. 4 from the subject's design source
   (:func:`avi_helpers.search.design_models`: balanced stochastic truncation, and the paper's
   classical balanced truncation beside it);
2. the evaluation grid, refined at the lightly damped poles and zeros of the design models,
   the design source and the complete model (:func:`avi_helpers.search.evaluation_grid`);
3. the elliptic weights of ``data/design_spec.json`` with ``V = M D^-1`` of eq. (42) on the
   design model's lowest pole pairs (the number of poles of ``V`` clipped to what the model
   has, with a note);
4. the bounded, verified search for the lowest controller order meeting (40) on the complete
   model (:func:`avi_helpers.search.spec40_search`), which fixes the design kept;
5. the same weights with ``V = 1``, each design full and reduced to the controller order
   (:func:`avi_helpers.design.with_without_v`).

It is a pure function of its inputs: the subject's design source and complete total-force
model (``subject.design_source``, ``subject.plants["force_flex"]``), the parsed specification
file and the :class:`DesignParams`. Nothing else is read; clipping notes are returned in the
outcome, not printed. :func:`design_key` hashes exactly those inputs, so that a result can
be stored once and handed to every notebook that asks for the same design.
"""

import copy
import hashlib
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from avi_helpers import design as dsn
from avi_helpers import search as srch
from avi_helpers import weights as wt
from avi_helpers.design import balanced_model, scaled
from avi_helpers.paths import DATA_DIR
from avi_helpers.robustness import is_closed_loop_stable

__all__ = [
    "SCOPES",
    "DEFAULT_SPEC_FILE",
    "DesignParams",
    "DesignOutcome",
    "load_design_spec",
    "check_design_spec",
    "is_paper_spec",
    "spec_40",
    "paper_spec_40",
    "scope_key",
    "paper_design",
    "design_inputs",
    "design_key",
    "sensor_cases",
]

#: Names of the search scopes of ``data/design_spec.json`` (``searches.spec40``).
SCOPES = ("default", "full", "quick")


#: The shipped specification file: the shape every specification file must have.
DEFAULT_SPEC_FILE = "design_spec.json"


def load_design_spec(spec_file=DEFAULT_SPEC_FILE):
    """The parsed specification file (a file name in ``data/``, or an absolute path; None is
    the shipped ``design_spec.json``), checked by :func:`check_design_spec`."""
    from pathlib import Path

    if spec_file is None:
        spec_file = DEFAULT_SPEC_FILE
    if not isinstance(spec_file, (str, Path)) or not str(spec_file).strip():
        raise ValueError(f"spec_file must be a file name in data/ or a path, got {spec_file!r}")
    path = Path(spec_file) if Path(spec_file).is_absolute() else DATA_DIR / spec_file
    if not path.is_file():
        raise FileNotFoundError(f"specification file {spec_file!r} not found (looked for {path})")
    try:
        spec = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"specification file {path} is not valid JSON: {exc}") from None
    return check_design_spec(spec, str(path))


def _is_doc(key):
    return key.startswith("_") or key.endswith("note") or key in ("source", "about")


def _spec_leaves(tree, path=()):
    """``(path, value)`` of every leaf of a specification below its documentation keys."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            if not _is_doc(k):
                yield from _spec_leaves(v, path + (k,))
    else:
        yield path, tree


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x)


def _is_int(x):
    return isinstance(x, int) and not isinstance(x, bool)


def check_design_spec(spec, source="the specification"):
    """``spec`` if it has every entry of the shipped ``data/design_spec.json`` with a value of
    the same kind, else a ValueError naming the first entry that is missing or wrong.

    Kinds: an integer where the shipped file has one (orders, numbers of points), a finite
    number where it has a number, a list of such where it has a list, text where it has
    text. Entries the shipped file does not have are allowed; documentation entries
    (``_about``, ``*note``, ``source``) are not checked. Besides: every frequency band
    ``[lo, hi]`` must have ``0 < lo < hi``, the evaluation grid ``0 < f_min_hz < f_max_hz``
    and ``n_freq >= 2``, the band of (40) within that grid, ``evaluation.outband_hz`` inside it and
    ``sf_low_f_hz`` above its bottom, every number of the weights (``weights_base``, ``elliptic``) must be
    positive,
    ``synthesis.gamma_factor >= 1`` and ``0 < synthesis.rtol < 1``.
    """
    if not isinstance(spec, dict):
        raise ValueError(f"{source}: a specification is a JSON object, got {type(spec).__name__}")
    shipped = json.loads((DATA_DIR / DEFAULT_SPEC_FILE).read_text())
    for path, ref in _spec_leaves(shipped):
        name = ".".join(path)
        node = spec
        for i, k in enumerate(path):
            if not isinstance(node, dict) or k not in node:
                raise ValueError(
                    f"{source}: entry {'.'.join(path[: i + 1])!r} is missing (needed for {name!r})"
                )
            node = node[k]
        if isinstance(ref, list):
            kinds = {_is_int(x) for x in ref if not isinstance(x, (str, list, dict))}
            ints = kinds == {True}
            ok = isinstance(node, list) and all(_is_int(x) if ints else _is_number(x) for x in node)
            what = "a list of integers" if ints else "a list of finite numbers"
        elif isinstance(ref, str):
            ok, what = isinstance(node, str), "text"
        elif _is_int(ref):
            ok, what = _is_int(node), "an integer"
        else:
            ok, what = _is_number(node), "a finite number"
        if not ok:
            raise ValueError(f"{source}: {name!r} must be {what}, got {node!r}")
    for path, v in _spec_leaves(spec):
        name = ".".join(path)
        if path[-1].endswith("band_hz") and isinstance(v, list):
            if len(v) != 2 or not all(_is_number(x) for x in v) or not 0 < v[0] < v[1]:
                raise ValueError(
                    f"{source}: {name!r} must be a band [lo, hi] with 0 < lo < hi, got {v!r}"
                )
        elif path[:1] in (("weights_base",), ("elliptic",)) and _is_number(v) and not v > 0:
            raise ValueError(f"{source}: {name!r} must be positive, got {v!r}")
    ev = spec["evaluation"]
    if not 0 < ev["f_min_hz"] < ev["f_max_hz"]:
        raise ValueError(
            f"{source}: the evaluation grid needs 0 < f_min_hz < f_max_hz, "
            f"got {ev['f_min_hz']!r}, {ev['f_max_hz']!r}"
        )
    if ev["n_freq"] < 2:
        raise ValueError(f"{source}: 'evaluation.n_freq' must be at least 2, got {ev['n_freq']!r}")
    lo, hi = spec["spec_40"]["band_hz"]
    grid = f"the evaluation grid {ev['f_min_hz']!r}-{ev['f_max_hz']!r} Hz (evaluation.f_min_hz, f_max_hz)"
    if not ev["f_min_hz"] <= lo < hi <= ev["f_max_hz"]:
        raise ValueError(f"{source}: 'spec_40.band_hz' {[lo, hi]!r} must lie within {grid}")
    olo, ohi = ev["outband_hz"]
    if not ev["f_min_hz"] < olo < ohi < ev["f_max_hz"]:
        raise ValueError(
            f"{source}: 'evaluation.outband_hz' {[olo, ohi]!r} must lie inside {grid}: |S| is judged "
            "below its lower and above its upper edge"
        )
    if not spec["spec_40"]["sf_low_f_hz"] > ev["f_min_hz"]:
        raise ValueError(
            f"{source}: 'spec_40.sf_low_f_hz' {spec['spec_40']['sf_low_f_hz']!r} must lie above the "
            f"bottom of {grid}: |S F| is judged below it"
        )
    syn = spec["synthesis"]
    if not syn["gamma_factor"] >= 1:
        raise ValueError(
            f"{source}: 'synthesis.gamma_factor' must be at least 1, got {syn['gamma_factor']!r}"
        )
    if not 0 < syn["rtol"] < 1:
        raise ValueError(f"{source}: 'synthesis.rtol' must be in (0, 1), got {syn['rtol']!r}")
    return spec


def paper_spec_40():
    """The specifications (40) of the shipped ``data/design_spec.json``, the paper's: the
    numbers that notebooks set beside theirs as the paper's, whatever specification file
    a run designs to."""
    return spec_40(load_design_spec(DEFAULT_SPEC_FILE))


def is_paper_spec(spec_all):
    """Whether ``spec_all`` is the shipped specification file, the paper's (40) with the
    weights and search scopes of this project (its content, not its name)."""
    return spec_all == load_design_spec(DEFAULT_SPEC_FILE)


def is_paper_design(subject, params, spec_all):
    """Whether a design runs in the paper's configuration, where its claims are asserted: the
    engine model, the default :class:`DesignParams` and the shipped specification file."""
    return subject.is_engine and params == DesignParams() and is_paper_spec(spec_all)


def spec_40(spec_all):
    """The specifications (40) with the evaluation's out-of-band limits and the tolerance of
    ``|S|`` there (``outband_dev_db``), as the searches use them."""
    ev = spec_all["evaluation"]
    return spec_all["spec_40"] | {
        "outband_hz": ev["outband_hz"],
        "outband_dev_db": ev["outband_dev_db"],
    }


def scope_key(quick=False, full_search=False):
    """The search scope a notebook's ``quick`` / ``full_search`` parameters select."""
    return "quick" if quick else ("full" if full_search else "default")


@dataclass(frozen=True)
class DesignParams:
    """Every parameter of the design procedure besides the model and the specification file.

    Attributes
    ----------
    design_model_order : int
        Order of the design model (paper: 8); clipped to what the model allows, with a note.
    controller_order : int
        The reduced controller's order (paper: 12); always among the orders searched.
    v_zeta_factor : float
        Damping of the zeros of ``M`` relative to the poles of ``V`` (eq. (42)).
    gamma_factor : float
        Design gamma relative to the verified optimum.
    gamma_rtol : float
        Relative tolerance of the gamma bisection.
    n_freq : int
        Log-spaced points of the evaluation grid (before its refinement).
    scope : str
        Search scope of ``searches.spec40`` in the specification file (one of :data:`SCOPES`).
    """

    design_model_order: int = 8
    controller_order: int = 12
    v_zeta_factor: float = 2.0
    gamma_factor: float = 1.05
    gamma_rtol: float = 1e-3
    n_freq: int = 4000
    scope: str = "default"

    def __post_init__(self):
        for name in ("design_model_order", "controller_order", "n_freq"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        for name in ("v_zeta_factor", "gamma_factor", "gamma_rtol"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float, np.floating))
                or not np.isfinite(v)
                or v <= 0
            ):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if self.gamma_factor < 1:
            raise ValueError(
                "gamma_factor must be at least 1 (a gamma below the optimum has no "
                f"controller), got {self.gamma_factor!r}"
            )
        if self.scope not in SCOPES:
            raise ValueError(f"scope must be one of {SCOPES}, got {self.scope!r}")


@dataclass
class DesignOutcome:
    """What :func:`paper_design` returns.

    Attributes
    ----------
    params : DesignParams
    G, G_bt : control.StateSpace
        The design model (BST, or the classical truncation when no relative-error reduction
        exists) and the paper's classical balanced truncation.
    bst, info_bt
        The BST record (None if none) and the classical truncation's ``error`` / ``bound``.
    f_hz : ndarray
        The evaluation grid (Hz).
    weight_params : dict
        The elliptic weight block used, ``V`` filled in (None: ``V = 1``).
    W1, W2, V
        The weights of ``weight_params`` (``V`` a :class:`~avi_helpers.design.VWeight` or 1.0).
    synth_kw : dict
        Options of the verified synthesis.
    search : dict
        :func:`~avi_helpers.search.spec40_search`'s result.
    run : dict
        The search run of the design kept (the best one, else the first that synthesised).
    best_row, row_reduced : dict or None
        The row of the controller kept (the lowest order meeting (40) on the complete model,
        else the full controller) and the row of ``controller_order`` (None when that order
        is not below the minimal full order).
    with_without_v : dict or None
        :func:`~avi_helpers.design.with_without_v` of the design kept (None when ``V = 1``).
    notes : list of str
        Orders clipped and similar.
    """

    params: DesignParams
    G: object
    G_bt: object
    bst: object
    info_bt: dict
    f_hz: np.ndarray
    weight_params: dict
    W1: object
    W2: object
    V: object
    synth_kw: dict
    search: dict
    run: dict
    best_row: dict
    row_reduced: object
    with_without_v: object
    notes: list = field(default_factory=list)

    @property
    def has_v(self):
        """True when ``V`` is a weight (the design model has a complex pole pair)."""
        return not isinstance(self.V, float)

    @property
    def design(self):
        """The :class:`~avi_helpers.design.Design` kept (weights, plant, synthesis)."""
        return self.run["design"]

    @property
    def met(self):
        """True when some controller of the family searched meets (40) on the complete model."""
        return self.search["best"] is not None

    @property
    def F_best(self):
        """The controller of Figs. 12-13: the lowest order meeting (40), else the full one."""
        return self.best_row.get("F", self.design.result.F)

    @property
    def F_reduced(self):
        """The ``controller_order``-state controller of the design kept (None if not reduced);
        whether it stabilises the design and the complete model is in ``row_reduced``
        (``stable_design``, ``stable_full``): unlike :meth:`controllers`' entries, it is returned
        even when it does not."""
        return (self.row_reduced or {}).get("F")

    @property
    def scope_text(self):
        """The spec40 search's scope, one line."""
        return srch.scope_text(self.search["scope"])

    def controllers(self):
        """``(label, "full" | "reduced") -> controller`` for the designs with and without ``V``
        (empty when ``V = 1``), as notebook 04 compares them: the design with ``V`` is the design
        kept and its reduced controller :attr:`F_reduced`; the reduced controller without ``V``
        is None where the reduction is refused or does not stabilise the design model."""
        if self.with_without_v is None:
            return {}
        c = dict(self.with_without_v["controllers"])
        c[("with V", "full")], c[("with V", "reduced")] = self.design.result.F, self.F_reduced
        return c


def design_inputs(design_source, complete, spec_all, params):
    """Everything :func:`paper_design` depends on, as plain data (arrays and JSON)."""
    if not isinstance(params, DesignParams):
        raise ValueError(f"params must be a DesignParams, got {type(params).__name__}")
    mats = {}
    for name, sys in (("design_source", design_source), ("complete", complete)):
        for m in "ABCD":
            mats[f"{name}.{m}"] = np.ascontiguousarray(np.asarray(getattr(sys, m), dtype=float))
    return dict(params=asdict(params), spec=spec_all, matrices=mats)


def design_key(subject, params, spec_all):
    """A SHA-256 content hash of the inputs of :func:`paper_design` for ``subject``.

    Equal keys mean equal inputs (the same matrices to the last bit, the same specification
    file content, the same parameters); it does not cover the package's own source.
    """
    d = design_inputs(subject.design_source, subject.plants["force_flex"], spec_all, params)
    h = hashlib.sha256()
    h.update(json.dumps(d["params"], sort_keys=True).encode())
    h.update(json.dumps(d["spec"], sort_keys=True).encode())
    for k in sorted(d["matrices"]):
        a = d["matrices"][k]
        h.update(f"{k}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def paper_design(subject, params, spec_all, use_cache=True):
    """The design procedure of Sec. 4.1 on ``subject`` (see the module docstring).

    The outcome is kept in the cache of :mod:`avi_helpers.cache` under a key of every input
    (the two plants' matrices, the parameters, the specification file's content, the
    package's source and the library versions), so that notebook 05 reuses notebook 04's
    design when their inputs agree and recomputes it when they do not; what is read back is
    verified (the kept controller must stabilise the design model again) before it is used.
    ``use_cache=False`` computes it afresh.

    Parameters
    ----------
    subject : Subject
        Only ``subject.design_source`` and ``subject.plants["force_flex"]`` are used.
    params : DesignParams
    spec_all : dict
        The parsed specification file (:func:`load_design_spec`).

    Returns
    -------
    DesignOutcome

    Raises
    ------
    RuntimeError
        If no synthesis of the family searched succeeds.
    """
    if not isinstance(params, DesignParams):
        raise ValueError(f"params must be a DesignParams, got {type(params).__name__}")
    G_src, G_flex = subject.design_source, subject.plants["force_flex"]

    def compute():
        return _paper_design(G_src, G_flex, params, spec_all)

    if not use_cache:
        return compute()
    from avi_helpers.cache import cached

    return cached(
        "paper_design",
        design_inputs(G_src, G_flex, spec_all, params),
        compute,
        check=_verified_outcome,
    )


def _verified_outcome(out):
    """A design outcome read back is used only if its controller stabilises its design model."""
    return isinstance(out, DesignOutcome) and is_closed_loop_stable(out.G, out.design.result.F)


def _paper_design(G_src, G_flex, params, spec_all):
    notes = []
    G, G_bt, bst, info_bt = srch.design_models(G_src, params.design_model_order, notes)
    ev = spec_all["evaluation"]
    f = srch.evaluation_grid(
        ev["f_min_hz"], ev["f_max_hz"], params.n_freq, (G, G_bt, G_src, G_flex)
    )
    lim = wt.v_damping_limit(params.v_zeta_factor)
    n_all = wt.complex_pole_pairs(G).size
    n_pairs = wt.complex_pole_pairs(G, lim).size
    ep = copy.deepcopy(spec_all["elliptic"])
    ep["V"] = (
        None
        if n_pairs == 0
        else {
            "n_modes": srch.clip_order(ep["V"]["n_modes"], n_pairs, "number of poles of V", notes),
            "zeta_factor": params.v_zeta_factor,
        }
    )
    if n_pairs < n_all:
        notes.append(
            f"{n_all - n_pairs} complex pole pair(s) of the design model are damped "
            f"{lim:.4g} or more: with v_zeta_factor = {params.v_zeta_factor:g} M's damping "
            "there would reach 1, and V (which keeps the controller from cancelling "
            "lightly damped poles) is not placed on them"
        )
    if n_pairs == 0:
        notes.append(
            "the design model has no complex pole pair damped lightly enough for V, so V = 1"
        )
    W1, W2, V = wt.elliptic_weights(G, ep)
    synth_kw = dict(
        rtol=params.gamma_rtol,
        gamma_factor=params.gamma_factor,
        norm_tol=spec_all["synthesis"]["norm_tol"],
    )
    sc = spec_all["searches"]["spec40"][params.scope]
    s40 = srch.spec40_search(
        G,
        G_flex,
        ep,
        sc["filter_orders"],
        list(sc["controller_orders"]) + [params.controller_order],
        f,
        spec_40(spec_all),
        synth_kw,
    )
    best = s40["best"]
    run = best["run"] if best else next((r for r in s40["runs"] if "error" not in r), None)
    if run is None:
        raise RuntimeError(
            "no synthesis of the family searched succeeded: "
            + "; ".join(r.get("error", "") for r in s40["runs"])
        )
    row_best = best["row"] if best else run["rows"][-1]
    row12 = next((r for r in run["rows"] if r["order"] == params.controller_order), None)
    dsg = run["design"]
    wv = (
        dsn.with_without_v(G, dsg.params, params.controller_order, synth_kw, design_with_v=dsg)
        if n_pairs
        else None
    )
    return DesignOutcome(
        params=params,
        G=G,
        G_bt=G_bt,
        bst=bst,
        info_bt=info_bt,
        f_hz=f,
        weight_params=ep,
        W1=W1,
        W2=W2,
        V=V,
        synth_kw=synth_kw,
        search=s40,
        run=run,
        best_row=row_best,
        row_reduced=row12,
        with_without_v=wv,
        notes=notes,
    )


def sensor_cases(plants, scope, accel_ref_hz):
    """The loops of the force-against-acceleration study (notebook 05, study 2).

    The acceleration is divided by ``g_ref = |G_a(i w_ref)| / |G(i w_ref)|`` of the rigid-subframe
    models at ``accel_ref_hz``, so that one ``W2`` asks the same actuator force of both sensors.
    Acceleration design models are classical balanced truncations (the acceleration has a
    double zero at ``s = 0``, where a relative-error reduction is unbounded); force design
    models are balanced stochastic truncations of the rigid-subframe model.

    Parameters
    ----------
    plants : dict
        The engine subject's plants (``force_flex, force_rigid, accel_flex, accel_rigid``).
    scope : dict
        One scope of ``searches.sensors`` in the specification file.
    accel_ref_hz : float

    Returns
    -------
    dict
        ``cases`` and ``rolloffs`` for :func:`avi_helpers.search.sensor_search`, ``g_ref``,
        and the scaled acceleration plants ``accel_rigid``, ``accel_flex``.
    """
    from avi_helpers.reduction import stochastic_truncation

    if any(
        plants.get(k) is None for k in ("force_flex", "force_rigid", "accel_flex", "accel_rigid")
    ):
        raise ValueError(
            "the sensor study needs the rigid-subframe and flexible force and acceleration plants"
        )
    if not (np.isfinite(accel_ref_hz) and accel_ref_hz > 0):
        raise ValueError(f"accel_ref_hz must be a positive frequency, got {accel_ref_hz!r}")
    from avi_helpers.lti import freqresp

    w_ref = [2 * np.pi * float(accel_ref_hz)]
    g_ref = float(
        abs(freqresp(plants["accel_rigid"], w_ref)[0])
        / abs(freqresp(plants["force_rigid"], w_ref)[0])
    )
    Ar, Af = scaled(plants["accel_rigid"], g_ref), scaled(plants["accel_flex"], g_ref)
    cases = [
        dict(sensor="acceleration", kind="rigid", G=balanced_model(Ar, o)[0], G_full=Af)
        for o in scope["acceleration_rigid"]
    ]
    cases += [
        dict(sensor="acceleration", kind="flexible", G=balanced_model(Af, o)[0], G_full=Af)
        for o in scope["acceleration_flexible"]
    ]
    cases += [
        dict(
            sensor="force",
            kind="rigid",
            G=stochastic_truncation(plants["force_rigid"], o).sys,
            G_full=plants["force_flex"],
        )
        for o in scope["force_rigid"]
    ]
    roll = {
        s: [(0.0, None)] + [(g, fr) for g in scope["roll_gain"] for fr in scope[f"{s}_roll_hz"]]
        for s in ("acceleration", "force")
    }
    return dict(cases=cases, rolloffs=roll, g_ref=g_ref, accel_rigid=Ar, accel_flex=Af)
