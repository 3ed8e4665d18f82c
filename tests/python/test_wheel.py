"""The Python wheel (`make wheel`, issue 19): installed into a fresh venv whose PATH has no cargo
or rustc, it gives the `eka-fmu` command and the package ekf_allocator, whose robot_fmus makes
example-robot-data's UR10 pair (FMI 2.0 and 3.0) and whose simulate_pair drives each to a
reachable target; the two standards' runs are the same to the bit, and a wrong tip is a
ValueError with eka-fmu's one line."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from robotloop import chain_model, task_pose

# The wheel installed into a fresh venv: deep (make pytest-deep, in make test-deep).
pytestmark = pytest.mark.deep

ROOT = Path(__file__).resolve().parents[2]
ROBOTS_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
UR10 = ROBOTS_DIR / "ur_description/urdf/ur10_robot.urdf"

CHILD = r"""
import json, sys
import numpy as np
import ekf_allocator
urdf, target, out = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3]
runs = {}
for fmi in (2, 3):
    alloc, arm = ekf_allocator.robot_fmus(urdf, "tool0", "position", "UR10", out=f"{out}/fmi{fmi}", fmi=fmi)
    runs[fmi] = ekf_allocator.simulate_pair(alloc, arm, target, stop_time=10.0)
try:
    ekf_allocator.robot_fmus(urdf, "no_such_link", "position", "Bad", out=f"{out}/bad")
    refused = None
except ValueError as e:
    refused = str(e)
r = runs[2]
print(json.dumps({
    "error": float(np.linalg.norm(r["y"][-1] - np.array(target))),
    "rows": len(r["time"]), "end": float(r["time"][-1]),
    "same": all(np.array_equal(runs[2][k].view(np.uint64), runs[3][k].view(np.uint64)) for k in r),
    "refused": refused,
}))
"""


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    wheels = sorted((ROOT / "target" / "wheels").glob("ekf_allocator-*.whl"))
    if len(wheels) != 1:
        pytest.fail(f"expected one wheel in target/wheels, found {wheels}; run `make wheel`",
                    pytrace=False)
    v = tmp_path_factory.mktemp("wheel") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(v)], check=True)
    # Its dependencies at the versions the project pins (requirements.txt as constraints).
    subprocess.run([str(v / "bin" / "python"), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                    "-c", str(ROOT / "requirements.txt"), str(wheels[0])], check=True)
    return v


def test_the_wheel_needs_no_rust_and_simulates_a_ur10(venv, tmp_path):
    pin = pytest.importorskip("pinocchio")
    path = f"{venv / 'bin'}:/usr/bin:/bin"
    assert shutil.which("cargo", path=path) is None and shutil.which("rustc", path=path) is None
    env = {"PATH": path, "HOME": str(tmp_path), "LANG": "C.UTF-8"}
    platforms = subprocess.run(["eka-fmu", "platforms"], env=env, capture_output=True, text=True, check=True)
    ours = subprocess.run([str(ROOT / "target/release/eka-fmu"), "platforms"], capture_output=True, text=True,
                          check=True)
    assert platforms.stdout == ours.stdout and platforms.stdout.split(), platforms.stdout
    model, fid = chain_model(pin, UR10, "tool0")
    data = model.createData()
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q_star = (lo + hi) / 2 + 0.25 * (hi - lo) * 0.5
    target = task_pose(pin, model, data, fid, q_star, "position")
    r = subprocess.run([str(venv / "bin" / "python"), "-c", CHILD, str(UR10), json.dumps(target), str(tmp_path)],
                       env=env, capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.splitlines()[-1])
    print(got)
    assert got["error"] < 1e-4, got
    assert got["rows"] == 10001 and abs(got["end"] - 10.0) < 1e-9
    assert got["same"], "FMI 3.0 and FMI 2.0 runs differ"
    assert got["refused"] and "no_such_link" in got["refused"] and "\n" not in got["refused"]
