"""Taking a controller away: a continuous SISO controller, its discrete-time version and its
second-order sections, written to ``.npz`` and ``.mat`` files after the discrete loop is verified.

Conventions as in :mod:`avi_helpers.design`: the controller ``F`` closes the loop as
``u = -F y`` (``y`` the measured output of the plant ``G``, ``u`` its actuator input), so the
actuator command is **minus** the output of every system written here.

What :func:`export_controller` does, in order:

1. checks its input (SISO and finite; ``F`` stabilises ``G`` in continuous time; a
   sample rate at least twice the highest frequency of interest; a prewarp frequency
   between 0 and the Nyquist frequency);
2. discretises ``F`` by the bilinear (Tustin) transform with prewarping at ``f_p``,
   ``s = w_p / tan(w_p T / 2) (z - 1) / (z + 1)`` with ``w_p = 2 pi f_p`` (:func:`tustin`), so
   that ``F_d(e^{i w_p T}) = F(i w_p)`` exactly and the left half plane maps into the unit
   disc: a stable ``F`` gives a stable ``F_d``;
3. discretises ``G`` with a zero-order hold (:func:`zoh`), optionally behind a computation
   delay of whole samples. The ZOH equivalent is the exact sampled model of a plant driven by
   a DAC that holds its value over a sample and measured by a sampler at the sampling
   instants; Tustin would only approximate it and would miss the half-sample lag of the hold;
4. verifies the discrete closed loop ``(G_zoh, F_d)``: every pole inside the circle of radius
   ``exp(-margin T)`` (``margin`` an equivalent continuous decay rate, 1/s), and reports its
   in-band maximum of ``|S|`` beside the continuous loop's on the same grid;
5. checks whether the controller can run on a digital controller
   (:func:`avi_helpers.implementation.implementation_check`): the sampled loop with the causal
   timing of a DSP (one sample of computation delay), the same with unmodelled first-order
   lags, the continuous loop with the lags, and the lowest sample rate that works; the
   verification of step 4 is made at that causal timing when the controller runs with it. A
   controller that does not is still written, with ``implementable: false`` and the reason in
   its metadata;
6. forms second-order sections of ``F_d`` from the poles and zeros of ``F`` mapped by the same
   transform (a zero at infinity of ``F`` becomes a zero at ``z = -1``), with
   ``scipy.signal.zpk2sos`` (``pairing='nearest'``); the cascade is checked against the
   discrete state space up to the Nyquist frequency, and converted back to a state space
   whose closed loop with ``G_zoh`` must be stable too.

Files (:func:`load_controller` reads the ``.npz`` back without pickle):

``A, B, C, D``        the continuous controller (s)
``Ad, Bd, Cd, Dd``    the discrete controller, ``x[k+1] = Ad x[k] + Bd y[k]``,
                      ``v[k] = Cd x[k] + Dd y[k]``, ``u[k] = -v[k]``
``dt``                the sample period (s); ``sample_rate_hz``, ``prewarp_hz``
``sos``               ``n x 6`` rows ``[b0, b1, b2, a0, a1, a2]`` with ``a0 = 1``,
                      ``F_d(z) = prod_k (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``
                      (the ``sosfilt`` format of scipy, MATLAB and Octave); the overall gain is
                      in the first row; the rows run from the poles farthest from the unit
                      circle to those closest to it; an odd count of poles or zeros is padded
                      with one at the origin (``a2 = 0`` or ``b2 = 0`` in that row)
``meta_json``         the metadata (signal names and units, convention, discretisation,
                      versions), the verification numbers, ``implementable`` with
                      ``not_implementable_because`` and the ``implementation`` check, as JSON
                      text (also a struct ``meta`` in the ``.mat`` file)
"""

import json
from dataclasses import dataclass, field
from importlib import metadata as _metadata
from pathlib import Path

import control
import numpy as np
import scipy.io

