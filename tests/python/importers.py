"""The paper's scenario (both targets, 62 s, 1 ms) through the FMI importers on PyPI.

Each runner returns a `Run`: the arm's end effector `y` after every communication step
(row k - 1 at t = k h, k = 1 … n), the wall time of initialisation and stepping, and what
ran it. Three masters, each in two ways: the two FMUs connected by hand, and the project's SSP
file loaded as it is.

* `jacobi`: an fmpy master that steps both FMUs from the same inputs, then transfers the
  outputs (the reference of the importers below). Started as fmpy's `simulate_ssp` starts, every
  connector at 0 (`transfer_initial_outputs=False`), it is that function's loop; started as the
  FMI importers start, with the arm's initial outputs transferred before the first step, it is
  theirs.
* `libcosim` (PyPI `libcosimpy`, the Open Simulation Platform): its default master,
  `fixed_step_algorithm`, steps every simulator at the same t on a thread pool and transfers
  afterwards: Jacobi. Time is integer nanoseconds, so t = k h exactly. The second target is set
  with an override manipulator between two `simulate_until`.
* `ecos` (PyPI `ecospy`, Vico's successor): its `fixed_step_algorithm` steps every instance at
  the same t (in parallel by default) and transfers after the step: Jacobi. Time accumulates
  (t += h), so after 62,000 steps it is 62 - 5.4e-11 s. The second target is set by `set_real`
  in a loop of single steps.

Both targets are switched before the step that starts at 31 s, as `cosim.run` does.
"""

from __future__ import annotations

import contextlib
import ctypes
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import cosim

STEP = 1e-3  # s, the allocator's Ts
N_STEPS = int(round(cosim.STOP_TIME / STEP))
K_SWITCH = int(round(cosim.SEGMENT_ENDS[0] / STEP))  # the step that starts at 31 s
FEEDBACK = cosim.arr("q", 3) + cosim.arr("qd", 3)  # arm -> allocator
COMMAND = cosim.arr("tau", 3)  # allocator -> arm
Y = cosim.arr("y", 2)
Y_REF = cosim.arr("y_ref", 2)


@dataclass
class Run:
    importer: str
    version: str
    how: str  # "by hand" or "SSP"
    algorithm: str  # "Gauss-Seidel" or "Jacobi"
    y: np.ndarray  # (N_STEPS, 2): row k - 1 after the step ending at k h
    wall_time: float

    def at(self, t: float) -> np.ndarray:
        return self.y[int(round(t / STEP)) - 1]

    def errors(self, segments) -> list[float]:
        """Distance to each target at the end of its movement (31 s, 62 s)."""
        return [float(np.hypot(*(self.at(t_end) - np.asarray(tgt)))) for t_end, tgt in segments]


def targets(fmu_directory=None):
    arm = cosim.Unit(cosim.fmu_path(cosim.ARM, fmu_directory))
    return cosim.paper_segments([arm.start(n) for n in cosim.arr("l", 3)])


# --- fmpy -----------------------------------------------------------------------------------

