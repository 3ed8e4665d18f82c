"""The paper's experiment through fmpy: results CSV, Figs. 4–6, a baseline comparison, a summary.

    .venv/bin/python tests/python/figures.py --out out     (the venv: `make venv`)

writes into out/:
  results.csv            every method's run, a row every --csv-interval s (default 0.05 s; the
                         runs step at 1 ms), columns cosim.CSV_COLUMNS, the method column first
  fig4_first_move.png    arm snapshots 0–31 s (initial solid green, final solid black,
                         intermediate dashed, spread over the motion and labelled with t;
                         red/blue/green for links 1/2/3; end-effector path on top)
  fig5_second_move.png   the same for 31–62 s
  fig6_joints_effector.png  (a) q(t); (b) y1, y2 against time; (c) y2 against the 1 cm bound
  fig7_methods_error.png every allocator method from the folded start, one panel each,
                         |y − y_ref| (log scale): a comparison beyond the paper
  paper.gif              the arm through both movements (3× speed, still parts left out)
  summary.txt            the table printed at the end
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cosim  # noqa: E402

LINK_COLORS = ("tab:red", "tab:blue", "tab:green")
PATH_COLOR = "tab:purple"
TARGET_COLOR = "m"
# A joint counts as moving above this rate (rad/s); below it on all joints the arm is at rest.
REST_RATE = 0.05
# Fig. 7 draws each error curve as its range over windows of this length (s).
ENVELOPE_WINDOW = 0.1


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
                alpha=style.get("alpha", 1.0), solid_capstyle="round", zorder=style.get("z", 2))
    ax.plot(p[:-1, 0], p[:-1, 1], "o", ms=style.get("ms", 2), color="k",
            alpha=style.get("alpha", 1.0), zorder=style.get("z", 2))


def rest_index(res: cosim.Result, k0: int, k1: int) -> int:
    """The last sample in [k0, k1] at which some joint still moves faster than REST_RATE."""
    moving = np.flatnonzero(np.max(np.abs(res.qd[k0 : k1 + 1]), axis=1) > REST_RATE)
    return k0 + int(moving[-1]) if moving.size else k0


def motion_samples(res: cosim.Result, k0: int, k1: int, n: int) -> list[int]:
    """n samples in (k0, k1) equally spaced along the joint-space path ∫|dq|, so that the
    intermediate arms spread over the motion instead of piling up on the state at rest."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(res.q[k0 : k1 + 1], axis=0),
                                                         axis=1))])
    if s[-1] <= 0.0:
        return []
    return sorted({k0 + int(np.searchsorted(s, s[-1] * i / (n + 1))) for i in range(1, n + 1)})


