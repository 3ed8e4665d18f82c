"""The eka-chain crate (src/chain) against Pinocchio, on example-robot-data's own URDFs.

The probe (src/chain/examples/probe.rs, built by `make test-pinocchio`, or here when missing) reads
a URDF and a tip link and prints, for configurations given on stdin, the tip pose, the geometric
Jacobian, its derivatives and the dynamics. Pinocchio gets the same URDF
(pin.buildModelFromUrdf), reduced to the same chain (pin.buildReducedModel, every other joint
locked at its neutral position, i.e. 0) and the same gravity.

Conventions matched here:
* the root frame is the URDF root link (Pinocchio's universe);
* the tip frame is the tip link's BODY frame; its Jacobian is taken LOCAL_WORLD_ALIGNED: the
  linear velocity of the tip point and the angular velocity, both in root axes (rows
  linear first, as ours);
* a continuous joint has nq = 2 in Pinocchio (cos q, sin q) and nv = 1: q is mapped for it;
* the Hessian slices are checked against central differences of Pinocchio's Jacobian, and
  against pin.getJointKinematicHessian of the last joint carried to the tip point (see the
  test); the Python binding hands over that tensor's column-major storage as a row-major array
  (found by comparing it with the same differences), which is read back here.
"""

import json
import subprocess
import sysconfig
import zlib
from pathlib import Path

import numpy as np
import pytest

import robotloop

pin = pytest.importorskip("pinocchio")

ROOT = Path(__file__).resolve().parents[2]
ROBOTS_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"

