"""A robot's pair as one SSP 1.0 system (`eka-fmu robot --ssp`, issue 19; docs/robots.md), run as
it is by the importers `make test` drives:

* the SSD validates against the SSP 1.0 schema (fmpy's), connects the arm's q, q̇ to the
  allocator and the allocator's τ to the arm by name, and wraps the very FMUs written beside it;
* the bound target is the task's value at the documented configuration (every joint a quarter
  of its half range above its midpoint), checked against Pinocchio;
* the Panda's system (pose task) reaches that target through fmpy's simulate_ssp, libcosim and
  ecos, each from the SSP file alone (the step, the stop time and the target read from it), and
  example-robot-data's UR10 (position task) through fmpy;
* `--ssp` with `--fmi 3` is refused, nothing written.

All three masters are Jacobi: τ reaches the arm one communication step late. The system's step
is Ts/4 (eka_fmu::SYSTEM_STEPS_PER_SAMPLE); each run also prints the error at a step of Ts, where
the Panda's pose loop does not settle (docs/robots.md).
"""

import zipfile

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd
from lxml import etree

import cosim
from importers import removing_ecos_unpacked
from robotloop import chain_model, errors, task_pose
from test_eka_fmu import PANDA, UR10, eka_fmu
from test_ssp import ssp_run_args

# The robot SSP systems through fmpy, libcosim and ecos: deep (make pytest-deep).
pytestmark = pytest.mark.deep

NS = cosim.SSP_NS
QUARTER = 0.25  # eka_fmu::SYSTEM_TARGET_FRACTION
P_TOL, O_TOL = 1e-4, 1e-3  # m, rad at the stop time, as test_eka_fmu's reachable targets


@pytest.fixture(scope="module")
def systems(tmp_path_factory):
    """Name: (the .ssp, its directory, URDF, tip, task)."""
    out = tmp_path_factory.mktemp("robot-ssp")
    specs = {"Panda": (PANDA, "panda_hand_tcp", "pose"), "UR10": (UR10, "tool0", "position")}
    made = {}
    for name, (urdf, tip, task) in specs.items():
        r = eka_fmu("robot", "--urdf", urdf, "--tip", tip, "--task", task, "--name", name,
                    "--out", out, "--ssp")
        assert r.returncode == 0, r.stderr
        assert f"{name}System.ssp" in r.stdout
        made[name] = (out / f"{name}System.ssp", out, urdf, tip, task)
    return made


def ssd(path):
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read("SystemStructure.ssd"))


def plan(path):
    """What the SSD says: the allocator's bound y_ref, the step, the stop time."""
    root = ssd(path)
    y_ref = {}
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        for p in comp.iterfind(".//ssv:Parameter", NS):
            if p.get("name").startswith("y_ref["):
                y_ref[int(p.get("name")[6:-1])] = float(p[0].get("value"))
    step = float(root.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize"))
    stop = float(root.find("ssd:DefaultExperiment", NS).get("stopTime"))
    return [y_ref[i] for i in sorted(y_ref)], step, stop


def test_the_ssd_connects_the_pair_and_wraps_the_fmus_beside_it(systems):
    for name, (path, out, _, _, _) in systems.items():
        read_ssd(str(path), validate=True)  # the SSP 1.0 schema, as fmpy ships it
        root = ssd(path)
        arm, alloc = f"{name}Arm", f"{name}Allocator"
        n = sum(v.name.startswith("tau[") for v in cosim.Unit(out / f"{arm}.fmu").md.modelVariables)
        links = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                  c.get("endConnector")) for c in root.iterfind(".//ssd:Connection", NS)}
        want = {(arm, f"{v}[{i}]", alloc, f"{v}[{i}]") for v in ("q", "qd") for i in range(1, n + 1)}
        want |= {(alloc, f"tau[{i}]", arm, f"tau[{i}]") for i in range(1, n + 1)}
        assert links == want, sorted(links ^ want)
        with zipfile.ZipFile(path) as z:
            for fmu in (arm, alloc):
                assert z.read(f"resources/{fmu}.fmu") == (out / f"{fmu}.fmu").read_bytes(), fmu
        assert root.find("ssd:System", NS).get("name") == f"{name}System"


