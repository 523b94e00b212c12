"""Model files: bring your own structure (M, C, K, q, v, k, c of eqs. (1), (8), (10)).

A model file describes one isolation system: the mass, damping and stiffness matrices of
eq. (1), the actuator load vector ``q``, the sensor vector ``v`` of eq. (10) and the
passive stage ``k, c`` of eq. (8) in the actuator direction. :func:`load_model` reads it,
checks it and returns a :class:`LoadedModel` whose ``system`` is a
:class:`~avi_helpers.modal.MechanicalSystem` ready for the analyses of the notebooks.

Contents (the same names in every format)
------------------------------------------
========== ========== =========================================================================
name       required   meaning
========== ========== =========================================================================
M          yes        (n, n) mass matrix, symmetric positive definite
K          yes        (n, n) stiffness matrix, symmetric positive semi-definite
C          no         (n, n) damping matrix, symmetric; not together with ``zeta``
zeta       no         modal damping ratio, a scalar or one per mode (ascending frequency), each
                      in [0, 1); not together with ``C``. Without ``C`` and ``zeta`` the model
                      is undamped (C = 0).
q          yes        (n,) actuator load vector: the actuator force ``u`` enters as ``q u``;
                      ``q^T x`` is the extension of the passive stage
v          yes        (n,) sensor vector: ``v^T x`` is the displacement seen by the
                      accelerometer (the output is ``v^T x''``)
k, c       yes        passive-stage stiffness (N/m) and damping (N s/m) in the actuator
                      direction, scalars >= 0
dof_labels no         n strings
name       no         a string for figure titles (default: the file's name)
========== ========== =========================================================================

``(n,)`` vectors may also be given as ``(n, 1)`` or ``(1, n)`` arrays and scalars as
``(1, 1)`` arrays (as MATLAB writes them). Any other name is refused (a misspelled
``zeta`` would otherwise be ignored silently).

Formats
-------
``.npz`` (``numpy.savez``): one array per name. A sparse matrix ``X`` (``M``, ``K`` or
``C``) may be stored as its CSR components ``X_data``, ``X_indices``, ``X_indptr`` and
``X_shape`` instead of a dense ``X`` (what :func:`save_model` writes for sparse input).
Pickled (object) arrays are refused.

``.mat`` (MATLAB ``save -v7`` or older; ``-v7.3`` HDF5 files are refused): one variable per
name; ``M``, ``K``, ``C`` may be MATLAB sparse matrices; ``dof_labels`` a cell array of
character vectors or a char matrix; ``name`` a character vector.

A folder of Matrix Market files (``load_model`` is given the folder)::

    my_model/
        M.mtx        required, real or integer, coordinate or array format
        K.mtx        required
        C.mtx        optional (not together with "zeta" in model.json)
        q.mtx        optional, n x 1 (else "q" in model.json)
        v.mtx        optional, n x 1 (else "v" in model.json)
        model.json   required: {"k": ..., "c": ..., and optionally "q": [...], "v": [...],
                     "zeta": ..., "dof_labels": [...], "name": "..."}

Other ``.mtx`` names and other keys of ``model.json`` are refused; other files are
ignored. A vector given both as ``.mtx`` and in ``model.json`` is refused.

Massless DOFs (e.g. the rotations of a lumped-mass model: rows and columns of ``M`` that
are all zero) are condensed statically (Guyan) before anything else, with a printed note of
how many: ``x_s = -K_ss^-1 K_sm x_m``, ``K_r = K_mm - K_ms K_ss^-1 K_sm``, the sensor
``v_r = v_m - K_ms K_ss^-1 v_s``. This is exact when the massless DOFs carry no damping and no
actuator load, and only then is it done: a model whose ``M`` is singular otherwise is refused
with the reason (damping or actuator load on a massless DOF; a massless mechanism, ``K_ss``
singular; a singular ``M`` whose null space is not a set of DOFs). ``zeta`` then counts the
modes of the condensed model.

Checks
------
Every problem is refused with a :class:`ModelFileError` (a ``ValueError``) whose message
starts with the file and names the array: unreadable or corrupt file, unknown file type,
missing or unknown arrays, non-numeric or complex data (never cast), wrong shapes,
non-square or mismatched matrices, NaN or inf, asymmetric ``M``, ``K`` or ``C`` (never
symmetrised; tolerance ``1e-9`` of the largest entry, as in ``MechanicalSystem``), ``M``
not positive definite, ``K`` not positive semi-definite, zero ``q`` or ``v``, negative
``k`` or ``c``, ``zeta`` outside [0, 1) or of the wrong length, both ``C`` and ``zeta``,
rigid-body (zero-frequency) modes without a passive stage (``k = c = 0``: nothing in the
model then describes an isolator, and the rigid-body integrators make the plant unsuitable for
the norms and the design), and, for a reduced model, ``q`` or ``v`` orthogonal to every
retained mode (the actuator, or the sensor, would see none of the analysed dynamics).

Large models and modal reduction
--------------------------------
Models with at most ``dense_max`` DOFs (default 500) are checked with dense LAPACK and
returned unchanged in physical coordinates, unless a reduction is asked for (``n_modes``
or ``f_max_hz``). Larger models are never densified: symmetry is checked on the sparse
matrices; definiteness by Sylvester's law of inertia on a symmetric sparse LDL^T
factorisation (SuperLU without off-diagonal pivoting; the number of negative pivots of
``K - sigma M`` is the number of eigenvalues below ``sigma``); and the lowest ``n_modes``
modes (default 40, or all modes below ``f_max_hz``, counted by the same inertia) come from
a shift-invert Lanczos solve (``scipy.sparse.linalg.eigsh``) with that factorisation.
The reduced system is in modal coordinates: ``M = I``, ``K = diag(omega^2)``, ``C`` the
projected damping matrix (or ``diag(2 zeta omega)``), ``q`` and ``v`` projected; numerical
rigid-body eigenvalues (at round-off level, below
:func:`~avi_helpers.modal.zero_frequency_tol`, as in
:func:`~avi_helpers.modal.undamped_modes`) are set to exactly 0.

Static correction. Modal truncation drops the static (residual) flexibility of the
neglected modes. For the force output ``H_1`` this shifts the low-frequency level by
about ``k q^T R q`` (``R`` the residual flexibility), usually small; for the acceleration
output ``H_2 = -w^2 v^T H_xu`` the residual term ``-w^2 v^T R q`` grows with frequency and
moves anti-resonances, which is exactly what the design and the pole/zero checks look at.
So by default (``static_correction=True``) the basis is augmented with one residual
attachment vector, the static response ``(K + tau M)^-1 q`` to the actuator load (``tau``
a tiny shift, ``1e-9`` of the largest eigenvalue, that keeps free structures solvable),
made mass-orthogonal to the retained modes. A Rayleigh-Ritz step keeps the retained modes
unchanged and adds one pseudo-mode above them; with it the static response of every
output to the actuator is that of the full model (up to the shift), and below the
dropped modes their contribution to ``H_1``, ``H_2`` is in error by a fraction of order
``(w / w_dropped)^2`` instead of order 1. Its damping
comes from the projected ``C``, or from the ``zeta`` entry of the first dropped mode (a
scalar ``zeta`` applies to it too). The static correction removes the static error only:
near the anti-resonances of the acceleration output the inertia of the dropped modes still
matters, so check convergence with :func:`reduction_error` against a load with more modes.
The feed-through ``v^T M^-1 q`` of the acceleration output is not corrected (the reduced
one is that of the retained basis); with a diagonal (lumped) ``M`` and a sensor on DOFs
the actuator does not load, it is zero in both.
"""

