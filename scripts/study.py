"""The paper's sensitivity study (issue 12) on Dask: `make study`.

Every allocator on the same random reachable-target cases of the paper's arm, under one
uncertainty at a time (the allocator's link lengths off, noise on the measured q and q̇, a
measurement delay, another Ts; src/core/src/study.rs says exactly what each does), at several levels.

    STUDY_CASES=N            cases per method and level (default DEFAULT_CASES)
    STUDY_SCHEDULER=tcp://host:port   run on that Dask cluster (default: a LocalCluster sized to
                             the machine, one single-threaded worker process per core)
    STUDY_PAIR=ALLOCATOR,ARM the shipped FMU pair the study is about (default
                             EkfAllocator,PlanarArm, the paper's arm; PlanarAllocator5,PlanarArm5
                             is the 5-link one; a robot pair such as PandaAllocator,PandaArm, or
                             any from `make robot-fmus`, runs on the robot its FMUs carry, natively:
                             src/chain/src/study.rs); its results go to OUT/<ALLOCATOR>-<ARM>/

Writes OUT (out/study/): cases.csv, appended as cases finish (a rerun skips the cases already
there with the same seed and horizon, if the same build wrote them: cases.key holds the runner's,
the robot's and the FMUs' hash, and another build's cases.csv moves to cases.csv.stale),
summary.md, success.png, tconv.png. Case i of a level is
the same start, target and noise stream for every method and level (seeded by its index), so its
result does not depend on the worker that ran it or on the order. Bad arguments and an
unreachable scheduler are refused with one line, before any work and before anything is written.

Workers of an existing cluster need this repository, built (`make study` builds
target/release/study-case), at the same path, and the project's Python packages.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlparse

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import study_case as sc  # noqa: E402

DEFAULT_CASES = 20
DEFAULT_LEVELS = {
    "mismatch": [0.0, 1e-4, 1e-3, 1e-2, 0.1],
    "noise": [0.0, 1e-5, 1e-4, 1e-3, 1e-2],
    "delay": [0.0, 1.0, 2.0, 3.0],
    "ts": [0.001, 0.002, 0.005, 0.01],
}
UNITS = {"mismatch": "relative", "noise": "rad, rad/s", "delay": "samples", "ts": "s"}
COLUMNS = ["key", "method", "uncertainty", "level", "index", "start", "seed", "horizon",
           "success", "t_conv", "final_err", "excursion", "max_rate", "steps"]
# A method "breaks" at the first level whose success rate falls below this share of its
# success rate at the uncertainty's first (nominal) level.
BREAK_SHARE = 0.9
# The standard normal's 97.5 % quantile: the z of a 95 % two-sided interval.
Z95 = 1.959963984540054


class StudyError(Exception):
    pass


def describe(binary) -> tuple[list[str], dict]:
    if not Path(binary).is_file():
        raise StudyError(f"{binary} not found: build it with `cargo build --release -p eka-tools --bin study-case`")
    out = subprocess.run([str(binary), "--describe"], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    methods, ranges = [], {}
    for line in out.splitlines():
        f = line.split()
        if f[0] == "methods":
            methods = f[1:]
        elif f[0] == "uncertainty":
            ranges[f[1]] = (float(f[2]), float(f[3]), f[4] == "1")
    return methods, ranges


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=None,
                   help=f"cases per method and level (default $STUDY_CASES or {DEFAULT_CASES})")
    p.add_argument("--scheduler", default=None,
                   help="address of a Dask scheduler (default $STUDY_SCHEDULER, else a LocalCluster)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the machine's cores)")
    p.add_argument("--methods", default=None, help="comma-separated (default: all)")
    p.add_argument("--uncertainties", default=None,
                   help="comma-separated, of " + ", ".join(DEFAULT_LEVELS) + " (default: all)")
    p.add_argument("--levels", action="append", default=[], metavar="NAME=V1,V2,..",
                   help="the levels of one uncertainty (the first is its nominal one)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--horizon", type=float, default=sc.HORIZON, help="seconds per case (10)")
    p.add_argument("--path", choices=["native", "fmu"], default="native",
                   help="native: the Rust runner (default, the faster); fmu: the FMUs from Python")
    p.add_argument("--batch", type=int, default=8, help="cases per Dask task")
    p.add_argument("--pair", default=None, metavar="ALLOCATOR,ARM",
                   help="the shipped planar FMU pair (default $STUDY_PAIR or "
                        "EkfAllocator,PlanarArm); another pair writes into OUT/ALLOCATOR-ARM/")
    p.add_argument("--fmu-dir", default=None, help="where the FMUs are (default target/fmu)")
    p.add_argument("--out", default="out/study")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--binary", default=str(sc.BINARY))
    return p.parse_args(argv)


def plan(a, out: Path) -> tuple[list, dict]:
    """Validates everything and returns (cases, levels); raises StudyError. A robot pair's URDF is
    written into `out` (robot.urdf), once all is valid, for the native runner to read."""
    methods, ranges = describe(a.binary)
    cases = a.cases if a.cases is not None else int(os.environ.get("STUDY_CASES") or DEFAULT_CASES)
    if cases <= 0:
        raise StudyError(f"the number of cases must be > 0, got {cases}")
    if a.batch <= 0 or not (a.horizon > 0 and math.isfinite(a.horizon)):
        raise StudyError("--batch and --horizon must be > 0")
    chosen = a.methods.split(",") if a.methods else methods
    for m in chosen:
        if m not in methods:
            raise StudyError(f"unknown method {m!r}; the methods are {', '.join(methods)}")
    given = {}
    for spec in a.levels:
        name, _, vals = spec.partition("=")
        try:
            given[name] = [float(v) for v in vals.split(",") if v]
        except ValueError:
            raise StudyError(f"--levels {spec}: levels must be numbers") from None
        if not given[name]:
            raise StudyError(f"--levels {spec}: no level given")
    names = (a.uncertainties.split(",") if a.uncertainties
             else list(given) if given else list(DEFAULT_LEVELS))
    for name in names + list(given):
        if name not in ranges:
            raise StudyError(f"unknown parameter {name!r}; the parameters are {', '.join(ranges)}")
    levels = {n: given.get(n, DEFAULT_LEVELS[n]) for n in names}
    for name, vals in levels.items():
        lo, hi, integer = ranges[name]
        for v in vals:
            if not (lo <= v <= hi) or (integer and v != int(v)):
                raise StudyError(f"level {v:g} of {name} is outside its range [{lo:g}, {hi:g}]"
                                 + (" (integers)" if integer else ""))
    robot, spec = None, None
    try:
        # The paper's pair is the study's default machine: its 3 links need no FMU at hand (the
        # native path runs without them); another pair is read from its FMUs.
        if tuple(a.pair) == sc.DEFAULT_PAIR:
            links = 3
        else:
            robot = sc.robot_pair(a.pair, a.fmu_dir)
            links = robot[3] if robot else sc.pair_links(a.pair, a.fmu_dir)
    except ValueError as e:
        raise StudyError(f"--pair {','.join(a.pair)}: {e}") from None
    if robot:
        if a.path != "native":
            raise StudyError(f"--pair {','.join(a.pair)}: a robot pair runs natively only (--path native)")
        out.mkdir(parents=True, exist_ok=True)
        (out / "robot.urdf").write_bytes(robot[0])
        spec = f"{(out / 'robot.urdf').resolve()}:{robot[1]}:{robot[2]}"
    geo = sc.geometry(cases, a.seed, a.binary, links, spec)
    work = []
    for name, vals in levels.items():
        for v in vals:
            for m in chosen:
                for (i, start, q0, tgt) in geo:
                    key = f"{m}:{name}:{v!r}:{i}"
                    work.append((key, m, name, v, i, start,
                                 sc.case_line(key, m, name, v, a.seed, i, q0, tgt)))
    return work, {"methods": chosen, "levels": levels, "cases": cases, "links": links,
                  "robot": spec, "task": robot and robot[2]}


def check_scheduler(address: str, variable: str = "STUDY_SCHEDULER"):
    u = urlparse(address)
    if u.scheme not in ("tcp", "tls") or not u.hostname or not u.port:
        raise StudyError(f"{variable}={address!r} is not a tcp://host:port address")
    try:
        socket.create_connection((u.hostname, u.port), timeout=3).close()
    except OSError as e:
        raise StudyError(f"the Dask scheduler {address} is unreachable: {e.strerror or e}") from None


def read_done(path: Path, seed: int, horizon: float) -> dict:
    """The finished cases of cases.csv (same seed and horizon), by key. A torn last line (a run
    killed while writing) is cut off, so that appends start on a fresh line."""
    done = {}
    if not path.exists():
        return done
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(raw.rfind(b"\n") + 1)
    with open(path, newline="", encoding="utf-8") as f:
        r = csv.reader(f)
        header = next(r, None)
        if header is None:
            return done
        if header != COLUMNS:
            raise StudyError(f"{path} has other columns than this study's; move it away first")
        for row in r:
            if len(row) == len(COLUMNS) and int(row[6]) == seed and float(row[7]) == horizon:
                done[row[0]] = row
    return done


def row_of(w, seed, horizon, res) -> list[str]:
    key, m, name, v, i, start, _ = w
    assert res[0] == key, (res[0], key)
    _, ok, t, err, ex, rate, steps = res
    return [key, m, name, repr(v), str(i), start, str(seed), repr(horizon), str(int(ok)),
            repr(t), repr(err), repr(ex), repr(rate), str(steps)]


def run_batch(lines, horizon, path, binary, scripts_dir, pair=None, fmu_dir=None, robot=None):
    """One Dask task: a few cases, through the native runner or the FMUs. It imports
    study_case from this repository's scripts/ (at the same path on every worker), so that a
    worker started with `dask worker` needs nothing on its own PYTHONPATH."""
    import sys as _sys
    if scripts_dir not in _sys.path:
        _sys.path.insert(0, scripts_dir)
    import study_case
    if path == "native":
        return study_case.run_native(lines, horizon, binary, robot)
    return study_case.run_fmu_batch(lines, horizon, fmu_dir, pair or study_case.DEFAULT_PAIR)


def make_client(a):
    import logging

    from distributed import Client, LocalCluster
    if a.scheduler:
        return Client(a.scheduler, timeout="10s"), None
    n = a.workers or os.cpu_count() or 1
    # The cluster's scratch space, which close_client removes: Dask's default
    # (TMPDIR/dask-scratch-space) outlives it. Given to the scheduler (in this process) and to
    # the workers and their nannies only: this process's environment and Dask config keep none.
    scratch = tempfile.mkdtemp(prefix="study-dask-")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL,
                           local_directory=scratch, scheduler_kwargs={"local_directory": scratch})
    cluster.scratch = scratch
    return Client(cluster), cluster


def close_client(client, cluster):
    """Closes what make_client opened, the LocalCluster's scratch space included."""
    try:
        client.close()
    finally:
        if cluster is not None:
            cluster.close()
            shutil.rmtree(cluster.scratch, ignore_errors=True)