def test_the_bound_target_is_the_task_at_the_documented_configuration(systems):
    pin = pytest.importorskip("pinocchio")
    for name, (path, out, urdf, tip, task) in systems.items():
        model, fid = chain_model(pin, urdf, tip)
        lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
        q_star = (lo + hi) / 2 + QUARTER * (hi - lo) / 2
        want = np.array(task_pose(pin, model, model.createData(), fid, q_star, task))
        y_ref, step, stop = plan(path)
        got = np.array(y_ref)
        if task == "pose" and got[3] < 0:
            got[3:] = -got[3:]  # the same rotation
        print(f"{name}: target {np.round(got, 4)}, step {step} s, stop {stop} s")
        assert np.abs(got - want).max() < 1e-12, (got, want)
        ts = cosim.Unit(out / f"{name}Allocator.fmu").start("Ts")
        assert step == pytest.approx(ts / 4, rel=1e-15)


def final_y(importer, path, arm, m, step=None):
    """The arm's y at the stop time of the SSP run as it is by `importer` (`step`: another
    communication step, for the comparison printed)."""
    _, h, stop = plan(path)
    h = step or h
    names = cosim.arr("y", m)
    if importer == "fmpy":
        args = ssp_run_args(path)
        args["step_size"] = h
        r = simulate_ssp(str(path), **args)
        return np.array([r[f"{arm.instance_name}.{n}"][-1] for n in names])
    if importer == "libcosim":
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver

        log_output_level(CosimLogLevel.ERROR)
        ex = CosimExecution.from_ssp_file(str(path))  # the step from the SSD's osp:Algorithm
        i_arm = ex.slave_index_from_instance_name(arm.instance_name)
        observer = CosimObserver.create_last_value()
        ex.add_observer(observer)
        assert ex.simulate_until(int(round(stop * 1e9))), ex.status()
        return np.array(observer.last_real_values(i_arm, arm.vrs(names)))
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    with removing_ecos_unpacked(), EcosSimulation(ssp_path=str(path), step_size=h) as sim:
        assert sim.init(), EcosLib.get_last_error()  # plain: the target from the ecos scenario
        for _ in range(int(round(stop / h))):
            sim.step()
        return np.array([sim.get_real(f"{arm.instance_name}::{n}") for n in names])


@pytest.mark.parametrize("importer", ["fmpy", "libcosim", "ecos"])
def test_the_panda_system_reaches_its_target_as_it_is(systems, importer):
    path, out, _, _, task = systems["Panda"]
    arm = cosim.Unit(out / "PandaArm.fmu")
    target, h, stop = plan(path)
    p, o = errors(final_y(importer, path, arm, len(target)), target, task)
    print(f"Panda, {importer}: {p:.2e} m, {o:.2e} rad at {stop} s (step {h} s)")
    if importer == "fmpy":
        p1, o1 = errors(final_y(importer, path, arm, len(target), step=4 * h), target, task)
        print(f"  at a step of Ts = {4 * h} s instead: {p1:.2e} m, {o1:.2e} rad")
    assert p < P_TOL and o < O_TOL, (p, o)


def test_the_ur10_system_reaches_its_target_through_fmpy(systems):
    path, out, _, _, task = systems["UR10"]
    target, _, stop = plan(path)
    p, _ = errors(final_y("fmpy", path, cosim.Unit(out / "UR10Arm.fmu"), 3), target, task)
    print(f"UR10, fmpy: {p:.2e} m at {stop} s")
    assert p < P_TOL, p


def test_an_ssp_of_fmi3_fmus_is_refused_and_nothing_written(tmp_path):
    out = tmp_path / "out"
    r = eka_fmu("robot", "--urdf", PANDA, "--tip", "panda_hand_tcp", "--task", "pose", "--name",
                "Panda", "--fmi", "3", "--ssp", "--out", out)
    assert r.returncode != 0
    assert "--ssp with --fmi 3" in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert not out.exists()
