"""What the tests of robot FMU pairs share (test_robot_fmus.py: pairs made by `make robot-fmus`;
test_shipped_robots.py: the Panda and UR5 pairs `make fmus` ships): the fmpy Gauss–Seidel loop
of an allocator and an arm, the task errors, and the arm's trajectory against Pinocchio's ABA
integrated by SciPy.

Every value reference is looked up by name (`q[1]`, `tau[3]`, `y_ref[7]`, …: docs/robots.md's
contract).
"""

import functools
import math
import os
import subprocess
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

import cosim

ROOT = Path(__file__).resolve().parents[2]

# The robots `make fmus` ships, name: (URDF, tip, task): the Makefile's SHIPPED_ROBOTS
# (test_shipped_robots.py checks that the two lists are one).
SHIPPED = {
    "Panda": (ROOT / "packaging/robots/panda.urdf", "panda_hand_tcp", "pose"),
    "UR5": (ROOT / "packaging/robots/ur5.urdf", "tool0", "position"),
}


def chain_example(name: str, env_var: str) -> Path:
    """eka-chain's example `name` (src/chain/examples/): the path in `env_var`, else
    target/release/examples/<name>, built by `make chain-probe` when missing. Built by make's
    command only: `cargo build -p eka-chain` alone would resolve other features of syn than the
    release builds around it, and rebuild nalgebra and everything above it."""
    path = Path(os.environ.get(env_var, ROOT / "target" / "release" / "examples" / name))
    if not path.is_file():
        subprocess.run(["make", "--no-print-directory", "-s", "chain-probe"], cwd=ROOT,
                       check=True)
    return path


def vrs(md, names):
    by = {v.name: v for v in md.modelVariables}
    return [by[n].valueReference for n in names]


def starts(md, names):
    by = {v.name: v for v in md.modelVariables}
    return [float(by[n].start) for n in names]


def count(md, prefix):
    return sum(1 for v in md.modelVariables if v.name.startswith(prefix + "["))


class FMU2ExtractedSlave(FMU2Slave):
    """An FMU2Slave over a cosim.Extraction it keeps, removed when the slave is freed (or, when
    freeInstance() is never reached, at the slave's end). (The name starts with FMU2: fmpy reads
    the FMI version of a slave's functions from its class name.)"""

    def __init__(self, extraction: cosim.Extraction, **kwargs):
        self.extraction = extraction
        super().__init__(unzipDirectory=extraction.dir, **kwargs)

    def freeInstance(self):
        try:
            super().freeInstance()
        finally:
            self.extraction.remove()


def slave(path, md, guid=None):
    """The FMU at `path` extracted and instantiated; `freeInstance()` removes the extraction
    (as it does when instantiate fails)."""
    extraction = cosim.Extraction(path)
    try:
        s = FMU2ExtractedSlave(extraction, guid=guid or md.guid,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=path.stem)
        s.instantiate()
    except BaseException:
        extraction.remove()
        raise
    return s


def method_codes(md):
    return {i.name: int(i.value) for t in md.typeDefinitions if t.name == "ChainMethod" for i in t.items}


