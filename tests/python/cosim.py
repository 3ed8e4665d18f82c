"""Gauss–Seidel co-simulation master for the paper's experiment (Evain et al., ACC 2016, §IV-B).

Loads `EkfAllocator.fmu` and `PlanarArm.fmu` with `fmpy.fmi2.FMU2Slave` and steps them at the
allocator's sample time: per step, the allocator samples the arm's `q`, `qd` and the scripted
`y_ref` at t, `doStep(t, h)` yields `tau` for [t, t+h], then the arm integrates over [t, t+h]
with that fresh `tau` (Gauss–Seidel). This is the core's native closed loop, so the two agree to
rounding.

Every value reference is looked up by name in the model descriptions; the names are the
interface contract of the FMI issue (`q[1]`, `tau[3]`, …). The hot loop uses the raw ctypes
entry points with value-reference arrays and numpy-backed buffers prepared once, so a step
costs seven FMI calls and one row copy into a preallocated result array.

Usable as a module (`run(...)`) and as a CLI, with the project's venv (`make venv`)::

    .venv/bin/python tests/python/cosim.py --method 0 --csv out/ekf2.csv
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import subprocess
import sys
import time as _time
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

REPO_ROOT = Path(__file__).resolve().parents[2]

ALLOCATOR = "EkfAllocator"
ARM = "PlanarArm"

# `fmu-package`, which `make fmus` builds: it writes the FMUs, the SSP and the paper's scenario.
FMU_PACKAGE = REPO_ROOT / "target" / "release" / "fmu-package"


def _paper_scenario() -> tuple[tuple, tuple]:
    """(q0, end times of the movements) of the paper's scenario, from the Rust
    (`fmu-package --scenario`: eka_core::scenario::Scenario::paper), never written here."""
    if not FMU_PACKAGE.is_file():
        raise FileNotFoundError(f"{FMU_PACKAGE} missing: `make fmus` builds it")
    out = subprocess.run([str(FMU_PACKAGE), "--scenario"], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    rows = [line.split() for line in out.splitlines()]
    q0 = tuple(float(v) for f in rows if f[0] == "q0" for v in f[1:])
    return q0, tuple(float(f[1]) for f in rows if f[0] == "target")


# The paper's scenario (§IV-B): folded singular start, then two singular targets; the end times
# (s) of the two movements (31 s, 62 s), each target holding from the previous end time.
Q0, SEGMENT_ENDS = _paper_scenario()
STOP_TIME = SEGMENT_ENDS[-1]


def paper_segments(lengths) -> tuple:
    """((end time, target), ...): first (−(l1 + l2 + l3), 0) – the reach, as the paper writes it
    and as the core computes it (a sum of floats: 1.2000000000000002 for 3 × 0.4; typing −1.2
    instead changes the target by 2e-16 m, enough for the chaotic Jacobian-transpose run to
    drift 0.7 rad from the native loop) – then the base (0, 0)."""
    reach = sum(float(v) for v in lengths)
    return ((SEGMENT_ENDS[0], (-reach, 0.0)), (SEGMENT_ENDS[1], (0.0, 0.0)))
# Paper's accuracy claim: "an error of less than 0.0003 m".
PAPER_TOL = 3e-4

N_JOINTS = 3
# Layout of one recorded row (also the CSV header). Columns 1..8 are, in this order, exactly
# the allocator's inputs, and 11..16 its outputs, so the buffers below are contiguous slices.
COLUMNS = (
    ["t"]
    + [f"q{i}" for i in range(1, 4)]
    + [f"qd{i}" for i in range(1, 4)]
    + ["yref1", "yref2"]
    + ["y1", "y2"]
    + [f"tau{i}" for i in range(1, 4)]
    + [f"dq{i}" for i in range(1, 4)]
)
COL = {name: i for i, name in enumerate(COLUMNS)}
# CSV column order: the method, then the brief's (time, q, q̇, τ, y, target, Δq), the same as the
# native paper_loop's --csv.
CSV_COLUMNS = (
    ["method", "t"] + [f"q{i}" for i in range(1, 4)] + [f"qd{i}" for i in range(1, 4)]
    + [f"tau{i}" for i in range(1, 4)] + ["y1", "y2", "yref1", "yref2"]
    + [f"dq{i}" for i in range(1, 4)]
)


# The SSD's namespaces (SSP 1.0's three, then the importers' annotations), as src/tools/src/ssp.rs
# declares them.
SSP_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "ecos": "http://github.com/Ecos-platform/libecos/resources/schema/ScenarioConfig",
}
PAPER_SYSTEM = "PaperSystem"


def write_paper_ssp(fmu_directory, out) -> Path:
    """PaperSystem.ssp around the FMUs of `fmu_directory`, as `make ssp` writes it
    (`fmu-package --ssp`, which `make fmus` builds)."""
    subprocess.run([str(FMU_PACKAGE), "--ssp", "--fmu-dir", str(fmu_directory), "--out", str(out)],
                   check=True, capture_output=True, text=True)
    return Path(out)


def fmu_dir() -> Path:
    """Where `make fmus` puts the FMUs (override with $FMU_DIR)."""
    return Path(os.environ.get("FMU_DIR", REPO_ROOT / "target" / "fmu"))


def fmu_path(name: str, directory: Path | str | None = None) -> Path:
    return Path(directory or fmu_dir()) / f"{name}.fmu"


def arr(prefix: str, n: int) -> list[str]:
    """Contract names of an array variable: arr('q', 3) -> ['q[1]', 'q[2]', 'q[3]']."""
    return [f"{prefix}[{i}]" for i in range(1, n + 1)]


def release(units, dirs=()):
    """The `finally` of a master that instantiated its own slaves: terminates and frees each of
    `units`, then removes the extraction folders `dirs`."""
    for s in units:
        s.terminate()
        s.freeInstance()
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)


class Extraction:
    """An FMU extracted into a folder of its own (`dir`). `remove()` removes the folder; so does
    the object's end (garbage collection, or the interpreter's exit) when nobody called it: keep
    the object on whatever uses the folder, for as long as it does."""

    def __init__(self, path: Path | str):
        self.dir = extract(str(path))
        self.remove = weakref.finalize(self, shutil.rmtree, self.dir, True)


class FmiError(RuntimeError):
    pass


class Unit:
    """One FMU: model description, variables by name, and (once started) an FMU2Slave. The
    FMI 3.0 master's Unit3 (cosim3.py) is one too, but for its life cycle and its values."""

    MAKE = "make fmus"
    SLAVE = FMU2Slave  # Unit3's: FMU3Slave

    def __init__(self, path: Path | str, instance_name: str | None = None):
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path} not found: build it with `{self.MAKE}`")
        self.md = read_model_description(str(self.path))
        if (why := self.unusable()) is not None:
            raise FmiError(f"{self.path.name} {why}")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.instance_name = instance_name or self.md.coSimulation.modelIdentifier
        self.unzipdir: str | None = None
        self._extraction: Extraction | None = None
        self.slave = None

    def unusable(self) -> str | None:
        """Why this master cannot run the FMU, if it cannot."""
        return None if self.md.coSimulation is not None else "has no Co-Simulation interface"

    # --- look-ups ---------------------------------------------------------------------------
    def var(self, name: str):
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(
                f"{self.path.name} has no variable {name!r}; it has: {', '.join(self.vars)}"
            ) from None

    def vrs(self, names) -> list[int]:
        return [self.var(n).valueReference for n in names]

    def start(self, name: str):
        v = self.var(name)
        if v.start is None:
            return None
        if v.type == "Real":
            return float(v.start)
        if v.type in ("Integer", "Enumeration"):
            return int(v.start)
        if v.type == "Boolean":
            return str(v.start).lower() in ("true", "1")
        return v.start

    # --- life cycle -------------------------------------------------------------------------
    def extract(self) -> str:
        """The FMU extracted for an instance (an Extraction): close() removes the folder, and so
        does the unit's end when nobody called close()."""
        self._extraction = Extraction(self.path)
        self.unzipdir = self._extraction.dir
        return self.unzipdir

    def new_slave(self):
        """A new SLAVE over the folder extract() made (not yet instantiated)."""
        return self.SLAVE(guid=self.md.guid, unzipDirectory=self.unzipdir,
                          modelIdentifier=self.md.coSimulation.modelIdentifier,
                          instanceName=self.instance_name)

    def instantiate(self, start_time: float, stop_time: float | None):
        self.extract()
        self.slave = self.new_slave()
        self.slave.instantiate(loggingOn=False)
        self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)

    def set(self, values: dict):
        """Set variables by name, dispatching on their declared type."""
        for name, value in values.items():
            v = self.var(name)
            if v.type == "Real":
                self.slave.setReal([v.valueReference], [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.slave.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.slave.setBoolean([v.valueReference], [bool(value)])
            else:
                self.slave.setString([v.valueReference], [str(value)])

    def get_real(self, names) -> list[float]:
        return self.slave.getReal(self.vrs(names))

    def close(self):
        if self.slave is not None:
            try:
                self.slave.terminate()
            finally:
                self.slave.freeInstance()
                self.slave = None
        if self._extraction is not None:
            self._extraction.remove()
            self._extraction = self.unzipdir = None

    # --- fast path --------------------------------------------------------------------------
    def raw(self, fname: str):
        """The bare ctypes entry point (argtypes set by fmpy), status checked by the caller."""
        return self.slave._functions[fname]


def _step(unit: Unit, name: str):
    """A prepared fmi2DoStep(t, h), its status checked."""
    fn, comp = unit.raw("fmi2DoStep"), unit.slave.component

    def step(t: float, h: float):
        st = fn(comp, t, h, 1)
        if st > 1:
            raise FmiError(f"{name} fmi2DoStep(t={t}) returned status {st}")
    return step


class _RealPort:
    """A prepared fmi2GetReal/fmi2SetReal call: VR array once, values in a numpy view."""

    def __init__(self, unit: Unit, names, view: np.ndarray, setter: bool):
        assert view.flags.c_contiguous and view.dtype == np.float64 and view.size == len(names)
        self.fn = unit.raw("fmi2SetReal" if setter else "fmi2GetReal")
        self.c = unit.slave.component
        vr = unit.vrs(names)
        self.vr = (ctypes.c_uint * len(vr))(*vr)
        self.n = len(vr)
        self.buf = view.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.what = f"{'fmi2SetReal' if setter else 'fmi2GetReal'}({unit.instance_name}, {names})"

    def __call__(self):
        status = self.fn(self.c, self.vr, self.n, self.buf)
        if status > 1:  # fmi2Warning is acceptable, Discard/Error/Fatal are not
            raise FmiError(f"{self.what} returned status {status}")


def _columns(first: str, last: str) -> property:
    """A property of Result: the columns `first` to `last` of its data (a view)."""
    return property(lambda self: self.data[:, COL[first] : COL[last] + 1])


@dataclass
class Result:
    """One closed-loop run. `data[k]` is the row at t_k = k h (see COLUMNS): the state sampled
    at t_k, the target in force, and the allocator outputs for [t_k, t_k + h]. The last row is
    the final state; its tau and dq are NaN (no step follows)."""

    data: np.ndarray
    h: float
    method: int | None
    method_label: str
    wall_time: float
    segments: tuple = ()
    params: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, COL[name]]

    @property
    def t(self):
        return self["t"]

    q = _columns("q1", "q3")
    qd = _columns("qd1", "qd3")
    y = _columns("y1", "y2")
    target = _columns("yref1", "yref2")
    tau = _columns("tau1", "tau3")
    dq = _columns("dq1", "dq3")

    def index(self, t: float) -> int:
        return int(round(t / self.h))

    def error(self) -> np.ndarray:
        """|y − target in force| at every sample."""
        return np.hypot(*(self.y - self.target).T)

    def error_at(self, t: float, target) -> float:
        """End-effector distance to `target` at sample time t."""
        k = self.index(t)
        return float(np.hypot(*(self.y[k] - np.asarray(target))))

    @property
    def stop_time(self) -> float:
        return float(self.t[-1])

    def summary(self) -> dict:
        out = {"method": self.method_label}
        for t_end, target in self.segments:
            if t_end <= self.stop_time + 0.5 * self.h:
                out[f"err@{t_end:g}s"] = self.error_at(t_end, target)
        out["max|y2|"] = float(np.nanmax(np.abs(self["y2"])))
        out["max|qd|"] = float(np.nanmax(np.abs(self.qd)))
        out["wall_s"] = self.wall_time
        out["rtf"] = self.stop_time / self.wall_time if self.wall_time > 0 else float("inf")
        return out

    def write_csv(self, path: Path | str, interval: float | None = None):
        write_csv(path, [self], interval)


# 12 significant digits: errors down to 1e-12 m on the arm's 1.2 m scale, and a target the user
# typed as -1.2 reads -1.2 (the run's -(0.4 + 0.4 + 0.4) is -1.2000000000000002).
CSV_FORMAT = "%.12g"


def write_csv(path: Path | str, results: list[Result], interval: float | None = None):
    """One CSV of several runs (CSV_COLUMNS, `method` being each run's label), a row every
    `interval` seconds of each (default: every sample), the last sample always included."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = [COL[c] for c in CSV_COLUMNS[1:]]
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(CSV_COLUMNS) + "\n")
        for res in results:
            every = 1 if interval is None else max(1, int(round(interval / res.h)))
            rows = np.unique(np.r_[np.arange(0, len(res.data), every), len(res.data) - 1])
            label = res.method_label.replace(",", ";")
            for row in res.data[rows][:, cols]:
                f.write(label + "," + ",".join(CSV_FORMAT % v for v in row) + "\n")


def allocator_methods(alloc: Unit) -> list[tuple[int, str]]:
    """Every value of the allocator's `method` selector with its label: the items of its
    `<Enumeration>` type (the item's description, e.g. "EKF 2nd order (paper)", else its name)."""
    v = alloc.var("method")
    if v.type != "Enumeration" or v.declaredType is None:
        raise FmiError(f"`method` is a {v.type}, not an Enumeration with a declared type")
    return [(int(it.value), it.description or it.name) for it in v.declaredType.items]


def method_label(alloc: Unit, method: int | None) -> str:
    m = alloc.start("method") if method is None else method
    for k, label in allocator_methods(alloc):
        if k == m:
            return label
    return f"method {m}"


def steps_and_schedule(segments, stop_time: float, h: float) -> tuple[int, list]:
    """The number of steps of h to stop_time (a multiple of h), and the sample index at which
    each target of `segments` (end time, target) takes over: (index, target)."""
    n_steps = int(round(stop_time / h))
    if abs(n_steps * h - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop time {stop_time} is not a multiple of Ts = {h}")
    starts = [0] + [int(round(t_end / h)) for t_end, _ in segments[:-1]]
    return n_steps, [(k, target) for k, (_, target) in zip(starts, segments)]


def gauss_seidel(n_steps: int, h: float, schedule, row: np.ndarray, data: np.ndarray, sample,
                 arm_in, arm_step, arm_state, arm_y, report=None, report_every: int = 0) -> float:
    """The closed loop's rows into `data` (see Result), through `row`, which the ports share:
    at t = k h the target in force goes into `row`, `sample(k, t)` puts the allocator's outputs
    for [t, t + h] there, `arm_in()` and `arm_step(t, h)` integrate the arm over [t, t + h] with
    them, the row is recorded, and `arm_state()`, `arm_y()` sample the arm at t + h; the final
    state is the last row (tau and dq NaN). `report(t, seconds)` every `report_every` steps, if
    given. Returns the loop's wall time. (cosim3.run drives the FMI 3.0 pair with it too.)"""
    c = COL
    switches = dict(schedule)
    wall0 = _time.perf_counter()
    for k in range(n_steps):
        t = k * h
        row[0] = t
        tgt = switches.get(k)
        if tgt is not None:
            row[c["yref1"]], row[c["yref2"]] = tgt
        sample(k, t)
        arm_in()
        arm_step(t, h)
        data[k] = row
        arm_state()
        arm_y()
        if report is not None and k and k % report_every == 0:
            report(t, _time.perf_counter() - wall0)
    wall = _time.perf_counter() - wall0
    row[0] = n_steps * h
    row[c["tau1"] :] = np.nan
    data[n_steps] = row
    return wall


def run(
    fmu_directory: Path | str | None = None,
    method: int | None = None,
    stop_time: float = STOP_TIME,
    segments=None,
    q0=Q0,
    allocator_params: dict | None = None,
    arm_params: dict | None = None,
    progress: bool = True,
    progress_every: float = 5.0,
) -> Result:
    """Run the paper's closed loop through both FMUs (Gauss–Seidel at h = the allocator's Ts)."""
    alloc = Unit(fmu_path(ALLOCATOR, fmu_directory))
    arm = Unit(fmu_path(ARM, fmu_directory))
    allocator_params = dict(allocator_params or {})
    if method is not None:
        allocator_params["method"] = method
    h = float(allocator_params.get("Ts", alloc.start("Ts")))
    arm_params = {**{n: v for n, v in zip(arr("q0", N_JOINTS), q0)}, **(arm_params or {})}
    if segments is None:
        segments = paper_segments([arm_params.get(n, arm.start(n)) for n in arr("l", N_JOINTS)])
    n_steps, schedule = steps_and_schedule(segments, stop_time, h)

    data = np.full((n_steps + 1, len(COLUMNS)), np.nan)
    row = np.full(len(COLUMNS), np.nan)
    c = COL
    try:
        arm.instantiate(0.0, stop_time)
        alloc.instantiate(0.0, stop_time)
        arm.set(arm_params)
        alloc.set(allocator_params)
        arm.slave.enterInitializationMode()
        arm.slave.exitInitializationMode()
        # initial sample of the arm feeds the allocator's initialization
        row[c["q1"] : c["qd3"] + 1] = arm.get_real(arr("q", 3) + arr("qd", 3))
        row[c["y1"] : c["y2"] + 1] = arm.get_real(arr("y", 2))
        row[c["yref1"] : c["yref2"] + 1] = schedule[0][1]
        alloc.slave.enterInitializationMode()
        alloc.set({n: row[c["q1"] + i] for i, n in enumerate(arr("q", 3) + arr("qd", 3))})
        alloc.set({n: row[c["yref1"] + i] for i, n in enumerate(arr("y_ref", 2))})
        alloc.slave.exitInitializationMode()

        alloc_in = _RealPort(alloc, arr("q", 3) + arr("qd", 3) + arr("y_ref", 2),
                             row[c["q1"] : c["yref2"] + 1], setter=True)
        alloc_out = _RealPort(alloc, arr("tau", 3) + arr("dq", 3),
                              row[c["tau1"] : c["dq3"] + 1], setter=False)
        arm_in = _RealPort(arm, arr("tau", 3), row[c["tau1"] : c["tau3"] + 1], setter=True)
        arm_state = _RealPort(arm, arr("q", 3) + arr("qd", 3), row[c["q1"] : c["qd3"] + 1],
                              setter=False)
        arm_y = _RealPort(arm, arr("y", 2), row[c["y1"] : c["y2"] + 1], setter=False)
        alloc_step, arm_step = _step(alloc, ALLOCATOR), _step(arm, ARM)

        def sample(k, t):
            alloc_in()
            alloc_step(t, h)
            alloc_out()

        label = method_label(alloc, allocator_params.get("method"))

        def report(t, seconds):
            print(f"  [{label}] t = {t:5.1f} / {stop_time:g} s, wall {seconds:5.2f} s",
                  file=sys.stderr, flush=True)

        wall = gauss_seidel(n_steps, h, schedule, row, data, sample, arm_in, arm_step, arm_state,
                            arm_y, report if progress else None,
                            max(1, int(round(progress_every / h))))
    finally:
        alloc.close()
        arm.close()
    if progress:
        print(f"  [{label}] done: {stop_time:g} s simulated in {wall:.2f} s "
              f"(real-time factor {stop_time / wall:.0f})", file=sys.stderr, flush=True)
    return Result(data=data, h=h, method=allocator_params.get("method"), method_label=label,
                  wall_time=wall, segments=tuple(segments), params={"allocator": allocator_params, "arm": arm_params})


def format_table(rows: list[dict]) -> str:
    """A plain-text table of Result.summary() dicts."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
        return str(v)
    cells = [[fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    line = lambda items: "  ".join(s.rjust(w) if i else s.ljust(w)
                                   for i, (s, w) in enumerate(zip(items, widths)))
    return "\n".join([line(keys), line(["-" * w for w in widths])] + [line(c) for c in cells])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--fmu-dir", default=None, help="directory holding the two FMUs "
                   "(default: $FMU_DIR or target/fmu)")
    p.add_argument("--method", type=int, default=None,
                   help="allocator variant (the allocator's `method` parameter; default: its start value)")
    p.add_argument("--list-methods", action="store_true", help="list the allocator variants and exit")
    p.add_argument("--stop-time", type=float, default=STOP_TIME)
    p.add_argument("--csv", default=None, help="write the per-step results here")
    p.add_argument("--csv-interval", type=float, default=None,
                   help="one CSV row every this many seconds (default: every step)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    a = p.parse_args(argv)
    if a.list_methods:
        for k, label in allocator_methods(Unit(fmu_path(ALLOCATOR, a.fmu_dir))):
            print(k, label)
        return 0
    res = run(a.fmu_dir, method=a.method, stop_time=a.stop_time, progress=not a.quiet)
    if a.csv:
        res.write_csv(a.csv, a.csv_interval)
    print(format_table([res.summary()]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
