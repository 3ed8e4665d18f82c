"""`make bench-quality` on Dask (issue 12): scripts/bench_quality_dask.py on a real scheduler
and two worker processes (the fixture of test_study_dask.py) makes, from chunks of cases run on
the workers and merged with `bench-quality --from-results`, the table of a plain local run of
the same cases, written between the same markers. An unreachable scheduler is refused before
anything is written."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

# The quality harness on a real Dask cluster: deep (make pytest-deep, in make test-deep).
pytestmark = pytest.mark.deep

pytest.importorskip("distributed")
from test_study_dask import cluster  # noqa: E402,F401  (the fixture)

REPO = Path(__file__).resolve().parents[2]
BINARY = REPO / "target" / "release" / "bench-quality"
SCRIPT = [sys.executable, str(REPO / "scripts" / "bench_quality_dask.py")]
# 9 cases in chunks of 2: five tasks, so both workers get some.
ARGS = ["--cases", "9", "--horizon", "1.5", "--methods", "ekf2,pinv,dls"]
MARKED = "before\n<!-- bench-quality:begin -->\nold\n<!-- bench-quality:end -->\nafter\n"


def env():
    return {k: v for k, v in os.environ.items() if k not in ("BENCH_SCHEDULER", "STUDY_SCHEDULER")}


def block(path: Path) -> list[str]:
    """The table lines between the markers (the header line above them carries the timing)."""
    text = path.read_text()
    assert text.startswith("before\n<!-- bench-quality:begin -->\n") and text.endswith(
        "<!-- bench-quality:end -->\nafter\n"), text
    inner = text.split("<!-- bench-quality:begin -->\n")[1].split("<!-- bench-quality:end -->")[0]
    lines = inner.splitlines()
    assert lines[0].startswith("9 cases per method (seed 1, horizon 1.5 s"), lines[0]
    return lines[1:]


@pytest.fixture(autouse=True)
def built():
    if not BINARY.is_file():
        pytest.fail(f"{BINARY} missing: `make pytest` builds it (study-bin)")


def test_cluster_table_equals_local(cluster, tmp_path):  # noqa: F811
    local, remote = tmp_path / "local.md", tmp_path / "remote.md"
    local.write_text(MARKED)
    remote.write_text(MARKED)
    subprocess.run([str(BINARY), *ARGS, "--markdown", str(local)], check=True,
                   capture_output=True, timeout=120)
    p = subprocess.run(SCRIPT + ARGS + ["--chunk", "2", "--markdown", str(remote)],
                       env={**env(), "BENCH_SCHEDULER": cluster.address},
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr
    assert "5 chunks" in p.stderr and "9/9 cases" in p.stderr, p.stderr
    table = block(local)
    assert len(table) == 2 + 1 + 3 and table[3].startswith("| ekf2 |"), table
    assert block(remote) == table
    counts = {}
    for t in cluster.client.get_task_stream():
        if str(t["key"]).startswith("bench-quality-"):
            counts[t["worker"]] = counts.get(t["worker"], 0) + 1
    assert sum(counts.values()) == 5 and len(counts) == 2, counts


def test_unreachable_scheduler_is_refused_up_front(tmp_path):
    md = tmp_path / "t.md"
    md.write_text(MARKED)
    p = subprocess.run(SCRIPT + ARGS + ["--markdown", str(md)],
                       env={**env(), "STUDY_SCHEDULER": "tcp://127.0.0.1:1"},
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "unreachable" in p.stderr, p.stderr
    assert md.read_text() == MARKED