from dataclasses import dataclass, field
import json
import os
from pathlib import Path

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .modal import MechanicalSystem, zero_frequency_tol
from .paths import REPO_ROOT

__all__ = ["ModelFileError", "LoadedModel", "resolve_model_path", "load_model", "model_plants",
           "reduction_error", "save_model", "save_system",
           "REQUIRED_NAMES", "OPTIONAL_NAMES", "DEFAULT_N_MODES"]

#: Names every model file must provide.
REQUIRED_NAMES = ("M", "K", "q", "v", "k", "c")
#: Names a model file may provide.
OPTIONAL_NAMES = ("C", "zeta", "dof_labels", "name")
#: Modes kept when a large model is reduced and neither ``n_modes`` nor ``f_max_hz`` is given.
DEFAULT_N_MODES = 40

_MATRICES = ("M", "K", "C")
_CSR_PARTS = ("data", "indices", "indptr", "shape")
_SYM_RTOL = 1e-9          # symmetry tolerance, as in MechanicalSystem
_NEG_RTOL = 1e-12         # a pencil eigenvalue below -_NEG_RTOL lambda_max: K is not PSD
_SHIFT_RTOL = 1e-9        # the shift tau of the shift-invert solve, relative to lambda_max
_ORTHO_RTOL = 1e-8        # "orthogonal to every retained mode"
_MAX_MODES = 400          # most modes a reduction may keep
_DAMPED_RTOL = 1e-9       # smallest damping ratio of a pole that counts as damped


class ModelFileError(ValueError):
    """A model file that cannot be used, with the file and the offending array named.

    Attributes
    ----------
    path : str
        The file (or, for a Matrix Market folder, the file in it) at fault.
    array : str or None
        The array at fault, if one is.
    problem : str
        What is wrong.
    """

    def __init__(self, path, problem, array=None):
        self.path = str(path)
        self.array = array
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


@dataclass
class LoadedModel:
    """A loaded model file and how it was turned into the analysed system.

    Attributes
    ----------
    system : MechanicalSystem
        The system to analyse: the file's matrices in physical coordinates, or, if
        ``reduced``, the modal model (``M = I``, ``K = diag(omega^2)``).
    source : Path
        The file (or Matrix Market folder) read.
    file_format : {"npz", "mat", "mtx"}
    reduced : bool
        True if ``system`` is a modal reduction of the file's model.
    n_dof_original : int
        DOFs of the file's model.
    n_modes : int
        Eigenmodes in ``system`` (``system.n`` if not reduced); the static-correction
        pseudo-mode, if any, is not counted.
    f_max_hz : float
        Highest natural frequency among those eigenmodes (Hz).
    static_correction : bool
        True if ``system`` has the residual (static-correction) pseudo-mode as its last DOF.
    f_correction_hz : float or None
        Frequency of that pseudo-mode (Hz).
    n_rigid : int
        Zero-frequency (rigid-body) modes among the retained ones.
    damping : {"C", "zeta", "none"}
        Where the damping came from.
    sparse : bool
        True if the file held sparse matrices.
    basis : ndarray or None
        ``(n_dof_original, system.n)``: physical DOFs ``x = basis @ eta`` of the modal
        coordinates ``eta`` (None if not reduced; condensed massless DOFs are recovered
        statically).
    condensed_dofs : ndarray of int
        The file's massless DOFs, condensed statically (Guyan) before the analysis (see
        the module docstring); ``system`` has the others, in the file's order.
    """

    system: MechanicalSystem
    source: Path
    file_format: str
    reduced: bool
    n_dof_original: int
    n_modes: int
    f_max_hz: float
    static_correction: bool = False
    f_correction_hz: float = None
    n_rigid: int = 0
    damping: str = "none"
    sparse: bool = False
    basis: np.ndarray = field(default=None, repr=False)
    condensed_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int),
                                       repr=False)

    @property
    def n_condensed(self):
        """Massless DOFs of the file condensed statically (Guyan) before the analysis."""
        return int(np.size(self.condensed_dofs))

    @property
    def name(self):
        """The system's name (the file's ``name`` entry or the file's stem)."""
        return self.system.name

    def describe(self):
        """A one-line summary, e.g. for a notebook's figure captions."""
        if not self.reduced:
            how = f"{self.n_dof_original} DOFs (not reduced)"
        else:
            how = (f"{self.n_dof_original} DOFs reduced to {self.n_modes} modes up to "
                   f"{self.f_max_hz:.4g} Hz")
            if self.static_correction:
                how += f" + static correction ({self.f_correction_hz:.4g} Hz)"
        if self.n_condensed:
            how += f"; {self.n_condensed} massless DOF(s) condensed statically"
        return f"{self.name} ({self.source.name}): {how}"


# ----------------------------------------------------------------------------- reading

_ZIP_MAGIC = b"PK\x03\x04"
_ZIP_EMPTY = b"PK\x05\x06"
_NPY_MAGIC = b"\x93NUMPY"


def _read_npz(path):
    try:
        with open(path, "rb") as fh:
            head = fh.read(6)
    except OSError as err:
        raise ModelFileError(path, f"cannot open the file ({err.strerror})") from None
    if head.startswith(_NPY_MAGIC):
        raise ModelFileError(path, "is a single .npy array, not an .npz archive of named "
                                   "arrays (write it with numpy.savez)")
    if not (head.startswith(_ZIP_MAGIC) or head.startswith(_ZIP_EMPTY)):
        raise ModelFileError(path, "cannot read the file as .npz: it is not a zip archive "
                                   f"(first bytes {head[:4]!r}; numpy.savez writes a zip "
                                   "archive of .npy arrays)")
    out = {}
    with open(path, "rb") as fh:            # closed on every path, also when reading fails
        try:
            z = np.load(fh, allow_pickle=False)
        except Exception as err:   # any failure to open is a corrupt or foreign file
            raise ModelFileError(path, f"cannot read the file as .npz ({type(err).__name__}: "
                                       f"{err})") from None
        with z:
            for key in z.files:
                try:
                    out[key] = z[key]
                except ValueError as err:
                    if "pickle" in str(err):
                        raise ModelFileError(path, f"{key} is an object array (stored by "
                                                   "pickling); store numeric arrays",
                                             key) from None
                    raise ModelFileError(path, f"cannot read array {key} ({err})",
                                         key) from None
                except Exception as err:
                    raise ModelFileError(path, f"cannot read array {key}, the file is corrupt "
                                               f"({type(err).__name__}: {err})", key) from None
    return out


def _read_mat(path):
    import scipy.io as sio

    try:
        raw = sio.loadmat(path)
    except NotImplementedError:
        raise ModelFileError(path, "MATLAB v7.3 (HDF5) files are not supported; save with "
                                   "save(..., '-v7')") from None
    except Exception as err:
        raise ModelFileError(path, f"cannot read the file as MATLAB .mat "
                                   f"({type(err).__name__}: {err})") from None
    return {k: v for k, v in raw.items() if not k.startswith("__")}


