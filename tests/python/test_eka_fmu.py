"""The generic robot libraries and their generator (issue 19; docs/robots.md), and the findings of
issue 23 they close, through the FMUs as a user gets them:

* `eka-fmu robot` writes pairs whose FMUs carry the URDF byte for byte and robot.txt in
  resources/, and the same library bytes (SHA-256) for the Panda, the UR5, example-robot-data's
  UR10 and a 4-joint arm written here; each pair reaches random reachable targets through fmpy;
  a copy of eka-fmu moved elsewhere (another directory, another working directory, a space in
  the paths) writes the same pair;
* fmi2Instantiate refuses, with the reason logged, an FMU whose resources were edited (a mass,
  a joint origin, an axis: the GUID covers every number of the URDF), removed or malformed;
* four URDFs that differ in a mass, a joint origin or an axis give four GUIDs, and a state saved
  in one robot's allocator does not load into another's;
* `make robot-fmus` passes NAME, TIP, TASK and URDF to eka-fmu as values: a quote, a `$(...)`
  or make's `$(shell ...)` in them runs nothing, and the value is refused with one line, nothing
  written;
* a target quaternion of zero through fmpy is refused (fmi2Error, the reason logged), the state
  is still savable, and the restored allocator steps on as its twin that never saw it.
"""

import hashlib
import itertools
import os
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

from ctypes import CFUNCTYPE, c_char_p, c_int, c_void_p, cast

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions

import cosim
from robotloop import chain_model, close_loop, count, errors, slave, task_pose, vrs

ROOT = Path(__file__).resolve().parents[2]
EKA_FMU = ROOT / "target" / "release" / "eka-fmu"
PANDA = ROOT / "packaging" / "robots" / "panda.urdf"
UR5 = ROOT / "packaging" / "robots" / "ur5.urdf"


def eka_fmu(*args, exe=EKA_FMU, cwd=ROOT):
    if not exe.is_file():
        pytest.fail(f"{exe} is missing; run `make fmus`", pytrace=False)
    return subprocess.run([str(exe), *map(str, args)], cwd=cwd, capture_output=True, text=True)


def make_pair(out, name, urdf, tip, task, *options, exe=EKA_FMU, cwd=ROOT):
    r = eka_fmu("robot", "--urdf", urdf, "--tip", tip, "--task", task, "--name", name, "--out", out,
                *options, exe=exe, cwd=cwd)
    assert r.returncode == 0, r.stderr
    return Path(out) / f"{name}Allocator.fmu", Path(out) / f"{name}Arm.fmu"


# The FMI 2.0 logger is variadic; every message of this project's layer is logged as
# logger(env, name, status, category, "%s", text), so on x86-64 (SysV: variadic arguments are
# passed as the fixed ones) a callback declared with the sixth argument reads the text, with
# none of fmpy's logger proxy (whose one global callback would outlive ours).
LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p, c_char_p)


def instantiate(unzipped, md, guid=None):
    """fmi2Instantiate on an unpacked FMU, as fmpy does; (the slave or None, the messages logged)."""
    messages = []
    log = LOGGER(lambda env, name, status, category, fmt, text: messages.append(text.decode()))
    cb = fmi2CallbackFunctions()
    cb.logger = cast(log, type(cb.logger))
    s = FMU2Slave(guid=guid or md.guid, unzipDirectory=str(unzipped),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="i")
    s._keep = (cb, log)
    try:
        s.instantiate(callbacks=cb)
    except Exception:
        s.freeLibrary()
        return None, messages
    return s, messages


ROBOTS_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
UR10 = ROBOTS_DIR / "ur_description/urdf/ur10_robot.urdf"


FOUR_JOINTS = [("j1", "base", "l1", "0 0 0.1", "0 0 1"), ("j2", "l1", "l2", "0 0 0.3", "0 1 0"),
               ("j3", "l2", "l3", "0 0 0.3", "0 1 0"), ("j4", "l3", "l4", "0 0 0.3", "1 0 0")]


