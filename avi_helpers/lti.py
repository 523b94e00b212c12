"""The LTI layer: building state-space systems from matrices and reading them back.

Everything above the mechanical layers (weights, design, robustness) builds its state-space
systems through :func:`state_space` (python-control's ``ss``, with its deprecation notices
silenced and every matrix at least 2-D) and reads them through :func:`matrices` (float
copies of A, B, C, D), so that one place decides how systems are made.
"""

import warnings

import control
import numpy as np

__all__ = ["state_space", "matrices"]


def state_space(A, B, C, D):
    """``control.StateSpace`` of the four matrices (scalars and 1-D arrays promoted to 2-D)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return control.ss(np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C), np.atleast_2d(D))


def matrices(sys):
    """``(A, B, C, D)`` of a state-space system as 2-D float arrays (copies)."""
    return tuple(np.array(m, dtype=float, ndmin=2) for m in (sys.A, sys.B, sys.C, sys.D))