def _read_mtx(path, name):
    import scipy.io as sio

    try:
        info = sio.mminfo(path)
    except Exception as err:
        raise ModelFileError(path, f"cannot read the file as Matrix Market "
                                   f"({type(err).__name__}: {err})", name) from None
    fieldname = info[4]
    if fieldname == "complex":
        raise ModelFileError(path, f"{name} is complex; the model must be real (an "
                                   "imaginary part is never dropped silently)", name)
    if fieldname not in ("real", "integer", "double"):
        raise ModelFileError(path, f"{name} has Matrix Market field {fieldname!r}; "
                                   "expected real or integer values", name)
    try:
        a = sio.mmread(path)
    except Exception as err:
        raise ModelFileError(path, f"cannot read {name} ({type(err).__name__}: {err})",
                             name) from None
    return sp.csr_matrix(a) if sp.issparse(a) else np.asarray(a)


def _read_mtx_folder(path):
    files = {p.stem: p for p in sorted(path.glob("*.mtx"))}
    allowed = ("M", "K", "C", "q", "v")
    unknown = sorted(set(files) - set(allowed))
    if unknown:
        raise ModelFileError(path, f"unknown Matrix Market file(s) "
                                   f"{', '.join(u + '.mtx' for u in unknown)}; "
                                   f"expected {', '.join(a + '.mtx' for a in allowed)}",
                             unknown[0])
    where = {}
    for req in ("M", "K"):
        if req not in files:
            raise ModelFileError(path, f"{req}.mtx is missing (a Matrix Market model folder "
                                       "needs M.mtx, K.mtx and model.json)", req)
    out = {}
    for stem, p in files.items():
        out[stem] = _read_mtx(p, stem)
        where[stem] = p
    jpath = path / "model.json"
    if not jpath.is_file():
        raise ModelFileError(path, "model.json is missing (it holds k and c, and q, v if "
                                   "there are no q.mtx, v.mtx)")
    try:
        meta = json.loads(jpath.read_text())
    except Exception as err:
        raise ModelFileError(jpath, f"cannot read the file as JSON ({type(err).__name__}: "
                                    f"{err})") from None
    if not isinstance(meta, dict):
        raise ModelFileError(jpath, f"must hold a JSON object, got {type(meta).__name__}")
    json_ok = ("q", "v", "k", "c", "zeta", "dof_labels", "name")
    bad = sorted(set(meta) - set(json_ok))
    if bad:
        raise ModelFileError(jpath, f"unknown key(s) {', '.join(bad)}; known: "
                                    f"{', '.join(json_ok)}", bad[0])
    for key, val in meta.items():
        if key in out:
            raise ModelFileError(jpath, f"{key} is given twice, in {key}.mtx and in "
                                        "model.json (ambiguous)", key)
        if key in ("name",):
            out[key] = val
        elif key == "dof_labels":
            out[key] = val if isinstance(val, list) else [val]
        else:
            out[key] = _json_array(jpath, key, val)
        where[key] = jpath
    return out, where


def _json_array(jpath, key, val):
    if isinstance(val, bool) or not _is_number_tree(val):
        raise ModelFileError(jpath, f"{key} must be a number or a list of numbers, got "
                                    f"{json.dumps(val)[:60]}", key)
    return np.asarray(val, dtype=float)


def _is_number_tree(val):
    if isinstance(val, bool):
        return False
    if isinstance(val, (int, float)):
        return True
    if isinstance(val, list):
        return all(_is_number_tree(x) for x in val)
    return False


def _assemble_csr(path, raw):
    """Replace X_data, X_indices, X_indptr, X_shape by a CSR matrix X."""
    for X in _MATRICES:
        parts = {p: raw.pop(f"{X}_{p}") for p in _CSR_PARTS if f"{X}_{p}" in raw}
        if not parts:
            continue
        if X in raw:
            raise ModelFileError(path, f"{X} is given both dense and as CSR components "
                                       f"{X}_data, ... (ambiguous)", X)
        missing = [f"{X}_{p}" for p in _CSR_PARTS if p not in parts]
        if missing:
            raise ModelFileError(path, f"{', '.join(missing)} missing: a sparse {X} needs "
                                       f"{', '.join(f'{X}_{p}' for p in _CSR_PARTS)}", X)
        for p, a in parts.items():
            _check_dtype(path, f"{X}_{p}", a, integer=(p != "data"))
        shape = tuple(int(s) for s in np.asarray(parts["shape"]).ravel())
        if len(shape) != 2:
            raise ModelFileError(path, f"{X}_shape must hold 2 integers, got {shape}", X)
        try:
            A = sp.csr_matrix((parts["data"].ravel(), parts["indices"].ravel(),
                               parts["indptr"].ravel()), shape=shape)
            A.check_format(full_check=True)
        except Exception as err:
            raise ModelFileError(path, f"{X}: inconsistent CSR components ({err})", X) from None
        raw[X] = A
    return raw


# ----------------------------------------------------------------------------- checking

def _check_dtype(path, name, a, integer=False):
    dt = a.dtype
    if dt.kind == "c":
        raise ModelFileError(path, f"{name} is complex (dtype {dt}); the model must be real "
                                   "(an imaginary part is never dropped silently)", name)
    if dt.kind in "USO" or dt.kind == "V":
        raise ModelFileError(path, f"{name} is not numeric (dtype {dt})", name)
    if dt.kind == "b":
        raise ModelFileError(path, f"{name} is boolean, not numeric", name)
    if integer and dt.kind not in "iu":
        raise ModelFileError(path, f"{name} must hold integers (dtype {dt})", name)
    if dt.kind not in "fiu":
        raise ModelFileError(path, f"{name} is not numeric (dtype {dt})", name)


def _matrix(path, name, a):
    if sp.issparse(a):
        _check_dtype(path, name, a)
        a = sp.csr_matrix(a, dtype=float)
        vals = a.data
    else:
        a = np.asarray(a)
        _check_dtype(path, name, a)
        if a.ndim != 2:
            raise ModelFileError(path, f"{name} must be a 2-D matrix, got shape {a.shape}",
                                 name)
        a = a.astype(float)
        vals = a
    if a.shape[0] != a.shape[1]:
        raise ModelFileError(path, f"{name} must be a square matrix, got shape {a.shape}", name)
    if not np.all(np.isfinite(vals)):
        bad = int(np.size(vals) - np.count_nonzero(np.isfinite(vals)))
        raise ModelFileError(path, f"{name} contains NaN or inf ({bad} entries)", name)
    return a


def _vector(path, name, a, n):
    if sp.issparse(a):
        _check_dtype(path, name, a)
        a = a.toarray()
    a = np.asarray(a)
    _check_dtype(path, name, a)
    if not (a.ndim == 1 or (a.ndim == 2 and 1 in a.shape)) or a.size != n:
        raise ModelFileError(path, f"{name} must be a vector of length {n} (the number of "
                                   f"DOFs of M), got shape {a.shape}", name)
    a = a.astype(float).ravel()
    if not np.all(np.isfinite(a)):
        raise ModelFileError(path, f"{name} contains NaN or inf", name)
    if not np.any(a):
        raise ModelFileError(path, f"{name} is zero: the {'actuator' if name == 'q' else 'sensor'}"
                                   " acts on no DOF", name)
    return a


