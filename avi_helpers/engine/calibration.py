"""Calibration of the engine-mount and B1 stiffnesses to Table 1's engine rigid-body modes.

The paper gives no stiffness data, only the eigenmodes of Table 1. The six engine
rigid-body modes (Table 1, modes 3-8: 4.1, 5.1, 7.4, 8.4, 9.1, 14.7 Hz, natural-frequency
column) are governed by the engine mounts and the torque-rod's soft B1. The calibration
adjusts the free stiffness parameters listed in ``calibration.free`` of the parameter file
(in log space, bounded to a factor ``BOUND`` = 6 about their start values) to minimise

    sum_i (log f_i / f_i^target)^2 + w^2 sum_j (log p_j / p_j^start)^2,

where ``f_i`` are the undamped natural frequencies ``|lambda_i| / (2 pi)`` of the six
lowest complex poles (sorted) and ``w`` the prior weight. The rest of the model (subframe,
torque-rod, other bushings) is not calibrated.
"""

import copy

import numpy as np
import scipy.optimize as so

from . import build_engine_model, plain, set_value

__all__ = ["engine_mode_frequencies", "calibrate", "calibration_residual"]

#: Bound of the fit: each free parameter stays within this factor of its start value.
BOUND = 6.0


def engine_mode_frequencies(model, n=6):
    """Natural frequencies (Hz) ``|lambda| / 2 pi`` of the ``n`` lowest complex pole pairs."""
    s = model.system
    nd = s.n
    Minv = np.linalg.inv(s.M)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ s.K, -Minv @ s.C]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 1e-6 * np.abs(lam)]
    return np.sort(np.abs(lam))[:n] / (2 * np.pi)


def _apply(params, free, values):
    p = params
    for path, val in zip(free, values):
        bush, _, idx = path.rpartition(".k.")
        p = set_value(p, f"bushings.{bush}.k.{idx}", float(val))
    return p


def calibration_residual(params, values=None, n_flex=24):
    """Residual vector of the calibration (log-frequency errors, then weighted prior terms)."""
    cal = plain(params["calibration"])
    free, start = cal["free"], np.asarray(cal["start"], float)
    values = start if values is None else np.asarray(values, float)
    model = build_engine_model(_apply(params, free, values), n_flex=n_flex)
    f = engine_mode_frequencies(model)
    tgt = np.asarray(cal["targets_hz"], float)
    return np.concatenate([np.log(f / tgt), cal["prior_weight"] * np.log(values / start)])


def calibrate(params, n_flex=24, verbose=0):
    """Fit the free stiffnesses; return ``(calibrated_params, info)``.

    The returned parameter tree has the fitted values in place and their status set to
    ``"calibrated"``; ``info`` holds the fitted values, the model and target frequencies and
    the optimiser's message.
    """
    cal = plain(params["calibration"])
    free, start = cal["free"], np.asarray(cal["start"], float)
    res = so.least_squares(lambda z: calibration_residual(params, start * np.exp(z), n_flex),
                           np.zeros(len(free)), bounds=(np.full(len(free), -np.log(BOUND)),
                                                        np.full(len(free), np.log(BOUND))),
                           x_scale=1.0, diff_step=1e-4, verbose=verbose)
    values = start * np.exp(res.x)
    out = _apply(copy.deepcopy(params), free, values)
    model = build_engine_model(out, n_flex=n_flex)
    return out, {"free": free, "values": values.tolist(),
                 "f_model_hz": engine_mode_frequencies(model).tolist(),
                 "f_target_hz": cal["targets_hz"], "message": res.message, "nfev": res.nfev}
