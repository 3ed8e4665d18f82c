"""The Makefile's front door: `make` alone prints the help, the help names every target, and
`make clean` removes what the build made and nothing else."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENV = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}


def make(*args, cwd=ROOT, ok=True):
    r = subprocess.run(["make", "--no-print-directory", *args], cwd=cwd, env=ENV,
                       capture_output=True, text=True)
    if ok:
        assert r.returncode == 0, f"make {' '.join(args)}: {r.stdout}\n{r.stderr}"
        return r.stdout
    return r


def copy_tree(dest: Path) -> set[str]:
    """A copy of the tracked files as they are in the work tree; returns their paths."""
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    for f in tracked:
        if (ROOT / f).is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dest / f)
    return {str(p.relative_to(dest)) for p in dest.rglob("*") if p.is_file()}


def fake_python(path: Path, version=None, prefix=None) -> Path:
    """An interpreter that is this one, but claims another version or base prefix."""
    patch = []
    if version:
        patch.append(f"sys.version_info = {tuple(version) + ('final', 0)!r}")
    if prefix:
        patch.append(f"sys.base_prefix = {prefix!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"""#!/bin/sh
[ "$1" = -c ] || exit 9
exec {sys.executable} -c "import sys; {'; '.join(patch)}
$2"
""")
    path.chmod(0o755)
    return path


def test_old_python_stops_make_at_once(tmp_path):
    py = fake_python(tmp_path / "python3.10", version=(3, 10, 13))
    for goal in ("demo", "test"):
        r = make(goal, f"PYTHON={py}", ok=False)
        assert r.returncode == 2 and r.stdout == "", (r.stdout, r.stderr)
        line = r.stderr.strip()
        assert "\n" not in line, f"more than one line:\n{line}"
        assert "is Python 3.10.13" in line and ">= 3.11" in line and "PYTHON=" in line, line


def test_venv_of_another_python_is_made_again(tmp_path):
    tree = tmp_path / "tree"
    copy_tree(tree)
    (tree / ".venv").mkdir()
    (tree / ".venv" / ".requirements.stamp").touch()
    # requirements.txt older than the stamp: only the interpreter differs
    os.utime(tree / "requirements.txt", (0, 0))
    fake_python(tree / ".venv" / "bin" / "python", prefix="/elsewhere")
    plan = make("-n", "venv", f"PYTHON={sys.executable}", cwd=tree)
    assert "rm -rf .venv" in plan and "-m venv .venv" in plan, plan
    # the same interpreter: nothing to do
    fake_python(tree / ".venv" / "bin" / "python")
    assert "-m venv" not in make("-n", "venv", f"PYTHON={sys.executable}", cwd=tree)


def phony_targets() -> set[str]:
    """Every .PHONY target of the Makefile, from make's own database."""
    db = subprocess.run(["make", "-pRrq", "-f", "Makefile", ":"], cwd=ROOT, env=ENV,
                        capture_output=True, text=True).stdout
    names = set()
    for line in db.splitlines():
        if line.startswith(".PHONY:"):
            names.update(line.split(":", 1)[1].split())
    return names


def test_default_goal_is_the_help():
    assert make() == make("help")


def test_help_lists_every_target():
    text = make("help")
    listed = set(re.findall(r"^  ([a-z][a-z0-9-]*)\s", text, re.M))
    # plumbing that is no user's entry point
    internal = {
        "venv-stale", "pkg-config-tool", "valgrind-installed", "mingw", "importers-apt",
        "importers-src", "lib-linux64", "lib-win64",
    }
    missing = phony_targets() - internal - listed
    assert not missing, f"make help does not mention {sorted(missing)} (mk/help.txt)"
    assert not listed - phony_targets(), f"help lists unknown targets {sorted(listed - phony_targets())}"


def ignored_here() -> list[str]:
    """What `git status --ignored` shows as ignored in this work tree now, as files: a folder
    (shown with its trailing slash) as one file inside it. Inside `make test` that is what the
    build and the runs before this test made."""
    out = subprocess.run(["git", "status", "--ignored", "--porcelain=v1"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    paths = [line[3:] for line in out.splitlines() if line.startswith("!! ")]
    return [p + "made-by-a-run" if p.endswith("/") else p for p in paths]


def test_clean_removes_what_the_build_made(tmp_path):
    # A copy of the tracked files, plus what a build makes, plus whatever git ignores here now.
    clone = tmp_path / "clone"
    kept = copy_tree(clone)
    made = ["target/release/libekf_allocator.so", "target/fmu/EkfAllocator.fmu",
            "out/results.csv", ".venv/bin/python", "tests/python/__pycache__/cosim.pyc",
            "scripts/__pycache__/study.pyc", ".pytest_cache/v/cache/lastfailed",
            "src/generator/python/ekf_allocator/__pycache__/__init__.pyc"] + ignored_here()
    for f in made:
        (clone / f).parent.mkdir(parents=True, exist_ok=True)
        (clone / f).write_text("built\n")
    make("clean", cwd=clone)
    left = {str(p.relative_to(clone)) for p in clone.rglob("*") if p.is_file()}
    assert left == kept, f"make clean left {sorted(left - kept)}, removed {sorted(kept - left)}"
    for d in ("target", "out", ".venv", "tests/python/__pycache__"):
        assert not (clone / d).exists(), f"make clean left the directory {d}"


def test_target_times_gives_each_recipe_its_own_seconds(tmp_path):
    # A stamped `make --trace` log (test-fresh-clone's): each target's time runs from its trace
    # line to the next one, a nested make's targets included, and the last to the end line.
    log = tmp_path / "test.log"
    log.write_text("""\
    0 Makefile:138: target 'lib' does not exist
    0 cargo build --release -p ekf_allocator --lib
   95    Compiling eka-core v0.2.1
  120 make[1]: Makefile:150: update target 'fmus' due to: lib
  150 Makefile:275: target 'pytest' does not exist
  160 make[1]: Makefile:138: target 'lib' does not exist
  161 Makefile:233: update target 'test' due to: lib fmus pytest
  163 (end)
""")
    out = subprocess.run(["scripts/build.sh", "target-times", str(log)], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    rows = [line.split() for line in out.splitlines()]
    assert rows == [["121", "s", "lib"], ["30", "s", "fmus"], ["10", "s", "pytest"],
                    ["2", "s", "test"]], out


def test_every_crate_resolves_the_same_syn():
    """One syn for every build (eka-core's and eka-engine's feature request, docs/architecture.md):
    whichever workspace crate a command selects, cargo resolves syn 2 with the same features, so
    no command builds a syn of its own, and nalgebra and every crate above it again."""
    meta = subprocess.run(["cargo", "metadata", "--no-deps", "--format-version", "1"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout
    names = sorted(p["name"] for p in json.loads(meta)["packages"])
    assert "eka-core" in names and "ekf_allocator" in names, names
    features = {}
    for name in names:
        r = subprocess.run(["cargo", "tree", "-p", name, "-e", "normal,build", "-i", "syn@2",
                            "-f", "{f}", "--depth", "0"], cwd=ROOT, capture_output=True,
                           text=True)
        if r.returncode == 0 and r.stdout.strip():
            features[name] = r.stdout.splitlines()[0].strip()
    assert len(features) >= 10, features
    assert len(set(features.values())) == 1, "\n".join(f"{k}: {v}" for k, v in features.items())
