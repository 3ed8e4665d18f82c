"""One case of the sensitivity study (issue 12), two ways that give the same numbers bit for bit:

* `run_native(lines)`: the Rust runner `target/release/study-case` (src/core/src/study.rs), fed the case
  lines on stdin;
* `run_fmu(line)`: a thin Gauss–Seidel master over `EkfAllocator.fmu` and `PlanarArm.fmu`
  (tests/python/cosim.py's `Unit` and prepared ctypes ports), doing what src/core/src/study.rs does: the
  true arm is the FMU PlanarArm with its default lengths, the allocator FMU gets the perturbed
  lengths or Ts, and this master adds the measurement noise (the normals of the case's stream, which
  `study-case --noise` draws: `noise` below) and the delay before it hands q, q̇ to the allocator.
  The `method` codes are the allocator FMU's, read from its modelDescription.xml.

A case line: `key method uncertainty level seed index q0_1 … q0_n target_x target_y` (n the arm's
links: 3 for the paper's pair, 5 for PlanarAllocator5/PlanarArm5; any planar pair of the FMUs).
A robot pair's cases (the robot read from its FMUs' resources, `robot_pair`) run natively only,
through `study-case --robot` (src/chain/src/study.rs); their lines end with the y_ref of the task.
A result: (key, success, t_conv, final_err, excursion, max_rate, steps).
"""

from __future__ import annotations

import collections
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT / "tests" / "python"))
import cosim  # noqa: E402

BINARY = Path(os.environ.get("STUDY_BINARY", REPO_ROOT / "target" / "release" / "study-case"))
TOL = 1e-4
HORIZON = 10.0


def noise(seed: int, index: int, pairs: int, binary: Path | str = BINARY) -> list[tuple[float, float]]:
    """The first `pairs` normal pairs of the noise of case `index` of the study seeded `seed`, from
    the Rust (src/core/src/study.rs noise_rng, through `study-case --noise`)."""
    p = subprocess.run([str(binary), "--noise", str(pairs), "--seed", str(seed), "--index", str(index)],
                       capture_output=True, text=True, timeout=600, check=True)
    out = [(float(a), float(b)) for a, b in (r.split() for r in p.stdout.splitlines())]
    if len(out) != pairs:
        raise RuntimeError(f"{binary}: {len(out)} noise pairs for {pairs}")
    return out


def method_codes(alloc_u) -> dict[str, int]:
    """The allocator FMU's `method` values by name: the items of its Enumeration type."""
    return {it.name: int(it.value) for it in alloc_u.var("method").declaredType.items}


def parse_result(line: str) -> tuple:
    f = line.split()
    return (f[0], f[1] == "1", float(f[2]), float(f[3]), float(f[4]), float(f[5]), int(f[6]))


def run_native(lines: list[str], horizon: float = HORIZON, binary: Path | str = BINARY,
               robot: str | None = None) -> list:
    """The cases through the Rust runner, one process for the whole batch; `robot` is its
    `--robot URDF:TIP:TASK` for a robot pair's cases (src/chain/src/study.rs)."""
    p = subprocess.run([str(binary), "--horizon", repr(float(horizon))]
                       + (["--robot", robot] if robot else []), input="\n".join(lines) + "\n",
                       capture_output=True, text=True, timeout=3600)
    if p.returncode != 0:
        raise RuntimeError(f"{binary}: {p.stderr.strip()}")
    out = [parse_result(r) for r in p.stdout.splitlines() if r.strip()]
    if len(out) != len(lines):
        raise RuntimeError(f"{binary}: {len(out)} results for {len(lines)} cases")
    return out


# FMUs extracted once per process (a Dask worker runs many cases).
_UNITS: dict = {}


def _unit(name: str, fmu_dir):
    key = (name, str(fmu_dir))
    if key not in _UNITS:
        u = cosim.Unit(cosim.fmu_path(name, fmu_dir))
        u.extract()
        _UNITS[key] = u
    return _UNITS[key]


def _instantiate(u):
    s = u.new_slave()
    s.instantiate(loggingOn=False)
    s.setupExperiment(startTime=0.0)
    return s


def _segment_distance(yx, yy, ax, ay, bx, by) -> float:
    """src/core/src/study.rs's segment_distance, operation for operation."""
    dx, dy = bx - ax, by - ay
    s = ((yx - ax) * dx + (yy - ay) * dy) / (dx * dx + dy * dy)
    s = min(max(s, 0.0), 1.0)
    ex, ey = yx - (ax + dx * s), yy - (ay + dy * s)
    return math.sqrt(ex * ex + ey * ey)


DEFAULT_PAIR = (cosim.ALLOCATOR, cosim.ARM)