def four_joint_urdf(joints=FOUR_JOINTS):
    """A 4-joint arm written here (axes z, y, y, x; 0.3 m links of 2 kg), for the position task;
    or the arm of `joints` (name, parent, child, origin, axis), the tip 0.2 m above the last."""
    def link(name, mass):
        return (f'<link name="{name}"><inertial><origin xyz="0 0 0.15"/><mass value="{mass}"/>'
                '<inertia ixx="0.02" iyy="0.02" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    body = link("base", 5) + "".join(link(c, 2) for _, _, c, _, _ in joints)
    body += f'<link name="tip"/><joint name="tip_joint" type="fixed"><parent link="{joints[-1][2]}"/>' \
            '<child link="tip"/><origin xyz="0 0 0.2"/></joint>'
    for name, parent, child, xyz, axis in joints:
        body += (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                 f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>'
                 '<limit lower="-2.5" upper="2.5" effort="50" velocity="2"/></joint>')
    return f'<?xml version="1.0"?>\n<robot name="four">{body}</robot>\n'


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    """Name: (URDF, tip, task, the pair eka-fmu wrote)."""
    out = tmp_path_factory.mktemp("eka-fmu")
    four = out / "four.urdf"
    four.write_text(four_joint_urdf())
    specs = {"P": (PANDA, "panda_hand_tcp", "pose"), "U": (UR5, "tool0", "position"),
             "UR10": (UR10, "tool0", "position"), "Four": (four, "tip", "position")}
    return {k: (u, t, task, make_pair(out / "fmus", k, u, t, task)) for k, (u, t, task) in specs.items()}


@pytest.fixture(scope="module")
def two_robots(robots):
    return {k: robots[k][3] for k in ("P", "U")}


def test_every_robot_carries_the_same_libraries_and_its_own_urdf(robots):
    for side in (0, 1):
        libraries = set()
        for name, (urdf, _, _, paths) in robots.items():
            with zipfile.ZipFile(paths[side]) as z:
                assert z.read("resources/robot.urdf") == urdf.read_bytes()
                assert f"name = {name}" in z.read("resources/robot.txt").decode()
                bins = sorted((n.split("/")[1], hashlib.sha256(z.read(n)).hexdigest())
                              for n in z.namelist() if n.startswith("binaries/"))
            assert bins, paths[side]
            libraries.add(tuple(bins))
        assert len(libraries) == 1, libraries
        print(f"{('allocator', 'arm')[side]}: {len(robots)} robots, one library per platform: {bins}")
    platforms = eka_fmu("platforms").stdout.split()
    assert sorted(platforms) == sorted(p for p, _ in bins)


def reaches_random_reachable_targets(name, urdf, tip, task, paths, count=3):
    """Through fmpy, as the shipped pairs do: targets the forward kinematics (by Pinocchio) of
    configurations drawn in the middle half of the joint ranges, from rest at the midpoints with
    gravity on, reached within 10 s to 1e-4 m and 1e-3 rad, no joint outside its limits."""
    pin = pytest.importorskip("pinocchio")
    model, fid = chain_model(pin, urdf, tip)
    data = model.createData()
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    rng = np.random.default_rng(19)
    for k in range(count):
        q_star = mid + 0.5 * half * rng.uniform(-1, 1, model.nq)
        target = task_pose(pin, model, data, fid, q_star, task)
        qs, ys, _, _ = close_loop(paths, target, 10.0)
        p, o = errors(ys[-1], target, task)
        inside = float(min((qs - lo).min(), (hi - qs).min()))
        print(f"{name} target {k}: {p:.2e} m, {o:.2e} rad at 10 s; closest to a limit {inside:.3f}")
        assert p < 1e-4 and o < 1e-3, (k, p, o)
        assert inside >= 0, f"target {k}: a joint left its limits by {-inside}"


@pytest.mark.parametrize("name", ["P", "U", "UR10", "Four"])
def test_each_pair_reaches_random_reachable_targets(robots, name):
    reaches_random_reachable_targets(name, *robots[name])


def start_values(md, *names):
    by = {v.name: v for v in md.modelVariables}
    return [float(by[k].start) for k in names]


@pytest.mark.parametrize("name", ["P", "U"])
def test_a_pair_made_for_another_ts_derives_its_defaults_and_reaches(robots, name, tmp_path):
    """Issue 22: `eka-fmu robot --ts 0.005` derives the allocator's defaults for a sample period
    of 5 ms (T_v = 1.25 Ts; R_model and F[1] from the joints' rates, as at 1 ms), writes the Ts
    into robot.txt (so into the GUID) and the values as start values, and the pair reaches
    random reachable targets at that Ts. The default pair with Ts set to 5 ms keeps T_v at
    1.25 ms, where the velocity loop held over a sample (gain Ts/T_v = 4) is unstable:
    fmi2ExitInitializationMode refuses it with the rule."""
    urdf, tip, task, default = robots[name]
    paths = make_pair(tmp_path, name, urdf, tip, task, "--ts", "0.005")
    md, md0 = (read_model_description(str(p)) for p in (paths[0], default[0]))
    assert md.guid != md0.guid
    with zipfile.ZipFile(paths[0]) as z:
        assert "ts = 0.005\n" in z.read("resources/robot.txt").decode()
    ts, t_v, r_model, f1 = start_values(md, "Ts", "T_v", "R_model", "F[1]")
    ts0, t_v0, r_model0, f10 = start_values(md0, "Ts", "T_v", "R_model", "F[1]")
    assert (ts0, t_v0, ts, t_v) == (1e-3, 1.25e-3, 5e-3, 1.25 * 5e-3)
    # The rule compares rates: R_model and f1 as at 1 ms.
    assert (r_model, f1) == (r_model0, f10)
    reaches_random_reachable_targets(f"{name} at Ts = 5 ms", urdf, tip, task, paths)
    # The default pair asked for Ts = 5 ms, T_v left at its default.
    s, messages = instantiate(extract(str(default[0]), unzipdir=str(tmp_path / "default")), md0)
    assert s is not None
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal(vrs(md0, ["Ts"]), [5e-3])
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            s.exitInitializationMode()
    finally:
        s.freeInstance()
    text = " ".join(messages)
    assert "unstable for Ts/T_v >= 2" in text and "T_v = 0.00125" in text, messages


def test_a_copy_of_eka_fmu_elsewhere_writes_the_same_pair(two_robots, tmp_path):
    exe = tmp_path / "elsewhere" / "eka-fmu"
    exe.parent.mkdir()
    shutil.copy2(EKA_FMU, exe)
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(PANDA, work / "my panda.urdf")  # a space in the path
    made = make_pair("out dir", "P", "my panda.urdf", "panda_hand_tcp", "pose", exe=exe, cwd=work)
    for a, b in zip(made, two_robots["P"]):
        assert (work / a).read_bytes() == b.read_bytes(), a


def edit(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


# Each changes one number the model uses: a mass, a joint origin, an axis.
EDITS = {
    "mass": lambda u: edit(u, '<mass value="', '<mass value="1'),
    "origin": lambda u: edit(u, '<origin xyz="0 0 0.333"', '<origin xyz="0 0 0.334"'),
    "axis": lambda u: edit(u, '<axis xyz="0 0 1"/>', '<axis xyz="0 1 0"/>'),
}


def test_an_edited_missing_or_malformed_resource_is_refused_with_the_reason(two_robots, tmp_path):
    path = two_robots["P"][0]
    md = read_model_description(str(path))
    s, _ = instantiate(extract(str(path), unzipdir=str(tmp_path / "as-made")), md)
    assert s is not None
    s.freeInstance()
    urdf = PANDA.read_text()
    cases = [(f"{k} edited", "robot.urdf", f(urdf), "matches no model") for k, f in EDITS.items()]
    cases += [("robot.urdf removed", "robot.urdf", None, "robot.urdf"),
              ("robot.txt removed", "robot.txt", None, "robot.txt"),
              ("robot.txt malformed", "robot.txt", "name: P\n", "not `key = value`"),
              ("URDF malformed", "robot.urdf", "<robot", "malformed XML")]
    for what, file, content, says in cases:
        d = Path(extract(str(path), unzipdir=str(tmp_path / what)))
        if content is None:
            (d / "resources" / file).unlink()
        else:
            (d / "resources" / file).write_text(content)
        s, messages = instantiate(d, md)
        assert s is None, what
        text = " ".join(messages)
        assert "fmi2Instantiate" in text and says in text, f"{what}: {messages}"
        print(f"{what}: {messages[-1]}")


def test_every_number_of_the_urdf_is_in_the_guid_and_states_do_not_cross(tmp_path):
    urdf = PANDA.read_text()
    variants = {"base": urdf, **{k: f(urdf) for k, f in EDITS.items()}}
    guids, pairs = {}, {}
    for k, text in variants.items():
        f = tmp_path / f"{k}.urdf"
        f.write_text(text)
        pairs[k] = make_pair(tmp_path / k, "P", f, "panda_hand_tcp", "pose")
        guids[k] = read_model_description(str(pairs[k][0])).guid
    assert len(set(guids.values())) == len(variants), guids
    # A state of the base robot's allocator, offered to the mass-edited one: refused.
    base, other = (read_model_description(str(pairs[k][0])) for k in ("base", "mass"))
    a = slave(pairs["base"][0], base)
    b = slave(pairs["mass"][0], other)
    try:
        blob = a.serializeFMUstate(a.getFMUstate())
        with pytest.raises(Exception, match="fmi2DeSerializeFMUstate"):
            b.deSerializeFMUstate(blob)
    finally:
        a.freeInstance()
        b.freeInstance()


def test_a_chain_with_fewer_joints_than_its_task_is_written_with_a_warning(tmp_path):
    """Issue 24: a 1-joint chain (axis y, the tip 0.2 m from it) on a pose or a position task is
    written, with one warning line on stderr that says what the pair does; and it does that: to a
    target off its circle the tip goes to the circle's nearest point (the least-squares point of
    the position error), not to the target. The 4-joint arm's position task has no warning."""
    urdf = tmp_path / "one.urdf"
    urdf.write_text(four_joint_urdf([("j1", "base", "l1", "0 0 0.1", "0 1 0")]))
    for task, m in (("pose", 6), ("position", 3)):
        r = eka_fmu("robot", "--urdf", urdf, "--tip", "tip", "--task", task, "--name", "One",
                    "--out", tmp_path / task)
        assert r.returncode == 0, r.stderr
        assert r.stderr.splitlines() == [
            f"eka-fmu: warning: the chain from `base` to `tip` has 1 moving joint, fewer than the {m} "
            f"degrees of freedom of the {task} task: the allocator is under-actuated and, for a "
            "target the chain cannot reach exactly, converges to the least-squares point of the "
            "task error, not to the target"], r.stderr
    paths = (tmp_path / "position" / "OneAllocator.fmu", tmp_path / "position" / "OneArm.fmu")
    # The tip is (0.2 sin q, 0, 0.1 + 0.2 cos q); the target (0.3, 0.1, 0.1) is nearest to q = π/2.
    qs, ys, _, _ = close_loop(paths, [0.3, 0.1, 0.1], 10.0)
    print(f"1 joint, position: q = {qs[-1][0]:.6f}, tip {ys[-1]}")
    assert qs[-1][0] == pytest.approx(np.pi / 2, abs=1e-3)
    assert ys[-1] == pytest.approx([0.2, 0.0, 0.1], abs=1e-3)
    four = tmp_path / "four.urdf"
    four.write_text(four_joint_urdf())
    r = eka_fmu("robot", "--urdf", four, "--tip", "tip", "--task", "position", "--name", "Four",
                "--out", tmp_path / "four", "--check")
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_robot_fmus_of_the_python_package_passes_the_warning_on(tmp_path, monkeypatch):
    """ekf_allocator.robot_fmus (the wheel's, from this tree's sources, driving this tree's
    eka-fmu whatever the venv has installed) raises eka-fmu's warning as a UserWarning."""
    import importlib.util
    src = ROOT / "src" / "generator" / "python" / "ekf_allocator" / "__init__.py"
    spec = importlib.util.spec_from_file_location("ekf_allocator_of_this_tree", src)
    ekf_allocator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ekf_allocator)
    monkeypatch.setattr(ekf_allocator, "eka_fmu", lambda: str(EKA_FMU))
    urdf = tmp_path / "two.urdf"
    urdf.write_text(four_joint_urdf(FOUR_JOINTS[:2]))
    with pytest.warns(UserWarning, match=r"has 2 moving joints, fewer than the 6 degrees of freedom"):
        paths = ekf_allocator.robot_fmus(urdf, "tip", "pose", "Two", out=tmp_path)
    assert all(p.is_file() for p in paths)
    # ts is eka-fmu's --ts: the Ts the allocator's defaults are derived for.
    paths = ekf_allocator.robot_fmus(PANDA, "panda_hand_tcp", "pose", "P2", out=tmp_path, ts=2e-3)
    md = read_model_description(str(paths[0]))
    assert start_values(md, "Ts", "T_v") == [2e-3, 2.5e-3]
    with pytest.raises(ValueError, match=r"Ts = -0.001 must be finite and > 0"):
        ekf_allocator.robot_fmus(PANDA, "panda_hand_tcp", "pose", "P3", out=tmp_path, ts=-1e-3)


def test_make_robots_list_lists_example_robot_datas_panda_with_its_tip(tmp_path):
    """`make robots-list` (eka-fmu tips on the venv's example-robot-data, whose
    `import example_robot_data` fails): the folder, then each URDF with its tips; the Panda's
    hand is one (7 joints, pose), its mimic finger is said to be unusable, and eka-fmu makes a
    pair of every tip listed for the Panda."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    r = subprocess.run(["make", "--no-print-directory", "-s", "robots-list"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith(f"{ROBOTS_DIR}: ") and " URDF files, " in lines[0], lines[0]
    start = lines.index("panda_description/urdf/panda.urdf")
    block = list(itertools.takewhile(lambda line: line.startswith("  "), lines[start + 1:]))
    rows = [b.split() for b in block if not b.startswith("  not usable")]
    assert ["panda_hand_tcp", "7", "joints", "pose"] in rows, block
    assert any(b.startswith("  not usable: panda_rightfinger: ") and "mimic" in b for b in block), block
    for tip, _, _, task in rows:
        make_pair(tmp_path, "ErdPanda", ROBOTS_DIR / "panda_description/urdf/panda.urdf", tip, task)
    print("\n".join([lines[0], lines[start], *block]))


@pytest.mark.parametrize("var", ["NAME", "TIP", "TASK", "URDF", "TS"])
def test_make_robot_fmus_passes_its_variables_as_values(var, tmp_path):
    marker = tmp_path / "ran"
    values = {"NAME": "Inj", "TIP": "panda_hand_tcp", "TASK": "pose", "URDF": str(PANDA)}
    values[var] = (f"x' \"$(touch {marker})\" `touch {marker}`; touch {marker}; ' "
                   f"$(shell touch {marker}) $$(touch {marker})")
    out = tmp_path / "out"
    r = subprocess.run(["make", "--no-print-directory", "robot-fmus", *(f"{k}={v}" for k, v in values.items()),
                        f"FMU_DIR={out}"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode != 0
    lines = [line for line in r.stderr.splitlines() if not line.startswith("make")]
    assert len(lines) == 1 and lines[0].startswith("eka-fmu: "), r.stderr
    print(lines[0])
    assert not marker.exists(), "the payload ran"
    assert not out.exists() or not list(out.iterdir()), "something was written"


def test_a_zero_target_quaternion_is_refused_and_poisons_nothing(two_robots):
    """Issue 23's high finding, at the C boundary, on the default method (ekf2)."""
    path = two_robots["P"][0]
    md = read_model_description(str(path))
    n = count(md, "q")
    q, qd, y_ref = cosim.arr("q", n), cosim.arr("qd", n), cosim.arr("y_ref", 7)
    a, b = slave(path, md), slave(path, md)
    target = [0.4, 0.1, 0.5, 0.0, 1.0, 0.0, 0.0]
    state = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8] + [0.0] * n
    out = vrs(md, cosim.arr("tau", n) + cosim.arr("dq", n))
    try:
        for s in (a, b):
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.setReal(vrs(md, q + qd + y_ref), state + target)
            s.exitInitializationMode()
        h = 1e-3
        for k in range(20):
            for s in (a, b):
                s.doStep(k * h, h)
        saved = a.getFMUstate()
        a.setReal(vrs(md, y_ref[3:]), [0.0] * 4)
        with pytest.raises(Exception, match="fmi2DoStep"):
            a.doStep(20 * h, h)
        a.freeFMUstate(a.getFMUstate())  # still savable
        a.setFMUstate(saved)
        a.setReal(vrs(md, y_ref), target)
        for k in range(20, 40):
            for s in (a, b):
                s.doStep(k * h, h)
            ra, rb = np.array(a.getReal(out)), np.array(b.getReal(out))
            assert np.array_equal(ra.view(np.uint64), rb.view(np.uint64)), k
        assert np.abs(ra[n:]).max() > 0, "the allocator no longer moves"
        a.freeFMUstate(saved)
    finally:
        for s in (a, b):
            s.freeInstance()