def progress(n, total, t0, final=False, name="study"):
    el = time.perf_counter() - t0
    left = el * (total - n) / n if n else float("nan")
    end = "\n" if final or not sys.stderr.isatty() else ""
    print(f"\r{name}: {n}/{total} cases, {el:.0f} s elapsed, ~{left:.0f} s left   ",
          end=end, file=sys.stderr, flush=True)


def build_key(a, robot=None) -> str:
    """What the cases' results depend on besides their lines: the runner's bytes, the robot it
    runs (a robot pair's URDF, tip and task), and on the FMU path the two FMUs' bytes. A
    rebuild that changes any of them (a default, a fix) makes the finished cases stale."""
    h = hashlib.sha256(Path(a.binary).read_bytes())
    if robot:
        urdf, tip, task = robot.rsplit(":", 2)
        h.update(Path(urdf).read_bytes() + f"\0{tip}\0{task}".encode())
    if a.path == "fmu":
        for id in a.pair:
            h.update(sc.cosim.fmu_path(id, a.fmu_dir).read_bytes())
    return h.hexdigest()


def check_build(csv_path: Path, key: str):
    """Keeps cases.csv only if it was written by the build of `key` (cases.key beside it):
    otherwise it moves to cases.csv.stale, replacing an older one, and every case runs again."""
    key_path = csv_path.with_suffix(".key")
    if csv_path.exists() and (not key_path.exists() or key_path.read_text().strip() != key):
        csv_path.replace(csv_path.with_suffix(".csv.stale"))
        print(f"study: {csv_path} was written by another build (runner, robot or FMUs); "
              f"moved to cases.csv.stale", file=sys.stderr, flush=True)
    key_path.write_text(key + "\n")