def run_fmu(line: str, horizon: float = HORIZON, fmu_dir=None, pair=DEFAULT_PAIR) -> tuple:
    """One case through the two FMUs of `pair` (allocator, arm), an n-link planar pair."""
    f = line.split()
    key, method, unc, level = f[0], f[1], f[2], float(f[3])
    seed, index = int(f[4]), int(f[5])
    n = len(f) - 8
    q0 = [float(v) for v in f[6:6 + n]]
    tx, ty = float(f[6 + n]), float(f[7 + n])
    alloc_u, arm_u = _unit(pair[0], fmu_dir), _unit(pair[1], fmu_dir)
    lengths = [arm_u.start(v) for v in cosim.arr("l", n)]
    ts = alloc_u.start("Ts")
    aparams = {"method": method_codes(alloc_u)[method]}
    sigma, delay = 0.0, 0
    if unc == "mismatch":
        aparams.update({v: l * (1.0 + level) for v, l in zip(cosim.arr("l", n), lengths)})
    elif unc == "noise":
        sigma = level
    elif unc == "delay":
        delay = int(level)
    elif unc == "ts":
        ts = level
        aparams["Ts"] = ts
    else:
        raise ValueError(f"unknown uncertainty {unc!r}")
    steps = int(round(horizon / ts))
    settle = int(round(0.5 / ts))
    # One pair per two measured values per sample, for at most `steps` samples.
    draws = iter(noise(seed, index, steps * n) if sigma > 0.0 else ())

    meas = np.zeros(2 * n + 2)  # the allocator's inputs: q, qd (measured), y_ref
    meas[2 * n:] = (tx, ty)
    tau = np.zeros(2 * n)  # tau(n), dq(n)
    state = np.zeros(2 * n)  # true q, qd
    y = np.zeros(2)
    arm = _instantiate(arm_u)
    alloc = _instantiate(alloc_u)
    try:
        arm_u.slave = arm
        alloc_u.slave = alloc
        arm_u.set(dict(zip(cosim.arr("q0", n), q0)))
        alloc_u.set(aparams)
        arm.enterInitializationMode()
        arm.exitInitializationMode()
        alloc.enterInitializationMode()
        alloc.exitInitializationMode()
        arm_state = cosim._RealPort(arm_u, cosim.arr("q", n) + cosim.arr("qd", n), state, False)
        arm_y = cosim._RealPort(arm_u, cosim.arr("y", 2), y, False)
        alloc_in = cosim._RealPort(alloc_u, cosim.arr("q", n) + cosim.arr("qd", n)
                                   + cosim.arr("y_ref", 2), meas, True)
        alloc_out = cosim._RealPort(alloc_u, cosim.arr("tau", n) + cosim.arr("dq", n), tau, False)
        arm_in = cosim._RealPort(arm_u, cosim.arr("tau", n), tau[:n], True)
        alloc_step, ac = alloc_u.raw("fmi2DoStep"), alloc.component
        arm_step, rc = arm_u.raw("fmi2DoStep"), arm.component
        arm_state()
        arm_y()
        y0x, y0y = float(y[0]), float(y[1])
        excursion = max_rate = 0.0
        below_since, settled_for = None, 0
        err = math.inf
        k_last = 0
        diverged = False
        queue: collections.deque = collections.deque()
        for k in range(steps + 1):
            yx, yy = float(y[0]), float(y[1])
            dx, dy = yx - tx, yy - ty
            err = math.sqrt(dx * dx + dy * dy)
            excursion = max(excursion, _segment_distance(yx, yy, y0x, y0y, tx, ty))
            m = state.tolist()
            rate = 0.0
            for v in m[n:]:
                rate = max(rate, abs(v))
            max_rate = max(max_rate, rate)
            k_last = k
            if err < TOL:
                if below_since is None:
                    below_since = k
            else:
                below_since = None
            settled_for = settled_for + 1 if (err < TOL and rate < 1e-3) else 0
            if k == steps or settled_for >= settle:
                break
            if sigma > 0.0:
                for i in range(0, 2 * n, 2):
                    z0, z1 = next(draws)
                    m[i] += sigma * z0
                    m[i + 1] += sigma * z1
            if not queue:
                queue.extend([m] * delay)
            queue.append(m)
            meas[:2 * n] = queue.popleft()
            t = k * ts
            alloc_in()
            if alloc_step(ac, t, ts, 1) > 1:
                raise cosim.FmiError(f"{pair[0]} fmi2DoStep(t={t}) failed")
            alloc_out()
            arm_in()
            if arm_step(rc, t, ts, 1) > 1:  # non-finite state or too many sub-steps
                diverged = True
                break
            arm_state()
            arm_y()
    finally:
        for s in (alloc, arm):
            try:
                s.terminate()
            finally:
                s.freeInstance()
        arm_u.slave = alloc_u.slave = None
    if diverged:
        err, below_since = math.inf, None
    success = err < TOL and below_since is not None
    t_conv = below_since * ts if success else math.nan
    return (key, success, t_conv, err, excursion, max_rate, k_last)