# ------------------------------------------------------------------------------------------------
# FMI 3.0 robots: the same libraries' FMI 3.0 twins, the vectors as arrays.

def close_loop3(paths, target, steps, start):
    """close_loop's Gauss–Seidel master over the FMI 3.0 pair, one value reference per array;
    the arm's q and qd after each step, and the allocator's tau and dq."""
    from fmpy.fmi3 import FMU3Slave
    mds = [read_model_description(str(p)) for p in paths]
    by = [{v.name: v for v in md.modelVariables} for md in mds]
    n = len(start) // 2
    dirs = [extract(str(p)) for p in paths]
    s = [FMU3Slave(guid=md.guid, unzipDirectory=d,
                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName=p.stem)
         for p, md, d in zip(paths, mds, dirs)]
    alloc, arm = s
    vr = lambda k, *names: [by[k][x].valueReference for x in names]  # noqa: E731
    rows = []
    try:
        for x in s:
            x.instantiate()
            x.enterInitializationMode(startTime=0.0)
        arm.setFloat64(vr(1, "q0", "qd0"), start)
        arm.exitInitializationMode()
        state = arm.getFloat64(vr(1, "q", "qd"), 2 * n)
        alloc.setFloat64(vr(0, "q", "qd", "y_ref"), state + list(target))
        alloc.exitInitializationMode()
        h = alloc.getFloat64(vr(0, "Ts"))[0]
        for k in range(steps):
            t = k * h
            alloc.setFloat64(vr(0, "q", "qd"), state)
            alloc.doStep(t, h)
            out = alloc.getFloat64(vr(0, "tau", "dq"), 2 * n)
            arm.setFloat64(vr(1, "tau"), out[:n])
            arm.doStep(t, h)
            state = arm.getFloat64(vr(1, "q", "qd"), 2 * n)
            rows.append(state + out)
    finally:
        cosim.release(s, dirs)
    return np.array(rows)