from avi_helpers import __version__
from avi_helpers.controller_file import check_claims, check_fields, load_fields
from avi_helpers.decisions import stability_decision
from avi_helpers.discrete_controller import discretise_controller
from avi_helpers.implementation import RATES_HZ, implementation_check
from avi_helpers.lti import as_siso, matrices, state_space
from avi_helpers.robustness import closed_loop
from avi_helpers.sampled import (
    DiscreteLoop,  # noqa: F401  (re-exported)
    UnstableDiscreteLoop,
    discrete_closed_loop,
    discrete_freqresp,
    discrete_hinf_norm,
    discrete_state_space,
    tustin,
    zoh,
)
from avi_helpers.sections import (
    InaccurateSections,
    check_sos,
    controller_sos,
    fixed_point_check,
    quantise_sos,
    sos_to_state_space,
    tustin_zpk,
)

__all__ = [
    "tustin",
    "tustin_zpk",
    "zoh",
    "discrete_freqresp",
    "discrete_hinf_norm",
    "DiscreteLoop",
    "discrete_closed_loop",
    "sos_to_state_space",
    "controller_sos",
    "quantise_sos",
    "fixed_point_check",
    "ExportedController",
    "UnstableDiscreteLoop",
    "InaccurateSections",
    "export_controller",
    "load_controller",
    "summary_table",
    "SOS_COLUMNS",
    "CONVENTION",
    "NPZ_KEYS",
    "export_controllers",
    "delay_check",
    "implementation_check",
    "RATES_HZ",
]

#: The column meaning of the ``sos`` array (one row per section).
SOS_COLUMNS = ("b0", "b1", "b2", "a0", "a1", "a2")
#: How the written controllers close the loop.
CONVENTION = "u = -F y (the actuator command is minus the controller output)"


NPZ_KEYS = (
    "A",
    "B",
    "C",
    "D",
    "Ad",
    "Bd",
    "Cd",
    "Dd",
    "dt",
    "sos",
    "sample_rate_hz",
    "prewarp_hz",
    "meta_json",
)


@dataclass
class ExportedController:
    """A controller as written to (or read from) disk.

    Attributes
    ----------
    F, Fd : control.StateSpace
        Continuous controller and discrete controller (``dt`` set), ``u = -F y``.
    sos : ndarray
        ``n x 6`` second-order sections of ``Fd`` (columns :data:`SOS_COLUMNS`).
    meta : dict
        Signal names and units, convention, discretisation, versions and the verification
        report of :func:`~avi_helpers.discrete_controller.discretise_controller` (under
        ``"verification"``).
    paths : dict
        ``{"npz": Path, "mat": Path}`` of the files (only ``"npz"`` when loaded).
    """

    F: control.StateSpace
    Fd: control.StateSpace
    sos: np.ndarray
    meta: dict
    paths: dict = field(default_factory=dict)


def _name(name):
    if (
        not isinstance(name, str)
        or not name
        or any(c in name for c in '/\\:*?"<>|')
        or name.startswith(".")
    ):
        raise ValueError(
            f"name must be a non-empty file stem without path separators, got {name!r}"
        )
    return name


def _label(what, x):
    if not isinstance(x, str) or not x.strip():
        raise ValueError(f"{what} must be a non-empty string, got {x!r}")
    return x


def _versions():
    out = {"avi_helpers": __version__}
    for d in ("numpy", "scipy", "control"):
        try:
            out[d] = _metadata.version(d)
        except _metadata.PackageNotFoundError:
            out[d] = "unknown"
    return out