def execute(a, work, out: Path, robot=None) -> float:
    """Runs the cases not yet in cases.csv (those of another build are stale: `check_build`);
    returns the cases per second of this run."""
    from distributed import as_completed

    csv_path = out / "cases.csv"
    check_build(csv_path, build_key(a, robot))
    done = read_done(csv_path, a.seed, a.horizon)
    todo = [w for w in work if w[0] not in done]
    print(f"study: {len(work)} cases, {len(work) - len(todo)} already in {csv_path}, "
          f"{len(todo)} to run", file=sys.stderr, flush=True)
    if not todo:
        return float("nan")
    client, cluster = make_client(a)
    try:
        print(f"study: Dask dashboard at {client.dashboard_link}", file=sys.stderr, flush=True)
        by_key = {w[0]: w for w in todo}
        batches = [todo[i:i + a.batch] for i in range(0, len(todo), a.batch)]
        futures = [client.submit(run_batch, [w[6] for w in b], a.horizon, a.path,
                                 str(Path(a.binary).resolve()), str(HERE), list(a.pair),
                                 a.fmu_dir and str(Path(a.fmu_dir).resolve()), robot,
                                 key=f"study-case-{b[0][0]}-{len(b)}", retries=2)
                   for b in batches]
        new = not csv_path.exists() or csv_path.stat().st_size == 0
        t0 = time.perf_counter()
        n, last = 0, 0.0
        with open(csv_path, "a", newline="", encoding="utf-8") as f:
            wr = csv.writer(f, lineterminator="\n")
            if new:
                wr.writerow(COLUMNS)
            for fut in as_completed(futures):
                res = fut.result()
                for r in res:
                    wr.writerow(row_of(by_key[r[0]], a.seed, a.horizon, r))
                f.flush()
                n += len(res)
                if time.perf_counter() - last >= 1.0:
                    last = time.perf_counter()
                    progress(n, len(todo), t0)
        wall = time.perf_counter() - t0
        progress(n, len(todo), t0, final=True)
        return len(todo) / wall
    finally:
        close_client(client, cluster)


