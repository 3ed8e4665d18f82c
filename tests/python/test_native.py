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
def native_dir(tmp_path_factory):
    """Runs every native method once: `--method all --csv DIR/run.csv` gives DIR/run-<name>.csv."""
    if not EXAMPLE.is_file():
        pytest.fail(f"{EXAMPLE.relative_to(cosim.REPO_ROOT)} does not exist: the native closed "
                    "loop (the core's `paper_loop` example) must ship", pytrace=False)
    d = tmp_path_factory.mktemp("native")
    proc = subprocess.run(
        ["cargo", "run", "--release", "--quiet", "--example", "paper_loop", "--",
         "--method", "all", "--csv", str(d / "run.csv")],
        cwd=cosim.REPO_ROOT, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, f"paper_loop failed:\n{proc.stderr[-4000:]}"
    # stdout: a header line, then one line per method in the core's order (Method::ALL)
    order = [line.split()[0] for line in proc.stdout.splitlines()[1:] if line.strip()]
    runs = [(name, d / f"run-{name}.csv") for name in order]
    missing = [str(p) for _, p in runs if not p.is_file()]
    assert runs and not missing, f"paper_loop did not write {missing or 'any CSV'}:\n{proc.stdout}"
    return runs


def _compare(res, path):
    t_nat, q_nat = read_native_csv(path)
    h = res.h
    k = np.rint(t_nat / h).astype(int)
    assert np.allclose(k * h, t_nat, atol=1e-9), "native samples are not on the Ts grid"
    inside = (k >= 0) & (k < len(res.t))
    k, q_nat = k[inside], q_nat[inside]
    # the native run must cover the whole scenario, sample by sample
    assert len(np.unique(k)) >= len(res.t) - 1, (
        f"native CSV covers {len(np.unique(k))} samples, the fmpy run {len(res.t)}")
    diff = np.abs(res.q[k] - q_nat)
    worst = int(np.argmax(diff.max(axis=1)))
    return float(diff.max()), float(k[worst] * h)


def test_fmpy_loop_matches_native_rust_loop(native_dir, paper_run, alloc_unit):
    """The default allocator (the paper's second-order EKF) against the native one."""
    name, path = native_dir[alloc_unit.start("method")]
    assert name == "ekf2", f"FMU default method maps to native {name!r}, expected the paper's ekf2"
    worst, at = _compare(paper_run, path)
    print(f"\n  fmpy vs native ({paper_run.method_label}): max |dq| = {worst:.3g} rad")
    assert worst <= TOL_RAD, f"max |q_fmpy - q_native| = {worst:.3g} rad at t = {at:g} s"


def test_every_method_matches_native(native_dir, alloc_unit, fmu_paths):
    """Every allocator variant: FMU `method` k is the k-th of the core's Method::ALL (the order
    paper_loop --method all runs them in). A reordering on either side shows up as a mismatch."""
    methods = cosim.allocator_methods(alloc_unit)
    assert len(methods) == len(native_dir), (
        f"FMU offers {len(methods)} methods {methods}, the core {len(native_dir)}: "
        f"{[n for n, _ in native_dir]}")
    bad = []
    for m, lab in methods:
        name, path = native_dir[m]
        res = cosim.run(fmu_paths[cosim.ALLOCATOR].parent, method=m, progress=False)
        worst, at = _compare(res, path)
        print(f"  method {m} {lab!r} vs native {name}: max |dq| = {worst:.3g} rad")
        if not worst <= TOL_RAD:
            bad.append(f"{m} {lab!r} vs {name}: {worst:.3g} rad at t = {at:g} s")
    assert not bad, "fmpy and native loops differ: " + "; ".join(bad)