def close_loop2(paths, target, steps, start):
    """The same master over the FMI 2.0 pair (scalars)."""
    mds = [read_model_description(str(p)) for p in paths]
    n = count(mds[0], "q")
    q, qd = cosim.arr("q", n), cosim.arr("qd", n)
    alloc, arm = (slave(p, md) for p, md in zip(paths, mds))
    rows = []
    try:
        for x in (alloc, arm):
            x.setupExperiment(startTime=0.0)
            x.enterInitializationMode()
        arm.setReal(vrs(mds[1], cosim.arr("q0", n) + cosim.arr("qd0", n)), start)
        arm.exitInitializationMode()
        state = arm.getReal(vrs(mds[1], q + qd))
        alloc.setReal(vrs(mds[0], q + qd + cosim.arr("y_ref", len(target))), state + list(target))
        alloc.exitInitializationMode()
        h = alloc.getReal(vrs(mds[0], ["Ts"]))[0]
        for k in range(steps):
            t = k * h
            alloc.setReal(vrs(mds[0], q + qd), state)
            alloc.doStep(t, h)
            out = alloc.getReal(vrs(mds[0], cosim.arr("tau", n) + cosim.arr("dq", n)))
            arm.setReal(vrs(mds[1], cosim.arr("tau", n)), out[:n])
            arm.doStep(t, h)
            state = arm.getReal(vrs(mds[1], q + qd))
            rows.append(state + out)
    finally:
        cosim.release((alloc, arm))
    return np.array(rows)


