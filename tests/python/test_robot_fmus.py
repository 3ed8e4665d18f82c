"""Robot FMU pairs from a URDF (issue 10, docs/robots.md): `make robot-fmus` on example-robot-data's
own URDFs (the Panda, pose task, tip panda_hand; the UR5, position task, tip tool0) and on the
paper's planar arm written as a URDF (packaging/robots/planar3.urdf), then

* fmpy's validate_fmu finds no problem, the libraries export only fmi2* symbols, and each library
  refuses the other robot's GUID at fmi2Instantiate;
* a Gauss–Seidel loop through fmpy at Ts reaches a reachable target (the forward kinematics of a
  configuration that the native loop of test_chain_allocator.py reaches) within 1e-4 m and
  1e-3 rad, with every |dq_i| ≤ qd_sat_i Ts, and its joint trajectory (so also its distance to
  the joint limits, which test_chain_allocator.py checks) is the native ChainController/ChainPlant loop's (src/chain/examples/reach.rs, same
  tuning as test_chain_allocator.py: T_v = 2 ms, q̇_sat = 0.95 × the URDF limits) bit for bit;
* the planar URDF's pair gives the paper's end errors at 31 s and 62 s within 1e-9 m of the
  EkfAllocator/PlanarArm pair (tests/python/cosim.py's run).
* the FMU state of an initialised pair (get/set and serialized), for every method, restores the
  run to the bit; a forged serialized state is refused.

The pairs are built once per module, under names of their own and into a directory of their own
(FMU_DIR=…: target/fmu keeps only what `make fmus` ships, which check-binaries checks).
"""

import json
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, supported_platforms
from fmpy.validation import validate_fmu

import cosim
from robotloop import (chain_example, check_arm_against_aba, close_loop, count, errors, method_codes,
                       slave, starts, vrs)

ROOT = Path(__file__).resolve().parents[2]
ROBOTS_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"

TOL_P = 1e-4
TOL_O = 1e-3
HORIZON = 10.0
T_V = 0.002
HEADROOM = 0.95

# name: (URDF, tip, task, the reach target (seed 1) to run: one test_chain_allocator.py reaches)
ROBOTS = {
    "ErdPanda": (ROBOTS_DIR / "panda_description/urdf/panda.urdf", "panda_hand", "pose", 1),
    "ErdUR5": (ROBOTS_DIR / "ur_description/urdf/ur5_robot.urdf", "tool0", "position", 2),
    "PaperPlanar": (ROOT / "packaging/robots/planar3.urdf", "tip", "planar", None),
}


def make_pair(name, urdf, tip, task, fmu_dir):
    return subprocess.run(
        ["make", "--no-print-directory", "robot-fmus", f"URDF={urdf}", f"TIP={tip}",
         f"TASK={task}", f"NAME={name}", f"FMU_DIR={fmu_dir}"],
        cwd=ROOT, capture_output=True, text=True)


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("robot-fmus")


@pytest.fixture(scope="module")
def pairs(fmu_dir):
    out = {}
    for name, (urdf, tip, task, _) in ROBOTS.items():
        if not urdf.is_file():
            pytest.skip(f"no {urdf}")
        r = make_pair(name, urdf, tip, task, fmu_dir)
        assert r.returncode == 0, r.stdout + r.stderr
        out[name] = (fmu_dir / f"{name}Allocator.fmu", fmu_dir / f"{name}Arm.fmu")
    return out