def fnum(s):
    return float(s)


def median(v):
    v = sorted(v)
    if not v:
        return math.nan
    k = len(v) // 2
    return v[k] if len(v) % 2 else 0.5 * (v[k - 1] + v[k])


def quantile(v, p):
    v = sorted(v)
    return v[int(round((len(v) - 1) * p))] if v else math.nan


def aggregate(rows, info):
    """{(unc, level, method): dict of figures} over the study's own rows."""
    cells = {}
    for r in rows:
        cells.setdefault((r[2], float(r[3]), r[1]), []).append(r)
    agg = {}
    for name, vals in info["levels"].items():
        for v in vals:
            for m in info["methods"]:
                rs = cells.get((name, v, m), [])
                ok = [r for r in rs if r[8] == "1"]
                agg[(name, v, m)] = {
                    "n": len(rs),
                    "k": len(ok),
                    "success": len(ok) / len(rs) if rs else math.nan,
                    "t_conv": [fnum(r[9]) for r in ok],
                    "final_err": median([fnum(r[10]) for r in rs]),
                    "excursion": median([fnum(r[11]) for r in rs]),
                    "max_rate": max((fnum(r[12]) for r in rs), default=math.nan),
                }
    return agg


def breaks(agg, info, name, m):
    """The first level at which method m breaks (its point rate below BREAK_SHARE × the nominal
    one), with "(n.s.)", not significant, when that level's 95 % Wilson interval still reaches the
    nominal one's: a drop that sampling noise alone may make."""
    vals = info["levels"][name]
    nominal = agg[(name, vals[0], m)]
    if not nominal["success"] > 0:
        return "never succeeds"
    for v in vals[1:]:
        c = agg[(name, v, m)]
        if c["success"] < BREAK_SHARE * nominal["success"]:
            noise = wilson(c["k"], c["n"])[1] >= wilson(nominal["k"], nominal["n"])[0]
            return f"{v:g}" + (" (n.s.)" if noise else "")
    return f"> {vals[-1]:g}"


