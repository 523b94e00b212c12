"""Benchmarks named in the issues, each measured against its baseline in the same run.

Writes ``results/bench.json`` as ``{name: {"ours_s", "baseline_s", "ratio", "max_rel_err"}}``
with medians over repeats (these machines are noisy: read the ratios, not the times).

``load_5000_sparse``: load a 5,000-DOF sparse model file and run the modal analysis, against
the same with a dense eigensolver (see ``bench_model_io.py``).

``frf_84_1e4``: frequency response of a synthetic 84-state lightly damped modal model
(41 mode pairs from 4 to 1900 Hz plus 2 real poles, D = 1) at 1e4 frequencies, by the
vectorised modal sum of ``ModalForm.frf`` against ``control.frequency_response``.
"""

import json
import sys

import control
import numpy as np

from avi_helpers.paths import output_dirs
from avi_helpers.realization import ModalForm
from bench_model_io import bench_load_sparse, median_time


def synthetic_modal_model(seed=0):
    """84 states: 41 pairs (4-1900 Hz, 1-15 % damping) and 2 real poles; D = 1."""
    rng = np.random.default_rng(seed)
    f = np.geomspace(4.0, 1900.0, 41)
    zeta = rng.uniform(0.01, 0.15, f.size)
    blocks, b, c = [], [], []
    for fi, zi in zip(f, zeta):
        w0 = 2 * np.pi * fi
        sig, wd = -zi * w0, w0 * np.sqrt(1 - zi**2)
        blocks.append(np.array([[sig, wd], [-wd, sig]]))
        b += [rng.uniform(0.5, 2.0), 0.0]
        c += list(rng.normal(size=2) * w0 * 1e-2)
    for p in (-2 * np.pi * 243.2, -2 * np.pi * 8546.6):
        blocks.append(np.array([[p]]))
        b.append(1.0)
        c.append(1e-2 * abs(p))
    from scipy.linalg import block_diag

    return control.ss(block_diag(*blocks), np.array(b)[:, None], np.array(c)[None, :], 1.0)


def bench_frf(repeat=7):
    sys_ = synthetic_modal_model()
    mf = ModalForm(sys_)
    w = 2 * np.pi * np.geomspace(1.0, 2e3, 10_000)
    base_s, h_base = median_time(lambda: control.frequency_response(sys_, w).complex.ravel(), repeat)
    ours_s, h_ours = median_time(lambda: mf.frf(w), repeat)
    err = float(np.max(np.abs(h_ours - h_base) / np.abs(h_base)))
    return {"ours_s": ours_s, "baseline_s": base_s, "ratio": base_s / ours_s, "max_rel_err": err,
            "repeats": repeat}


def main():
    root, _, _ = output_dirs()
    results = {"frf_84_1e4": bench_frf(), "load_5000_sparse": bench_load_sparse()}
    for name, r in results.items():
        print(f"{name}: ours {r['ours_s'] * 1e3:.2f} ms, baseline {r['baseline_s'] * 1e3:.2f} ms, "
              f"ratio {r['ratio']:.1f}x, max rel err {r['max_rel_err']:.2e} (median of {r['repeats']})")
    (root / "bench.json").write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