def close_loop(paths, target, seconds, alloc_params=None, arm_params=None, gravity=None, method=None,
               setup=None):
    """Gauss–Seidel at Ts; returns (q rows: the start, then after each step; y rows, the same;
    max |dq_i|/(qd_sat_i Ts), qd_sat). `arm_params` may hold the start (`q0[i]`, `qd0[i]`);
    `setup(alloc, amd)`, if given, runs in the allocator's initialisation mode (for integer or
    boolean parameters)."""
    amd, rmd = (read_model_description(str(p)) for p in paths)
    n, m = count(rmd, "q"), count(rmd, "y")
    assert count(amd, "tau") == n and count(amd, "y_ref") == m == len(target)
    alloc, arm = slave(paths[0], amd), slave(paths[1], rmd)
    q, qd = cosim.arr("q", n), cosim.arr("qd", n)
    try:
        for s in (alloc, arm):
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        if gravity is not None:
            for s, md in ((alloc, amd), (arm, rmd)):
                s.setReal(vrs(md, cosim.arr("gravity", 3)), list(gravity))
        if method is not None:
            alloc.setInteger(vrs(amd, ["method"]), [method_codes(amd)[method]])
        if setup is not None:
            setup(alloc, amd)
        for s, md, params in ((alloc, amd, alloc_params), (arm, rmd, arm_params)):
            for k, v in (params or {}).items():
                s.setReal(vrs(md, [k]), [v])
        arm.exitInitializationMode()
        state = arm.getReal(vrs(rmd, q + qd))
        alloc.setReal(vrs(amd, q + qd + cosim.arr("y_ref", m)), state + list(target))
        alloc.exitInitializationMode()
        h = alloc.getReal(vrs(amd, ["Ts"]))[0]
        qd_sat = alloc.getReal(vrs(amd, cosim.arr("qd_sat", n)))
        a_in = vrs(amd, q + qd)
        a_out = vrs(amd, cosim.arr("tau", n) + cosim.arr("dq", n))
        r_tau, r_state, r_y = vrs(rmd, cosim.arr("tau", n)), vrs(rmd, q + qd), vrs(rmd, cosim.arr("y", m))
        qs, ys, step_ratio = [state[:n]], [arm.getReal(r_y)], 0.0
        for k in range(int(round(seconds / h))):
            t = k * h
            alloc.setReal(a_in, state)
            alloc.doStep(t, h)  # fmpy raises on a status above fmi2Warning
            out = alloc.getReal(a_out)
            step_ratio = max(step_ratio, max(abs(d) / (s * h) for d, s in zip(out[n:], qd_sat)))
            arm.setReal(r_tau, out[:n])
            arm.doStep(t, h)
            state = arm.getReal(r_state)
            qs.append(state[:n])
            ys.append(arm.getReal(r_y))
    finally:
        cosim.release((alloc, arm))
    return np.array(qs), np.array(ys), step_ratio, qd_sat


def errors(y, target, task):
    """(position error, orientation error: the rotation angle between the quaternions)."""
    k = 2 if task == "planar" else 3
    p = float(np.linalg.norm(np.asarray(target[:k]) - y[:k]))
    o = 0.0
    if task == "pose":
        # the angle of the rotation from y to the target: 2 atan2(|vec(q_r⁻¹ q)|, |w(q_r⁻¹ q)|)
        (w1, x1, y1, z1), (w2, x2, y2, z2) = np.asarray(target[3:]), np.asarray(y[3:])
        w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
        v = np.array([w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2,
                      w1 * y2 - y1 * w2 - z1 * x2 + x1 * z2,
                      w1 * z2 - z1 * w2 - x1 * y2 + y1 * x2])
        o = 2.0 * math.atan2(float(np.linalg.norm(v)), abs(float(w)))
    return p, o


def chain_model(pin, urdf, tip, continuous=False):
    """Pinocchio's model of the chain from the URDF's root to `tip`, every other joint locked at
    0 (the side branches that eka_chain attaches rigidly at 0), and the tip frame's id. A
    continuous joint (two entries of Pinocchio's q: see `to_pin_q`) is refused unless asked for."""
    full = pin.buildModelFromUrdf(str(urdf))
    fid = full.getFrameId(tip)
    chain, j = [], full.frames[fid].parentJoint
    while j > 0:
        chain.append(j)
        j = full.parents[j]
    lock = [j for j in range(1, full.njoints) if j not in chain]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    assert continuous or all(model.joints[k].nq == 1 for k in range(1, model.njoints)), \
        "revolute/prismatic only"
    return model, model.getFrameId(tip)


def to_pin_q(model, q):
    """Our joint angles to Pinocchio's configuration (cos, sin for continuous joints)."""
    out = np.zeros(model.nq)
    for k in range(1, model.njoints):
        j = model.joints[k]
        if j.nq == 2:
            out[j.idx_q : j.idx_q + 2] = np.cos(q[j.idx_v]), np.sin(q[j.idx_v])
        else:
            out[j.idx_q] = q[j.idx_v]
    return out


def task_pose(pin, model, data, fid, q, task):
    """y of `task` at q, from Pinocchio: (x, y[, z][, qw, qx, qy, qz]) with qw ≥ 0."""
    pin.framesForwardKinematics(model, data, np.asarray(q, float))
    om = data.oMf[fid]
    if task == "planar":
        return list(om.translation[:2])
    if task == "position":
        return list(om.translation)
    x, y, z, w = pin.Quaternion(om.rotation).coeffs()
    quat = np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)
    return list(om.translation) + list(quat)