def summary_md(agg, info, a) -> str:
    meth = info["methods"]
    s = [f"# Sensitivity study\n",
         f"{info['cases']} cases per method and level (seed {a.seed}, horizon {a.horizon:g} s, "
         f"{machine(a, info)}, random reachable targets, "
         + ("the starts drawn in the middle 80 % of the joint limits). Success: the tip ends "
            "within 1e-4 m of the target" + (" and 1e-3 rad of its orientation" if info["task"] == "pose" else "")
            + " and stays there, no joint ever outside its limits (the baselines have no limit "
            "rows). " if info["robot"] else
            "a fifth of the starts exactly singular). Success: the end effector ends within "
            "1e-4 m of the target and stays there. ")
         + f"A method "
         f"*breaks* at the first level whose success rate is below {BREAK_SHARE:g} × its rate at "
         f"the first (nominal) level, on the point rates; a break marked (n.s.), not significant, is "
         f"one whose level's 95 % interval overlaps the nominal level's: a drop sampling noise "
         f"alone may make. A success rate is given with its 95 % Wilson score interval in "
         f"brackets (`wilson` in scripts/study.py).\n",
         "## First level at which each method breaks\n",
         "| method | " + " | ".join(f"{n} ({UNITS[n]})" for n in info["levels"]) + " |",
         "|---" * (len(info["levels"]) + 1) + "|"]
    for m in meth:
        s.append(f"| {m} | " + " | ".join(breaks(agg, info, n, m) for n in info["levels"]) + " |")
    for name, vals in info["levels"].items():
        s += [f"\n## {name} ({UNITS[name]})\n",
              "| method | level | success (95 % interval) | t_conv median (s) | t_conv p90 (s) | final error median (m) "
              "| excursion median (m) | max \\|q̇\\| (rad/s) |",
              "|---|---|---|---|---|---|---|---|"]
        for m in meth:
            for v in vals:
                c = agg[(name, v, m)]
                s.append(f"| {m} | {v:g} | {rate_text(c)} | {median(c['t_conv']):.2f} | "
                         f"{quantile(c['t_conv'], 0.9):.2f} | {c['final_err']:.2e} | "
                         f"{c['excursion']:.3f} | {c['max_rate']:.2f} |")
    return "\n".join(s) + "\n"


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a rate of k successes in n cases (95 % at the default z):
    (centre ∓ half) with centre = (p + z²/2n) / (1 + z²/n) and half = z √(p(1 − p)/n + z²/4n²)
    / (1 + z²/n). Unlike p ± z √(p(1 − p)/n) it stays inside [0, 1] and is not empty at 0/n
    or n/n. NaN, NaN for n = 0. The bounds are held to p: in floating point centre − half at
    0/n and centre + half at n/n land a rounding off it (1e-17 above 0 for 0 of 3, 1 − 1e-16 for
    10 of 10), on the wrong side, and an error bar drawn from p to them is negative."""
    if n <= 0:
        return math.nan, math.nan
    p, d = k / n, 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half))


def rate_text(c) -> str:
    """A cell's success rate and its 95 % Wilson interval, in percent: "80 % (58–92)"."""
    if not c["n"]:
        return "nan"
    lo, hi = wilson(c["k"], c["n"])
    return f"{100 * c['success']:.0f} % ({100 * lo:.0f}–{100 * hi:.0f})"


# One marker and line style per method (the colours alone are lost where lines coincide).
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*", "<", ">"]
STYLES = ["-", "--", "-.", ":"]
# The span of the methods' horizontal dodge around each level, in level steps.
DODGE = 0.6


