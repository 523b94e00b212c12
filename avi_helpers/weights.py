"""Weights with elliptic band edges, in which specification (40) can be stated.

Eq. (40) asks for ``|S| <= -20 dB`` over 30-200 Hz, no control action outside, and
``|S F| < -20 dB`` below 10 Hz. With the low-order shelves of
:func:`avi_helpers.design.band_weight` the weight on ``S F`` changes by a few dB between 10
and 30 Hz, so a design can never be asked for both parts at once. Elliptic filters change
their gain by tens of dB within a fraction of an octave, so

* ``W1 = g1 EHP(f_lo) ELP(f_hi) + c1`` (about ``g1`` inside 30-200 Hz, ``c1`` outside) and
* ``W2 = g2 ELP(f_sf) + c2 [+ g3 EHP(f_roll)]`` (about ``g2`` below 10 Hz, ``c2`` in the band,
  and optionally a roll-off above ``f_roll``)

state (40) directly: with ``gamma`` near 1, ``|S| <= gamma / |W1 V|`` and
``|S F| <= gamma / |W2 V|`` pointwise. EHP and ELP are analog elliptic high- and low-pass
filters (``scipy.signal.ellip``) with unit passband peak, realised as cascades of first- and
second-order sections in a real rotation form (entries of the size of the pole magnitudes, no
companion form).

:func:`elliptic_weights` builds ``(W1, W2, V)`` from the ``"elliptic"`` block of
``data/design_spec.json``; :func:`elliptic_design` runs the verified synthesis of
:mod:`avi_helpers.design` on them.
"""

import copy
import warnings

import control
import numpy as np
import scipy.signal as ss

from . import design as dsn
from .lti import matrices as _mats, state_space as _ss

__all__ = ["elliptic_filter", "band_edge_weight", "parallel", "elliptic_weights",
           "elliptic_design", "with_without_v", "ELLIPTIC_KEYS"]

#: Keys of the ``"elliptic"`` weight block (see ``data/design_spec.json``).
ELLIPTIC_KEYS = ("order", "rp_db", "rs_db", "W1_gain", "W1_floor", "W1_f_lo_hz", "W1_f_hi_hz",
                 "W2_gain", "W2_floor", "W2_f_hz")


def _cascade(a, b):
    """``a * b`` (b first)."""
    Aa, Ba, Ca, Da = _mats(a)
    Ab, Bb, Cb, Db = _mats(b)
    na, nb = Aa.shape[0], Ab.shape[0]
    A = np.block([[Ab, np.zeros((nb, na))], [Ba @ Cb, Aa]])
    return _ss(A, np.vstack([Bb, Ba @ Db]), np.hstack([Da @ Cb, Ca]), Da @ Db)


def parallel(*systems):
    """``sum(systems)`` for SISO state-space systems (block-diagonal ``A``)."""
    mats = [_mats(s) for s in systems]
    import scipy.linalg as sla
    A = sla.block_diag(*[m[0] for m in mats])
    return _ss(A, np.vstack([m[1] for m in mats]), np.hstack([m[2] for m in mats]),
               sum(m[3] for m in mats))


def _section(poles, zeros_, k):
    """``k prod(s - z)/prod(s - p)`` for one real pole or one conjugate pair (with at most as
    many zeros), in a real rotation form."""
    p = poles[0]
    if len(poles) == 1:
        a = float(np.real(p))
        if len(zeros_) == 0:            # k / (s - a)
            return _ss([[a]], [[1.0]], [[k]], [[0.0]])
        z = float(np.real(zeros_[0]))   # k (s - z)/(s - a) = k + k (a - z)/(s - a)
        return _ss([[a]], [[1.0]], [[k * (a - z)]], [[k]])
    sig, om = float(p.real), abs(float(p.imag))
    den = np.array([1.0, -2 * sig, sig ** 2 + om ** 2])
    num = np.real(np.poly(zeros_)) if len(zeros_) else np.array([1.0])
    num = k * np.concatenate([np.zeros(3 - num.size), num])
    d = num[0]                          # feedthrough
    beta1, beta0 = num[1] - d * den[1], num[2] - d * den[2]
    # C (sI - A)^-1 B = (beta1 s + beta0)/den for A = [[sig, om], [-om, sig]], B = [0, 1]^T
    A = np.array([[sig, om], [-om, sig]])
    C = np.array([[(beta0 + beta1 * sig) / om, beta1]])
    return _ss(A, [[0.0], [1.0]], C, [[d]])


