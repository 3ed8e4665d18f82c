#!/usr/bin/env python3
"""Cost of one allocate step against n, from `cargo bench --bench allocate` output (divan's table).

    .venv/bin/python scripts/bench_plot.py out/bench-allocate.txt --out out

Writes out/bench-allocate.csv (method, configuration, n, median ns) and, when matplotlib is
importable, out/bench-allocate.png (log-log, generic configuration). Prints the fitted exponent
of t ~ n^k per method (least squares in log-log over all n, and over n >= 15, the asymptotic one).
"""
import argparse
import csv
import math
import re
import sys
from pathlib import Path

UNIT = {"ns": 1.0, "µs": 1e3, "us": 1e3, "ms": 1e6, "s": 1e9}
TIME = re.compile(r"([0-9.]+)\s*(ns|µs|us|ms|s)\b")


def parse(text):
    rows, path = [], []
    for line in text.splitlines():
        m = re.search(r"(├─|╰─)\s*(\S+)", line)
        if not m:
            continue
        depth = m.start() // 3
        label = m.group(2)
        path = path[:depth] + [label]
        fields = line[m.end():].split("│")
        times = [TIME.search(f) for f in fields[:3]]
        if all(times) and len(path) >= 3:
            median = float(times[2].group(1)) * UNIT[times[2].group(2)]
            rows.append((path[0], path[1], int(path[2]), median))
    return rows


def fit(points):
    if len(points) < 2:
        return float("nan")
    xs = [math.log(n) for n, _ in points]
    ys = [math.log(t) for _, t in points]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bench_output")
    ap.add_argument("--out", default="out")
    a = ap.parse_args()
    rows = parse(Path(a.bench_output).read_text(encoding="utf-8"))
    if not rows:
        sys.exit(f"no divan rows in {a.bench_output}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "bench-allocate.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "configuration", "n", "median_ns"])
        w.writerows(rows)
    series = {}
    for method, conf, n, t in rows:
        series.setdefault((method, conf), []).append((n, t))
    print(f"{'method':<20} {'config':<8} " + " ".join(f"{'n=' + str(n):>10}" for n, _ in sorted(next(iter(series.values()))))
          + f" {'k (all n)':>10} {'k (n>=15)':>10}")
    exps = {}
    for (method, conf), pts in sorted(series.items()):
        pts.sort()
        k_all, k_big = fit(pts), fit([p for p in pts if p[0] >= 15])
        exps[(method, conf)] = (k_all, k_big)
        cells = " ".join(f"{t / 1e3:>8.3f}us" for _, t in pts)
        print(f"{method:<20} {conf:<8} {cells} {k_all:>10.2f} {k_big:>10.2f}")
    try:
        import matplotlib
        import matplotlib.ticker

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not importable: wrote the CSV only", file=sys.stderr)
        return
    fig, ax = plt.subplots(figsize=(7, 5))
    for (method, conf), pts in sorted(series.items()):
        if conf != "generic":
            continue
        ns, ts = zip(*pts)
        k_all, k_big = exps[(method, conf)]
        ax.loglog(ns, [t / 1e3 for t in ts], "o-", label=f"{method} (k = {k_big:.2f} for n ≥ 15)")
    ax.axhline(1.0, color="grey", ls=":", lw=1)
    ax.axhline(100.0, color="grey", ls=":", lw=1)
    ax.plot([3], [1.0], "k*", ms=10)
    ax.plot([31], [100.0], "k*", ms=10, label="ekf2 targets (1 µs at n = 3, 100 µs at n = 31)")
    ax.set_xlabel("joints n")
    ax.set_ylabel("one allocate step, median (µs)")
    ax.set_title("Allocator cost against n (generic configuration)")
    ax.set_xticks([3, 7, 15, 31, 63], labels=["3", "7", "15", "31", "63"])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "bench-allocate.png", dpi=120)
    print(f"wrote {out / 'bench-allocate.png'}")


if __name__ == "__main__":
    main()
