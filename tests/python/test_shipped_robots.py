"""The robot pairs that `make fmus` ships (issue 10): PandaAllocator/PandaArm (pose task, tip
panda_hand_tcp) and UR5Allocator/UR5Arm (position task, tip tool0), built from our own URDFs
(packaging/robots/panda.urdf and ur5.urdf, which cite their sources), loaded from target/fmu as
a user gets them, with their default parameters.

* fmpy's validate_fmu finds no problem in any of the four.
* The arm follows Pinocchio's ABA integrated by SciPy over 1 s to 1e-6 rad (robotloop).
* From an exactly singular configuration (a stretched elbow with aligned wrist axes), with the
  target along the lost direction, the pseudo-inverse is stuck and the EKF gets out and reaches.
* Random reachable targets (the forward kinematics, by Pinocchio, of configurations drawn in the
  middle 80 % of the joint limits) are reached through an fmpy Gauss–Seidel loop within 10 s to
  1e-4 m and 1e-3 rad, from rest at the limits' midpoints, with gravity on the arm and
  compensated; no joint ever leaves its limits, and every |dq_i| ≤ qd_sat_i Ts.
* A start at an exactly singular configuration (σ_min(J) < 1e-12, checked by Pinocchio) with the
  target along the lost direction: the pseudo-inverse stays where it is, the paper's EKF of
  order 2 gets out and reaches the target (§III-C of the paper: the second-order model M = [J H]).
"""

import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

import cosim
from robotloop import (SHIPPED, check_arm_against_aba, errors, model_of, run_shipped, shipped_pair,
                       singular_start, singular_target, task_pose)

pin = pytest.importorskip("pinocchio")

ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = cosim.fmu_path(cosim.ARM).parent

TARGETS = 5
HORIZON = 10.0
TOL_P = 1e-4
TOL_O = 1e-3


def pair(name):
    paths = shipped_pair(FMU_DIR, name)
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        pytest.fail(f"FMUs missing: {missing}; run `make fmus`", pytrace=False)
    return paths


def test_the_list_is_the_make_files():
    out = subprocess.run(["make", "--no-print-directory", "-s", "print-shipped-robots"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.split()
    assert sorted(out) == sorted(f"{n}:{u.relative_to(ROOT)}:{t}:{k}" for n, (u, t, k) in SHIPPED.items())


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_pair_validates(name):
    for p in pair(name):
        problems = validate_fmu(str(p))
        print(f"{p.name}: validate_fmu {len(problems)} problems")
        assert problems == [], problems


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_arm_follows_pinocchios_aba(name):
    urdf, tip, _ = SHIPPED[name]
    check_arm_against_aba(pair(name)[1], urdf, tip)


def converged_at(ys, target, task, h):
    """The first time from which the errors stay below the tolerances to the end, or None."""
    ok = [p < TOL_P and o < TOL_O for p, o in (errors(y, target, task) for y in ys)]
    if not ok[-1]:
        return None
    k = len(ok) - 1
    while k > 0 and ok[k - 1]:
        k -= 1
    return k * h


def reach(name, target, arm_params=None, method=None, w_saturation=None):
    return run_shipped(pair(name), name, target, HORIZON, arm_params=arm_params, method=method,
                       w_saturation=w_saturation)


def targets(name):
    urdf, tip, task = SHIPPED[name]
    model, data, fid = model_of(name)
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    return [task_pose(pin, model, data, fid, rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)), task)
            for _ in range(TARGETS)]


@pytest.mark.parametrize("name,k", [(n, k) for n in SHIPPED for k in range(1, TARGETS + 1)],
                         ids=[f"{n}-{k}" for n in SHIPPED for k in range(1, TARGETS + 1)])
def test_a_random_reachable_target_is_reached(name, k):
    _, _, task = SHIPPED[name]
    target = targets(name)[k - 1]
    qs, ys, step_ratio, inside = reach(name, target)
    p0, o0 = errors(ys[0], target, task)
    p, o = errors(ys[-1], target, task)
    t = converged_at(ys, target, task, 1e-3)
    print(f"{name} target {k}: {p0:.3f} m {o0:.3f} rad at the start, {p:.2e} m {o:.2e} rad at "
          f"{HORIZON:g} s, reached at {'never' if t is None else f'{t:.3f}'} s; "
          f"max |dq|/(qd_sat Ts) {step_ratio:.6f}; "
          f"closest to a limit {inside:.4f} rad")
    assert inside >= 0.0, "a joint left its limits"
    assert step_ratio <= 1.0 + 1e-12
    assert p < TOL_P and o < TOL_O and t is not None


