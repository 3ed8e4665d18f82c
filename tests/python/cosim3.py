"""The paper's closed loop through the FMI 3.0 FMUs (target/fmu3, `make fmus3`), with fmpy's
`FMU3Slave`: the master of cosim.py (Gauss–Seidel at h = Ts; per step the allocator samples the
arm's q, qd and the scripted y_ref at t, fmi3DoStep(t, h) yields tau for [t, t + h], then the arm
integrates over [t, t + h] with that tau), over the FMI 3.0 interface.

The FMI 3.0 FMUs declare the vectors as arrays: ONE variable `q` of `<Dimension start="3"/>`,
with one value reference, whose get or set moves its three values. The master therefore looks
up `q`, `qd`, `y_ref`, `tau`, `dq`, `y`, `q0` and `l` by name and passes one value reference per
array and the total number of values (`nValues`), as FMI 3.0 specifies.

It records the rows of cosim.COLUMNS in cosim.Result, the same layout as the FMI 2.0 master, so
that the two runs can be compared bit for bit (test_fmi3.py)::

    .venv/bin/python tests/python/cosim3.py --method 0
"""

from __future__ import annotations

import argparse
import ctypes
import os
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
from fmpy.fmi3 import FMU3Slave

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import cosim  # noqa: E402

REPO_ROOT = HERE.parents[1]


def fmu3_dir() -> Path:
    """Where `make fmus3` puts the FMI 3.0 FMUs (override with $FMU3_DIR)."""
    return Path(os.environ.get("FMU3_DIR", REPO_ROOT / "target" / "fmu3"))


def fmu3_path(name: str, directory: Path | str | None = None) -> Path:
    return Path(directory or fmu3_dir()) / f"{name}.fmu"


