"""`make bench-study`: the study's cases per second, (1) the native runner against the FMU master,
one process, on the same cases; (2) the Dask study on LocalClusters of 1 and 2 workers, run
alternately REPEATS times each and the best kept, and the scaling from one to two. Prints a Markdown table and writes it into OUT/bench-study.md."""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import study  # noqa: E402
import study_case as sc  # noqa: E402


def paths(n_cases: int, horizon: float) -> tuple[float, float]:
    geo = sc.geometry(n_cases, 1)
    methods, _ranges = study.describe(sc.BINARY)
    lines = [sc.case_line(f"{m}:noise:0.0001:{i}", m, "noise", 1e-4, 1, i, q0, tgt)
             for m in methods for i, _s, q0, tgt in geo]
    t = time.perf_counter()
    native = sc.run_native(lines, horizon)
    tn = time.perf_counter() - t
    t = time.perf_counter()
    fmu = sc.run_fmu_batch(lines, horizon)
    tf = time.perf_counter() - t
    assert [r[0] for r in native] == [r[0] for r in fmu]
    return len(lines) / tn, len(lines) / tf


def dask_rate(workers: int, cases: int, out: Path) -> float:
    shutil.rmtree(out, ignore_errors=True)
    p = subprocess.run([sys.executable, str(HERE / "study.py"), "--cases", str(cases),
                        "--workers", str(workers), "--no-figures", "--out", str(out)],
                       capture_output=True, text=True, timeout=3600)
    if p.returncode:
        raise SystemExit(p.stderr)
    return float(re.search(r"this run: ([0-9.]+) cases/s", p.stderr).group(1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=3, help="study cases per method and level")
    ap.add_argument("--repeats", type=int, default=2, help="runs per worker count (best kept)")
    ap.add_argument("--out", default="out")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    native, fmu = paths(3, 10.0)
    # Alternated and the best of each kept: on a shared machine, other work only slows a run.
    r1 = r2 = 0.0
    for _ in range(a.repeats):
        r1 = max(r1, dask_rate(1, a.cases, Path("target/bench-study/w1")))
        r2 = max(r2, dask_rate(2, a.cases, Path("target/bench-study/w2")))
    md = (f"| measure | cases/s |\n|---|---|\n"
          f"| native runner, one process (21 cases, noise 1e-4, 10 s horizon) | {native:.1f} |\n"
          f"| FMU master from Python, one process (the same cases) | {fmu:.1f} |\n"
          f"| Dask study, LocalCluster of 1 worker ({a.cases} cases per method and level, "
          f"best of {a.repeats}) | {r1:.1f} |\n"
          f"| Dask study, LocalCluster of 2 workers (the same) | {r2:.1f} |\n"
          f"| scaling 1 → 2 workers | {r2 / r1:.2f} × |\n")
    print(md, end="")
    (out / "bench-study.md").write_text(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