def jacobi(fmu_directory=None, transfer_initial_outputs=True, stop_time=cosim.STOP_TIME) -> Run:
    """fmpy, both FMUs stepped from the same inputs, outputs transferred after the step."""
    segments = targets(fmu_directory)
    n = int(round(stop_time / STEP))
    arm = cosim.Unit(cosim.fmu_path(cosim.ARM, fmu_directory))
    alloc = cosim.Unit(cosim.fmu_path(cosim.ALLOCATOR, fmu_directory))
    y = np.empty((n, 2))
    try:
        for u in (arm, alloc):
            u.instantiate(0.0, None)
        wall = time.perf_counter()  # from initialisation on, as for the importers
        arm.set(dict(zip(cosim.arr("q0", 3), cosim.Q0)))
        alloc.set(dict(zip(Y_REF, segments[0][1])))
        for u in (arm, alloc):
            u.slave.enterInitializationMode()
            u.slave.exitInitializationMode()
        vr = {u: (u.vrs(FEEDBACK if u is arm else COMMAND), u.vrs(COMMAND if u is arm else FEEDBACK))
              for u in (arm, alloc)}  # (outputs, inputs) of each
        outs = {u: (u.slave.getReal(vr[u][0]) if transfer_initial_outputs else [0.0] * len(vr[u][0]))
                for u in (arm, alloc)}
        y_vr = arm.vrs(Y)
        t = 0.0
        for k in range(n):
            if k == K_SWITCH:
                alloc.set(dict(zip(Y_REF, segments[1][1])))
            arm.slave.setReal(vr[arm][1], outs[alloc])
            alloc.slave.setReal(vr[alloc][1], outs[arm])
            for u in (arm, alloc):
                u.slave.doStep(t, STEP)
            outs = {u: u.slave.getReal(vr[u][0]) for u in (arm, alloc)}
            y[k] = arm.slave.getReal(y_vr)
            t += STEP  # as simulate_ssp
        wall = time.perf_counter() - wall
    finally:
        arm.close()
        alloc.close()
    import fmpy

    return Run("fmpy (Jacobi)", fmpy.__version__, "by hand", "Jacobi", y, wall)


# --- libcosim -------------------------------------------------------------------------------

