"""Helpers for the avi-repro notebooks.

The package reproduces C. Olsson, "Structure Flexibility Impacts on Robust Active
Vibration Isolation Using Mixed Sensitivity Optimisation" (2005). Modules by concept:

``paths``        repository, data and output folders
``modal``        n-DOF mechanical systems: modes, modal mass/damping, H_xu, H_1, H_2, h_r
``realization``  first-order and modal state-space forms, per-mode subsystems, fast FRFs
``reduction``    Gramians, HSVs, balanced and modal truncation, error bounds, H-inf norm
``examples``     the small systems of the theory notebooks (isolator example, 2-DOF of eq. (26))
``engine``       the engine / torque-rod / flexible-subframe model
``design``       weights, the generalized plant of eq. (41), verified synthesis, controller reduction
``robustness``   S, T, S F, Delta and the margins of eqs. (43)-(47)
``uncertainty``  Monte Carlo over the engine model's mount and bushing parameters
``simulation``   closed-loop time-domain simulation with engine-like excitation
``model_io``     a user's structure from .npz / .mat / Matrix Market files, checked and reduced
``structures``   the worked user example (two-stage isolator on a plate) and large test models
``subject``      which model a notebook runs on: the engine or a user's file
``plotting``     one figure style, Bode-magnitude axes in Hz and dB, figure saving
``values``       the per-notebook values JSON and the comparison table
``reproduce``    the headless runner
"""

__version__ = "0.1.0"
