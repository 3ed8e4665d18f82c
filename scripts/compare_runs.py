"""Compares runs written by tests/c/fmi3_driver.c (its outputs file: float64 values in this
machine's byte order) in pairs, and prints the largest difference of each pair, absolute and
relative to the largest value of the run; fails when one exceeds --tol (relative) or when the
two runs do not have the same length.

    python scripts/compare_runs.py --tol 1e-12 a.x86_64 a.aarch64 [b.x86_64 b.aarch64 ...]
"""

import argparse
import sys
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tol", type=float, required=True)
    ap.add_argument("runs", nargs="+")
    o = ap.parse_args()
    if len(o.runs) % 2:
        ap.error("runs come in pairs")
    bad = 0
    for a, b in zip(o.runs[::2], o.runs[1::2]):
        x, y = np.fromfile(a, dtype="<f8"), np.fromfile(b, dtype="<f8")
        if x.shape != y.shape or x.size == 0:
            print(f"{Path(a).name} / {Path(b).name}: {x.size} against {y.size} values")
            bad += 1
            continue
        d = float(np.abs(x - y).max())
        scale = max(float(np.abs(x).max()), 1e-300)
        ok = d <= o.tol * scale
        bad += not ok
        print(f"{Path(a).stem}: {x.size} values, max |x86-64 - aarch64| {d:.3e} "
              f"({d / scale:.1e} of the largest){'' if ok else f' > {o.tol:g}: FAILED'}")
    print(f"{len(o.runs) // 2 - bad} passed, {bad} failed")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