def _scalar(path, name, a):
    a = np.asarray(a.toarray() if sp.issparse(a) else a)
    _check_dtype(path, name, a)
    if a.size != 1 or a.ndim > 2:
        raise ModelFileError(path, f"{name} must be a scalar, got shape {a.shape}", name)
    val = float(a.ravel()[0])
    if not np.isfinite(val):
        raise ModelFileError(path, f"{name} is NaN or inf", name)
    if val < 0:
        raise ModelFileError(path, f"{name} (passive stage) must be non-negative, got {val:g}",
                             name)
    return val


def _zeta(path, a):
    a = np.asarray(a)
    _check_dtype(path, "zeta", a)
    if a.ndim > 2 or (a.ndim == 2 and 1 not in a.shape):
        raise ModelFileError(path, f"zeta must be a scalar or a vector, got shape {a.shape}",
                             "zeta")
    a = a.astype(float)
    if not np.all(np.isfinite(a)):
        raise ModelFileError(path, "zeta contains NaN or inf", "zeta")
    if a.size == 0:
        raise ModelFileError(path, "zeta is empty", "zeta")
    if np.any(a < 0) or np.any(a >= 1):
        bad = a.ravel()[(a.ravel() < 0) | (a.ravel() >= 1)][0]
        raise ModelFileError(path, f"zeta must lie in [0, 1) (modal damping ratios of "
                                   f"under-damped modes), got {bad:g}", "zeta")
    return float(a.ravel()[0]) if a.size == 1 else a.ravel()


def _labels(path, a, n):
    if isinstance(a, (list, tuple)):
        items = list(a)
    else:
        arr = np.asarray(a)
        if arr.dtype.kind == "O":        # MATLAB cell array: elements are arrays of str
            items = []
            for x in arr.ravel():
                x = np.asarray(x).ravel()
                if x.dtype.kind not in "US" or x.size > 1:
                    raise ModelFileError(path, "dof_labels must hold strings", "dof_labels")
                items.append(str(x[0]) if x.size else "")
        elif arr.dtype.kind in "US":
            items = [str(x) for x in arr.ravel()]
        else:
            raise ModelFileError(path, f"dof_labels must hold strings, got dtype {arr.dtype}",
                                 "dof_labels")
    if not all(isinstance(x, str) for x in items):
        raise ModelFileError(path, "dof_labels must hold strings", "dof_labels")
    if len(items) != n:
        raise ModelFileError(path, f"dof_labels has {len(items)} entries for {n} DOFs",
                             "dof_labels")
    return [x.strip() for x in items]


def _name(path, a):
    if isinstance(a, str):
        return a
    arr = np.asarray(a)
    if arr.dtype.kind in "US" and arr.size == 1:
        return str(arr.ravel()[0])
    raise ModelFileError(path, f"name must be a string, got {arr.dtype} of shape {arr.shape}",
                         "name")


def _symmetric(path, name, A):
    if sp.issparse(A):
        scale = abs(A).max() if A.nnz else 0.0
        diff = abs(A - A.T).max() if A.nnz else 0.0
    else:
        scale = np.abs(A).max()
        diff = np.abs(A - A.T).max()
    if diff > _SYM_RTOL * max(scale, np.finfo(float).tiny):
        raise ModelFileError(path, f"{name} is not symmetric (max |{name} - {name}^T| = "
                                   f"{diff:.3g}, largest entry {scale:.3g}); it is not "
                                   "symmetrised silently", name)


def _sym_ldl(A):
    """SuperLU with a symmetric ordering and diagonal pivots: returns (lu, n_neg, n_zero) or
    (lu, None, None) if SuperLU had to pivot off the diagonal (inertia then unknown).

    With ``P A P^T = L U`` and no pivoting, ``U = D L^T`` and, by Sylvester's law of
    inertia, the signs of ``diag(U)`` count the eigenvalues of ``A`` of each sign.
    """
    lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options=dict(SymmetricMode=True))
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return lu, None, None
    d = lu.U.diagonal()
    return lu, int(np.count_nonzero(d < 0)), int(np.count_nonzero(d == 0))


# ----------------------------------------------------------------------------- loading

def _collect(path, raw, where=None):
    """Check names and types; return a dict of checked fields."""
    where = where or {}

    def src(key):
        return where.get(key, path)

    known = REQUIRED_NAMES + OPTIONAL_NAMES
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise ModelFileError(path, f"unknown array(s) {', '.join(unknown)}; a model file "
                                   f"holds {', '.join(known)}", unknown[0])
    for req in REQUIRED_NAMES:
        if req not in raw:
            raise ModelFileError(path, f"{req} is missing (required: "
                                       f"{', '.join(REQUIRED_NAMES)})", req)
    if "C" in raw and "zeta" in raw:
        raise ModelFileError(path, "both C and zeta are given (ambiguous): give a damping "
                                   "matrix C or modal damping ratios zeta, not both", "zeta")
    f = {"M": _matrix(src("M"), "M", raw["M"])}
    n = f["M"].shape[0]
    if n == 0:
        raise ModelFileError(src("M"), "M is empty (0 x 0): a model needs at least one DOF",
                             "M")
    for X in ("K", "C"):
        if X in raw:
            f[X] = _matrix(src(X), X, raw[X])
            if f[X].shape != (n, n):
                raise ModelFileError(src(X), f"{X} has shape {f[X].shape} but M has {(n, n)}",
                                     X)
    f["q"] = _vector(src("q"), "q", raw["q"], n)
    f["v"] = _vector(src("v"), "v", raw["v"], n)
    f["k"] = _scalar(src("k"), "k", raw["k"])
    f["c"] = _scalar(src("c"), "c", raw["c"])
    f["zeta"] = _zeta(src("zeta"), raw["zeta"]) if "zeta" in raw else None
    if f["zeta"] is not None and np.ndim(f["zeta"]) == 1 and f["zeta"].size > n:
        raise ModelFileError(src("zeta"), f"zeta has {f['zeta'].size} entries for {n} modes",
                             "zeta")
    f["dof_labels"] = _labels(src("dof_labels"), raw["dof_labels"], n) \
        if "dof_labels" in raw else None
    f["name"] = _name(src("name"), raw["name"]) if "name" in raw else None
    return f


def _zeta_for(path, zeta, n_needed, n_total, what):
    """Damping ratios of the first ``n_needed`` modes."""
    if np.ndim(zeta) == 0:
        return np.full(n_needed, float(zeta))
    if zeta.size < n_needed or (what == "full" and zeta.size != n_total):
        need = f"{n_total} (one per mode)" if what == "full" else f"at least {n_needed}"
        raise ModelFileError(path, f"zeta has {zeta.size} entries; this model needs a scalar "
                                   f"or {need}", "zeta")
    return zeta[:n_needed]


def _normalise_signs(T):
    idx = np.argmax(np.abs(T), axis=0)
    s = np.sign(T[idx, np.arange(T.shape[1])])
    s[s == 0] = 1.0
    return T * s


