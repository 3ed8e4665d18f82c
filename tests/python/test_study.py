"""The sensitivity study (scripts/study.py, issue 12): the FMU master gives the native runner's
numbers bit for bit, bad input is refused before any work, and a rerun resumes."""

import math
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))
import study_case as sc  # noqa: E402

STUDY = [sys.executable, str(REPO / "scripts" / "study.py")]


def same(a, b) -> bool:
    """Equal bit for bit, NaN equal to NaN."""
    return len(a) == len(b) and all(
        (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
        or (type(x) is type(y) and x == y and (not isinstance(x, float) or math.copysign(1, x) == math.copysign(1, y)))
        for x, y in zip(a, b))


@pytest.fixture(scope="module")
def cases():
    if not sc.BINARY.is_file():
        pytest.fail(f"{sc.BINARY} missing: `make pytest` builds it (study-bin)")
    geo = sc.geometry(6, 1)
    lines = []
    for unc, lev in [("noise", 1e-3), ("noise", 1e-4), ("mismatch", 1e-2), ("delay", 3.0),
                     ("ts", 0.005), ("noise", 0.0)]:
        for m in ("ekf2", "pinv", "dls-adaptive"):
            for i, _start, q0, tgt in (geo[0], geo[5], geo[3]):
                lines.append(sc.case_line(f"{m}:{unc}:{lev!r}:{i}", m, unc, lev, 1, i, q0, tgt))
    return lines


def test_fmu_master_matches_native_bit_for_bit(cases):
    native = sc.run_native(cases, horizon=2.0)
    fmu = sc.run_fmu_batch(cases, horizon=2.0)
    assert [r[0] for r in native] == [r[0] for r in fmu]
    diff = [(n, f) for n, f in zip(native, fmu) if not same(n, f)]
    assert not diff, diff[:3]
    # The uncertainties do change the outcome (the comparison is not of identical runs).
    by = {r[0]: r for r in native}
    assert not same(by["ekf2:noise:0.001:3"], by["ekf2:noise:0.0:3"])
    assert not same(by["ekf2:delay:3.0:3"], by["ekf2:noise:0.0:3"])


PAIR5 = ("PlanarAllocator5", "PlanarArm5")


def test_another_shipped_pair_native_equals_fmu_bit_for_bit():
    """The study's machine is selectable: the 5-link pair, from its FMUs' tables (5 links), gives
    the same numbers through the native runner and through its two FMUs."""
    assert sc.pair_links(PAIR5) == 5
    geo = sc.geometry(6, 1, links=5)
    assert all(len(q0) == 5 for _, _, q0, _ in geo)
    lines = [sc.case_line(f"{m}:{unc}:{lev!r}:{i}", m, unc, lev, 1, i, q0, tgt)
             for unc, lev in [("noise", 1e-4), ("delay", 2.0), ("mismatch", 1e-2)]
             for m in ("ekf2", "dls")
             for i, _start, q0, tgt in (geo[0], geo[3])]
    native = sc.run_native(lines, horizon=2.0)
    fmu = sc.run_fmu_batch(lines, horizon=2.0, pair=PAIR5)
    diff = [(n, f) for n, f in zip(native, fmu) if not same(n, f)]
    assert [r[0] for r in native] == [r[0] for r in fmu] and not diff, diff[:3]
    # and they are not the 3-link arm's numbers
    three = sc.run_native([sc.case_line("k", "ekf2", "noise", 1e-4, 1, 3, geo3[2], geo3[3])
                           for geo3 in [sc.geometry(4, 1)[3]]], horizon=2.0)
    assert not same(three[0][1:], native[2][1:])


def test_a_pair_that_is_no_planar_pair_is_refused():
    with pytest.raises(ValueError, match="does not exist"):
        sc.pair_links(("NoSuchAllocator", "PlanarArm"))
    with pytest.raises(ValueError, match="is not a planar allocator for the 3 links"):
        sc.pair_links(("PlanarAllocator5", "PlanarArm"))


def test_a_robot_pair_is_studied_on_the_robot_its_fmus_carry(tmp_path):
    """STUDY_PAIR=PandaAllocator,PandaArm: the robot read from the FMUs' resources, its cases
    (src/chain/src/study.rs) run natively with the allocator's defaults; the nominal cases reach,
    a 10 % model mismatch does not."""
    import zipfile
    out = tmp_path / "study"
    p = subprocess.run(STUDY + ["--pair", "PandaAllocator,PandaArm", "--cases", "2", "--methods", "ekf2",
                                "--levels", "mismatch=0,0.1", "--horizon", "4", "--workers", "1",
                                "--no-figures", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    d = out / "PandaAllocator-PandaArm"
    with zipfile.ZipFile(sc.cosim.fmu_path("PandaAllocator")) as z:
        assert (d / "robot.urdf").read_bytes() == z.read("resources/robot.urdf")
    summary = (d / "summary.md").read_text()
    assert "the robot pair PandaAllocator / PandaArm (7 joints, pose task" in summary
    # 2 of 2 and 0 of 2, with their 95 % Wilson intervals (test_wilson_interval).
    assert "| ekf2 | 0 | 100 % (34–100) |" in summary and "| ekf2 | 0.1 | 0 % (0–66) |" in summary, summary
    # 0 of 2 is below 0.9 x 2 of 2, and within the noise of two cases (their intervals overlap).
    assert "| ekf2 | 0.1 (n.s.) |" in summary, summary
    rows = (d / "cases.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 2
    # The cases are the Rust generator's, with the task's 7 outputs.
    geo = sc.geometry(2, 1, links=7, robot=f"{d / 'robot.urdf'}:panda_hand_tcp:pose")
    assert [len(g[2]) for g in geo] == [7, 7] and [len(g[3]) for g in geo] == [7, 7]


def test_noise_is_reproducible_and_standard():
    """The noise the FMU master adds is drawn by the Rust (`study-case --noise`, the stream
    eka_core::study::noise_rng that run_case adds): the same for the same case, another for
    another index, standard normals. That the generator is SplitMix64 is checked against its
    reference outputs in src/core/src/rng.rs."""
    z = sc.noise(7, 3, 5000)
    assert z == sc.noise(7, 3, 5000)
    assert z[:100] != sc.noise(7, 4, 100)
    flat = [v for p in z for v in p]
    mean = sum(flat) / len(flat)
    var = sum((v - mean) ** 2 for v in flat) / len(flat)
    assert abs(mean) < 0.05 and abs(var - 1) < 0.05


@pytest.mark.parametrize("args, message", [
    (["--methods", "ekf2,newton"], "unknown method 'newton'"),
    (["--uncertainties", "gravity"], "unknown parameter 'gravity'"),
    (["--levels", "delay=0,4"], "level 4 of delay is outside its range"),
    (["--levels", "noise=-0.1"], "level -0.1 of noise is outside its range"),
    (["--scheduler", "tcp://127.0.0.1:FREE"], "unreachable"),
    (["--pair", "EkfAllocator,PlanarArm5"], "is not a planar allocator for the 5 links"),
    (["--pair", "EkfAllocator"], "give ALLOCATOR,ARM"),
    (["--pair", "PandaAllocator,UR5Arm"], "do not carry the same robot"),
    (["--pair", "PandaAllocator,PandaArm", "--path", "fmu"], "runs natively only"),
])
def test_bad_input_is_refused_before_any_work(tmp_path, args, message):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    args = [a.replace("FREE", str(free)) for a in args]
    out = tmp_path / "study"
    out.mkdir()
    (out / "cases.csv").write_text("keep me\n")
    p = subprocess.run(STUDY + ["--cases", "2", "--out", str(out), *args],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("study: ") and message in lines[0], p.stderr
    assert (out / "cases.csv").read_text() == "keep me\n"
    assert sorted(x.name for x in out.iterdir()) == ["cases.csv"]


def test_rerun_resumes_without_redoing_finished_cases(tmp_path):
    out = tmp_path / "study"
    args = STUDY + ["--cases", "3", "--methods", "ekf2,dls", "--levels", "delay=0,2",
                    "--horizon", "1.5", "--workers", "1", "--no-figures", "--out", str(out)]
    subprocess.run(args, check=True, capture_output=True, timeout=300)
    full = (out / "cases.csv").read_text().splitlines()
    assert len(full) == 1 + 2 * 2 * 3
    summary = (out / "summary.md").read_text()
    # Keep 5 finished cases and a torn sixth line, as a run killed while writing leaves them.
    (out / "cases.csv").write_text("\n".join(full[:6]) + "\n" + full[6][:10])
    p = subprocess.run(args, check=True, capture_output=True, text=True, timeout=300)
    assert "5 already in" in p.stderr and "7 to run" in p.stderr, p.stderr
    again = (out / "cases.csv").read_text().splitlines()
    assert again[:6] == full[:6] and sorted(again) == sorted(full)
    assert (out / "summary.md").read_text() == summary
    # Cases of another build (another runner, robot or FMUs: cases.key) are not reused: they
    # move to cases.csv.stale and every case runs again, to the same numbers here.
    key = (out / "cases.key").read_text()
    assert len(key.strip()) == 64
    (out / "cases.key").write_text("0" * 64 + "\n")
    p = subprocess.run(args, check=True, capture_output=True, text=True, timeout=300)
    assert "written by another build" in p.stderr and "0 already in" in p.stderr, p.stderr
    assert (out / "cases.csv.stale").read_text().splitlines() == again
    assert sorted((out / "cases.csv").read_text().splitlines()) == sorted(full)
    assert (out / "cases.key").read_text() == key
