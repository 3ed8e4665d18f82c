"""The robot API in C against the robot FMUs: the Panda closed loop of examples/robot/panda_loop.c
(eka_robot_allocator_step, then eka_robot_integrate, at Ts) and the shipped pair PandaAllocator
and PandaArm stepped by fmpy the same way (Gauss–Seidel at Ts, `robotloop.close_loop`) give the
same trajectory, bit for bit: the C API and the FMUs are one computation.

The example prints, after every sample, `t q_1..q_n qd_1..qd_n tau_1..tau_n` with "%.17g" (which
round-trips a double exactly)."""

import ctypes
import subprocess

import numpy as np

import cosim
import robotloop

EXAMPLE = cosim.REPO_ROOT / "examples" / "robot" / "panda_loop.c"
LIB_DIR = cosim.REPO_ROOT / "target" / "release"
PANDA = cosim.REPO_ROOT / "packaging" / "robots" / "panda.urdf"
TIP = "panda_hand_tcp"
SECONDS = 1.0


def build_example(tmp_path):
    exe = tmp_path / "panda_loop"
    subprocess.run(["cc", "-std=c99", "-O2", f"-I{cosim.REPO_ROOT / 'include'}", str(EXAMPLE),
                    f"-L{LIB_DIR}", "-lekf_allocator", f"-Wl,-rpath,{LIB_DIR}", "-lm",
                    "-o", str(exe)], check=True)
    return exe


def panda_target():
    """y_ref of the example: the pose at q_goal = mid + a quarter of each half range, computed
    by the library itself (eka_robot_pose), and the midpoints."""
    lib = ctypes.CDLL(str(LIB_DIR / "libekf_allocator.so"))
    robot = ctypes.c_void_p()
    pose_task = 2
    assert lib.eka_robot_from_urdf_file(str(PANDA).encode(), TIP.encode(), pose_task,
                                        ctypes.byref(robot)) == 0
    n = lib.eka_robot_n_joints(robot)
    dbl = ctypes.c_double * n
    lo, hi = dbl(), dbl()
    assert lib.eka_robot_limits(robot, ctypes.c_size_t(n), lo, hi, None) == 0
    mid = [0.5 * (a + b) for a, b in zip(lo, hi)]
    goal = dbl(*[m + 0.125 * (b - a) for m, a, b in zip(mid, lo, hi)])
    y = (ctypes.c_double * 7)()
    lib.eka_robot_pose.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                   ctypes.c_void_p, ctypes.c_size_t]
    assert lib.eka_robot_pose(robot, goal, n, y, 7) == 0
    lib.eka_robot_free(robot)
    return mid, list(y)


def test_the_c_panda_loop_is_the_fmu_pairs_bit_for_bit(tmp_path):
    exe = build_example(tmp_path)
    run = subprocess.run([str(exe), str(PANDA), TIP, str(SECONDS)], capture_output=True,
                         text=True, check=True)
    rows = np.array([[float(x) for x in line.split()] for line in run.stdout.splitlines()])
    n = 7
    assert rows.shape == (round(SECONDS / 1e-3), 1 + 3 * n)
    mid, target = panda_target()
    paths = robotloop.shipped_pair(cosim.fmu_path(cosim.ARM).parent, "Panda")
    qs, ys, _, _ = robotloop.close_loop(paths, target, SECONDS,
                                        arm_params={f"q0[{i + 1}]": v for i, v in enumerate(mid)})
    # close_loop's first row is the start; the example prints after each sample.
    assert qs.shape == (rows.shape[0] + 1, n)
    assert np.array_equal(qs[0], mid)
    same = rows[:, 1:1 + n] == qs[1:]
    assert same.all(), f"first difference at sample {np.argwhere(~same)[0][0]}"
    # The loop moved: the tip ends closer to the target than it started.
    start = np.linalg.norm(ys[0][:3] - np.array(target[:3]))
    end = np.linalg.norm(ys[-1][:3] - np.array(target[:3]))
    assert end < 0.5 * start, (start, end)