def _reduce(path, f, lam, Phi, lam_max, solve_shift, solve_M, static_correction):
    """Modal (+ static correction) reduction; returns (system arrays, record fields)."""
    M, K, q, v = f["M"], f["K"], f["q"], f["v"]
    n = M.shape[0]
    m = lam.size
    zero_tol = zero_frequency_tol(lam_max, n)
    if lam.min() < -max(_NEG_RTOL * lam_max, zero_tol):
        raise ModelFileError(path, f"K is not positive semi-definite: (K, M) has the "
                                   f"eigenvalue {lam.min():.4g}", "K")
    lam = np.where(lam <= zero_tol, 0.0, lam)
    n_rigid = int(np.count_nonzero(lam == 0.0))
    f_top = float(np.sqrt(lam.max()) / (2 * np.pi))
    for name, vec, who in (("q", q, "actuator excites"), ("v", v, "sensor sees")):
        full = float(np.sqrt(max(vec @ solve_M(vec), 0.0)))
        frac = float(np.linalg.norm(Phi.T @ vec)) / full
        if frac < _ORTHO_RTOL:
            raise ModelFileError(path, f"{name} is orthogonal to every retained mode (the {m} "
                                       f"modes up to {f_top:.4g} Hz carry a fraction "
                                       f"{frac:.1e} of it): the {who} none of them; keep more "
                                       "modes (n_modes, f_max_hz) or check the vector", name)
    basis = Phi
    corrected = False
    if static_correction and m < n:
        r = r_static = solve_shift(q)
        for _ in range(2):                     # Gram-Schmidt twice, in the M inner product
            r = r - Phi @ (Phi.T @ (M @ r))
        rn = float(np.sqrt(max(r @ (M @ r), 0.0)))
        r0 = float(np.sqrt(max(r_static @ (M @ r_static), 0.0)))
        if rn > 1e-6 * r0:
            basis = np.column_stack([Phi, r / rn])
            corrected = True
    Kp = basis.T @ (K @ basis)
    Mp = basis.T @ (M @ basis)
    lam_r, Y = sla.eigh(0.5 * (Kp + Kp.T), 0.5 * (Mp + Mp.T))
    lam_r = np.where(lam_r <= zero_tol, 0.0, lam_r)
    T = _normalise_signs(basis @ Y)
    nr = T.shape[1]
    omega = np.sqrt(lam_r)
    if f.get("C") is not None:
        Cr = T.T @ (f["C"] @ T)
        damping = "C"
    elif f["zeta"] is not None:
        z = _zeta_for(path, f["zeta"], nr, n, "reduced")
        Cr = np.diag(2 * z * omega)
        damping = "zeta"
    else:
        Cr = np.zeros((nr, nr))
        damping = "none"
    labels = [f"mode {i + 1} ({w / (2 * np.pi):.4g} Hz)" for i, w in enumerate(omega[:m])]
    if corrected:
        labels.append(f"static correction ({omega[-1] / (2 * np.pi):.4g} Hz)")
    arrays = dict(M=np.eye(nr), C=Cr, K=np.diag(lam_r), q=T.T @ q, v=T.T @ v,
                  dof_labels=labels)
    rec = dict(reduced=True, n_modes=m, f_max_hz=f_top, static_correction=corrected,
               f_correction_hz=float(omega[-1] / (2 * np.pi)) if corrected else None,
               n_rigid=n_rigid, damping=damping, basis=T)
    return arrays, rec


def _no_stage_check(path, n_rigid, f):
    if n_rigid and f["k"] == 0 and f["c"] == 0:
        raise ModelFileError(path, f"K has {n_rigid} rigid-body (zero-frequency) mode(s) and "
                                   "there is no passive stage (k = c = 0): the model does not "
                                   "describe an isolator and its rigid-body modes leave the "
                                   "plant with poles at s = 0; add the supporting stage to K "
                                   "and give its k, c", "K")


def _load_dense(path, f, n_modes, f_max_hz, static_correction):
    n = f["M"].shape[0]
    M = f["M"].toarray() if sp.issparse(f["M"]) else f["M"]
    K = f["K"].toarray() if sp.issparse(f["K"]) else f["K"]
    C = f.get("C")
    C = None if C is None else (C.toarray() if sp.issparse(C) else C)
    try:
        MechanicalSystem(M, np.zeros((n, n)) if C is None else C, K, f["q"], f["v"], f["k"],
                         f["c"], f["dof_labels"])
    except ValueError as err:
        raise ModelFileError(path, str(err), str(err).split(" ")[0]) from None
    lam, Phi = sla.eigh(K, M)
    lam_max = max(abs(lam).max(), np.finfo(float).tiny)
    lam_z = np.where(lam <= zero_frequency_tol(lam_max, n), 0.0, lam)
    reduce_ = n_modes is not None or f_max_hz is not None
    if not reduce_:
        _no_stage_check(path, int(np.count_nonzero(lam_z == 0)), f)
        if f["zeta"] is not None:
            z = _zeta_for(path, f["zeta"], n, n, "full")
            MP = M @ Phi
            C = (MP * (2 * z * np.sqrt(lam_z))) @ MP.T
            damping = "zeta"
        elif C is None:
            C = np.zeros((n, n))
            damping = "none"
        else:
            damping = "C"
        arrays = dict(M=M, C=C, K=K, q=f["q"], v=f["v"], dof_labels=f["dof_labels"])
        rec = dict(reduced=False, n_modes=n, f_max_hz=float(np.sqrt(lam_z.max()) / (2 * np.pi)),
                   n_rigid=int(np.count_nonzero(lam_z == 0)), damping=damping)
        return arrays, rec
    if f_max_hz is not None:
        m = int(np.count_nonzero(lam_z <= (2 * np.pi * f_max_hz) ** 2))
        _check_mode_count(path, m, f_max_hz, n)
    else:
        m = n_modes
    Phi = Phi[:, :m]
    tau = _SHIFT_RTOL * lam_max
    cK = sla.cho_factor(K + tau * M)
    cM = sla.cho_factor(M)
    f = dict(f, M=M, K=K, C=C)
    arrays, rec = _reduce(path, f, lam[:m], Phi, lam_max, lambda b: sla.cho_solve(cK, b),
                          lambda b: sla.cho_solve(cM, b), static_correction)
    _no_stage_check(path, rec["n_rigid"], f)
    return arrays, rec


def _check_mode_count(path, m, f_max_hz, n):
    if m == 0:
        raise ModelFileError(path, f"no mode lies below f_max_hz = {f_max_hz:g} Hz")
    if m > min(_MAX_MODES, n - 2):
        raise ModelFileError(path, f"{m} modes lie below f_max_hz = {f_max_hz:g} Hz, more than "
                                   f"the {min(_MAX_MODES, n - 2)} a reduction may keep; lower "
                                   "f_max_hz or give n_modes")


def _count_below(path, K, M, sigma):
    """Number of eigenvalues of (K, M) below ``sigma`` (Sturm count by inertia)."""
    for j in range(4):   # nudge the shift if it hits an eigenvalue exactly
        try:
            _, cnt, _ = _sym_ldl(K - (sigma * (1 + 1e-7 * j) + 1e-12 * j * abs(sigma)) * M)
        except RuntimeError:
            cnt = None
        if cnt is not None:
            return cnt
    raise ModelFileError(path, f"cannot count the modes below omega^2 = {sigma:.6g} "
                               "(singular factorisation); give n_modes instead")