@pytest.fixture(scope="module")
def fmi3_pairs(tmp_path_factory):
    out = tmp_path_factory.mktemp("eka-fmu3")
    made = {}
    for name, (urdf, tip, task) in {"P": (PANDA, "panda_hand_tcp", "pose"),
                                    "U": (UR5, "tool0", "position")}.items():
        r = eka_fmu("robot", "--urdf", urdf, "--tip", tip, "--task", task, "--name", name,
                    "--fmi", "3", "--out", out)
        assert r.returncode == 0, r.stderr
        made[name] = (out / f"{name}Allocator.fmu", out / f"{name}Arm.fmu")
    return made


def test_fmi3_pairs_validate_and_declare_arrays(fmi3_pairs):
    from fmpy.validation import validate_fmu
    for name, paths in fmi3_pairs.items():
        for p in paths:
            problems = validate_fmu(str(p))
            md = read_model_description(str(p))
            print(f"{p.name}: FMI {md.fmiVersion}, validate_fmu {len(problems)} problems")
            assert md.fmiVersion == "3.0" and problems == [], problems
            q = next(v for v in md.modelVariables if v.name == "q")
            assert len(q.dimensions) == 1, "q is one array variable"
            with zipfile.ZipFile(p) as z:
                tuples = sorted(n.split("/")[1] for n in z.namelist() if n.startswith("binaries/"))
            assert tuples == sorted(eka_fmu("platforms", "--fmi", "3").stdout.split())
            assert "x86_64-linux" in tuples, tuples  # (aarch64: make test-aarch64)