def figures(agg, info, out: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(info["levels"])
    cols = min(2, len(names))
    rows_n = math.ceil(len(names) / cols)
    meths = info["methods"]
    counts = sorted({c["n"] for c in agg.values()})
    n_text = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}–{counts[-1]}"
    half = wilson(counts[0] // 2, counts[0]) if counts[0] else (math.nan, math.nan)
    noise = (f"{n_text} cases per point: a rate of {100 * (counts[0] // 2) / max(counts[0], 1):.0f} % "
             f"is known to {100 * half[0]:.0f}–{100 * half[1]:.0f} % (95 % Wilson interval)")
    step = DODGE / max(len(meths), 1)
    for what in ("success", "tconv"):
        fig, axes = plt.subplots(rows_n, cols, figsize=(6.5 * cols, 4 * rows_n + 0.4), squeeze=False)
        for ax, name in zip(axes.flat, names):
            vals = info["levels"][name]
            x = list(range(len(vals)))
            for j, m in enumerate(meths):
                cs = [agg[(name, v, m)] for v in vals]
                off = [xi + step * (j - (len(meths) - 1) / 2) for xi in x]
                style = dict(marker=MARKERS[j % len(MARKERS)], capsize=2, label=m, markersize=4)
                if what == "success":
                    p = [100 * c["success"] for c in cs]
                    ci = [wilson(c["k"], c["n"]) for c in cs]
                    ax.errorbar(off, p, yerr=[[pi - 100 * lo for pi, (lo, _) in zip(p, ci)],
                                               [100 * hi - pi for pi, (_, hi) in zip(p, ci)]],
                                linestyle=STYLES[j % len(STYLES)], linewidth=1, elinewidth=0.8,
                                **style)
                else:
                    med = [median(c["t_conv"]) for c in cs]
                    lo = [med[i] - quantile(c["t_conv"], 0.1) for i, c in enumerate(cs)]
                    hi = [quantile(c["t_conv"], 0.9) - med[i] for i, c in enumerate(cs)]
                    ax.errorbar(off, med, yerr=[lo, hi], linestyle="none", **style)
            ax.set_xticks(x, [f"{v:g}" for v in vals])
            ax.set_xlabel(f"{name} ({UNITS[name]})")
            ax.set_ylabel(f"success (%), 95 % interval, n = {n_text}" if what == "success"
                          else "time to converge (s): median, p10–p90")
            if what == "success":
                ax.set_ylim(-5, 105)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(names):]:
            ax.axis("off")
        # One legend for all panels, below them, where it hides no point.
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=min(len(meths), 7), fontsize=8,
                   frameon=False)
        fig.suptitle("Success rate against each uncertainty\n" + noise if what == "success"
                     else f"Time to converge of the successful cases\n{n_text} cases per point, "
                          "each point over those that succeeded (none: no point)", fontsize=10)
        fig.tight_layout(rect=(0, 0.05, 1, 1))
        fig.savefig(out / f"{what}.png", dpi=110)
        plt.close(fig)


def machine(a, info) -> str:
    if tuple(a.pair) == sc.DEFAULT_PAIR:
        return "the paper's arm"
    if info["robot"]:
        return (f"the robot pair {a.pair[0]} / {a.pair[1]} ({info['links']} joints, "
                f"{info['task']} task; the allocator with its defaults)")
    return f"the pair {a.pair[0]} / {a.pair[1]}"


def main(argv=None) -> int:
    a = parse_args(argv)
    if a.scheduler is None:
        a.scheduler = os.environ.get("STUDY_SCHEDULER") or None
    pair = a.pair or os.environ.get("STUDY_PAIR") or ",".join(sc.DEFAULT_PAIR)
    a.pair = tuple(p.strip() for p in pair.split(","))
    try:
        if len(a.pair) != 2 or not all(a.pair):
            raise StudyError(f"--pair {pair}: give ALLOCATOR,ARM (two FMU names)")
        if a.scheduler:
            check_scheduler(a.scheduler)
        out = Path(a.out) if a.pair == sc.DEFAULT_PAIR else Path(a.out) / "-".join(a.pair)
        work, info = plan(a, out)
        out.mkdir(parents=True, exist_ok=True)
        rate = execute(a, work, out, info["robot"])
        keys = {w[0] for w in work}
        rows = [r for k, r in read_done(out / "cases.csv", a.seed, a.horizon).items() if k in keys]
    except StudyError as e:
        print(f"study: {e}", file=sys.stderr)
        return 2
    if len(rows) != len(work):
        print(f"study: only {len(rows)} of {len(work)} cases finished", file=sys.stderr)
        return 1
    agg = aggregate(rows, info)
    (out / "summary.md").write_text(summary_md(agg, info, a), encoding="utf-8")
    if not a.no_figures:
        figures(agg, info, out)
    if rate == rate:
        print(f"study: {len(work)} cases; this run: {rate:.1f} cases/s", file=sys.stderr)
    print(f"study: wrote {out}/cases.csv, summary.md" + ("" if a.no_figures else
                                                          ", success.png, tconv.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