@pytest.mark.parametrize("name", SHIPPED)
def test_a_singular_start_leaves_the_pseudo_inverse_stuck_and_the_ekf_gets_out(name):
    """The paper's claim on a real arm: from an exactly singular configuration, with the target
    along the lost direction, the pseudo-inverse does not move and the EKF gets out and reaches.

    With `w_saturation = norm`, which keeps the direction of the error (the UR5's position task's
    default, docs/paper-notes.md §17): the Panda's pose task's default clamps each component, which
    turns the error out of the lost direction by itself, so the pseudo-inverse is no longer stuck
    (it moves at once; the next test is the same start with the defaults)."""
    _, _, task = SHIPPED[name]
    q, u, smin = singular_start(name)
    assert smin < 1e-12, "the start is singular"
    target = singular_target(name, q, u)
    start = {f"q0[{i + 1}]": float(v) for i, v in enumerate(q)}
    res = {}
    for method in ("pinv", "ekf2"):
        qs, ys, step_ratio, inside = reach(name, target, arm_params=start, method=method,
                                           w_saturation="norm")
        p0, o0 = errors(ys[0], target, task)
        p, o = errors(ys[-1], target, task)
        t = converged_at(ys, target, task, 1e-3)
        moved = float(np.abs(qs - q).max())
        res[method] = (p0, p, o, t, moved)
        print(f"{name} from the singular start (σ_min {smin:.1e}), {method}: {p0:.3f} m {o0:.3f} rad "
              f"at the start, {p:.2e} m {o:.2e} rad at {HORIZON:g} s, reached at "
              f"{'never' if t is None else f'{t:.3f}'} s; the joints moved up to {moved:.2e} rad; "
              f"closest to a limit {inside:.4f} rad")
        assert inside >= 0.0 and step_ratio <= 1.0 + 1e-12
    p0, p, _, _, moved = res["pinv"]
    assert p > 0.99 * p0 and moved < 1e-9, "the pseudo-inverse is stuck at the singularity"
    _, p, o, t, _ = res["ekf2"]
    assert p < TOL_P and o < TOL_O and t is not None, "the EKF leaves the singularity and reaches"


@pytest.mark.parametrize("name", SHIPPED)
def test_a_singular_start_is_left_with_every_default(name):
    """The same start and target with nothing set: the robot defaults of docs/paper-notes.md §15
    and §17 (w clamped per component for the Panda's pose task, by its norm for the UR5's
    position task). The EKF leaves the singularity and reaches, every joint
    inside its limits (with the planar tuning the Panda's stopped at the elbow's near limit,
    0.11 m short, §12)."""
    _, _, task = SHIPPED[name]
    q, u, smin = singular_start(name)
    assert smin < 1e-12, "the start is singular"
    target = singular_target(name, q, u)
    start = {f"q0[{i + 1}]": float(v) for i, v in enumerate(q)}
    qs, ys, step_ratio, inside = reach(name, target, arm_params=start)
    p, o = errors(ys[-1], target, task)
    t = converged_at(ys, target, task, 1e-3)
    print(f"{name} from the singular start, defaults: {p:.2e} m {o:.2e} rad at {HORIZON:g} s, "
          f"reached at {'never' if t is None else f'{t:.3f}'} s; closest to a limit {inside:.4f} rad")
    assert inside >= 0.0 and step_ratio <= 1.0 + 1e-12
    assert p < TOL_P and o < TOL_O and t is not None, "the EKF leaves the singularity and reaches"


def test_the_demo_draws_the_panda_out_of_its_singularity(tmp_path):
    """robot_figure.py (run by `make demo`) writes its figure and the figures behind it: the EKF
    reaches, the pseudo-inverse stays at its start's error."""
    import robot_figure

    assert robot_figure.main(["--fmu-dir", str(FMU_DIR), "--out", str(tmp_path)]) == 0
    png = tmp_path / "fig8_panda_singular.png"
    assert png.stat().st_size > 20_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = (tmp_path / "fig8_panda_singular.txt").read_text().splitlines()
    final = {line.split(":")[0]: float(line.split(", ")[1].split()[0]) for line in lines[1:]}
    assert set(final) == {m for m, _, _ in robot_figure.METHODS}
    assert final["ekf2"] < 1e-4 and final["ekf1"] < 1e-4 and final["pinv"] > 0.09