def elliptic_filter(kind, f_edge_hz, order=4, rp_db=0.5, rs_db=40.0):
    """An analog elliptic low-pass (``kind="low"``) or high-pass (``"high"``) filter.

    Passband edge ``f_edge_hz``, passband ripple ``rp_db``, stopband attenuation ``rs_db``
    (``scipy.signal.ellip``); the passband peak gain is 1.

    Returns
    -------
    control.StateSpace
        ``order`` states, a cascade of first- and second-order sections.
    """
    if kind not in ("low", "high"):
        raise ValueError(f"kind must be 'low' or 'high', got {kind!r}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    for name, x in (("f_edge_hz", f_edge_hz), ("rp_db", rp_db), ("rs_db", rs_db)):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(x) and x > 0):
            raise ValueError(f"{name} must be a positive finite number, got {x!r}")
    if not rs_db > rp_db:
        raise ValueError(f"rs_db ({rs_db}) must exceed rp_db ({rp_db})")
    z, p, k = ss.ellip(int(order), float(rp_db), float(rs_db), 2 * np.pi * float(f_edge_hz),
                       btype=kind, analog=True, output="zpk")
    # sections: each pole pair takes one zero pair (nearest in magnitude) or up to two real
    # zeros, each real pole one real zero, while they last
    tiny = lambda q: abs(q.imag) <= 1e-9 * max(1.0, abs(q))
    zpair = sorted([q for q in z if not tiny(q) and q.imag > 0], key=abs)
    zreal = [float(q.real) for q in z if tiny(q)]
    ppair = sorted([q for q in p if not tiny(q) and q.imag > 0], key=abs)
    preal = [float(q.real) for q in p if tiny(q)]
    out = None
    for q in ppair:
        if zpair:
            zq = zpair.pop(0)
            zz = [zq, np.conj(zq)]
        else:
            zz = [zreal.pop() for _ in range(min(2, len(zreal)))]
        sec = _section([q, np.conj(q)], zz, 1.0)
        out = sec if out is None else _cascade(out, sec)
    for a in preal:
        zz = [zreal.pop()] if zreal else []
        sec = _section([complex(a)], zz, 1.0)
        out = sec if out is None else _cascade(out, sec)
    if zpair or zreal:
        raise RuntimeError("elliptic filter has more zeros than its sections can hold")
    # scale to unit passband peak
    f_grid = np.geomspace(f_edge_hz / 30, f_edge_hz * 30, 4000)
    h = np.abs(ss.freqs_zpk(z, p, k, 2 * np.pi * f_grid)[1])     # same shape as the cascade (tested)
    h = h * abs(dsn.freqresp(out, [2 * np.pi * f_edge_hz])[0]) / abs(ss.freqs_zpk(z, p, k, [2 * np.pi * f_edge_hz])[1][0])
    pas = f_grid <= f_edge_hz if kind == "low" else f_grid >= f_edge_hz
    A, B, C, D = _mats(out)
    g = 1.0 / h[pas].max()
    return _ss(A, B, C * g, D * g)


def band_edge_weight(gain, floor, f_hp_hz=None, f_lp_hz=None, order=4, rp_db=0.5, rs_db=40.0):
    """``gain EHP(f_hp_hz) ELP(f_lp_hz) + floor`` (either filter left out when its edge is None).

    About ``gain`` (within the ripple) between the edges and ``floor`` (plus ``gain`` times the
    stopband level) outside; biproper when ``floor > 0``.
    """
    for name, x in (("gain", gain), ("floor", floor)):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(x) and x >= 0):
            raise ValueError(f"{name} must be a non-negative finite number, got {x!r}")
    if f_hp_hz is None and f_lp_hz is None:
        raise ValueError("give at least one of f_hp_hz and f_lp_hz")
    if f_hp_hz is not None and f_lp_hz is not None and not f_hp_hz < f_lp_hz:
        raise ValueError(f"need f_hp_hz < f_lp_hz, got {f_hp_hz} and {f_lp_hz}")
    parts = []
    if f_hp_hz is not None:
        parts.append(elliptic_filter("high", f_hp_hz, order, rp_db, rs_db))
    if f_lp_hz is not None:
        parts.append(elliptic_filter("low", f_lp_hz, order, rp_db, rs_db))
    filt = parts[0] if len(parts) == 1 else _cascade(parts[1], parts[0])
    A, B, C, D = _mats(filt)
    return _ss(A, B, C * float(gain), D * float(gain) + float(floor))


