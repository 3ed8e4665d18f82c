"""A robot's FMU pair from its URDF, with no compiler, and a co-simulation master for it.

    import ekf_allocator
    alloc, arm = ekf_allocator.robot_fmus("ur10.urdf", "tool0", "position", "UR10", out="fmus")
    run = ekf_allocator.simulate_pair(alloc, arm, [0.6, 0.3, 0.5], stop_time=5.0)
    run["y"][-1]        # the tip at the end: the target

`robot_fmus` runs the `eka-fmu` executable this wheel installs (the generic robot libraries of
every platform are inside it); `simulate_pair` drives the pair through fmpy. The variables are
docs/robots.md's contract: the allocator's inputs `y_ref`, `q`, `qd` and outputs `tau`, `dq`;
the arm's input `tau` and outputs `q`, `qd`, `y`.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import warnings
from pathlib import Path

__all__ = ["eka_fmu", "robot_fmus", "simulate_pair"]


def eka_fmu() -> str:
    """The path of the eka-fmu executable: the one installed beside this package (the
    environment's scripts directory), else the first on PATH."""
    name = "eka-fmu.exe" if os.name == "nt" else "eka-fmu"
    beside = Path(sysconfig.get_path("scripts")) / name
    if beside.is_file():
        return str(beside)
    found = shutil.which("eka-fmu")
    if found is None:
        raise FileNotFoundError("eka-fmu is not installed with this package nor on PATH")
    return found


def robot_fmus(urdf, tip: str, task: str, name: str, out=None, fmi: int = 2,
               ts: float | None = None) -> tuple[Path, Path]:
    """Writes `<name>Allocator.fmu` and `<name>Arm.fmu` for the chain of `urdf` from its root to
    the link `tip`, with `task` one of "planar", "position", "pose", as FMI `fmi` (2 or 3), into
    `out` (default: target/fmu for FMI 2.0, target/fmu3 for FMI 3.0, relative to the working
    directory), with the allocator's defaults derived for the sample period `ts` in seconds
    (default 1 ms: T_v = 1.25 ts; `eka-fmu robot --ts`). Returns the two paths. A wrong URDF, tip, task or name raises ValueError with
    eka-fmu's one-line message (the file, the element and the rule); nothing is written then.
    A chain with fewer moving joints than the task has degrees of freedom (pose 6, position 3)
    is written, with eka-fmu's warning as a UserWarning: it reaches only the targets its joints
    can, and elsewhere settles at the least-squares point."""
    if fmi not in (2, 3):
        raise ValueError(f"fmi = {fmi!r}: 2 or 3")
    out = Path(out) if out is not None else Path("target/fmu" if fmi == 2 else "target/fmu3")
    r = subprocess.run([eka_fmu(), "robot", "--urdf", os.fspath(urdf), "--tip", tip, "--task", task,
                        "--name", name, "--fmi", str(fmi), "--out", os.fspath(out),
                        *([] if ts is None else ["--ts", repr(float(ts))])],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise ValueError(r.stderr.strip())
    for line in r.stderr.splitlines():
        if line.startswith("eka-fmu: warning: "):
            warnings.warn(line.removeprefix("eka-fmu: "), UserWarning, stacklevel=2)
    return out / f"{name}Allocator.fmu", out / f"{name}Arm.fmu"


def _schedule(targets, start_time):
    """[(from time, y_ref), ...] sorted by time, from one y_ref (numbers) or such pairs."""
    targets = list(targets)
    if targets and not hasattr(targets[0], "__len__"):
        return [(start_time, [float(x) for x in targets])]
    return sorted((float(t), [float(x) for x in y]) for t, y in targets)


class _Unit:
    """One FMU of the pair through fmpy: FMI 2.0 scalars `name[i]`, or FMI 3.0 arrays `name`."""

    def __init__(self, path, unzipdir):
        from fmpy import read_model_description
        self.md = read_model_description(os.fspath(path))
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.by = {v.name: v for v in self.md.modelVariables}
        ident = self.md.coSimulation.modelIdentifier
        if self.fmi3:
            from fmpy.fmi3 import FMU3Slave
            self.slave = FMU3Slave(guid=self.md.guid, unzipDirectory=unzipdir, modelIdentifier=ident,
                                   instanceName=ident)
        else:
            from fmpy.fmi2 import FMU2Slave
            self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir, modelIdentifier=ident,
                                   instanceName=ident)

    def size(self, name):
        """The number of values of `name`: an array's (FMI 3.0) or vector's (FMI 2.0, `name[i]`)
        elements, 1 for a scalar."""
        if name in self.by:
            v = self.by[name]
            return int(v.dimensions[0].start) if self.fmi3 and v.dimensions else 1
        return sum(1 for k in self.by if k.startswith(name + "["))

    def refs(self, *names):
        """The value references of `names` and the number of values they hold."""
        if self.fmi3:
            return [self.by[n].valueReference for n in names], sum(self.size(n) for n in names)
        vrs = [self.by[n].valueReference if n in self.by else self.by[f"{n}[{i}]"].valueReference
               for n in names for i in range(1, self.size(n) + 1)]
        return vrs, len(vrs)

    def get(self, refs):
        vrs, count = refs
        return self.slave.getFloat64(vrs, count) if self.fmi3 else self.slave.getReal(vrs)

    def set(self, refs, values):
        vrs, _ = refs
        values = [float(x) for x in values]
        if self.fmi3:
            self.slave.setFloat64(vrs, values)
        else:
            self.slave.setReal(vrs, values)

    def set_named(self, values: dict):
        """Parameters by name: Reals (an FMI 3.0 array as a list), integers, booleans, and
        enumerations by item name or value (`{"method": "ekf1"}`)."""
        for k, v in values.items():
            var = self.by.get(k)
            if var is None:
                raise KeyError(f"{self.md.coSimulation.modelIdentifier} has no variable {k!r}")
            vr = [var.valueReference]
            if var.type in ("Real", "Float64"):
                vals = [float(x) for x in (v if hasattr(v, "__len__") else [v])]
                (self.slave.setFloat64 if self.fmi3 else self.slave.setReal)(vr, vals)
            elif var.type == "Boolean":
                self.slave.setBoolean(vr, [bool(v)])
            else:
                if isinstance(v, str):
                    items = {i.name: int(i.value) for i in var.declaredType.items}
                    if v not in items:
                        raise ValueError(f"{k} = {v!r}: not one of {', '.join(items)}")
                    v = items[v]
                if not self.fmi3:
                    self.slave.setInteger(vr, [int(v)])
                elif var.type == "Enumeration":
                    self.slave.setInt64(vr, [int(v)])
                else:
                    self.slave.setInt32(vr, [int(v)])

    def start(self, t0):
        if self.fmi3:
            self.slave.instantiate()
            self.slave.enterInitializationMode(startTime=t0)
        else:
            self.slave.instantiate()
            self.slave.setupExperiment(startTime=t0)
            self.slave.enterInitializationMode()

    def step(self, t, h):
        self.slave.doStep(t, h)

    def close(self):
        try:
            self.slave.terminate()
        except Exception:  # an instance in the error state: freed all the same
            pass
        self.slave.freeInstance()


def simulate_pair(allocator, arm, targets, stop_time: float, step_size: float | None = None,
                  allocator_parameters: dict | None = None, arm_parameters: dict | None = None,
                  start_time: float = 0.0):
    """Simulates a robot pair written by `robot_fmus` (FMI 2.0 or 3.0): a Gauss–Seidel master at
    the allocator's sample time Ts (or `step_size`). At each step from t the allocator is given
    the arm's q and q̇ and the target in force at t, steps over [t, t + h] and yields τ, with
    which the arm steps over the same interval.

    `targets` is one y_ref (m values: x y [z] [qw qx qy qz]) or a list of (from time, y_ref).
    `allocator_parameters` and `arm_parameters` set parameters by name in the initialization
    mode: `{"T_v": 0.004, "qd_sat[1]": 1.0, "method": "ekf1"}` in FMI 2.0, `{"qd_sat": [...]}`
    for an FMI 3.0 array; the arm's start is its `q0` and `qd0` (default: the midpoints of the
    joint limits, at rest).

    Returns a dict of numpy arrays, one row per communication point from `start_time`: "time",
    the arm's "q", "qd", "y", and the allocator's "y_ref", "tau", "dq" over the step from there
    (the last row of those repeats the one before). fmpy raises on an FMU's refusal (a status
    above warning), with the FMU's message logged to stdout.
    """
    import numpy as np
    from fmpy import extract

    schedule = _schedule(targets, start_time)
    if not schedule:
        raise ValueError("no target")
    dirs = [extract(os.fspath(p)) for p in (allocator, arm)]
    a, r = _Unit(allocator, dirs[0]), _Unit(arm, dirs[1])
    try:
        n, m = r.size("q"), r.size("y")
        if a.size("tau") != n or a.size("y_ref") != m:
            raise ValueError(f"{allocator} and {arm} are not one pair (n = {a.size('tau')}, {n}; "
                             f"m = {a.size('y_ref')}, {m})")
        if any(len(y) != m for _, y in schedule):
            raise ValueError(f"a target has not m = {m} values")
        a.start(start_time)
        r.start(start_time)
        a.set_named(allocator_parameters or {})
        r.set_named(arm_parameters or {})
        r.slave.exitInitializationMode()
        a_state, a_ref = a.refs("q", "qd"), a.refs("y_ref")
        a_out, r_tau = a.refs("tau", "dq"), r.refs("tau")
        r_state, r_y = r.refs("q", "qd"), r.refs("y")

        def target_at(t):
            y = schedule[0][1]
            for t0, y0 in schedule:
                if t0 <= t + 1e-12:
                    y = y0
            return y

        state = r.get(r_state)
        a.set(a_state, state)
        a.set(a_ref, target_at(start_time))
        a.slave.exitInitializationMode()
        h = step_size if step_size is not None else a.get(a.refs("Ts"))[0]
        steps = int(round((stop_time - start_time) / h))
        rows = {k: [] for k in ("time", "q", "qd", "y", "y_ref", "tau", "dq")}
        y = r.get(r_y)
        for k in range(steps + 1):
            t = start_time + k * h
            y_ref = target_at(t)
            rows["time"].append(t)
            rows["q"].append(state[:n])
            rows["qd"].append(state[n:])
            rows["y"].append(y)
            rows["y_ref"].append(y_ref)
            if k == steps:
                rows["tau"].append(rows["tau"][-1] if rows["tau"] else [0.0] * n)
                rows["dq"].append(rows["dq"][-1] if rows["dq"] else [0.0] * n)
                break
            a.set(a_state, state)
            a.set(a_ref, y_ref)
            a.step(t, h)
            out = a.get(a_out)
            rows["tau"].append(out[:n])
            rows["dq"].append(out[n:])
            r.set(r_tau, out[:n])
            r.step(t, h)
            state = r.get(r_state)
            y = r.get(r_y)
        return {k: np.array(v) for k, v in rows.items()}
    finally:
        for u in (a, r):
            u.close()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
