"""The quality table of `make bench-quality` made on Dask (issue 12).

    BENCH_SCHEDULER=tcp://host:port make bench-quality     (or STUDY_SCHEDULER)
    scripts/bench_quality_dask.py [--scheduler ADDR] [--cases N] [--chunk K] [--markdown PATH]...
                                  [bench-quality options: --seed, --horizon, --methods, --threads]

Splits cases 0..N into chunks of K; each chunk is one Dask task that runs
`target/release/bench-quality --case-range A..B --emit-results FILE` on a worker and returns
the file's text; the texts are written into a temporary directory here and the table is built
by `bench-quality --from-results` and written between the markers of every --markdown file. Case
i is drawn from its own seeded stream and the files hold exact values, so the table is the one a
plain local run of the same cases and seed makes (only the header line's timing differs).

Without a scheduler it runs on a LocalCluster sized to the machine. Workers of an existing
cluster need this repository, built (`cargo build --release -p eka-tools --bin bench-quality`), at the same
path, as the study's workers do (scripts/study.py). The scheduler address is checked, and the
binary's arguments too (by a one-case run here), before any task is sent.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from study import StudyError, check_scheduler, close_client, make_client, progress  # noqa: E402

BINARY = HERE.parent / "target" / "release" / "bench-quality"


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scheduler", default=None,
                   help="a Dask scheduler (default $BENCH_SCHEDULER, $STUDY_SCHEDULER, else a "
                        "LocalCluster)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the machine's cores)")
    p.add_argument("--cases", type=int, default=10_000, help="cases per method (10000)")
    p.add_argument("--chunk", type=int, default=100, help="cases per Dask task (100)")
    p.add_argument("--markdown", action="append", default=[],
                   help="a file whose bench-quality block is replaced by the table")
    p.add_argument("--results", default=None,
                   help="keep the per-chunk result files in this directory (default: temporary)")
    p.add_argument("--binary", default=str(BINARY))
    a, rest = p.parse_known_args(argv)
    a.rest = rest
    return a


def run_slice(binary: str, lo: int, hi: int, rest: list[str]) -> str:
    """One Dask task: cases lo..hi of bench-quality on this worker; the results file's text."""
    import os as _os
    import subprocess as _sp
    import tempfile as _tf
    fd, path = _tf.mkstemp(prefix="bench-quality-", suffix=".txt")
    _os.close(fd)
    try:
        _sp.run([binary, "--case-range", f"{lo}..{hi}", "--emit-results", path, *rest],
                check=True, capture_output=True, text=True)
        with open(path, encoding="utf-8") as f:
            return f.read()
    finally:
        _os.unlink(path)


def main(argv=None) -> int:
    a = parse_args(argv)
    a.scheduler = (a.scheduler or os.environ.get("BENCH_SCHEDULER")
                   or os.environ.get("STUDY_SCHEDULER") or None)
    # One thread per task unless told otherwise: the parallelism is Dask's.
    rest = a.rest if "--threads" in a.rest else [*a.rest, "--threads", "1"]
    binary = str(Path(a.binary).resolve())
    try:
        if a.cases <= 0 or a.chunk <= 0:
            raise StudyError("--cases and --chunk must be > 0")
        if not Path(binary).is_file():
            raise StudyError(f"{binary} not found: build it with "
                             "`cargo build --release -p eka-tools --bin bench-quality`")
        if a.scheduler:
            check_scheduler(a.scheduler, "BENCH_SCHEDULER")
        # The options are the binary's: a one-case, short run here refuses bad ones up front.
        probe = subprocess.run([binary, "--case-range", "0..1", "--emit-results", os.devnull,
                                *rest, "--horizon", "0.01"], capture_output=True, text=True)
        if probe.returncode != 0:
            raise StudyError(probe.stderr.strip().removeprefix("bench-quality: "))
    except StudyError as e:
        print(f"bench-quality: {e}", file=sys.stderr)
        return 2
    from distributed import as_completed

    chunks = [(lo, min(lo + a.chunk, a.cases)) for lo in range(0, a.cases, a.chunk)]
    client, cluster = make_client(a)
    try:
        print(f"bench-quality: {a.cases} cases in {len(chunks)} chunks; Dask dashboard at "
              f"{client.dashboard_link}", file=sys.stderr, flush=True)
        futures = {client.submit(run_slice, binary, lo, hi, rest,
                                 key=f"bench-quality-{lo}-{hi}", retries=2): (lo, hi)
                   for lo, hi in chunks}
        texts = {}
        t0, last, n = time.perf_counter(), 0.0, 0
        for fut in as_completed(futures):
            lo, hi = futures[fut]
            texts[lo] = fut.result()
            n += hi - lo
            if time.perf_counter() - last >= 1.0:
                last = time.perf_counter()
                progress(n, a.cases, t0, name="bench-quality")
        progress(n, a.cases, t0, final=True, name="bench-quality")
    finally:
        close_client(client, cluster)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.results or tmp)
        out.mkdir(parents=True, exist_ok=True)
        files = []
        for lo, hi in chunks:
            f = out / f"cases-{lo}-{hi}.txt"
            f.write_text(texts[lo], encoding="utf-8")
            files.append(str(f))
        cmd = [binary, "--from-results", *files]
        for md in a.markdown:
            cmd += ["--markdown", md]
        return subprocess.run(cmd).returncode


if __name__ == "__main__":
    sys.exit(main())