def elliptic_weights(G, params):
    """``(W1, W2, V)`` from the ``"elliptic"`` parameter block.

    ``params`` holds :data:`ELLIPTIC_KEYS`; optionally ``W2_roll_gain`` and ``W2_roll_hz``
    (a roll-off ``W2_roll_gain EHP(W2_roll_hz)`` added to ``W2``), and ``V`` as in
    :func:`avi_helpers.design.weights_from_params` (``None``: ``V = 1``).
    """
    if not isinstance(params, dict):
        raise ValueError("params must be a dict")
    missing = [k for k in ELLIPTIC_KEYS if k not in params]
    if missing:
        raise ValueError(f"elliptic weight parameters lack {missing}")
    o, rp, rs = params["order"], params["rp_db"], params["rs_db"]
    W1 = band_edge_weight(params["W1_gain"], params["W1_floor"], params["W1_f_lo_hz"],
                          params["W1_f_hi_hz"], o, rp, rs)
    W2 = band_edge_weight(params["W2_gain"], params["W2_floor"], None, params["W2_f_hz"], o, rp, rs)
    if params.get("W2_roll_gain"):
        W2 = parallel(W2, band_edge_weight(params["W2_roll_gain"], 0.0, params["W2_roll_hz"],
                                           None, o, rp, rs))
    pv = params.get("V")
    if pv is None:
        V = 1.0
    else:
        n_v = int(pv.get("n_modes", 2))
        V = dsn.v_weight(dsn.lowest_modes(G, n_v), zeta_factor=pv.get("zeta_factor", 2.0),
                         zeta_add=pv.get("zeta_add", 0.0))
    return W1, W2, V


def elliptic_design(G, params, reduced_order=None, strict=True, **synth_kw):
    """The verified mixed-sensitivity design of eq. (41) with :func:`elliptic_weights`.

    As :func:`avi_helpers.design.mixed_sensitivity_design`, with the elliptic weight family.

    Returns
    -------
    avi_helpers.design.Design
    """
    W1, W2, V = elliptic_weights(G, params)
    P = dsn.generalized_plant(G, W1, W2, V)
    res = dsn.synthesize(P, **synth_kw)
    red = None
    if reduced_order is not None and reduced_order < res.order:
        red = dsn.reduce_controller(res.F, reduced_order, P)
        if strict and not red.closed_loop_stable:
            raise RuntimeError(f"the controller reduced to order {reduced_order} does not "
                               "stabilise the design model")
    return dsn.Design(params=copy.deepcopy(params), W1=W1, W2=W2, V=V, P=P, result=res,
                      reduced=red)


def with_without_v(G, params, reduced_order, synth_kw, design_with_v=None):
    """The design of :func:`elliptic_design` with ``V`` of ``params`` and with ``V = 1``, each
    full and reduced to ``reduced_order`` states (the comparison of Sec. 4.1).

    Returns
    -------
    dict
        ``designs`` (``"with V"``, ``"without V"`` -> :class:`~avi_helpers.design.Design`),
        ``controllers`` (``(label, "full" | "reduced")`` -> controller, or None where the
        reduction is refused or does not stabilise the design model), ``notes`` (why).

    ``design_with_v`` (a :class:`~avi_helpers.design.Design` of the same ``params``) is used
    instead of synthesising the design with ``V`` again.
    """
    p_nov = copy.deepcopy(params)
    p_nov["V"] = None
    designs = {"with V": design_with_v if design_with_v is not None else elliptic_design(G, params, **synth_kw),
               "without V": elliptic_design(G, p_nov, **synth_kw)}
    ctrl, notes = {}, []
    for lab, dz in designs.items():
        ctrl[(lab, "full")] = dz.result.F
        try:
            rc = dsn.reduce_controller(dz.result.F, int(reduced_order), dz.P)
        except ValueError as err:
            ctrl[(lab, "reduced")] = None
            notes.append(f"{lab}: no {reduced_order}-state reduction ({err})")
            continue
        ctrl[(lab, "reduced")] = rc.F if rc.closed_loop_stable else None
        if not rc.closed_loop_stable:
            notes.append(f"{lab}: the {reduced_order}-state reduction does not stabilise the design model")
    return dict(designs=designs, controllers=ctrl, notes=notes)