def test_generated_pairs_validate(pairs):
    platforms = subprocess.run(["make", "--no-print-directory", "-s", "print-platforms"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.split()
    for name, paths in pairs.items():
        for p in paths:
            problems = validate_fmu(str(p))
            print(f"{p.name}: validate_fmu {len(problems)} problems, platforms {supported_platforms(str(p))}")
            assert problems == [], f"{p.name}: {problems}"
            assert sorted(supported_platforms(str(p))) == sorted(platforms), "a library for every platform"


def test_libraries_export_only_fmi2_functions(pairs, tmp_path):
    for name, paths in pairs.items():
        for p in paths:
            unzipped = Path(extract(str(p), unzipdir=str(tmp_path / p.stem)))
            lib = unzipped / "binaries" / "linux64" / f"{p.stem}.so"
            out = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True,
                                 text=True, check=True).stdout
            symbols = [line.split()[-1] for line in out.splitlines() if line.strip()]
            assert symbols and all(s.startswith("fmi2") for s in symbols), symbols


def test_each_library_refuses_another_guid(pairs):
    panda, ur5 = pairs["ErdPanda"], pairs["ErdUR5"]
    for mine, other in ((panda[1], ur5[1]), (ur5[0], panda[0]), (panda[0], panda[1])):
        md, omd = read_model_description(str(mine)), read_model_description(str(other))
        assert md.guid != omd.guid
        with pytest.raises(Exception):
            slave(mine, md, guid=omd.guid)
        s = slave(mine, md)  # its own GUID is served
        s.freeInstance()


def test_a_wrong_urdf_tip_task_or_name_gets_one_error_line_and_writes_nothing(pairs, fmu_dir, tmp_path):
    urdf = ROBOTS["ErdUR5"][0]
    broken = tmp_path / "broken.urdf"
    broken.write_text('<robot name="r"><link name="a"/>')
    floating = tmp_path / "floating.urdf"
    floating.write_text('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="floating">'
                        '<parent link="a"/><child link="b"/></joint></robot>')
    def two_links(joint_b, inertia_b='ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"', extra=""):
        return ('<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/>'
                f'<inertia {inertia_b}/></inertial></link>{extra}'
                f'<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
                f'<limit lower="-1" upper="1" effort="1" velocity="1"/>{joint_b}</joint></robot>')
    loop = tmp_path / "loop.urdf"
    loop.write_text(two_links("", extra='<link name="c"/><joint name="k" type="fixed"><parent link="c"/>'
                                        '<child link="b"/></joint><joint name="l" type="fixed">'
                                        '<parent link="a"/><child link="c"/></joint>'))
    mimic = tmp_path / "mimic.urdf"
    mimic.write_text(two_links('<mimic joint="i"/>', extra='<link name="z"/><joint name="i" type="revolute">'
                                                          '<parent link="a"/><child link="z"/><axis xyz="0 0 1"/>'
                                                          '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'))
    heavy = tmp_path / "negative_inertia.urdf"
    heavy.write_text(two_links("", inertia_b='ixx="-1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"'))
    for path, tip, task, name, says in (
            (loop, "b", "position", "Bad6", "loop.urdf: link `b` is the child of several joints"),
            (mimic, "b", "position", "Bad7", "mimic.urdf: joint `j` in the chain mimics `i`"),
            (heavy, "b", "position", "Bad8", "negative_inertia.urdf: link `b` <inertial>"),
            (urdf, "no_such_link", "position", "Bad1", "no_such_link"),
            (urdf, "tool0", "twist", "Bad2", "TASK"),
            (urdf, "tool0", "position", "9Bad", "NAME"),
            (urdf, "tool0", "position", "Planar", "PlanarArm is a model `make fmus` ships"),
            (broken, "a", "position", "Bad3", "broken.urdf: malformed XML"),
            (floating, "b", "position", "Bad4", "floating"),
            (tmp_path / "missing.urdf", "b", "position", "Bad5", "missing.urdf")):
        r = make_pair(name, path, tip, task, fmu_dir)
        assert r.returncode != 0
        lines = [line for line in r.stderr.splitlines() if not line.startswith("make")]
        assert len(lines) == 1 and says in lines[0], r.stderr
        print(lines[0])
        assert not list(fmu_dir.glob(f"{name}*")), f"{name}: something was written"


def native_runs(urdf, tip, task, targets):
    reach = chain_example("reach", "CHAIN_REACH")
    out = subprocess.run(
        [str(reach), str(urdf), tip, task, "--targets", str(targets), "--horizon", str(HORIZON),
         "--tv", str(T_V), "--headroom", str(HEADROOM), "--seed", "1"],
        capture_output=True, text=True, check=True).stdout
    return [json.loads(line) for line in out.splitlines()]


@pytest.mark.parametrize("name", ["ErdPanda", "ErdUR5"])
def test_the_pair_reaches_a_target_as_the_native_loop_does(pairs, name):
    urdf, tip, task, k = ROBOTS[name]
    native = native_runs(urdf, tip, task, k)[k - 1]
    target = native["target"]
    amd = read_model_description(str(pairs[name][0]))
    n = count(amd, "q")
    urdf_rates = starts(amd, cosim.arr("qd_sat", n))  # the default: the URDF velocity limits
    params = {"T_v": T_V, **{f"qd_sat[{i + 1}]": HEADROOM * v for i, v in enumerate(urdf_rates)}}
    qs, ys, step_ratio, qd_sat = close_loop(pairs[name], target, HORIZON, alloc_params=params)
    p, o = errors(ys[-1], target, task)
    p0, _ = errors(ys[0], target, task)
    print(f"{name} ({task}, target {k}): FMU loop error at {HORIZON:g} s {p:.3e} m {o:.3e} rad "
          f"(from {p0:.3f} m); native {native['position_error']:.3e} m "
          f"{native['orientation_error']:.3e} rad, converged at {native['converged_at']} s; "
          f"max |dq|/(qd_sat Ts) {step_ratio:.6f}")
    assert p0 > 100 * TOL_P, "the run starts away from the target"
    assert p < TOL_P and o < TOL_O
    assert step_ratio <= 1.0 + 1e-12
    # The native loop's q_final is q at t = HORIZON − Ts (the last sample it observed).
    q_native = np.array(native["q_final"])
    diff = np.abs(qs[-2] - q_native).max()
    print(f"{name}: max |q_FMU − q_native| at {HORIZON - 1e-3:g} s = {diff:.3e}")
    assert np.array_equal(qs[-2], q_native), "the FMU pair is the native loop, bit for bit"
    assert abs(p - native["position_error"]) < 1e-12


@pytest.mark.parametrize("name", ["ErdPanda", "ErdUR5"])
def test_the_arm_follows_pinocchios_aba(pairs, name):
    """Over 1 s under a torque profile, from the limits' midpoints, the arm FMU against
    Pinocchio's ABA integrated by SciPy at tight tolerance (robotloop.arm_against_aba)."""
    urdf, tip, _, _ = ROBOTS[name]
    check_arm_against_aba(pairs[name][1], urdf, tip)


def test_planar_urdf_pair_gives_the_papers_end_errors(pairs):
    paper = cosim.run(progress=False).summary()
    segments = cosim.paper_segments([0.4, 0.4, 0.4])  # the planar URDF's beams
    got = {}
    q0 = {f"q0[{i + 1}]": v for i, v in enumerate(cosim.Q0)}
    paths = pairs["PaperPlanar"]
    ys, qds = close_loop_segments(paths, segments, q0)
    for t_end, target in segments:
        k = int(round(t_end / 1e-3)) - 1  # ys[k] is y at t_end
        got[t_end] = float(np.hypot(*(ys[k] - np.asarray(target))))
    for key, got_v in (("max|y2|", float(np.abs(ys[:, 1]).max())), ("max|qd|", float(np.abs(qds).max()))):
        print(f"planar URDF pair: {key} {got_v:.9g}, EkfAllocator/PlanarArm {paper[key]:.9g}, "
              f"difference {abs(got_v - paper[key]):.2e}")
        assert abs(got_v - paper[key]) < 1e-9, key
    for t_end, _ in segments:
        want = paper[f"err@{t_end:g}s"]
        print(f"planar URDF pair: error at {t_end:g} s {got[t_end]:.6e} m, "
              f"EkfAllocator/PlanarArm {want:.6e} m, difference {abs(got[t_end] - want):.2e}")
        assert abs(got[t_end] - want) < 1e-9
    assert abs(got[cosim.SEGMENT_ENDS[0]] - 9.8626e-5) < 1e-8


def close_loop_segments(paths, segments, q0):
    """The paper's run on a planar pair: gravity off, the diagonal K_w (T_v = 0), the targets of
    `segments` in turn; y and qd after each step."""
    amd, rmd = (read_model_description(str(p)) for p in paths)
    n = 3
    alloc, arm = slave(paths[0], amd), slave(paths[1], rmd)
    q, qd = cosim.arr("q", n), cosim.arr("qd", n)
    try:
        for s, md in ((alloc, amd), (arm, rmd)):
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.setReal(vrs(md, cosim.arr("gravity", 3)), [0.0, 0.0, 0.0])
        alloc.setReal(vrs(amd, ["T_v"]), [0.0])
        arm.setReal(vrs(rmd, list(q0)), list(q0.values()))
        arm.exitInitializationMode()
        alloc.exitInitializationMode()
        h = alloc.getReal(vrs(amd, ["Ts"]))[0]
        a_in, a_ref, a_tau = vrs(amd, q + qd), vrs(amd, cosim.arr("y_ref", 2)), vrs(amd, cosim.arr("tau", n))
        r_tau, r_state, r_y = vrs(rmd, cosim.arr("tau", n)), vrs(rmd, q + qd), vrs(rmd, cosim.arr("y", 2))
        state = arm.getReal(r_state)
        ys, qds = [], []
        k = 0
        for t_end, target in segments:
            alloc.setReal(a_ref, list(target))
            while k < int(round(t_end / h)):
                t = k * h
                alloc.setReal(a_in, state)
                alloc.doStep(t, h)
                arm.setReal(r_tau, alloc.getReal(a_tau))
                arm.doStep(t, h)
                state = arm.getReal(r_state)
                ys.append(arm.getReal(r_y))
                qds.append(state[n:])
                k += 1
    finally:
        for s in (alloc, arm):
            s.terminate()
            s.freeInstance()
    return np.array(ys), np.array(qds)


def test_the_dls_baseline_runs_in_the_same_pair(pairs):
    """`method = dls`: the baseline of the quality tables in the same FMU, within its rate bounds;
    its figures on this target are reported, not required (it has no joint-limit rows)."""
    name = "ErdUR5"
    urdf, tip, task, k = ROBOTS[name]
    amd = read_model_description(str(pairs[name][0]))
    n = count(amd, "q")
    target = native_runs(urdf, tip, task, k)[k - 1]["target"]
    urdf_rates = starts(amd, cosim.arr("qd_sat", n))
    params = {"T_v": T_V, **{f"qd_sat[{i + 1}]": HEADROOM * v for i, v in enumerate(urdf_rates)}}
    qs, ys, step_ratio, _ = close_loop(pairs[name], target, HORIZON, alloc_params=params, method="dls")
    p, _ = errors(ys[-1], target, task)
    p0, _ = errors(ys[0], target, task)
    print(f"{name} DLS: error {p0:.3f} m at the start, {p:.3e} m at {HORIZON:g} s; "
          f"max |dq|/(qd_sat Ts) {step_ratio:.6f}")
    assert step_ratio <= 1.0 + 1e-12
    assert p < 0.5 * p0


@pytest.mark.parametrize("name", ["PaperPlanar", "ErdPanda"])
def test_the_fmu_state_of_an_initialised_pair_is_exact(pairs, name):
    """fmi2GetFMUstate/SetFMUstate and fmi2SerializeFMUstate/DeSerializeFMUstate of an initialised
    pair, for every item of ChainMethod: 100 steps, the states taken (and serialized), 150 more
    steps, then restored (from the state, then from the deserialized bytes) and the same 150 steps
    again: tau, dq, q and qd equal to the bit. A forged serialized state is refused."""
    paths = pairs[name]
    amd, rmd = (read_model_description(str(p)) for p in paths)
    n, m = count(rmd, "q"), count(rmd, "y")
    codes = method_codes(amd)
    # Every method of the core (eka_core::params::METHODS), as the committed modelDescription.xml
    # of EkfAllocator lists them (cargo test checks that file against the tables).
    core = read_model_description(str(cosim.REPO_ROOT / "modelDescription.xml"))
    assert set(codes) == {i.name for t in core.typeDefinitions if t.name == "Method" for i in t.items}
    q, qd = cosim.arr("q", n), cosim.arr("qd", n)
    for method, code in codes.items():
        alloc, arm = slave(paths[0], amd), slave(paths[1], rmd)
        refused = False
        try:
            for s in (alloc, arm):
                s.setupExperiment(startTime=0.0)
                s.enterInitializationMode()
            alloc.setInteger(vrs(amd, ["method"]), [code])
            arm.exitInitializationMode()
            y0 = arm.getReal(vrs(rmd, cosim.arr("y", m)))
            target = [y + (0.05 if i < 3 else 0.0) for i, y in enumerate(y0)]
            alloc.setReal(vrs(amd, cosim.arr("y_ref", m)), target)
            alloc.exitInitializationMode()
            h = alloc.getReal(vrs(amd, ["Ts"]))[0]
            a_in, a_tau = vrs(amd, q + qd), vrs(amd, cosim.arr("tau", n))
            a_out = vrs(amd, cosim.arr("tau", n) + cosim.arr("dq", n))
            r_tau, r_state = vrs(rmd, cosim.arr("tau", n)), vrs(rmd, q + qd)

            def run(k0, k1):
                rows = []
                for k in range(k0, k1):
                    t = k * h
                    alloc.setReal(a_in, arm.getReal(r_state))
                    alloc.doStep(t, h)
                    arm.setReal(r_tau, alloc.getReal(a_tau))
                    arm.doStep(t, h)
                    rows.append(alloc.getReal(a_out) + arm.getReal(r_state))
                return np.array(rows)

            run(0, 100)
            states = (alloc.getFMUstate(), arm.getFMUstate())
            blobs = (alloc.serializeFMUstate(states[0]), arm.serializeFMUstate(states[1]))
            on = run(100, 250)
            assert not np.array_equal(on[0], on[-1]), f"{name} {method}: nothing moved"
            alloc.setFMUstate(states[0])
            arm.setFMUstate(states[1])
            again = run(100, 250)
            assert np.array_equal(on.view(np.uint64), again.view(np.uint64)), f"{name} {method}: set state"
            for s, b in ((alloc, blobs[0]), (arm, blobs[1])):
                s.setFMUstate(s.deSerializeFMUstate(b))
            again = run(100, 250)
            assert np.array_equal(on.view(np.uint64), again.view(np.uint64)), f"{name} {method}: serialized"
            for s, st in zip((alloc, arm), states):
                s.freeFMUstate(st)
            # The refusal is an fmi2Error: the instance is then only to be freed.
            forged = bytearray(blobs[0])
            forged[len(forged) // 2] ^= 1
            refused = True
            with pytest.raises(Exception, match="fmi2DeSerializeFMUstate"):
                alloc.deSerializeFMUstate(bytes(forged))
        finally:
            for s in (alloc, arm):
                if not (refused and s is alloc):
                    s.terminate()
                s.freeInstance()
