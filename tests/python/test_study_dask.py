"""The study on a real Dask cluster (issue 12): a `dask scheduler` and two `dask worker`
processes on 127.0.0.1, started here as subprocesses on free ports, and the study pointed at
them through STUDY_SCHEDULER. It must give a local run's result bit for bit, spread its tasks
over both workers (counted from the scheduler's task stream), and complete with the same result
when one worker is killed mid-study."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

# A real Dask scheduler and worker processes: deep (make pytest-deep, in make test-deep).
pytestmark = pytest.mark.deep

distributed = pytest.importorskip("distributed")

REPO = Path(__file__).resolve().parents[2]
STUDY = [sys.executable, str(REPO / "scripts" / "study.py")]
DASK = str(Path(sys.executable).parent / "dask")
# A small study: 3 methods x 2 levels x 4 cases, one case per task so both workers get some.
ARGS = ["--cases", "4", "--methods", "ekf2,pinv,dls", "--levels", "delay=0,2", "--horizon", "2",
        "--batch", "1", "--no-figures"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


class Cluster:
    def __init__(self, tmp: Path):
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.procs = []
        self.workers = {}
        log = open(tmp / "dask.log", "w")
        # Dask's scratch space in tmp: its default (TMPDIR/dask-scratch-space) outlives the run.
        env = {**os.environ, "DASK_TEMPORARY_DIRECTORY": str(tmp / "dask-scratch")}
        common = dict(stdout=log, stderr=subprocess.STDOUT, cwd=tmp, env=env)
        self.procs.append(subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", self.address.rsplit(":", 1)[1],
             "--no-dashboard"], **common))
        for name in ("worker-a", "worker-b"):
            p = subprocess.Popen(
                [DASK, "worker", self.address, "--name", name, "--host", "127.0.0.1",
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--death-timeout", "30",
                 "--local-directory", str(tmp / name)],
                **common)
            self.procs.append(p)
            self.workers[name] = p
        self.client = None
        try:
            self.client = distributed.Client(self.address, timeout="30s")
            self.client.wait_for_workers(2, timeout=60)
            self.client.get_task_stream()  # installs the scheduler's task-stream plugin
        except BaseException:
            self.close()
            raise

    def tasks_by_worker(self) -> dict:
        """Finished study tasks per worker address, from the scheduler's task stream."""
        counts = {}
        for t in self.client.get_task_stream():
            if str(t["key"]).startswith("study-case-"):
                counts[t["worker"]] = counts.get(t["worker"], 0) + 1
        return counts

    def close(self):
        try:
            if self.client is not None:
                self.client.close(timeout=10)
        finally:
            stop(self.procs)


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


def study(out: Path, scheduler: str | None):
    env = {k: v for k, v in os.environ.items() if k not in ("STUDY_SCHEDULER", "STUDY_CASES")}
    if scheduler:
        env["STUDY_SCHEDULER"] = scheduler
    return subprocess.Popen(STUDY + ARGS + ["--out", str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(p, timeout=180):
    out, err = p.communicate(timeout=timeout)
    assert p.returncode == 0, err
    return err


def result(out: Path):
    rows = (out / "cases.csv").read_text().splitlines()
    return rows[0], sorted(rows[1:]), (out / "summary.md").read_text()


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "study"
    p = study(out, None)
    try:
        finish(p)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    return result(out)


def test_cluster_run_equals_local_and_uses_both_workers(cluster, tmp_path, local):
    out = tmp_path / "remote"
    p = study(out, cluster.address)
    try:
        err = finish(p)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    assert "24/24 cases" in err
    header, rows, summary = result(out)
    assert len(rows) == 24
    assert (header, rows, summary) == local
    counts = cluster.tasks_by_worker()
    assert sum(counts.values()) == 24 and len(counts) == 2, counts


def test_a_worker_killed_mid_study_loses_no_case(cluster, tmp_path, local):
    out = tmp_path / "killed"
    p = study(out, cluster.address)
    try:
        csv = out / "cases.csv"
        deadline = time.monotonic() + 120
        # Kill worker-a once the first case is written: the study is under way.
        while time.monotonic() < deadline and p.poll() is None:
            if csv.exists() and len(csv.read_text().splitlines()) >= 2:
                break
            time.sleep(0.02)
        assert p.poll() is None, "the study ended before a worker could be killed"
        done_at_kill = len(csv.read_text().splitlines()) - 1
        cluster.workers["worker-a"].send_signal(signal.SIGKILL)
        cluster.workers["worker-a"].wait(timeout=10)
        finish(p)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    assert done_at_kill < 24
    assert result(out) == local