def mark_joints(ax, q, lengths, color):
    """Label the joints and the end effector, grouping the ones that coincide (a folded arm
    puts several on one point), with arrows from below and above the arm in turn."""
    names = [f"joint {i + 1}" for i in range(len(lengths))] + ["end effector"]
    groups: dict = {}
    for name, p in zip(names, joint_positions(q, lengths)):
        groups.setdefault(tuple(np.round(p, 6)), []).append(name)
    for i, ((x, y), members) in enumerate(groups.items()):
        below = i % 2 == 0
        ax.plot(x, y, "o", ms=7, mfc="white", mec=color, mew=1.8, zorder=7)
        ax.annotate(" + ".join(members), (x, y), xytext=(14, -34 if below else 34),
                    textcoords="offset points", ha="left", va="center", fontsize=7.5,
                    color=color, zorder=9, arrowprops={"arrowstyle": "-", "color": color, "lw": 0.8},
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": color, "lw": 0.6})


def label_times(ax, points, texts, min_gap):
    """Write each text next to its point unless an earlier label lies within min_gap (data
    units): the intermediate arms of a stretched arm crowd onto one line."""
    placed = []
    for (x, y), text in zip(points, texts):
        if all(np.hypot(x - px, y - py) >= min_gap for px, py in placed):
            placed.append((x, y))
            ax.annotate(text, (x, y), xytext=(0, 4 if y >= 0 else -4), textcoords="offset points",
                        ha="center", va="bottom" if y >= 0 else "top", fontsize=6.5, color="0.25")


def fmt_angles(q) -> str:
    """(0, π, π) for multiples of π/4, else radians."""
    def one(v):
        m = v / np.pi
        if abs(m * 4 - round(m * 4)) > 1e-9:
            return f"{round(v, 2) + 0.0:.2f}"
        m = round(m * 4) / 4
        return "0" if m == 0 else ("π" if m == 1 else f"{m:g}π")
    return "(" + ", ".join(one(v + 0.0) for v in q) + ")"


def arm_axes(qs, lengths, pad: float, extra_height: float):
    """A figure whose (u_r, v_r) axes, at equal scale, hold every arm of `qs` with `pad` m to
    spare; `extra_height` inches go to the title and the legend."""
    pts = np.concatenate([joint_positions(q, lengths) for q in qs])
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    fig, ax = plt.subplots(figsize=(6.4, 6.4 * (hi[1] - lo[1]) / (hi[0] - lo[0]) + extra_height))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel(r"$u_r$ (m)")
    ax.set_ylabel(r"$v_r$ (m)")
    return fig, ax


def snapshots(res: cosim.Result, t0: float, t1: float, lengths, path: Path, title: str,
              n_between: int = 8):
    """Figs. 4 and 5: initial state solid green, final state solid black, intermediate states
    dashed (red, blue, green for links 1, 2, 3) spread over the motion, each labelled with its
    time at its joint farthest from the u_r axis; the end-effector path is drawn on top."""
    k0, k1 = res.index(t0), res.index(t1)
    k_rest = rest_index(res, k0, k1)
    ks = motion_samples(res, k0, k_rest, n_between)
    fig, ax = arm_axes(res.q[[k0, k1, *ks]], lengths, pad=0.17, extra_height=1.6)
    for k in ks:
        draw_arm(ax, res.q[k], lengths, {"ls": "--", "lw": 0.9, "alpha": 0.8})
    label_times(ax, [max(joint_positions(res.q[k], lengths), key=lambda p: abs(p[1])) for k in ks],
                [f"{res.t[k]:.1f} s" for k in ks], min_gap=0.09)
    draw_arm(ax, res.q[k0], lengths, {"ls": "-", "lw": 2.5, "color": "tab:green", "ms": 4, "z": 3})
    draw_arm(ax, res.q[k1], lengths, {"ls": "-", "lw": 2.5, "color": "k", "ms": 4, "z": 4})
    if len(np.unique(np.round(joint_positions(res.q[k0], lengths), 6), axis=0)) < len(lengths) + 1:
        mark_joints(ax, res.q[k0], lengths, "tab:green")  # folded: the links hide one another
    ax.plot(res.y[k0 : k1 + 1, 0], res.y[k0 : k1 + 1, 1], color=PATH_COLOR, lw=1.4, zorder=6,
            label="end-effector path")
    tgt = res.target[k0]
    ax.plot(*tgt, "x", color=TARGET_COLOR, ms=10, mew=2.2, zorder=8,
            label=f"target ({tgt[0]:.3g}, {tgt[1]:.3g}) m")
    ax.plot([], [], color="tab:green", lw=2.5,
            label=f"initial state, t = {t0:g} s, q = {fmt_angles(res.q[k0])}")
    ax.plot([], [], color="k", lw=2.5, label=f"final state, t = {t1:g} s")
    for i, c in enumerate(LINK_COLORS):
        ax.plot([], [], color=c, ls="--", lw=0.9, label=f"link {i + 1}, intermediate states")
    ax.plot([], [], ls="none", label=f"(labelled with t; at rest from {res.t[k_rest]:.1f} s)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2,
              frameon=False)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def fig6(res: cosim.Result, path: Path, bound: float = 0.01):
    """Fig. 6: (a) q(t); (b) y1, y2 and their targets, with the error at each target's end;
    (c) y2 zoomed, against the paper's 1 cm bound."""
    fig, (a, b, c) = plt.subplots(3, 1, figsize=(7, 8.2), sharex=True,
                                  gridspec_kw={"height_ratios": [1, 1, 0.8]})
    for i, col in enumerate(LINK_COLORS):
        a.plot(res.t, res.q[:, i], color=col, label=f"$q_{i + 1}$")
    a.set_ylabel("joint angle (rad)")
    a.set_title("(a) Angles q")
    a.legend(loc="center right")
    b.plot(res.t, res.y[:, 0], color="tab:blue", label="$y_1$")
    b.plot(res.t, res.y[:, 1], color="tab:orange", label="$y_2$")
    b.plot(res.t[:-1], res.target[:-1, 0], color="tab:blue", ls=":", lw=1, label="$y_{1,ref}$")
    b.plot(res.t[:-1], res.target[:-1, 1], color="tab:orange", ls=":", lw=1, label="$y_{2,ref}$")
    for t_end, target in res.segments:
        err = res.error_at(t_end, target)
        b.annotate(f"{err:.1e} m from the target at {t_end:g} s\n"
                   f"(paper: < {cosim.PAPER_TOL:g} m)", (t_end, target[0]), xytext=(-6, 12),
                   textcoords="offset points", ha="right", va="bottom", fontsize=7.5,
                   arrowprops={"arrowstyle": "->", "color": "0.3"})
    b.set_ylabel("end-effector position (m)")
    b.set_title("(b) End-effector position with respect to time")
    b.legend(ncol=2, fontsize=8, loc="lower right")
    y2 = res["y2"]
    k = int(np.nanargmax(np.abs(y2)))
    c.axhspan(-100 * bound, 100 * bound, color="tab:green", alpha=0.08)
    for s in (-1, 1):
        c.axhline(s * 100 * bound, color="k", ls="--", lw=1,
                  label=f"paper's bound ±{100 * bound:g} cm" if s > 0 else None)
    c.plot(res.t, 100 * y2, color="tab:orange", label="$y_2$")
    c.plot(res.t[k], 100 * y2[k], "o", color="tab:orange", mec="k")
    c.annotate(f"max |$y_2$| = {100 * abs(y2[k]):.2f} cm at {res.t[k]:.1f} s", (res.t[k], 100 * y2[k]),
               xytext=(10, 0), textcoords="offset points", fontsize=8, va="center")
    c.set_ylim(-130 * bound, 130 * bound)
    c.set_ylabel("$y_2$ (cm)")
    c.set_xlabel("time (s)")
    c.set_title(r"(c) $y_2$ zoomed: the error along $v_r$ stays within 1 cm")
    c.legend(fontsize=8, loc="lower right", ncol=2)
    for ax in (a, b, c):
        ax.grid(alpha=0.3)
        for t_end, _ in res.segments[:-1]:
            ax.axvline(t_end, color="0.6", lw=0.8, zorder=0)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def envelope(res: cosim.Result, window: float = ENVELOPE_WINDOW):
    """|y − y_ref| as (window centres, min, max) over consecutive windows: a curve that
    oscillates faster than the window shows as a band instead of a solid block of ink."""
    n = max(1, res.index(window))
    err = np.maximum(res.error()[:-1], 1e-12)
    m = len(err) // n * n
    blocks = err[:m].reshape(-1, n)
    return res.t[:m].reshape(-1, n).mean(axis=1), blocks.min(axis=1), blocks.max(axis=1)


def fig_methods(results: list[cosim.Result], path: Path):
    """Every method in its own panel (the others in grey behind it), error envelope on a log
    scale, the paper's tolerance and the target switch marked. Not a figure of the paper."""
    ncol = 2
    nrow = -(-(len(results) + 1) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(9, 1.9 * nrow + 1.1), sharex=True, sharey=True,
                             squeeze=False)
    envs = [envelope(r) for r in results]
    switch = results[0].segments[0]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (ax, res) in enumerate(zip(axes.flat, results)):
        col = colors[i % len(colors)]
        for j, (tc, _, hi) in enumerate(envs):
            if j != i:
                ax.plot(tc, hi, color="0.85", lw=0.7, zorder=1)
        tc, lo, hi = envs[i]
        ax.fill_between(tc, lo, hi, color=col, alpha=0.35, lw=0, zorder=2)
        ax.plot(tc, hi, color=col, lw=1.4, zorder=3)
        ax.axhline(cosim.PAPER_TOL, color="k", ls=":", lw=1, zorder=4)
        ax.axvline(switch[0], color="0.4", lw=0.8, ls="--", zorder=4)
        s = res.summary()
        errs = "   ".join(f"at {k[4:-1]} s: {v:.2g} m" for k, v in s.items() if k.startswith("err@"))
        ax.text(0.02, 0.05, f"error {errs}\nlargest joint rate {s['max|qd|']:.3g} rad/s",
                transform=ax.transAxes, ha="left", va="bottom", fontsize=7,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.8", "alpha": 0.9})
        ax.set_title(res.method_label, fontsize=9, loc="left", color=col, fontweight="bold")
        ax.set_yscale("log")
        ax.set_ylim(3e-13, 30)
        ax.grid(alpha=0.3, which="major")
        if i < ncol:
            ax.text(switch[0] + 0.7, 3, "target switch", fontsize=7, va="top", color="0.3")
    for ax in axes[:, 0]:
        ax.set_ylabel(r"$\|y - y_{ref}\|$ (m)", fontsize=8)
    for ax in axes.flat[max(0, len(results) - ncol) : len(results)]:
        ax.set_xlabel("time (s)")
        ax.xaxis.set_tick_params(labelbottom=True)
    key = axes.flat[len(results)]
    key.axis("off")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    nxt = results[0].segments[1][1]
    handles = [
        Line2D([], [], color="k", lw=1.4, label=f"error, largest in each {ENVELOPE_WINDOW:g} s"),
        Patch(color="k", alpha=0.35, label=f"its range in each {ENVELOPE_WINDOW:g} s (oscillation)"),
        Line2D([], [], color="0.85", lw=1.5, label="the other methods"),
        Line2D([], [], color="k", ls=":", label=f"paper's accuracy, {cosim.PAPER_TOL:g} m"),
        Line2D([], [], color="0.4", ls="--", lw=0.8,
               label=f"target switch at {switch[0]:g} s: ({switch[1][0]:.3g}, {switch[1][1]:.3g})"
                     f" → ({nxt[0]:.3g}, {nxt[1]:.3g}) m"),
    ]
    for ax in axes.flat[len(results) + 1 :]:
        ax.axis("off")
    key.legend(handles=handles, loc="center", fontsize=7.5, frameon=False,
               title="errors floored at 1e-12 m", title_fontsize=7.5)
    fig.suptitle("A comparison beyond the paper: every allocator from the folded start "
                 "q = (0, π, π)\n"
                 "(the paper shows only its EKF; same scenario, arm and gains)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def frame_times(res: cosim.Result, step: float, rest: float) -> list[np.ndarray]:
    """Sample times of the animation, one array per movement: from its start until `rest` s
    after the arm comes to rest, then the movement's end time (the still part in between is
    left out, so the last frame shows the error the paper states at 31 s and 62 s)."""
    times, k_start = [], 0
    for t_end, _ in res.segments:
        k_end = res.index(t_end)
        t_stop = min(float(res.t[rest_index(res, k_start, k_end)]) + rest, t_end - step)
        times.append(np.append(np.arange(res.t[k_start], t_stop + 0.5 * res.h, step), t_end))
        k_start = k_end
    return times


def animate(res: cosim.Result, lengths, path: Path, step: float = 0.15, fps: int = 20,
            rest: float = 1.0, hold: float = 1.0, dpi: int = 72):
    """The arm through both movements as a GIF (matplotlib's PillowWriter): the links in the
    colours of Figs. 4 and 5, the end-effector trail, the target and the distance to it."""
    from matplotlib.animation import PillowWriter

    movements = frame_times(res, step, rest)
    fig, ax = arm_axes(res.q[[res.index(t) for times in movements for t in times]], lengths,
                       pad=0.1, extra_height=0.9)
    ax.set_title(f"{res.method_label}, {step * fps:g}× speed, the arm's rest at each target "
                 "cut short", fontsize=9)
    links = [ax.plot([], [], color=c, lw=3.5, solid_capstyle="round")[0] for c in LINK_COLORS]
    joints = ax.plot([], [], "o", color="k", ms=5, zorder=5)[0]
    trail = ax.plot([], [], color=PATH_COLOR, lw=1.4, zorder=4)[0]
    target = ax.plot([], [], "x", color=TARGET_COLOR, ms=12, mew=2.5, zorder=6)[0]
    clock = ax.text(0.01, 0.98, "", transform=ax.transAxes, va="top", fontsize=8.5,
                    family="monospace")
    fig.tight_layout()
    # The axes, grid and title do not move: drawn once into a background image, they are not
    # laid out again for each frame (five times faster).
    fig.set_dpi(dpi)
    fig.canvas.draw()
    fig.figimage(np.asarray(fig.canvas.buffer_rgba()).copy(), zorder=-1)
    fig.set_layout_engine("none")  # no layout pass (a second draw) at each frame
    ax.set_axis_off()
    ax.set_title("", y=1.0)  # a fixed title position is not recomputed from the axis either
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(path), dpi):
        for i, times in enumerate(movements):
            k0 = res.index(times[0])
            tgt = res.target[k0]
            target.set_data([tgt[0]], [tgt[1]])
            for n, t in enumerate(times):
                k = res.index(t)
                p = joint_positions(res.q[k], lengths)
                for j, line in enumerate(links):
                    line.set_data(p[j : j + 2, 0], p[j : j + 2, 1])
                joints.set_data(p[:-1, 0], p[:-1, 1])
                trail.set_data(res.y[k0 : k + 1, 0], res.y[k0 : k + 1, 1])
                q = ", ".join(f"{round(v, 2) + 0.0:5.2f}" for v in res.q[k])
                clock.set_text(f"t = {t:4.1f} s   movement {i + 1}: to ({tgt[0]:.3g}, "
                               f"{tgt[1]:.3g}) m\nq = ({q}) rad\n"
                               f"|y - y_ref| = {np.hypot(*(res.y[k] - tgt)):.1e} m")
                for _ in range(1 + (n == len(times) - 1) * round(hold * fps)):
                    writer.grab_frame()
    plt.close(fig)


class Progress:
    """bench-quality's progress line, `name: done/total runs, E s elapsed, ~L s left`: rewritten
    in place on a terminal, one line per update otherwise (a log); `finish` ends it with
    `name: total runs in T s`."""

    def __init__(self, name: str, total: int, what: str = "runs", stream=None):
        self.name, self.total, self.what = name, total, what
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()

    def line(self, done: int, elapsed: float) -> str:
        left = f"~{elapsed * (self.total - done) / done:.0f} s" if done else "? s"
        return (f"{self.name}: {done}/{self.total} {self.what}, {elapsed:.0f} s elapsed, "
                f"{left} left")

    def _emit(self, text: str, final: bool = False):
        if self.tty:
            print(f"\r{text}{'':30}", end="\n" if final else "", file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)

    def update(self, done: int):
        self._emit(self.line(done, time.perf_counter() - self.start))

    def finish(self):
        self._emit(f"{self.name}: {self.total} {self.what} in "
                   f"{time.perf_counter() - self.start:.1f} s", final=True)


def _run_method(args):
    fmu_dir, method, stop_time = args
    return cosim.run(fmu_dir, method=method, stop_time=stop_time, progress=False)


def run_all(jobs: list, workers: int) -> list:
    """Every simulation of the demo, `workers` at a time, in the order of `jobs`, with a
    progress line (refreshed each second on a terminal, at each finished run in a log)."""
    bar = Progress("demo", len(jobs))
    bar.update(0)
    results = [None] * len(jobs)
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            index = {pool.submit(_run_method, job): i for i, job in enumerate(jobs)}
            pending = set(index)
            while pending:
                finished, pending = wait(pending, timeout=1.0 if bar.tty else None,
                                         return_when=FIRST_COMPLETED)
                for fut in finished:
                    results[index[fut]] = fut.result()
                bar.update(len(jobs) - len(pending))
    else:
        for i, job in enumerate(jobs):
            results[i] = _run_method(job)
            bar.update(i + 1)
    bar.finish()
    return results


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
    results = run_all(jobs, a.jobs)
    main_run = results[0]
    results_sorted = sorted(results, key=lambda r: (r.method is None, r.method if r.method is not None else 0))

    cosim.write_csv(out / "results.csv", results_sorted, a.csv_interval)
    first_end = cosim.SEGMENT_ENDS[0]
    drawings = [
        ("fig4_first_move.png", lambda p: snapshots(
            main_run, 0.0, first_end, lengths, p,
            f"Fig. 4: first movement (0–{first_end:g} s), {main_run.method_label}")),
        ("fig5_second_move.png", lambda p: snapshots(
            main_run, first_end, stop, lengths, p,
            f"Fig. 5: second movement ({first_end:g}–{stop:g} s), {main_run.method_label}")),
        ("fig6_joints_effector.png", lambda p: fig6(main_run, p)),
        ("paper.gif", lambda p: animate(main_run, lengths, p)),
    ]
    if methods:
        drawings.append(("fig7_methods_error.png", lambda p: fig_methods(results_sorted, p)))
    bar = Progress("demo figures", len(drawings), "files")
    for i, (name, draw) in enumerate(drawings):
        draw(out / name)
        bar.update(i + 1)
    bar.finish()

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