def run_fmu_batch(lines: list[str], horizon: float = HORIZON, fmu_dir=None,
                  pair=DEFAULT_PAIR) -> list:
    """The cases of `lines` through the FMUs; their extraction is removed afterwards (a Dask
    worker's process may end without running its finalizers)."""
    try:
        return [run_fmu(line, horizon, fmu_dir, tuple(pair)) for line in lines]
    finally:
        cleanup()


def pair_links(pair, fmu_dir=None) -> int:
    """The number of links of a shipped planar pair (allocator, arm), checked: both FMUs exist,
    the arm has l[1..n], q0[1..n], tau[1..n] and y[1..2], and the allocator the same n with
    y_ref[1..2] and a `method`. Raises ValueError naming what is wrong."""
    from fmpy import read_model_description
    names = []
    for id in pair:
        path = cosim.fmu_path(id, fmu_dir)
        if not path.is_file():
            raise ValueError(f"{path} does not exist (make fmus writes the shipped pairs)")
        names.append({v.name for v in read_model_description(str(path)).modelVariables})
    alloc, arm = names
    n = sum(1 for v in arm if v.startswith("tau["))
    need_arm = set(cosim.arr("l", n) + cosim.arr("q0", n) + cosim.arr("tau", n) + cosim.arr("y", 2))
    need_alloc = set(cosim.arr("q", n) + cosim.arr("qd", n) + cosim.arr("tau", n)
                     + cosim.arr("y_ref", 2) + cosim.arr("l", n) + ["method"])
    if n == 0 or not need_arm <= arm or "y[3]" in arm:
        raise ValueError(f"{pair[1]} is not a planar arm (l, q0, tau of n links and y[1..2])")
    if not need_alloc <= alloc or f"q[{n + 1}]" in alloc:
        raise ValueError(f"{pair[0]} is not a planar allocator for the {n} links of {pair[1]}")
    return n


def cleanup():
    for u in _UNITS.values():
        u.close()
    _UNITS.clear()


def geometry(n: int, seed: int, binary: Path | str = BINARY, links: int = 3,
             robot: str | None = None) -> list[tuple]:
    """(index, start, q0, target) of cases 0..n for an arm of `links` links (src/core/src/study.rs
    make_case), or for `robot` (URDF:TIP:TASK, `links` its joints: src/chain/src/study.rs), from
    the Rust."""
    p = subprocess.run([str(binary), "--geometry", str(n), "--seed", str(seed)]
                       + (["--robot", robot] if robot else ["--links", str(links)]),
                       capture_output=True, text=True, timeout=600, check=True)
    out = []
    for r in p.stdout.splitlines():
        f = r.split()
        out.append((int(f[0]), f[1], [float(v) for v in f[2:2 + links]],
                    tuple(float(v) for v in f[2 + links:])))
    return out


def robot_pair(pair, fmu_dir=None):
    """For a robot pair (an allocator and an arm FMU made by eka-fmu, each carrying the robot in
    resources/robot.urdf and robot.txt): (the URDF's bytes, tip, task, joints); None for a planar
    pair. Raises ValueError when the two FMUs do not carry the same robot."""
    import zipfile
    from fmpy import read_model_description
    found = []
    for id in pair:
        path = cosim.fmu_path(id, fmu_dir)
        if not path.is_file():
            raise ValueError(f"{path} does not exist (make fmus writes the shipped pairs)")
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            if "resources/robot.urdf" not in names:
                found.append(None)
                continue
            urdf, txt = z.read("resources/robot.urdf"), z.read("resources/robot.txt").decode()
        keys = dict(line.split(" = ", 1) for line in txt.splitlines() if " = " in line)
        joints = sum(1 for v in read_model_description(str(path)).modelVariables
                     if v.name.startswith("tau["))
        found.append((urdf, keys.get("tip"), keys.get("task"), joints))
    if found == [None, None]:
        return None
    if None in found or found[0] != found[1]:
        raise ValueError(f"{pair[0]} and {pair[1]} do not carry the same robot")
    return found[0]


def case_line(key, method, unc, level, seed, index, q0, target) -> str:
    return " ".join([key, method, unc, repr(float(level)), str(seed), str(index),
                     *(repr(float(v)) for v in q0), *(repr(float(v)) for v in target)])