def torque_profile(pin, model, data, q, t):
    """The torque held over a step from t: gravity at q plus M(q) times accelerations of 5 rad/s²
    (so that a light wrist is not spun round), sines of different frequencies and phases; it
    moves every joint by some tenths of a radian within 1 s."""
    n = model.nv
    k = np.arange(1, n + 1)
    m = pin.crba(model, data, q)
    m = np.triu(m) + np.triu(m, 1).T
    g = pin.computeGeneralizedGravity(model, data, q)
    return g + m @ (5.0 * np.sin(2.0 * math.pi * (0.5 + 0.25 * k) * t + 0.7 * k))


def arm_against_aba(arm_path, urdf, tip, q0, seconds=1.0, h=0.01):
    """The arm FMU over `seconds` under `torque_profile` (of the reference's state) held over each
    step of h, against Pinocchio's ABA integrated by SciPy's DOP853 (rtol = atol = 1e-12) step by
    step with the same held torques. Returns (max |q_FMU − q_ref| over the steps, max |qd_FMU − qd_ref|, the largest
    |q(t) − q0|, so that the motion is seen to be real)."""
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    model, _ = chain_model(pin, urdf, tip)
    data = model.createData()
    n = model.nv
    md = read_model_description(str(arm_path))
    assert count(md, "q") == n
    q0 = np.asarray(q0, float)
    arm = slave(arm_path, md)
    q, qd = cosim.arr("q", n), cosim.arr("qd", n)
    try:
        arm.setupExperiment(startTime=0.0)
        arm.enterInitializationMode()
        arm.setReal(vrs(md, cosim.arr("q0", n)), list(q0))
        arm.exitInitializationMode()
        r_tau, r_state = vrs(md, cosim.arr("tau", n)), vrs(md, q + qd)
        x = np.concatenate([q0, np.zeros(n)])
        dq_max = dqd_max = travel = 0.0
        for k in range(int(round(seconds / h))):
            t = k * h
            tau = torque_profile(pin, model, data, x[:n], t)
            arm.setReal(r_tau, list(tau))
            arm.doStep(t, h)
            got = np.array(arm.getReal(r_state))

            def rhs(_, s, tau=tau):
                return np.concatenate([s[n:], pin.aba(model, data, s[:n], s[n:], tau)])

            sol = solve_ivp(rhs, (t, t + h), x, method="DOP853", rtol=1e-12, atol=1e-12)
            assert sol.success, sol.message
            x = sol.y[:, -1]
            dq_max = max(dq_max, float(np.abs(got[:n] - x[:n]).max()))
            dqd_max = max(dqd_max, float(np.abs(got[n:] - x[n:]).max()))
            travel = max(travel, float(np.abs(x[:n] - q0).max()))
    finally:
        arm.terminate()
        arm.freeInstance()
    return dq_max, dqd_max, travel


def check_arm_against_aba(arm_path, urdf, tip):
    """The check of both robot test files: from the arm's default start (the limits' midpoints),
    `arm_against_aba` within 1e-6 rad, and the arm really moved."""
    md = read_model_description(str(arm_path))
    q0 = starts(md, cosim.arr("q0", count(md, "q")))
    dq, dqd, travel = arm_against_aba(arm_path, urdf, tip, q0)
    print(f"{arm_path.stem} against Pinocchio's ABA + DOP853 over 1 s: max |Δq| {dq:.2e} rad, "
          f"max |Δqd| {dqd:.2e} rad/s, the joints moved up to {travel:.3f} rad")
    assert travel > 0.05, "the torque profile moves the arm"
    assert dq < 1e-6


def shipped_pair(fmu_dir, name):
    """The allocator and arm FMUs of shipped robot `name` in fmu_dir."""
    return Path(fmu_dir) / f"{name}Allocator.fmu", Path(fmu_dir) / f"{name}Arm.fmu"


def set_enum(alloc, md, name, label):
    """Sets the allocator's enumeration parameter `name` to the item `label`."""
    items = {v.name: v.declaredType for v in md.modelVariables}[name].items
    alloc.setInteger(vrs(md, [name]), [next(int(i.value) for i in items if i.name == label)])