@pytest.mark.parametrize("name", ["P", "U"])
def test_the_fmi3_loop_is_the_fmi2_loop_bit_for_bit(two_robots, fmi3_pairs, name):
    md = read_model_description(str(two_robots[name][1]))
    n = count(md, "q")
    target = {"P": [0.4, 0.1, 0.5, 0.0, 1.0, 0.0, 0.0], "U": [0.3, 0.2, 0.4]}[name]
    start = [0.1 * (i + 1) for i in range(n)] + [0.0] * n
    a = close_loop2(two_robots[name], target, 500, start)
    b = close_loop3(fmi3_pairs[name], target, 500, start)
    assert np.abs(a[-1] - a[0]).max() > 1e-3, "the arm moved"
    assert np.array_equal(a.view(np.uint64), b.view(np.uint64))


def test_fmi3_refuses_edited_and_missing_resources(fmi3_pairs, tmp_path):
    from fmpy.fmi3 import FMU3Slave
    path = fmi3_pairs["P"][0]
    md = read_model_description(str(path))
    for what, change, says in (("mass edited", lambda d: (d / "robot.urdf").write_text(EDITS["mass"](PANDA.read_text())),
                                "matches no model"),
                               ("robot.urdf removed", lambda d: (d / "robot.urdf").unlink(), "robot.urdf")):
        d = Path(extract(str(path), unzipdir=str(tmp_path / what)))
        change(d / "resources")
        messages = []
        s = FMU3Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="i")
        with pytest.raises(Exception):
            s.instantiate(logMessage=lambda env, status, category, message: messages.append(message.decode()))
        s.freeLibrary()
        assert any(says in m for m in messages), f"{what}: {messages}"
        print(f"{what}: {messages[-1]}")