def _mat_struct(d):
    """A metadata dict as ``savemat`` writes it (nested dicts become structs, None becomes '')."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _mat_struct(v)
        elif v is None:
            out[k] = ""
        elif isinstance(v, (list, tuple)):
            out[k] = (
                np.asarray(v, dtype=float)
                if all(isinstance(x, (int, float)) for x in v)
                else np.asarray([str(x) for x in v], dtype=object)
            )
        else:
            out[k] = v
    return out


def export_controller(
    F,
    G,
    folder,
    name,
    sample_rate_hz,
    prewarp_hz,
    band_hz,
    input_name="y",
    input_unit="N",
    output_name="u",
    output_unit="N",
    description="",
    **verify_kw,
):
    """Discretise, verify and write a controller to ``folder/name.npz`` and ``folder/name.mat``.

    Parameters
    ----------
    F, G : control.StateSpace
        Continuous SISO controller (``u = -F y``) and the plant it was designed for.
    folder : str or Path
        Created if missing.
    name : str
        File stem.
    sample_rate_hz, prewarp_hz, band_hz
        As in :func:`~avi_helpers.discrete_controller.discretise_controller` (which also takes
        ``f_max_hz``, ``delay_samples``, ``margin``, ``sos_rtol``, ``n_freq`` as keywords).
    input_name, input_unit, output_name, output_unit : str
        The controller's input (the plant's measured output) and output (the actuator
        command, before the minus sign of ``u = -F y``) and their units, for the metadata.
    description : str
        Free text stored with the metadata.

    Returns
    -------
    ExportedController
        What was written, verified
        (:func:`~avi_helpers.discrete_controller.discretise_controller`); the files are read
        back and compared before returning.
    """
    name = _name(name)
    labels = {
        k: _label(k, v)
        for k, v in (
            ("input_name", input_name),
            ("input_unit", input_unit),
            ("output_name", output_name),
            ("output_unit", output_unit),
        )
    }
    if not isinstance(description, str):
        raise ValueError(f"description must be a string, got {type(description).__name__}")
    impl_kw = {k: verify_kw.pop(k) for k in ("lag_hz", "n_lags", "rates_hz") if k in verify_kw}
    impl = implementation_check(
        F, G, sample_rate_hz, prewarp_hz, verify_kw.get("delay_samples", 1), **impl_kw
    )
    if "delay_samples" not in verify_kw:
        # the causal timing when the controller runs with it; else the loop without delay, an
        # algebraic loop when G(inf) F_d(inf) != 0, kept only as a reference
        verify_kw["delay_samples"] = 1 if impl["stable_causal"] is True else 0
    dc = discretise_controller(F, G, sample_rate_hz, prewarp_hz, band_hz, **verify_kw)
    fs, fp = dc.report["sample_rate_hz"], dc.report["prewarp_hz"]
    meta = {
        "name": name,
        "description": description,
        "convention": CONVENTION,
        "input": {"name": labels["input_name"], "unit": labels["input_unit"]},
        "output": {"name": labels["output_name"], "unit": labels["output_unit"]},
        "continuous_order": int(dc.F.nstates),
        "discrete_order": int(dc.Fd.nstates),
        "sample_rate_hz": fs,
        "dt_s": 1.0 / fs,
        "prewarp_hz": fp,
        "discretisation": "bilinear (Tustin) with prewarping: s = wp / tan(wp T / 2) (z - 1) / (z + 1), "
        "wp = 2 pi prewarp_hz, T = dt_s",
        "plant_discretisation": "zero-order hold (exact for a DAC holding u over each sample), "
        f"{dc.report['delay_samples']} samples of computation delay",
        "sos_columns": list(SOS_COLUMNS),
        "sos_format": "F_d(z) = prod over rows of (b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2), "
        "a0 = 1; overall gain in the first row; rows ordered by scipy.signal.zpk2sos "
        "(pairing 'nearest'): poles closest to the unit circle last",
        "versions": _versions(),
        "verification": dc.report,
        "implementable": impl["implementable"],
        "not_implementable_because": impl["because"],
        "implementation": impl,
    }
    A, B, C, D = matrices(dc.F)
    Ad, Bd, Cd, Dd = matrices(dc.Fd)
    arrays = {
        "A": A,
        "B": B,
        "C": C,
        "D": D,
        "Ad": Ad,
        "Bd": Bd,
        "Cd": Cd,
        "Dd": Dd,
        "dt": np.float64(1.0 / fs),
        "sos": dc.sos,
        "sample_rate_hz": np.float64(fs),
        "prewarp_hz": np.float64(fp),
    }
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    npz, mat = folder / f"{name}.npz", folder / f"{name}.mat"
    text = json.dumps(meta, indent=1, sort_keys=True)
    np.savez(npz, **arrays, meta_json=np.array(text))
    scipy.io.savemat(
        mat,
        {**arrays, "meta_json": text, "meta": _mat_struct(meta)},
        oned_as="column",
        do_compression=False,
    )
    load_controller(npz)  # the loader's own checks
    with np.load(npz, allow_pickle=False) as z:
        nback = {k: z[k] for k in arrays}
    mback = scipy.io.loadmat(mat, squeeze_me=False)
    for k, v in arrays.items():
        if not (
            np.array_equal(nback[k], np.asarray(v))
            and np.array_equal(np.atleast_2d(mback[k]), np.atleast_2d(v))
        ):
            raise RuntimeError(
                f"{k} read back from the written files differs from what was written"
            )
    return ExportedController(
        F=dc.F, Fd=dc.Fd, sos=dc.sos, meta=meta, paths={"npz": npz, "mat": mat}
    )


def load_controller(path, plant=None):
    """Read a controller written by :func:`export_controller` from its ``.npz`` (no pickle),
    checking everything it claims.

    Every array must be real, finite and of the shape the others imply (``A`` n x n, ``B``
    n x 1, ``C`` 1 x n, ``D`` 1 x 1, the same for the discrete matrices with the same ``n``,
    ``sos`` k x 6, the rates scalars) and ``meta_json`` a JSON object with its ``verification``.
    The stored discrete controller must be the Tustin map of the stored continuous one at the
    stored rates (response within 1e-8), its poles must be those the verification states
    (``controller_pole_radius_max``), and the sections must realise it. Given the ``plant``
    the controller was verified on, the discrete loop (ZOH plant with the stored delay) is
    rebuilt and its poles must match ``pole_radius_max`` and lie inside the stated margin.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` file.
    plant : control.StateSpace, optional
        The continuous plant, to check the stored loop verification against.

    Returns
    -------
    ExportedController
        ``F`` (continuous), ``Fd`` (discrete, ``dt`` set), ``sos`` and ``meta``.

    Raises
    ------
    ValueError
        One, naming the file and the field, for a missing file, another format, a file that is
        not a zip of plain arrays, missing, complex, non-finite or mis-shaped arrays, a
        ``meta_json`` that is not a JSON object, or a stored claim its matrices contradict (a
        tampered ``Ad``).
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(
            f"load_controller reads the .npz file, got {path.name!r} "
            "(the .mat file is for MATLAB/Octave: scipy.io.loadmat reads it)"
        )
    if not path.is_file():
        raise ValueError(f"no controller file at {path}")
    data = load_fields(path)
    meta, ver = check_fields(path, data, NPZ_KEYS)
    dt = float(np.asarray(data["dt"]).ravel()[0])
    mats = {
        k: np.asarray(data[k], dtype=float) for k in ("A", "B", "C", "D", "Ad", "Bd", "Cd", "Dd")
    }
    try:
        F = as_siso(state_space(*(mats[k] for k in "ABCD")), "the stored controller")
        Fd = discrete_state_space(*(mats[k] for k in ("Ad", "Bd", "Cd", "Dd")), dt)
        sos = check_sos(data["sos"])
    except Exception as e:  # shapes are checked: what remains is the content
        raise ValueError(
            f"{path.name}: the stored matrices do not form a controller ({type(e).__name__}: {e})"
        ) from None
    check_claims(path, data, meta, ver, F, Fd, sos, plant)
    return ExportedController(F=F, Fd=Fd, sos=sos, meta=meta, paths={"npz": path})


def _fmt(x):
    return "–" if x is None else f"{x:.2f}"


def _impl_text(meta):
    """The implementation check of a controller file as one table cell (pipes escaped)."""
    im = meta.get("implementation") or {}
    if not im:
        return "–"
    low = im.get("lowest_rate_hz")
    ok = lambda b: "stable" if b is True else "**unstable**"
    return (
        ("yes" if im["implementable"] else "**no**")
        + f": delay {ok(im['stable_causal'])} (\\|z\\| {im['pole_radius_causal']:.6f}); "
        f"{im['n_lags']} lags at {im['lag_hz'] / 1e3:g} kHz {ok(im['stable_causal_with_lags'])}; "
        f"lowest rate {('%g kHz' % (low / 1e3)) if low else 'none of those scanned'}"
    )


def summary_table(exported):
    """Two markdown tables of the verification numbers of ``{label: ExportedController}``:
    the discrete controllers (the worst error against the continuous one over the band in dB
    and degrees, the SOS check, the loop with the sections rounded to fixed point) and their
    loops on the plant (the slowest closed-loop pole, the worst in-band ``|S|`` of the
    discrete and of the continuous loop, the implementation check)."""
    if not exported:
        return "No controller was written."
    bits = None
    discrete, loops = [], []
    for label, e in exported.items():
        r = e.meta["verification"]
        fx = r["fixed_point"]
        bits = bits or fx["frac_bits"]
        discrete.append(
            f"| `{label}` | {e.F.nstates} | {r['band_max_db_error']:.3f} / "
            f"{r['band_max_phase_error_deg']:.2f} | {r['sos_error']:.1e} | "
            + " / ".join("stable" if ok else "**unstable**" for ok in fx["loop_stable"])
            + " |"
        )
        loops.append(
            f"| `{label}` | {r['pole_radius_max']:.6f} ({_fmt(r['decay_rate_per_s'])}) | "
            f"{r['s_band_max_db_discrete']:.2f} / {r['s_band_max_db_continuous']:.2f} | "
            f"{_impl_text(e.meta)} |"
        )
    lo, hi = next(iter(exported.values())).meta["verification"]["band_hz"]
    head_discrete = (
        f"| file | states | \\|F_d/F\\| error over {lo:g}–{hi:g} Hz: dB / ° | "
        "SOS against state space | "
        f"loop with the SOS rounded to {' / '.join(str(b) for b in bits or [])} fractional bits |\n"
        "|---|---|---|---|---|\n"
    )
    head_loops = (
        "| file | largest closed-loop \\|z\\| (decay, 1/s) | "
        "worst \\|S\\| in band: discrete / continuous (dB) | "
        "implementable (one sample of delay; lags; lowest rate) |\n"
        "|---|---|---|---|\n"
    )
    return (
        head_discrete
        + "\n".join(discrete)
        + "\n\n*The sampled loops:*\n\n"
        + head_loops
        + "\n".join(loops)
    )


def export_controllers(controllers, G, folder, sample_rate_hz, prewarp_hz, band_hz, **names):
    """Export every controller of ``controllers`` (``{label: F or None}``) that stabilises ``G``.

    Controllers that are missing or do not stabilise ``G`` in continuous time are not written,
    and neither is one whose sampled loop fails its checks; each such case gives a note saying
    why. ``names`` go to :func:`export_controller` (``input_name``, ``output_name``, units,
    ``description``). Returns ``({label: ExportedController}, [notes])``.
    """
    exported, notes = {}, []
    for label, F in controllers.items():
        if F is None:
            notes.append(f"{label}: no such controller on this model")
            continue
        if stability_decision(closed_loop(G, F).poles).answer is not True:
            notes.append(
                f"{label}: does not stabilise the complete model in continuous time "
                "(decided with the eigenvalue margin); not written"
            )
            continue
        try:
            exported[label] = export_controller(
                F, G, folder, label, sample_rate_hz, prewarp_hz, band_hz, **names
            )
        except (UnstableDiscreteLoop, InaccurateSections) as err:
            notes.append(f"{label}: not written: {err}")
            continue
        meta = exported[label].meta
        if not meta["implementable"]:
            notes.append(
                f"{label}: written, but NOT implementable on a digital controller "
                f"(the file says so): {meta['not_implementable_because']}"
            )
    return exported, notes


def delay_check(F, G, sample_rate_hz, prewarp_hz, band_hz, delay_samples=1):
    """Whether the sampled loop of ``F`` on ``G`` stays stable with ``delay_samples`` samples of
    computation delay: ``(stable, message)``, the message saying why not when it is not."""
    try:
        discretise_controller(
            F, G, sample_rate_hz, prewarp_hz, band_hz, delay_samples=delay_samples, frac_bits=()
        )
    except UnstableDiscreteLoop as err:
        return False, str(err)
    return True, f"stable with {delay_samples} sample(s) of computation delay"
