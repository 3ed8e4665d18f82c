"""Singular starts on every arm of the test set, with every default (issue 22; paper-notes §12).

Each start is the exactly singular configuration that `eka_chain::targets::singular_start`
reaches from q = 0 ("zero": the stretched arm of most URDFs) or from the limits' midpoints
("mid"), 0.01 inside the limits, and the target is 0.1 along the lost direction, the way nearer
the root (`reach --singular`). The run is the native closed loop of eka-chain (gravity on and
compensated, the arm integrated by RK4 on the ABA), 10 s, with the robot allocators' defaults
(`RobotSettings::defaults`: ekf2, the per-component clamp of w for the pose task and its norm
for the position task (§17), the rule of §15, limit rows).

Checked: Pinocchio finds the start singular too (σ_min of the task rows of the frame Jacobian,
LOCAL_WORLD_ALIGNED); no joint leaves its limits; |Δq_i| ≤ q̇_sat,i Ts; the target is reached to
1e-4 m and 1e-3 rad and stays reached. Seeds from which the descent meets a limit before J loses
rank (the Panda's and the Kinova's from zero) are not singular starts and are not listed; on the
UR arms both seeds reach the same start (the elbow stretched, the wrist aligned), listed once. The
two strict xfails are diagnosed in paper-notes §12.
"""

import json
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest

import robotloop

pin = pytest.importorskip("pinocchio")

ROOT = Path(__file__).resolve().parents[2]
ROBOTS_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
SHIPPED_DIR = ROOT / "packaging" / "robots"
TOL_P = 1e-4
TOL_O = 1e-3

# (name, URDF (under ROBOTS_DIR, or shipped: under packaging/robots), tip, task, seeds): the arms
# of test_chain_pinocchio.py but the PR2's (no target makes sense for its arm from the base), with
# the tasks of paper-notes §11, and Talos's left arm (6 joints: n = m).
ARMS = [
    ("Panda", "shipped:panda.urdf", "panda_hand_tcp", "pose", ["mid"]),
    ("UR5", "shipped:ur5.urdf", "tool0", "position", ["zero"]),
    ("panda", "panda_description/urdf/panda.urdf", "panda_hand", "pose", ["mid"]),
    ("panda-link8", "panda_description/urdf/panda.urdf", "panda_link8", "pose", ["mid"]),
    ("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0", "position", ["zero"]),
    ("ur10", "ur_description/urdf/ur10_robot.urdf", "ee_link", "position", ["zero"]),
    ("ur3", "ur_description/urdf/ur3_robot.urdf", "tool0", "position", ["zero"]),
    ("kinova", "kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", "position", ["mid"]),
    ("xarm7", "xarm_description/urdf/xarm7.urdf", "link7", "pose", ["zero", "mid"]),
    ("tiago", "tiago_description/robots/tiago.urdf", "arm_tool_link", "pose", ["zero", "mid"]),
    ("talos", "talos_data/robots/talos_left_arm.urdf", "arm_left_7_link", "pose", ["zero", "mid"]),
]
KNOWN = {
    ("tiago", "zero"): "stops 1 cm short with a joint at its limit; the baselines reach only by "
                       "crossing one (paper-notes §12)",
    ("talos", "zero"): "the stretched arm at its elbow's limit: no method leaves it (paper-notes §12)",
}


def path_of(urdf):
    return SHIPPED_DIR / urdf.removeprefix("shipped:") if urdf.startswith("shipped:") else ROBOTS_DIR / urdf


def sigma_min(path, tip, rows, q):
    """Pinocchio's σ_min of the task rows of the tip's Jacobian at our joint angles q."""
    model, fid = robotloop.chain_model(pin, path, tip, continuous=True)
    data = model.createData()
    pin.computeJointJacobians(model, data, robotloop.to_pin_q(model, q))
    pin.updateFramePlacements(model, data)
    jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    return np.linalg.svd(jac[:rows], compute_uv=False)[-1]


def cases():
    for name, urdf, tip, task, seeds in ARMS:
        for seed in seeds:
            reason = KNOWN.get((name, seed))
            marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
            yield pytest.param(name, urdf, tip, task, seed, marks=marks, id=f"{name}-{seed}")


@pytest.mark.parametrize("name,urdf,tip,task,seed", list(cases()))
def test_a_singular_start_is_left_with_every_default(reach, name, urdf, tip, task, seed):
    path = path_of(urdf)
    if not path.is_file():
        pytest.skip(f"no {path}")
    out = subprocess.run([str(reach), str(path), tip, task, "--singular", seed],
                         capture_output=True, text=True, check=True).stdout
    r = json.loads(out)
    q0 = np.array(r["q0"])
    smin = sigma_min(path, tip, 3 if task == "position" else 6, q0)
    print(f"{name} from {seed}: σ_min {r['sigma_min']:.1e} (Pinocchio {smin:.1e}) at "
          f"q0 {np.round(q0, 3).tolist()}; {r['position_error']:.2e} m {r['orientation_error']:.2e} rad "
          f"at 10 s, reached at {r['converged_at']} s; closest to a limit {r['min_limit_distance']:.4f}")
    assert r["sigma_min"] < 1e-12 and smin < 1e-12, "the start is singular"
    assert r["min_limit_distance"] > 0.0, "a joint left its limits"
    assert r["max_step_ratio"] <= 1.0 + 1e-12, "|dq| > qd_sat Ts"
    assert r["position_error"] < TOL_P and r["orientation_error"] < TOL_O, "the target is reached"
    assert r["converged_at"] is not None