def _lowest_modes(path, K, M, luK, tau, m, keep_cluster=True):
    """The lowest ``m`` modes by shift-invert Lanczos at ``-tau``, verified by a Sturm count.

    If the count just above the highest computed eigenvalue exceeds ``m`` (ARPACK missed a
    mode, or a repeated frequency is cut in two), the solve is repeated for all the modes
    below it. With ``keep_cluster``, modes equal (to 1e-6) to the ``m``-th are kept too, so
    that a repeated frequency is never split arbitrarily.
    """
    n = K.shape[0]
    op = spla.LinearOperator((n, n), matvec=luK.solve, dtype=float)
    v0 = np.random.default_rng(0).standard_normal(n)      # deterministic start vector
    k = m
    for attempt in range(3):
        ncv = None if attempt == 0 else min(n - 1, max(3 * k, k + 30))
        try:
            lam, Phi = spla.eigsh(K, k=k, M=M, sigma=-tau, OPinv=op, which="LM", v0=v0,
                                  ncv=ncv)
        except spla.ArpackError as err:       # includes ArpackNoConvergence
            raise ModelFileError(path, f"the eigen-solver did not converge for the lowest {k} "
                                       f"modes ({err})") from None
        order = np.argsort(lam)
        lam, Phi = lam[order], Phi[:, order]
        top = lam[m - 1] + 1e-6 * abs(lam[m - 1]) + tau
        cnt = _count_below(path, K, M, top)
        found = int(np.count_nonzero(lam < top))
        if cnt == found:
            keep = found if keep_cluster and found <= min(_MAX_MODES, n - 2) else m
            return lam[:keep], Phi[:, :keep]
        k = cnt + 1 if cnt + 1 <= n - 2 else cnt
        if k > min(_MAX_MODES, n - 2):
            break
    raise ModelFileError(path, f"the eigen-solver found {found} of the {cnt} modes below "
                               f"{np.sqrt(max(top, 0.0)) / (2 * np.pi):.4g} Hz (Sturm count); "
                               "the reduction cannot be trusted")


def _load_sparse(path, f, n_modes, f_max_hz, static_correction):
    M, K = sp.csr_matrix(f["M"]), sp.csr_matrix(f["K"])
    C = f.get("C")
    C = None if C is None else sp.csr_matrix(C)
    n = M.shape[0]
    for name, A in (("M", M), ("K", K)) + ((("C", C),) if C is not None else ()):
        _symmetric(path, name, A)
    dM, dK = M.diagonal(), K.diagonal()
    if np.any(dM <= 0):
        i = int(np.flatnonzero(dM <= 0)[0])
        raise ModelFileError(path, f"M is not positive definite: diagonal entry {i} is "
                                   f"{dM[i]:.4g}", "M")
    if np.any(dK < 0):
        i = int(np.flatnonzero(dK < 0)[0])
        raise ModelFileError(path, f"K is not positive semi-definite: diagonal entry {i} is "
                                   f"{dK[i]:.4g}", "K")
    try:
        luM, neg, zero = _sym_ldl(M)
    except RuntimeError:
        raise ModelFileError(path, "M is singular (not positive definite)", "M") from None
    if neg is None:          # a zero pivot forced pivoting: M is not positive definite
        raise ModelFileError(path, "M is not positive definite (zero pivot in its LDL^T "
                                   "factorisation)", "M")
    if neg or zero:
        raise ModelFileError(path, f"M is not positive definite: {neg + zero} eigenvalue(s) "
                                   "<= 0 (non-positive pivots of its LDL^T factorisation)", "M")
    lam_max = float(max((dK / dM).max(), np.finfo(float).tiny))   # order of lambda_max
    tau = _SHIFT_RTOL * lam_max
    # K + tau M is positive definite iff K has no eigenvalue (of the pencil) below -tau;
    # elimination without pivoting then meets only positive pivots, so a singular
    # factorisation, an off-diagonal pivot or a negative pivot all mean "not PSD".
    try:
        luK, neg, zero = _sym_ldl(K + tau * M)
    except RuntimeError:
        neg = zero = None
    if neg is None or neg or zero:
        count = f"{neg + zero} eigenvalue(s)" if neg is not None else "eigenvalue(s)"
        raise ModelFileError(path, f"K is not positive semi-definite: (K, M) has {count} "
                                   f"at or below {-tau:.3g}", "K")
    if f_max_hz is not None:
        m = _count_below(path, K, M, (2 * np.pi * f_max_hz) ** 2)
        _check_mode_count(path, m, f_max_hz, n)
    else:
        m = n_modes
    lam, Phi = _lowest_modes(path, K, M, luK, tau, m, keep_cluster=f_max_hz is None)
    f = dict(f, M=M, K=K, C=C)
    arrays, rec = _reduce(path, f, lam, Phi, lam_max, luK.solve, luM.solve, static_correction)
    _no_stage_check(path, rec["n_rigid"], f)
    return arrays, rec


def resolve_model_path(model_path):
    """A notebook parameter ``model_path`` as a path: relative paths are taken from the
    repository root (as :func:`avi_helpers.paths.output_dirs` does), so that a run gives the
    same result from any working directory; ``None`` stays ``None`` (the built-in model).
    """
    if model_path is None:
        return None
    p = Path(model_path).expanduser()
    return p if p.is_absolute() else REPO_ROOT / p


