"""The FMUs through fmpy against the core's native Rust closed loop: the same computation, so
they agree to 1e-9 rad at every sample, or the FMI layer / the master has a bug.

The native run is the crate's example `paper_loop`, run as
    cargo run --release --example paper_loop -- --csv PATH
writing a CSV with a header row, a time column (`t` or `time`) and the joint angles
(`q1..q3`, `q[1]..q[3]` or `q_1..q_3`), one row per sample of the paper's scenario.
"""

import csv
import re
import subprocess

import numpy as np
import pytest

import cosim

EXAMPLE = cosim.REPO_ROOT / "examples" / "paper_loop.rs"
TOL_RAD = 1e-9


def read_native_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip() for h in rows[0]]
    body = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    tcol = next((i for i, h in enumerate(header) if h.lower() in ("t", "time", "t_s")), None)
    qcols = {}
    for i, h in enumerate(header):
        m = re.fullmatch(r"q_?\[?([1-3])\]?", h)
        if m:
            qcols[int(m.group(1))] = i
    if tcol is None or sorted(qcols) != [1, 2, 3]:
        raise ValueError(f"unrecognised native CSV header: {header}")
    return body[:, tcol], body[:, [qcols[1], qcols[2], qcols[3]]]


@pytest.fixture(scope="module")
def native_csv(tmp_path_factory):
    if not EXAMPLE.is_file():
        pytest.skip(f"native closed loop not available yet: {EXAMPLE.relative_to(cosim.REPO_ROOT)} "
                    "does not exist (the core's `paper_loop` example)")
    path = tmp_path_factory.mktemp("native") / "paper_loop.csv"
    proc = subprocess.run(
        ["cargo", "run", "--release", "--quiet", "--example", "paper_loop", "--", "--csv", str(path)],
        cwd=cosim.REPO_ROOT, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, f"paper_loop failed:\n{proc.stderr[-4000:]}"
    return read_native_csv(path)


def test_fmpy_loop_matches_native_rust_loop(native_csv, paper_run):
    t_nat, q_nat = native_csv
    h = paper_run.h
    k = np.rint(t_nat / h).astype(int)
    assert np.allclose(k * h, t_nat, atol=1e-9), "native samples are not on the Ts grid"
    inside = (k >= 0) & (k < len(paper_run.t))
    k, q_nat = k[inside], q_nat[inside]
    # the native run must cover the whole scenario, sample by sample
    assert len(np.unique(k)) >= len(paper_run.t) - 1, (
        f"native CSV covers {len(np.unique(k))} samples, the fmpy run {len(paper_run.t)}")
    diff = np.abs(paper_run.q[k] - q_nat)
    worst = int(np.argmax(diff.max(axis=1)))
    assert diff.max() <= TOL_RAD, (
        f"max |q_fmpy − q_native| = {diff.max():.3g} rad at t = {k[worst] * h:g} s")