class Unit3(cosim.Unit):
    """One FMI 3.0 FMU: cosim.Unit (its model description, variables by name, close) with an
    FMU3Slave, arrays and FMI 3.0's life cycle."""

    MAKE = "make fmus3"
    SLAVE = FMU3Slave

    def unusable(self) -> str | None:
        if self.md.fmiVersion != "3.0" or self.md.coSimulation is None:
            return "is not an FMI 3.0 Co-Simulation FMU"
        return None

    def attributes(self, name: str) -> dict:
        """The XML attributes of a variable, as written (fmpy does not read every one of them,
        e.g. a clock's intervalDecimal)."""
        with zipfile.ZipFile(self.path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        for v in root.find("ModelVariables"):
            if v.get("name") == name:
                return dict(v.attrib)
        raise KeyError(name)

    def size(self, name: str) -> int:
        """The number of values of a variable: the product of its dimensions (1 for a scalar)."""
        return int(np.prod(self.var(name).shape)) if self.var(name).shape else 1

    def start(self, name: str):
        """The start value(s): a list for an array, a number for a scalar."""
        v = self.var(name)
        if v.start is None:
            return None
        conv = {"Float64": float, "Int64": int, "Int32": int, "Enumeration": int,
                "Boolean": lambda s: str(s).lower() in ("true", "1")}[v.type]
        values = [conv(s) for s in str(v.start).split()]
        return values if v.shape else values[0]

    def instantiate(self, start_time: float, stop_time: float | None, event_mode: bool = False):
        self.extract()
        self.slave = self.new_slave()
        self.slave.instantiate(loggingOn=False, eventModeUsed=event_mode)
        self._times = (start_time, stop_time)

    def enter_initialization(self):
        start, stop = self._times
        self.slave.enterInitializationMode(startTime=start, stopTime=stop)

    def set(self, values: dict):
        """Set variables by name (an array from a sequence), dispatching on their type."""
        for name, value in values.items():
            v = self.var(name)
            vals = list(value) if v.shape else [value]
            if len(vals) != self.size(name):
                raise ValueError(f"{name} has {self.size(name)} values, got {len(vals)}")
            vr = [v.valueReference]
            if v.type == "Float64":
                self.slave.setFloat64(vr, [float(x) for x in vals])
            elif v.type in ("Int64", "Enumeration"):
                self.slave.setInt64(vr, [int(x) for x in vals])
            elif v.type == "Int32":
                self.slave.setInt32(vr, [int(x) for x in vals])
            elif v.type == "Boolean":
                self.slave.setBoolean(vr, [bool(x) for x in vals])
            else:
                raise cosim.FmiError(f"{name}: type {v.type} not handled by this master")

    def get_float64(self, names) -> list[float]:
        return self.slave.getFloat64(self.vrs(names), sum(self.size(n) for n in names))


class _Port:
    """A prepared fmi3GetFloat64/fmi3SetFloat64 of whole arrays into a numpy view."""

    def __init__(self, unit: Unit3, names, view: np.ndarray, setter: bool):
        n = sum(unit.size(name) for name in names)
        assert view.flags.c_contiguous and view.dtype == np.float64 and view.size == n
        fname = "fmi3SetFloat64" if setter else "fmi3GetFloat64"
        self.fn = unit.raw(fname)
        self.c = unit.slave.component
        vr = [unit.var(name).valueReference for name in names]
        self.vr = (ctypes.c_uint32 * len(vr))(*vr)
        self.nvr, self.n = len(vr), n
        self.buf = view.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.what = f"{fname}({unit.instance_name}, {names})"

    def __call__(self):
        status = self.fn(self.c, self.vr, self.nvr, self.buf, self.n)
        if status > 1:
            raise cosim.FmiError(f"{self.what} returned status {status}")


class _Step:
    """A prepared fmi3DoStep, its four outputs checked after every step."""

    def __init__(self, unit: Unit3):
        self.fn, self.c, self.name = unit.raw("fmi3DoStep"), unit.slave.component, unit.instance_name
        self.event, self.terminate, self.early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        self.last = ctypes.c_double()
        self.refs = [ctypes.byref(x) for x in (self.event, self.terminate, self.early, self.last)]

    def __call__(self, t: float, h: float):
        st = self.fn(self.c, t, h, True, *self.refs)
        if st > 1:
            raise cosim.FmiError(f"{self.name} fmi3DoStep(t={t}) returned status {st}")
        if self.event.value or self.terminate.value or self.early.value or self.last.value != t + h:
            raise cosim.FmiError(
                f"{self.name} fmi3DoStep(t={t}): eventHandlingNeeded={self.event.value}, "
                f"terminateSimulation={self.terminate.value}, earlyReturn={self.early.value}, "
                f"lastSuccessfulTime={self.last.value} (expected False, False, False, {t + h})")


class _Tick:
    """A clock tick of a clocked FMU, prepared once: from Step Mode (except the first, which
    fmi3ExitInitializationMode's Event Mode holds) fmi3EnterEventMode, the inputs, fmi3SetClock,
    fmi3UpdateDiscreteStates (which must ask for nothing more), fmi3EnterStepMode."""

    def __init__(self, unit: Unit3, clock: str, inputs: "_Port"):
        self.unit, self.inputs, self.name = unit, inputs, unit.instance_name
        self.c = unit.slave.component
        self.enter_event, self.enter_step = unit.raw("fmi3EnterEventMode"), unit.raw("fmi3EnterStepMode")
        self.set_clock, self.update = unit.raw("fmi3SetClock"), unit.raw("fmi3UpdateDiscreteStates")
        self.vr = (ctypes.c_uint32 * 1)(unit.var(clock).valueReference)
        self.active = (ctypes.c_bool * 1)(True)
        self.flags = [ctypes.c_bool() for _ in range(5)]
        self.next_time = ctypes.c_double()
        self.refs = [ctypes.byref(x) for x in self.flags] + [ctypes.byref(self.next_time)]

    def __call__(self, first: bool):
        def check(st, what):
            if st > 1:
                raise cosim.FmiError(f"{self.name} {what} returned status {st}")
        if not first:
            check(self.enter_event(self.c), "fmi3EnterEventMode")
        self.inputs()
        check(self.set_clock(self.c, self.vr, 1, self.active), "fmi3SetClock")
        check(self.update(self.c, *self.refs), "fmi3UpdateDiscreteStates")
        if any(f.value for f in self.flags):
            raise cosim.FmiError(f"{self.name} fmi3UpdateDiscreteStates asks for more: "
                                 f"{[f.value for f in self.flags]}")
        check(self.enter_step(self.c), "fmi3EnterStepMode")


def run(fmu_directory=None, method: int | None = None, stop_time: float = cosim.STOP_TIME,
        q0=cosim.Q0, progress: bool = False, clocked: bool = False) -> cosim.Result:
    """The paper's closed loop through the two FMI 3.0 FMUs, as cosim.run does through FMI 2.0.

    With `clocked`, the allocator is EkfAllocatorClocked, and the master honours its clock: it
    makes the communication points the clock's ticks (its intervalDecimal from the start time),
    and at each tick, in Event Mode, sets the allocator's inputs, activates the clock and lets
    fmi3UpdateDiscreteStates compute the sample, whose outputs it reads back in Step Mode; the
    allocator's fmi3DoStep then only advances to the next tick."""
    alloc = Unit3(fmu3_path(cosim.ALLOCATOR + ("Clocked" if clocked else ""), fmu_directory))
    arm = Unit3(fmu3_path(cosim.ARM, fmu_directory))
    allocator_params = {} if method is None else {"method": method}
    if clocked:
        clock = alloc.var("sample")
        if clock.type != "Clock" or clock.causality != "input" or clock.intervalVariability != "constant":
            raise cosim.FmiError(f"{alloc.path.name}: `sample` is not a constant input clock")
        h = float(alloc.attributes("sample")["intervalDecimal"])
        if float(alloc.attributes("sample").get("shiftDecimal", 0.0)) != 0.0:
            raise cosim.FmiError(f"{alloc.path.name}: `sample` is shifted; this master starts at 0")
    else:
        h = float(alloc.start("Ts"))
    segments = cosim.paper_segments(arm.start("l"))
    n_steps, schedule = cosim.steps_and_schedule(segments, stop_time, h)
    c = cosim.COL
    data = np.full((n_steps + 1, len(cosim.COLUMNS)), np.nan)
    row = np.full(len(cosim.COLUMNS), np.nan)
    try:
        arm.instantiate(0.0, stop_time)
        alloc.instantiate(0.0, stop_time, event_mode=clocked)
        arm.set({"q0": q0})
        alloc.set(allocator_params)
        arm.enter_initialization()
        arm.slave.exitInitializationMode()
        row[c["q1"] : c["qd3"] + 1] = arm.get_float64(["q", "qd"])
        row[c["y1"] : c["y2"] + 1] = arm.get_float64(["y"])
        row[c["yref1"] : c["yref2"] + 1] = schedule[0][1]
        alloc.enter_initialization()
        alloc.set({"q": row[c["q1"] : c["q3"] + 1], "qd": row[c["qd1"] : c["qd3"] + 1],
                   "y_ref": row[c["yref1"] : c["yref2"] + 1]})
        alloc.slave.exitInitializationMode()

        alloc_in = _Port(alloc, ["q", "qd", "y_ref"], row[c["q1"] : c["yref2"] + 1], setter=True)
        alloc_out = _Port(alloc, ["tau", "dq"], row[c["tau1"] : c["dq3"] + 1], setter=False)
        arm_in = _Port(arm, ["tau"], row[c["tau1"] : c["tau3"] + 1], setter=True)
        arm_state = _Port(arm, ["q", "qd"], row[c["q1"] : c["qd3"] + 1], setter=False)
        arm_y = _Port(arm, ["y"], row[c["y1"] : c["y2"] + 1], setter=False)
        alloc_step, arm_step = _Step(alloc), _Step(arm)
        tick = _Tick(alloc, "sample", alloc_in) if clocked else None

        def sample(k, t):
            if tick is None:
                alloc_in()
                alloc_step(t, h)
                alloc_out()
            else:  # the sample at the tick t, its outputs held over [t, t + h]
                tick(first=k == 0)
                alloc_out()
                alloc_step(t, h)

        wall = cosim.gauss_seidel(n_steps, h, schedule, row, data, sample, arm_in, arm_step,
                                  arm_state, arm_y)
    finally:
        alloc.close()
        arm.close()
    label = (f"method {method}" if method is not None else "default method") + \
        (", clocked" if clocked else "")
    if progress:
        print(f"  [FMI 3.0, {label}] {stop_time:g} s simulated in {wall:.2f} s", file=sys.stderr)
    return cosim.Result(data=data, h=h, method=method, method_label=label, wall_time=wall,
                        segments=tuple(segments), params={"allocator": allocator_params})


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--fmu-dir", default=None, help="directory of the FMI 3.0 FMUs (default target/fmu3)")
    p.add_argument("--method", type=int, default=None)
    p.add_argument("--stop-time", type=float, default=cosim.STOP_TIME)
    p.add_argument("--clocked", action="store_true", help="EkfAllocatorClocked, its clock honoured")
    a = p.parse_args(argv)
    res = run(a.fmu_dir, method=a.method, stop_time=a.stop_time, progress=True, clocked=a.clocked)
    print(cosim.format_table([res.summary()]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