def load_model(path, n_modes=None, f_max_hz=None, *, static_correction=True, dense_max=500,
               name=None):
    """Read, check and (for large models) reduce a model file; see the module docstring.

    Parameters
    ----------
    path : str or Path
        A ``.npz`` or ``.mat`` file, or a folder of Matrix Market files (or its
        ``model.json``). Relative paths are taken from the working directory (see
        :func:`resolve_model_path` for notebook parameters).
    n_modes : int, optional
        Reduce to the lowest ``n_modes`` modes. Default: no reduction for models of at most
        ``dense_max`` DOFs, :data:`DEFAULT_N_MODES` for larger ones.
    f_max_hz : float, optional
        Reduce to all modes below this frequency (Hz) instead (not with ``n_modes``).
    static_correction : bool
        Add the residual-flexibility pseudo-mode to a reduced model (see the module
        docstring).
    dense_max : int
        Largest model checked and reduced with dense methods; larger ones are never
        densified and always reduced.
    name : str, optional
        Name of the system (default: the file's ``name`` entry, else the file's stem).

    Returns
    -------
    LoadedModel
        ``.system`` is the :class:`~avi_helpers.modal.MechanicalSystem` to analyse.

    Raises
    ------
    ModelFileError
        For any problem with the file (the message names the file, the array and the
        problem).
    ValueError
        For invalid arguments (``n_modes`` and ``f_max_hz`` together, ``n_modes < 1``).
    """
    if n_modes is not None and f_max_hz is not None:
        raise ValueError("give n_modes or f_max_hz, not both")
    if n_modes is not None and (int(n_modes) != n_modes or n_modes < 1):
        raise ValueError(f"n_modes must be a positive integer, got {n_modes!r}")
    if f_max_hz is not None and not (np.isfinite(f_max_hz) and f_max_hz > 0):
        raise ValueError(f"f_max_hz must be positive and finite, got {f_max_hz!r}")
    if path is None or not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path must be a model file or folder (str or Path), got "
                         f"{type(path).__name__}")
    path = Path(path)
    where = None
    if path.name == "model.json" and path.is_file():   # the folder's description file
        path = path.parent
    if path.is_dir():
        fmt = "mtx"
        raw, where = _read_mtx_folder(path)
    elif not path.exists():
        raise ModelFileError(path, "no such file or folder")
    elif path.suffix.lower() == ".npz":
        fmt = "npz"
        raw = _assemble_csr(path, _read_npz(path))
    elif path.suffix.lower() == ".mat":
        fmt = "mat"
        raw = _read_mat(path)
    else:
        raise ModelFileError(path, f"unknown model file type {path.suffix or '(none)'!r}; "
                                   "expected .npz, .mat or a folder of .mtx files")
    f = _collect(path, raw, where)
    n_file = f["M"].shape[0]
    sparse_in = any(sp.issparse(f.get(X)) for X in _MATRICES)
    f, massless, recover = _condense_massless(path, f)
    n = f["M"].shape[0]
    if n_modes is not None and n_modes >= n:
        raise ValueError(f"n_modes = {n_modes} must be less than the {n} DOFs of the model")
    if n > dense_max:
        if n_modes is None and f_max_hz is None:
            n_modes = min(DEFAULT_N_MODES, n - 2)
        if n_modes is not None and n_modes > n - 2:
            raise ValueError(f"n_modes = {n_modes} must be at most n - 2 = {n - 2} for a "
                             "sparse model")
    try:
        if n <= dense_max:
            arrays, rec = _load_dense(path, f, n_modes, f_max_hz, static_correction)
        else:
            arrays, rec = _load_sparse(path, f, n_modes, f_max_hz, static_correction)
    except ModelFileError as err:
        if err.array == "M" and "positive definite" in err.problem:
            raise ModelFileError(err.path, f"{err.problem}; M is singular or indefinite in a "
                                           "way static condensation cannot fix (only DOFs "
                                           "whose rows and columns of M are all zero, massless "
                                           "DOFs, are condensed)", "M") from None
        raise
    sys_name = name or f["name"] or (path.name if path.is_dir() else path.stem)
    try:
        system = MechanicalSystem(arrays["M"], arrays["C"], arrays["K"], arrays["q"],
                                  arrays["v"], f["k"], f["c"], arrays["dof_labels"], sys_name)
    except ValueError as err:
        raise ModelFileError(path, f"the {'reduced' if rec['reduced'] else ''} model is not "
                                   f"valid: {err}") from None
    if massless.size and rec.get("basis") is not None:
        rec["basis"] = recover(rec["basis"])
    return LoadedModel(system=system, source=path, file_format=fmt, n_dof_original=n_file,
                       sparse=sparse_in, condensed_dofs=massless, **rec)


def _condense_massless(path, f):
    """Static (Guyan) condensation of the massless DOFs (zero rows and columns of M).

    A massless DOF without damping and without actuator load obeys an algebraic equation,
    ``K_sm x_m + K_ss x_s = 0``: eliminating ``x_s = -K_ss^-1 K_sm x_m`` is exact, giving
    ``K_r = K_mm - K_ms K_ss^-1 K_sm``, ``M_r = M_mm``, ``C_r = C_mm``, ``q_r = q_m`` and
    ``v_r = v_m - K_ms K_ss^-1 v_s``. Returns ``(f, massless indices, recover)`` where
    ``recover(X_m)`` gives the full DOFs of condensed-coordinate vectors (columns).
    """
    M = f["M"]
    n = M.shape[0]
    rowmass = (np.asarray(abs(M).sum(axis=1)).ravel() if sp.issparse(M)
               else np.abs(M).sum(axis=1))
    s_idx = np.flatnonzero(rowmass == 0)
    if s_idx.size == 0:
        return f, s_idx, None
    m_idx = np.flatnonzero(rowmass != 0)
    labels = f["dof_labels"]
    which = (", ".join(labels[i] for i in s_idx[:5]) if labels is not None
             else "index " + ", ".join(str(i) for i in s_idx[:5])) \
        + (", ..." if s_idx.size > 5 else "")
    if m_idx.size == 0:
        raise ModelFileError(path, "M is zero: no DOF carries mass", "M")
    C = f.get("C")
    if C is not None:
        Cs = C[s_idx] if sp.issparse(C) else C[s_idx, :]
        if (abs(Cs).max() if sp.issparse(Cs) else np.abs(Cs).max()) > 0:
            raise ModelFileError(path, f"M is singular: {s_idx.size} DOF(s) carry no mass "
                                       f"({which}) and C damps them, so they have first-order "
                                       "dynamics that static condensation cannot represent; "
                                       "give them mass or move the damping", "M")
    if np.any(f["q"][s_idx]):
        raise ModelFileError(path, f"M is singular: {s_idx.size} DOF(s) carry no mass "
                                   f"({which}) and the actuator loads them (q), so the "
                                   "passive-stage extension q^T x would follow the actuator "
                                   "force instantly (a feed-through eq. (8) has no term for); "
                                   "give them mass or apply q to DOFs with mass", "M")

    def part(A, r, c):
        A = A.tocsr()[r][:, c] if sp.issparse(A) else A[np.ix_(r, c)]
        return A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)

    K = f["K"]
    if s_idx.size * m_idx.size > 4e7:
        raise ModelFileError(path, f"{s_idx.size} massless DOF(s) ({which}) with "
                                   f"{m_idx.size} DOFs with mass: too large to condense "
                                   "here; condense them in the FE code", "M")
    Kss, Ksm = part(K, s_idx, s_idx), part(K, s_idx, m_idx)
    try:
        cho = sla.cho_factor(Kss)
        ok = np.all(np.isfinite(cho[0]))
    except (np.linalg.LinAlgError, ValueError):
        ok = False
    if ok:   # Cholesky succeeds on nearly singular matrices too: check the conditioning
        d = np.abs(np.diag(cho[0]))
        ok = d.min() > 1e-7 * d.max()
    if not ok:
        raise ModelFileError(path, f"M is singular in a way static condensation cannot fix: "
                                   f"{s_idx.size} DOF(s) carry no mass ({which}) and K "
                                   "restricted to them is singular or not positive definite "
                                   "(a massless mechanism: nothing holds those DOFs)", "M")
    X = sla.cho_solve(cho, Ksm)                          # K_ss^-1 K_sm
    Kr = part(K, m_idx, m_idx) - Ksm.T @ X
    Kr = 0.5 * (Kr + Kr.T)
    out = dict(f)
    out["M"] = part(M, m_idx, m_idx)
    out["K"] = Kr
    if C is not None:
        out["C"] = part(C, m_idx, m_idx)
    out["q"] = f["q"][m_idx]
    out["v"] = f["v"][m_idx] - X.T @ f["v"][s_idx]
    if not np.any(out["v"]):
        raise ModelFileError(path, "v is zero after condensing the massless DOFs: the sensor "
                                   "sees none of the DOFs with mass", "v")
    if labels is not None:
        out["dof_labels"] = [labels[i] for i in m_idx]
    print(f"{Path(path).name}: {s_idx.size} massless DOF(s) ({which}) condensed statically "
          f"(Guyan); {m_idx.size} DOFs with mass remain")

    def recover(Xm):
        full = np.zeros((n, Xm.shape[1]))
        full[m_idx] = Xm
        full[s_idx] = -X @ Xm
        return full

    return out, s_idx, recover


