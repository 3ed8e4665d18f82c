"""The paper's experiment through fmpy: results CSV, Figs. 4–6, a baseline comparison, a summary.

    .venv/bin/python tests/python/figures.py --out out     (the venv: `make venv`)

writes into out/:
  results.csv            every method's run, a row every --csv-interval s (default 0.05 s; the
                         runs step at 1 ms), columns cosim.CSV_COLUMNS, the method column first
  fig4_first_move.png    arm snapshots 0–31 s (initial solid green, final solid black,
                         intermediate dashed; red/blue/green for links 1/2/3)
  fig5_second_move.png   the same for 31–62 s
  fig6_joints_effector.png  (a) q(t); (b) y1, y2 against time
  fig7_methods_error.png every allocator method from the folded start, |y − y_ref| (log scale)
  summary.txt            the table printed at the end
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cosim  # noqa: E402

LINK_COLORS = ("tab:red", "tab:blue", "tab:green")


def joint_positions(q: np.ndarray, lengths) -> np.ndarray:
    """Base, joints and end effector, shape (n + 1, 2), of a planar arm in relative angles."""
    theta = np.cumsum(q)
    steps = np.stack([np.cos(theta), np.sin(theta)], axis=1) * np.asarray(lengths)[:, None]
    return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


def draw_arm(ax, q, lengths, style):
    p = joint_positions(q, lengths)
    for i in range(len(lengths)):
        color = style.get("color") or LINK_COLORS[i]
        ax.plot(p[i : i + 2, 0], p[i : i + 2, 1], color=color, ls=style["ls"], lw=style["lw"],
                alpha=style.get("alpha", 1.0), solid_capstyle="round")
    ax.plot(p[:-1, 0], p[:-1, 1], "o", ms=style.get("ms", 2), color="k", alpha=style.get("alpha", 1.0))


def snapshots(res: cosim.Result, t0: float, t1: float, lengths, path: Path, title: str,
              every: float = 1.0):
    k0, k1 = res.index(t0), res.index(t1)
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    for k in range(k0 + res.index(every), k1, res.index(every)):
        draw_arm(ax, res.q[k], lengths, {"ls": "--", "lw": 0.8, "alpha": 0.7})
    ax.plot(res.y[k0 : k1 + 1, 0], res.y[k0 : k1 + 1, 1], color="0.5", lw=0.8,
            label="end-effector path")
    draw_arm(ax, res.q[k0], lengths, {"ls": "-", "lw": 2.5, "color": "tab:green", "ms": 4})
    draw_arm(ax, res.q[k1], lengths, {"ls": "-", "lw": 2.5, "color": "k", "ms": 4})
    tgt = res.target[k0]
    ax.plot(*tgt, "x", color="m", ms=9, mew=2, label=f"target ({tgt[0]:g}, {tgt[1]:g}) m")
    ax.plot([], [], color="tab:green", lw=2.5, label=f"initial state (t = {t0:g} s)")
    ax.plot([], [], color="k", lw=2.5, label=f"final state (t = {t1:g} s)")
    for i, c in enumerate(LINK_COLORS):
        ax.plot([], [], color=c, ls="--", lw=0.8, label=f"link {i + 1}, every {every:g} s")
    reach = float(np.sum(lengths))
    ax.set_xlim(-1.1 * reach, 1.1 * reach)
    ax.set_ylim(-1.1 * reach, 1.1 * reach)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel(r"$u_r$ (m)")
    ax.set_ylabel(r"$v_r$ (m)")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def fig6(res: cosim.Result, path: Path):
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6.4), sharex=True)
    for i, c in enumerate(LINK_COLORS):
        a.plot(res.t, res.q[:, i], color=c, label=f"$q_{i + 1}$")
    a.set_ylabel("joint angle (rad)")
    a.set_title("(a) Angles q")
    a.legend()
    a.grid(alpha=0.3)
    b.plot(res.t, res.y[:, 0], color="tab:blue", label="$y_1$")
    b.plot(res.t, res.y[:, 1], color="tab:orange", label="$y_2$")
    b.plot(res.t[:-1], res.target[:-1, 0], color="tab:blue", ls=":", lw=1, label="$y_{1,ref}$")
    b.plot(res.t[:-1], res.target[:-1, 1], color="tab:orange", ls=":", lw=1, label="$y_{2,ref}$")
    b.set_ylabel("end-effector position (m)")
    b.set_xlabel("time (s)")
    b.set_title("(b) End-effector position with respect to time")
    b.legend(ncol=4, fontsize=8)
    b.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def fig_methods(results: list[cosim.Result], path: Path):
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    styles = ("-", "--", "-.", ":")
    for i, res in enumerate(results):
        err = res.error()[:-1]
        ax.semilogy(res.t[:-1], np.maximum(err, 1e-12), lw=1.2 if i else 1.8, ls=styles[i % 4],
                    label=res.method_label)
    ax.axhline(cosim.PAPER_TOL, color="k", ls=":", lw=1, label="paper's 3e-4 m")
    for t_end, _ in results[0].segments[:-1]:
        ax.axvline(t_end, color="0.6", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"$\|y - y_{ref}\|$ (m), floored at $10^{-12}$")
    ax.set_title("Every allocator from the folded start (0, π, π)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _run_method(args):
    fmu_dir, method, stop_time = args
    return cosim.run(fmu_dir, method=method, stop_time=stop_time, progress=True,
                     progress_every=10.0)


def main(argv=None):
    p = argparse.ArgumentParser(description="The paper's experiment through fmpy")
    p.add_argument("--fmu-dir", default=None)
    p.add_argument("--out", default="out")
    p.add_argument("--method", type=int, default=None, help="allocator for Figs. 4–6 (default: the FMU's)")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="parallel runs for the method comparison")
    p.add_argument("--no-compare", action="store_true", help="skip the method comparison")
    p.add_argument("--csv-interval", type=float, default=0.05,
                   help="seconds between the rows of results.csv (0.001: every step)")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()

    alloc = cosim.Unit(cosim.fmu_path(cosim.ALLOCATOR, a.fmu_dir))
    arm = cosim.Unit(cosim.fmu_path(cosim.ARM, a.fmu_dir))
    lengths = [arm.start(n) for n in cosim.arr("l", cosim.N_JOINTS)]
    default_method = alloc.start("method") if a.method is None else a.method
    methods = [] if a.no_compare else cosim.allocator_methods(alloc)
    stop = cosim.STOP_TIME

    print(f"Running the paper's scenario ({stop:g} s at Ts = {alloc.start('Ts'):g} s) "
          f"with {len(methods) or 1} allocator(s) ...", file=sys.stderr)
    jobs = [(a.fmu_dir, default_method, stop)] + [
        (a.fmu_dir, m, stop) for m, _ in methods if m != default_method]
    if a.jobs > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=a.jobs) as pool:
            results = list(pool.map(_run_method, jobs))
    else:
        results = [_run_method(j) for j in jobs]
    main_run = results[0]
    results_sorted = sorted(results, key=lambda r: (r.method is None, r.method if r.method is not None else 0))

    cosim.write_csv(out / "results.csv", results_sorted, a.csv_interval)
    first_end = cosim.SEGMENT_ENDS[0]
    snapshots(main_run, 0.0, first_end, lengths, out / "fig4_first_move.png",
              f"Fig. 4: first movement (0–{first_end:g} s), {main_run.method_label}")
    snapshots(main_run, first_end, stop, lengths, out / "fig5_second_move.png",
              f"Fig. 5: second movement ({first_end:g}–{stop:g} s), {main_run.method_label}")
    fig6(main_run, out / "fig6_joints_effector.png")
    if methods:
        fig_methods(results_sorted, out / "fig7_methods_error.png")

    table = cosim.format_table([r.summary() for r in results_sorted])
    total = time.perf_counter() - wall0
    text = (f"{table}\n\nerr@T: |y - target| at T; max|y2|: largest v_r excursion; "
            f"max|qd|: largest joint rate (rad/s, q̇sat = {alloc.start('qd_sat'):g});\n"
            f"wall_s / rtf: fmpy loop time and real-time factor of each run; "
            f"total wall time {total:.1f} s with {a.jobs} job(s).\n")
    (out / "summary.txt").write_text(text)
    print(text)
    print(f"wrote {', '.join(sorted(f.name for f in out.iterdir()))} into {out}/", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
