"""The paper's allocator on real robots (issue 10): the m-dimensional EKF of eka-core on
example-robot-data's own URDFs, in the native closed loop of eka-chain (gravity on the arm and
compensated, the arm integrated by RK4 on the ABA), through src/chain/examples/reach.rs.

Per robot: 10 targets, each the forward kinematics of a configuration drawn in the middle 80 % of
the joint limits; every run starts at rest at the limits' midpoints and lasts 10 s. The velocity
loop is τ = M(q)(Δq/Ts − q̇)/T_v + g(q) with T_v = 2 ms, q̇_sat = 0.95 × the URDF velocity limits
(the headroom covers the arm's lag behind the command), joint limits as EKF rows with a margin of
0.01 rad.

Checked on every target: the joints never leave their limits, |Δq_i| ≤ q̇_sat,i Ts, |q̇_i| within
the URDF velocity limit, and over the last second |Δq_i| ≤ 0.25 q̇_sat,i Ts (the arm is at rest,
reached or not: an unbounded barrier direction made the arms held at a limit chatter at the full
rate). Checked on every target but the known ones below: the target is reached
within 10 s to 1e-4 m and 1e-3 rad and stays reached. The known ones (two Panda targets; the UR5's
former one is reached since eq. (22)'s direction takes the barrier gradient) end with two joints
at their limits, a local minimum of the constrained problem on the arm's path: the free arm's own
path leaves the limits by about 0.9 rad on its way (docs/paper-notes.md §11). They are strict
xfails, so a change that makes them pass is reported.
"""

import json
import subprocess
import sysconfig
from pathlib import Path

import pytest

ROBOTS_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"

TARGETS = 10
HEADROOM = 0.95
TOL_P = 1e-4
TOL_O = 1e-3
HORIZON = 10.0

# (name, URDF under ROBOTS_DIR, tip, task, the targets known to end at a joint limit)
CASES = [
    ("panda", "panda_description/urdf/panda.urdf", "panda_hand", "pose", {9, 10}),
    ("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0", "position", set()),
]


_runs = {}


def runs(reach, name, urdf, tip, task):
    if name not in _runs:
        path = ROBOTS_DIR / urdf
        if not path.is_file():
            pytest.skip(f"example-robot-data has no {urdf}")
        out = subprocess.run(
            [str(reach), str(path), tip, task, "--targets", str(TARGETS), "--horizon", str(HORIZON),
             "--tv", "0.002", "--headroom", str(HEADROOM), "--seed", "1"],
            capture_output=True, text=True, check=True).stdout
        _runs[name] = [json.loads(line) for line in out.splitlines()]
        for r in _runs[name]:
            print(f"{name} target {r['k']}: error {r['position_error']:.2e} m "
                  f"{r['orientation_error']:.2e} rad, converged at {r['converged_at']} s, "
                  f"max |qd|/limit {r['max_rate_urdf_ratio']:.3f}, "
                  f"limit distance {r['min_limit_distance']:.4f}")
    return _runs[name]


def params():
    for name, urdf, tip, task, known in CASES:
        for k in range(1, TARGETS + 1):
            marks = [pytest.mark.xfail(strict=True, reason="ends at joint limits (a constrained local minimum)")] \
                if k in known else []
            yield pytest.param(name, urdf, tip, task, k, marks=marks, id=f"{name}-{k}")


@pytest.mark.parametrize("name,urdf,tip,task", [c[:4] for c in CASES], ids=[c[0] for c in CASES])
def test_limits_and_rates_hold_on_every_target(reach, name, urdf, tip, task):
    for r in runs(reach, name, urdf, tip, task):
        assert r["min_limit_distance"] > 0.0, f"target {r['k']}: a joint left its limits"
        assert r["max_step_ratio"] <= 1.0 + 1e-12, f"target {r['k']}: |dq| > qd_sat Ts"
        assert r["max_rate_urdf_ratio"] <= 1.0, f"target {r['k']}: |qd| over the URDF limit"
        # At rest by the end, reached or not: an arm held at a limit does not chatter.
        assert r["tail_step_ratio"] <= 0.25, \
            f"target {r['k']}: |dq| up to {r['tail_step_ratio']:.2f} qd_sat Ts in the last second"


@pytest.mark.parametrize("name,urdf,tip,task,k", list(params()))
def test_reachable_target_is_reached(reach, name, urdf, tip, task, k):
    r = runs(reach, name, urdf, tip, task)[k - 1]
    assert r["position_error"] < TOL_P and r["orientation_error"] < TOL_O, r
    assert r["converged_at"] is not None and r["converged_at"] <= HORIZON, r