def model_plants(model, outputs=("force", "accel")):
    """The open-loop plants of a loaded model, refused unless asymptotically stable.

    Parameters
    ----------
    model : LoadedModel
    outputs : sequence of {"force", "accel", "disp"}
        Outputs of :func:`avi_helpers.realization.first_order_ss`: total transmitted force
        (eq. (8)), acceleration (eq. (10)), displacement.

    Returns
    -------
    dict
        ``{output: control.StateSpace}`` from the actuator force ``u``, with ``2 n`` states.

    Raises
    ------
    ModelFileError
        If a plant has a pole with damping ratio below 1e-9 (an undamped or rigid-body
        mode): the H-infinity norms, Gramians and the design of the notebooks need a
        stable plant, and would otherwise fail deep inside slycot or return the L-inf norm.
    """
    from .realization import first_order_ss

    if not isinstance(model, LoadedModel):
        raise ValueError(f"expected a LoadedModel, got {type(model).__name__}")
    plants = {}
    for out in outputs:
        G = first_order_ss(model.system, out)
        lam = np.linalg.eigvals(np.asarray(G.A))
        mag = np.abs(lam)
        # a pole counts as damped if its damping ratio -Re/|lambda| exceeds 1e-9 (round-off
        # scatters undamped poles to either side of the axis); poles at 0 never do
        bad = lam.real >= -_DAMPED_RTOL * np.maximum(mag, 1e-12 * max(mag.max(), 1.0))
        if np.any(bad):
            raise ModelFileError(model.source, f"the {out} plant has {int(bad.sum())} "
                                               "undamped pole(s) (damping ratio below "
                                               f"{_DAMPED_RTOL:g}, largest real part "
                                               f"{lam.real.max():.3g}): undamped or "
                                               "rigid-body modes; give damping (C or zeta) "
                                               "and support the structure")
        plants[out] = G
    return plants


def reduction_error(model, reference, f_hz, outputs=("force", "accel")):
    """How much a reduction changes the exact responses: ``model`` against ``reference``.

    Typically ``reference`` is the same file loaded with more modes (e.g. twice as many,
    or unreduced if it is small): the convergence check of a modal truncation.

    Parameters
    ----------
    model, reference : LoadedModel
    f_hz : array_like
        Frequencies (Hz) to compare at.
    outputs : sequence of {"force", "accel", "disp"}

    Returns
    -------
    dict
        ``{output: {"max_rel": ..., "f_at_max_hz": ..., "median_rel": ...}}`` of
        ``|H - H_ref| / |H_ref|`` over ``f_hz`` (the maximum is usually at an anti-resonance
        of the acceleration output, where ``|H_ref|`` is small).
    """
    from .realization import first_order_ss, frequency_response

    f_hz = np.asarray(f_hz, dtype=float)
    w = 2 * np.pi * f_hz
    out = {}
    for o in outputs:
        h = frequency_response(first_order_ss(model.system, o), w)
        h_ref = frequency_response(first_order_ss(reference.system, o), w)
        rel = np.abs(h - h_ref) / np.abs(h_ref)
        i = int(np.argmax(rel))
        out[o] = {"max_rel": float(rel[i]), "f_at_max_hz": float(f_hz[i]),
                  "median_rel": float(np.median(rel))}
    return out


# ----------------------------------------------------------------------------- writing

def save_model(path, M, K, q, v, k, c, C=None, zeta=None, dof_labels=None, name=None):
    """Write a model file that :func:`load_model` reads; the format follows ``path``.

    Parameters
    ----------
    path : str or Path
        ``*.npz`` (compressed; sparse matrices as CSR components), ``*.mat`` (MATLAB v5,
        sparse kept sparse) or a folder name without a suffix (Matrix Market files plus
        ``model.json``, created if missing).
    M, K, C : array_like or scipy.sparse matrix
        Mass, stiffness and (optional) damping matrices.
    q, v : array_like
        Actuator load and sensor vectors.
    k, c : float
        Passive stage in the actuator direction.
    zeta : float or array_like, optional
        Modal damping ratios (not with ``C``).
    dof_labels : list of str, optional
    name : str, optional

    Returns
    -------
    Path
        The written file or folder.
    """
    if C is not None and zeta is not None:
        raise ValueError("give C or zeta, not both")
    path = Path(path)
    arrays = {"M": M, "K": K, "C": C}
    extra = {"q": np.asarray(q, dtype=float).ravel(), "v": np.asarray(v, dtype=float).ravel(),
             "k": float(k), "c": float(c)}
    if zeta is not None:
        extra["zeta"] = np.asarray(zeta, dtype=float)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        out = {}
        for X, A in arrays.items():
            if A is None:
                continue
            if sp.issparse(A):
                A = sp.csr_matrix(A)
                out.update({f"{X}_data": A.data, f"{X}_indices": A.indices,
                            f"{X}_indptr": A.indptr, f"{X}_shape": np.array(A.shape)})
            else:
                out[X] = np.asarray(A)
        out.update({key: np.asarray(val) for key, val in extra.items()})
        if dof_labels is not None:
            out["dof_labels"] = np.array([str(s) for s in dof_labels])
        if name is not None:
            out["name"] = np.array(str(name))
        np.savez_compressed(path, **out)
    elif suffix == ".mat":
        import scipy.io as sio

        out = {X: (sp.csc_matrix(A) if sp.issparse(A) else np.asarray(A))
               for X, A in arrays.items() if A is not None}
        out.update(extra)
        if dof_labels is not None:
            out["dof_labels"] = np.array([str(s) for s in dof_labels], dtype=object)
        if name is not None:
            out["name"] = str(name)
        sio.savemat(path, out)
    elif suffix == "":
        import scipy.io as sio

        path.mkdir(parents=True, exist_ok=True)
        for X, A in arrays.items():
            if A is not None:
                sio.mmwrite(path / f"{X}.mtx", sp.coo_matrix(A) if sp.issparse(A)
                            else sp.coo_matrix(np.asarray(A, dtype=float)))
        meta = {key: (val.tolist() if isinstance(val, np.ndarray) else val)
                for key, val in extra.items()}
        if dof_labels is not None:
            meta["dof_labels"] = [str(s) for s in dof_labels]
        if name is not None:
            meta["name"] = str(name)
        (path / "model.json").write_text(json.dumps(meta) + "\n")
    else:
        raise ValueError(f"unknown model file type {path.suffix!r}: use .npz, .mat or a folder "
                         "name without a suffix (Matrix Market)")
    return path


def save_system(path, system, **kw):
    """Write a :class:`~avi_helpers.modal.MechanicalSystem` with :func:`save_model`."""
    if not isinstance(system, MechanicalSystem):
        raise ValueError(f"expected a MechanicalSystem, got {type(system).__name__}")
    return save_model(path, system.M, system.K, system.q, system.v, system.k, system.c,
                      C=system.C, dof_labels=system.dof_labels, name=system.name, **kw)