def _libcosim_version() -> str:
    from libcosimpy.__about__ import __version__
    from libcosimpy._internal import libcosimc

    class Version(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    fn = libcosimc().cosim_libcosim_version
    fn.restype = Version
    v = fn()
    return f"libcosimpy {__version__} (libcosim {v.major}.{v.minor}.{v.patch})"


def libcosim(fmu_directory=None, ssp: Path | str | None = None) -> Run:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    segments = targets(fmu_directory)
    arm = cosim.Unit(cosim.fmu_path(cosim.ARM, fmu_directory))
    alloc = cosim.Unit(cosim.fmu_path(cosim.ALLOCATOR, fmu_directory))
    ns = lambda s: int(round(s * 1e9))  # noqa: E731  (libcosim's time is in nanoseconds)
    if ssp is not None:
        ex = CosimExecution.from_ssp_file(str(ssp))  # the step from the SSD's osp:Algorithm
        i_arm = ex.slave_index_from_instance_name(cosim.ARM)
        i_alloc = ex.slave_index_from_instance_name(cosim.ALLOCATOR)
    else:
        ex = CosimExecution.from_step_size(step_size=ns(STEP))
        i_arm = ex.add_local_slave(CosimLocalSlave(fmu_path=str(arm.path), instance_name=cosim.ARM))
        i_alloc = ex.add_local_slave(
            CosimLocalSlave(fmu_path=str(alloc.path), instance_name=cosim.ALLOCATOR))
        for a, b, ia, ib in ((arm, alloc, i_arm, i_alloc), (alloc, arm, i_alloc, i_arm)):
            for name in (FEEDBACK if a is arm else COMMAND):
                if ex.connect_real_variables(ia, a.var(name).valueReference,
                                             ib, b.var(name).valueReference) != 0:
                    raise RuntimeError(f"libcosim: cannot connect {name}")
        for vr, v in zip(alloc.vrs(Y_REF), segments[0][1]):
            assert ex.real_initial_value(i_alloc, vr, v)
        for vr, v in zip(arm.vrs(cosim.arr("q0", 3)), cosim.Q0):
            assert ex.real_initial_value(i_arm, vr, v)
    if i_arm is None or i_alloc is None:
        raise RuntimeError("libcosim: the SSP lacks a component")
    override = CosimManipulator.create_override()
    ex.add_manipulator(override)
    observer = CosimObserver.create_time_series(buffer_size=N_STEPS + 1)
    ex.add_observer(observer)
    y_vr = arm.vrs(Y)
    for vr in y_vr:
        observer.start_time_series(i_arm, vr, CosimVariableType.REAL)
    wall = time.perf_counter()
    if not ex.simulate_until(ns(cosim.SEGMENT_ENDS[0])):
        raise RuntimeError(f"libcosim stopped: {ex.status()}")
    override.slave_real_values(i_alloc, alloc.vrs(Y_REF), list(segments[1][1]))
    if not ex.simulate_until(ns(cosim.STOP_TIME)):
        raise RuntimeError(f"libcosim stopped: {ex.status()}")
    wall = time.perf_counter() - wall
    cols = []
    for vr in y_vr:
        # from step 1: libcosimpy drops as many samples as it reads step numbers 0
        t_ns, steps, values = observer.time_series_real_samples(i_arm, vr, 1, N_STEPS)
        if list(steps) != list(range(1, N_STEPS + 1)) or t_ns[-1] != ns(cosim.STOP_TIME):
            raise RuntimeError(f"libcosim recorded steps {steps[0]}…{steps[-1]}, t = {t_ns[-1]} ns")
        cols.append(values)
    return Run("libcosim", _libcosim_version(), "SSP" if ssp else "by hand", "Jacobi",
               np.array(cols).T, wall)


# --- ecos -----------------------------------------------------------------------------------

@contextlib.contextmanager
def removing_ecos_unpacked():
    """ecos unpacks an SSP into ecos_ssp_<uuid> in the temporary folder (the one it found when
    its library was loaded, whatever TMPDIR says later) and leaves it there: the block's are
    removed after it."""
    tmp = Path(tempfile.gettempdir())
    before = set(tmp.glob("ecos_ssp_*"))
    try:
        yield
    finally:
        for d in set(tmp.glob("ecos_ssp_*")) - before:
            shutil.rmtree(d, ignore_errors=True)


def ecos(fmu_directory=None, ssp: Path | str | None = None) -> Run:
    with removing_ecos_unpacked():
        return _ecos(fmu_directory, ssp)


def _ecos(fmu_directory, ssp) -> Run:
    from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure

    EcosLib.set_log_level("warn")
    segments = targets(fmu_directory)
    arm = cosim.Unit(cosim.fmu_path(cosim.ARM, fmu_directory))
    alloc = cosim.Unit(cosim.fmu_path(cosim.ALLOCATOR, fmu_directory))
    ident = lambda comp, name: f"{comp}::{name}"  # noqa: E731
    if ssp is not None:
        sim = EcosSimulation(ssp_path=str(ssp), step_size=STEP)
    else:
        structure = EcosSimulationStructure()
        for u in (arm, alloc):
            structure.add_model(u.instance_name, str(u.path))
        for src, dst, names in ((cosim.ARM, cosim.ALLOCATOR, FEEDBACK),
                                (cosim.ALLOCATOR, cosim.ARM, COMMAND)):
            for name in names:
                structure.make_real_connection(ident(src, name), ident(dst, name))
        structure.add_parameter_set("paper", {
            **{ident(cosim.ARM, n): v for n, v in zip(cosim.arr("q0", 3), cosim.Q0)},
            **{ident(cosim.ALLOCATOR, n): v for n, v in zip(Y_REF, segments[0][1])}})
        sim = EcosSimulation(structure=structure, step_size=STEP)
    y = np.empty((N_STEPS, 2))
    y_ids = [ident(cosim.ARM, n) for n in Y]
    try:
        wall = time.perf_counter()
        # the SSP as it is: a plain init() (by hand, the set made above is named)
        if not sim.init(parameter_set=None if ssp else "paper"):
            raise RuntimeError(f"ecos init: {EcosLib.get_last_error()}")
        for k in range(N_STEPS):
            if k == K_SWITCH:
                for n, v in zip(Y_REF, segments[1][1]):
                    sim.set_real(ident(cosim.ALLOCATOR, n), v)
            sim.step()
            y[k] = [sim.get_real(i) for i in y_ids]
        wall = time.perf_counter() - wall
        sim.terminate()
    finally:
        sim.free()
    return Run("ecos", f"ecospy {EcosLib.version()}".replace(" v", " "),
               "SSP" if ssp else "by hand", "Jacobi", y, wall)