# The robots `make fmus` ships, from URDFs of our own (robotloop.SHIPPED, checked against
# the Makefile's SHIPPED_ROBOTS by test_shipped_robots.py), as (name, URDF, tip).
SHIPPED = [(name, urdf, tip) for name, (urdf, tip, _) in robotloop.SHIPPED.items()]
# (name, URDF path under ROBOTS_DIR, or absolute, tip link)
ROBOTS = SHIPPED + [
    ("panda", "panda_description/urdf/panda.urdf", "panda_hand"),
    ("panda-link8", "panda_description/urdf/panda.urdf", "panda_link8"),
    ("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0"),
    ("ur10", "ur_description/urdf/ur10_robot.urdf", "ee_link"),
    ("ur3", "ur_description/urdf/ur3_robot.urdf", "tool0"),
    ("kinova", "kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    ("xarm7", "xarm_description/urdf/xarm7.urdf", "link7"),
    # A prismatic torso in the chain, and many side branches (head, other arm, sensors, wheels):
    ("tiago", "tiago_description/robots/tiago.urdf", "arm_tool_link"),
    ("pr2", "pr2_description/urdf/pr2.urdf", "l_gripper_palm_link"),
]
CONFIGS = 25
GRAVITY = np.array([0.3, -0.2, -9.81])  # not axis-aligned, to exercise every component

# Tolerances of the issue; the Hessian's against differences: central differences of step
# FD_STEP have a truncation error ~ FD_STEP² |∂³J| and a rounding error ~ 1e-16 / FD_STEP.
TOL_KIN = 1e-12
TOL_DYN = 1e-9
FD_STEP = 1e-5
TOL_FD = 1e-8


@pytest.fixture(scope="module")
def probe():
    return robotloop.chain_example("probe", "CHAIN_PROBE")


def reduced_model(urdf, joint_names):
    full = pin.buildModelFromUrdf(str(urdf))
    lock = [full.getJointId(name) for name in full.names[1:] if name not in joint_names]
    model = pin.buildReducedModel(full, lock, pin.neutral(full))
    model.gravity.linear = GRAVITY
    assert [model.names[k] for k in range(1, model.njoints)] == joint_names
    return model


def draw(header, rng):
    n = header["n"]
    lo = np.array([-np.pi if x is None else x for x in header["lower"]])
    hi = np.array([np.pi if x is None else x for x in header["upper"]])
    q = rng.uniform(lo, hi)
    qd = rng.uniform(-2.0, 2.0, n)
    qdd = rng.uniform(-5.0, 5.0, n)
    tau = rng.uniform(-20.0, 20.0, n)
    return q, qd, qdd, tau


def run_probe(probe, urdf, tip, rows):
    text = "\n".join(" ".join(repr(float(x)) for x in np.concatenate(r)) for r in rows) + "\n"
    res = subprocess.run(
        [str(probe), str(urdf), tip, "--gravity", *map(repr, GRAVITY.tolist())],
        input=text,
        capture_output=True,
        text=True,
        check=True,
    )
    lines = [json.loads(l) for l in res.stdout.splitlines()]
    return lines[0], lines[1:]


def header_of(probe, urdf, tip):
    res = subprocess.run([str(probe), str(urdf), tip], input="", capture_output=True, text=True, check=True)
    return json.loads(res.stdout.splitlines()[0])


def rel(a, b):
    """max |a − b| / max(1, max |b|)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def frame_jacobian(model, data, fid, qp):
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED).copy()


ERRORS = {}


@pytest.mark.parametrize("name,path,tip", ROBOTS, ids=[r[0] for r in ROBOTS])
def test_against_pinocchio(probe, name, path, tip):
    urdf = ROBOTS_DIR / path
    assert urdf.is_file(), f"no {urdf} (example-robot-data's wheel, or ours)"
    header = header_of(probe, urdf, tip)
    n = header["n"]
    model = reduced_model(urdf, header["joints"])
    assert model.nv == n
    data = model.createData()
    fid = model.getFrameId(tip, pin.BODY)
    assert fid < len(model.frames), f"no frame {tip}"
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    rows = [draw(header, rng) for _ in range(CONFIGS)]
    _, outs = run_probe(probe, urdf, tip, rows)
    assert len(outs) == CONFIGS
    err = dict.fromkeys(["fk", "J", "H_fd", "H_pin", "ff", "M", "rnea", "gravity", "aba"], 0.0)
    for (q, qd, qdd, tau), o in zip(rows, outs):
        qp = robotloop.to_pin_q(model, q)
        pin.framesForwardKinematics(model, data, qp)
        om = data.oMf[fid]
        quat = pin.Quaternion(om.rotation).coeffs()  # x, y, z, w
        wxyz = np.array([quat[3], quat[0], quat[1], quat[2]])
        if wxyz[0] < 0:
            wxyz = -wxyz
        err["fk"] = max(
            err["fk"],
            rel(o["p"], om.translation),
            rel(np.reshape(o["R"], (3, 3)), om.rotation),
            rel(o["quat"], wxyz),
        )
        jp = frame_jacobian(model, data, fid, qp)
        J = np.reshape(o["J"], (6, n))
        err["J"] = max(err["J"], rel(J, jp))
        # Hessian slices H_j = ∂J/∂q_j against central differences of Pinocchio's J.
        hs = [np.reshape(h, (6, n)) for h in o["Hs"]]
        for j in range(n):
            e = np.zeros(n)
            e[j] = FD_STEP
            fd = (frame_jacobian(model, data, fid, robotloop.to_pin_q(model, q + e))
                  - frame_jacobian(model, data, fid, robotloop.to_pin_q(model, q - e))) / (2 * FD_STEP)
            err["H_fd"] = max(err["H_fd"], rel(hs[j], fd))
        H = np.reshape(o["H"], (6, n))
        assert np.array_equal(H, np.stack([hs[i][:, i] for i in range(n)], axis=1))
        # All rows against Pinocchio's kinematic Hessian of the last joint (LOCAL_WORLD_ALIGNED,
        # at the joint's origin o), carried to the tip point e = o + r: v_e,i = v_o,i + ω_i × r
        # and ∂r/∂q_j = ω_j × r give ∂v_e,i/∂q_j = ∂v_o,i/∂q_j + ∂ω_i/∂q_j × r + ω_i × (ω_j × r).
        # (The binding hands over the tensor's column-major storage read as row-major: read back
        # in column-major order, kh[row, i, j] = ∂J_i/∂q_j[row].)
        pin.computeJointKinematicHessians(model, data, qp)
        jid = model.njoints - 1
        kh = np.array(pin.getJointKinematicHessian(model, data, jid, pin.LOCAL_WORLD_ALIGNED), copy=True)
        kh = np.reshape(kh.flatten(order="C"), (6, n, n), order="F")
        r = om.translation - data.oMi[jid].translation
        w = jp[3:]
        for j in range(n):
            exact = np.zeros((6, n))
            for i in range(n):
                exact[:3, i] = kh[:3, i, j] + np.cross(kh[3:, i, j], r) + np.cross(w[:, i], np.cross(w[:, j], r))
                exact[3:, i] = kh[3:, i, j]
            err["H_pin"] = max(err["H_pin"], rel(hs[j], exact))
        # eq. (15): ½ Σ_j Δq_j H'_j Δq, with Δq = q̇, from the slices of Pinocchio's differences.
        ff = np.zeros(6)
        for j in range(n):
            hj = hs[j].copy()
            hj[:, j] = 0.0
            ff += 0.5 * qd[j] * hj @ qd
        err["ff"] = max(err["ff"], rel(o["ff"], ff))
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        err["M"] = max(err["M"], rel(np.reshape(o["M"], (n, n)), M))
        err["rnea"] = max(err["rnea"], rel(o["rnea"], pin.rnea(model, data, qp, qd, qdd)))
        err["gravity"] = max(err["gravity"], rel(o["gravity"], pin.computeGeneralizedGravity(model, data, qp)))
        err["aba"] = max(err["aba"], rel(o["aba"], pin.aba(model, data, qp, qd, tau)))
    ERRORS[name] = err
    print(f"\n{name} (n = {n}, tip {tip}): " + ", ".join(f"{k} {v:.1e}" for k, v in err.items()))
    assert err["fk"] <= TOL_KIN, err
    assert err["J"] <= TOL_KIN, err
    assert err["H_fd"] <= TOL_FD, err
    assert err["H_pin"] <= TOL_KIN, err
    assert err["ff"] <= 1e-13, err
    for k in ("M", "rnea", "gravity", "aba"):
        assert err[k] <= TOL_DYN, (k, err)


def test_probe_rejects_a_missing_tip(probe):
    urdf = ROBOTS_DIR / "panda_description/urdf/panda.urdf"
    res = subprocess.run([str(probe), str(urdf), "no_such_link"], input="", capture_output=True, text=True)
    assert res.returncode == 1
    assert "no_such_link" in res.stderr and str(urdf) in res.stderr
