"""Helpers for the avi-repro notebooks.

The package reproduces C. Olsson, "Structure Flexibility Impacts on Robust Active
Vibration Isolation Using Mixed Sensitivity Optimisation" (2005). Modules by concept:

``paths``        repository, data and output folders
``modal``        n-DOF mechanical systems: modes, modal mass/damping, H_xu, H_1, H_2, h_r
``realization``  first-order and modal state-space forms, per-mode subsystems, fast FRFs
``reduction``    Gramians, HSVs, balanced and modal truncation, error bounds, H-inf norm
``engine``       the engine / torque-rod / flexible-subframe model
``design``       weights, the generalized plant of eq. (41), verified synthesis
``robustness``   S, T, S F, Delta and margins
``plotting``     one figure style, Bode-magnitude axes in Hz and dB, figure saving
``values``       the per-notebook values JSON and the comparison table
``reproduce``    the headless runner
"""

__version__ = "0.1.0"