def run_shipped(paths, name, target, seconds, arm_params=None, method=None, w_saturation=None):
    """`close_loop` on shipped robot `name`'s pair (`w_saturation`: an item of the allocator's
    enumeration, else its default), and the closest any joint came to its limits over the run
    (rad; negative: a joint left them)."""
    model, _, _ = model_of(name)
    setup = None if w_saturation is None else (lambda a, md: set_enum(a, md, "w_saturation", w_saturation))
    qs, ys, step_ratio, _ = close_loop(paths, target, seconds, arm_params=arm_params, method=method,
                                       setup=setup)
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    inside = float(min((qs - lo).min(), (hi - qs).min()))
    return qs, ys, step_ratio, inside


@functools.lru_cache(maxsize=None)
def model_of(name):
    """Pinocchio's model of shipped robot `name`'s chain, its data and the tip frame (read from
    the URDF once per process: every run, target and start of the tests asks for it)."""
    import pinocchio as pin

    urdf, tip, _ = SHIPPED[name]
    model, fid = chain_model(pin, urdf, tip)
    return model, model.createData(), fid


def singular_start(name):
    """An exactly singular configuration within the limits, the lost direction u (J's left
    singular vector of the zero singular value), and σ_min.

    Both are a stretched elbow with the wrist in the arm's plane (aligned wrist axes), and the
    tip cannot move along the arm:
    * UR5 (position): q3 = 0, the elbow stretched; q5 = 0, the axes of joints 4 and 6 aligned;
      q4 = π/2, the tool offset along the arm (else the wrist's offsets make up for the elbow).
    * Panda (pose): q4 = −(atan(0.0825/0.316) + atan(0.0825/0.384)), the elbow stretched (the
      shoulder and the wrist as far apart as the elbow's offsets let them be); q5 = 0, the axes
      of joints 4 and 6 parallel; q2 = 0.5, q6 = 2, so that no other pair of axes is aligned."""
    import pinocchio as pin

    _, _, task = SHIPPED[name]
    model, data, fid = model_of(name)
    rows = slice(0, 3) if task == "position" else slice(0, 6)
    if name == "UR5":
        q = np.array([0.0, -0.5, 0.0, math.pi / 2, 0.0, 0.0])
    else:
        q = np.array([0.0, 0.5, 0.0, -(math.atan(0.0825 / 0.316) + math.atan(0.0825 / 0.384)), 0.0, 2.0, 0.0])
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    u, s, _ = np.linalg.svd(pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[rows])
    return q, u[:, -1], s[-1]


def displaced(name, q, u, delta):
    """The task target whose error at q is exactly δ along the lost direction of the task's
    Jacobian (to rounding), so that a direction-keeping saturation keeps it there.

    Position rows: p + δ u_p. Orientation rows (eka_chain::task): e_o = 2 sin(θ/2) n of the error
    rotation, and the rows of J_t are L J_ω with L = cos(θ/2) 1 + [v_e]×; with v_e ∥ u_ω, the lost
    direction of J_t is (u_p, u_ω / cos(θ/2)), so e_o must be δ u_ω / cos(θ/2): a turn by θ =
    asin(δ |u_ω|) about u_ω (root axes)."""
    import pinocchio as pin

    _, _, task = SHIPPED[name]
    model, data, fid = model_of(name)
    pin.framesForwardKinematics(model, data, q)
    om = data.oMf[fid]
    p = om.translation + delta * u[:3]
    if task == "position":
        return list(p)
    s = float(np.linalg.norm(u[3:]))
    turn = pin.exp3(math.asin(delta * s) / s * u[3:]) if s > 0 else np.eye(3)
    x, y, z, w = pin.Quaternion(turn @ om.rotation).coeffs()
    return list(p) + list(np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0))


def singular_target(name, q, u, delta=0.1):
    """The target `delta` along the lost direction from the singular start q, the way that brings
    the tip nearer the root (along a stretched arm, outwards is out of reach)."""
    target = displaced(name, q, u, delta)
    other = displaced(name, q, u, -delta)
    return target if np.linalg.norm(target[:3]) <= np.linalg.norm(other[:3]) else other
