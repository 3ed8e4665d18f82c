"""A tiny run of the robot benchmarks (`make bench-robots`, src/tools/src/bin/bench-robots.rs), so
that the harness cannot rot: the KDL peer built as `make bench-robot-quality` builds it (its Debian
packages installed when missing), both robots of example-robot-data, one target each with a short
horizon, a few timed calls. Structure and sanity only, no times: KDL computes our chain (FK, RNEA,
forward dynamics within 1e-9), our C API in the KDL peer's process computes KDL's FK, Jacobian,
RNEA and forward dynamics and our Rust's EKF step, every table (the one through the C API too)
has its rows, and the blocks land between their markers. Pinocchio's C++ peer (about 3 minutes to compile) is left to `make bench-robots`; its
agreement with eka-chain is checked there before anything is timed, and from Python by
test_chain_pinocchio.py.
"""

import re
import subprocess
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BINARY = ROOT / "target" / "release" / "bench-robots"
KDL_PEER = ROOT / "target" / "robot-bench" / "kdl_peer"
ROBOTS_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
ROBOTS = {
    "Panda": (ROBOTS_DIR / "panda_description/urdf/panda.urdf", "panda_hand", "pose"),
    "UR5": (ROBOTS_DIR / "ur_description/urdf/ur5_robot.urdf", "tool0", "position"),
}
MARKED = ("before\n<!-- bench-robots-speed:begin -->\nold\n<!-- bench-robots-speed:end -->\n"
          "<!-- bench-robots-capi:begin -->\nold\n<!-- bench-robots-capi:end -->\n"
          "<!-- bench-robots-quality:begin -->\nold\n<!-- bench-robots-quality:end -->\nafter\n")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    for urdf, _, _ in ROBOTS.values():
        if not urdf.is_file():
            pytest.skip(f"example-robot-data has no {urdf}")
    subprocess.run(["make", "--no-print-directory", str(KDL_PEER.relative_to(ROOT))], cwd=ROOT,
                   check=True)
    # -p eka-tools, as make study-bin and fmus build it: without it cargo selects every default
    # member, whose features build eka-fmi2 and what is above it again.
    subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "eka-tools", "--bin",
                    "bench-robots"], cwd=ROOT, check=True)
    tmp = tmp_path_factory.mktemp("bench-robots")
    md = tmp / "bench.md"
    md.write_text(MARKED)
    # A file without the C-API block's markers (as README.md) gets the other blocks only.
    short = tmp / "short.md"
    short.write_text(MARKED.replace("<!-- bench-robots-capi:begin -->\nold\n<!-- bench-robots-capi:end -->\n", ""))
    args = [str(BINARY), "--kdl-peer", str(KDL_PEER), "--targets", "1", "--horizon", "0.5",
            "--threads", "1", "--calls", "200", "--batches", "3", "--markdown", str(md),
            "--markdown", str(short), "--out", str(tmp)]
    for name, (urdf, tip, task) in ROBOTS.items():
        args += ["--robot", f"{name}={urdf}:{tip}:{task}"]
    p = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "bench-robots-capi" not in short.read_text()
    assert block(short.read_text(), "bench-robots-speed") == block(md.read_text(), "bench-robots-speed")
    return md.read_text(), p.stderr


def block(text, name):
    begin, end = f"<!-- {name}:begin -->\n", f"<!-- {name}:end -->"
    assert text.count(begin) == 1 and text.count(end) == 1, text
    return text.split(begin)[1].split(end)[0]


def test_kdl_computes_our_chain(run):
    text, _ = run
    lines = [l for l in block(text, "bench-robots-speed").splitlines() if "against kdl_peer" in l]
    assert [l.split()[1] for l in lines] == list(ROBOTS), lines
    for line in lines:
        diffs = [float(x) for x in re.findall(r"(\d\.\de[-+]\d+)", line)]
        assert len(diffs) == 4, line
        assert max(diffs) < 1e-9, line


def test_the_speed_table_has_its_rows(run):
    text, _ = run
    rows = [l for l in block(text, "bench-robots-speed").splitlines() if l.startswith("| ")]
    assert rows[0].startswith("| what | eka-chain (Rust) | KDL | Pinocchio C++ |"), rows
    body = rows[1:]
    assert [r.split("|")[1].split()[0] for r in body] == ["RNEA", "ABA", "EKF", "EKF", "EKF", "of"], rows
    for r in body[:2]:
        cells = [c.strip() for c in r.split("|")[2:-1]]
        assert re.fullmatch(r"[\d.]+ (ns|µs)", cells[0]) and re.fullmatch(r"[\d.]+ (ns|µs)", cells[1]), r
        assert cells[2] == "—", r  # no Pinocchio peer in this run


def test_every_method_and_both_kdl_solvers_have_a_quality_row(run):
    text, _ = run
    quality = block(text, "bench-robots-quality")
    tables = quality.split("**")[1:]
    names = [t for t in tables[0::2]]
    assert names == list(ROBOTS), names
    for rows in tables[1::2]:
        body = [l for l in rows.splitlines() if l.startswith("| ")][1:]
        methods = [l.split("|")[1].strip() for l in body]
        assert {"ekf2", "ekf1", "dls", "KDL pinv", "KDL wdls"} <= set(methods), methods
        for l in body:
            assert re.search(r"^\| [^|]+ \| [01]/1 \| [01]/1 \| [01] / [01] \|", l), l
            assert "NaN" not in l and "inf" not in l, l
    assert text.startswith("before\n") and text.endswith("after\n")


def test_our_c_api_computes_kdls_chain_in_its_process(run):
    text, _ = run
    lines = [l for l in block(text, "bench-robots-capi").splitlines() if "our C API in kdl_peer" in l]
    assert len(lines) == 1 and lines[0].startswith("- Panda, "), lines
    diffs = [float(x) for x in re.findall(r"(\d\.\de[-+]?\d+)", lines[0])]
    assert len(diffs) == 6, lines[0]  # FK position, rotation, Jacobian, RNEA, forward dynamics, step
    assert max(diffs) < 1e-9, lines[0]
    assert diffs[-1] == 0.0, lines[0]  # the step: the same code, bit for bit


def test_the_c_api_table_has_its_rows(run):
    text, _ = run
    rows = [l for l in block(text, "bench-robots-capi").splitlines() if l.startswith("| ")]
    assert rows[0].startswith("| what | ours, C API | ours, Rust | C API / Rust | KDL | Pinocchio C++ |"), rows
    body = rows[1:]
    assert [r.split("|")[1].split()[0] for r in body] == ["FK", "Jacobian", "RNEA", "ABA", "EKF"], rows
    time, ratio = r"[\d.]+ (ns|µs)", r"[\d.]+ \([\d.]+–[\d.]+\)"
    for r in body:
        cells = [c.strip() for c in r.split("|")[2:-1]]
        for c in (cells[0], cells[1], cells[3]):
            assert re.fullmatch(time, c), r
        assert re.fullmatch(ratio + r", [+-]\d+ ns", cells[2]) and re.fullmatch(ratio, cells[6]), r
        assert cells[4] == "—" and cells[5] == "—", r  # no Pinocchio peer in this run
