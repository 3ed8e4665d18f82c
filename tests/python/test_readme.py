"""Every shell snippet of README.md and docs/*.md works when pasted into a shell at the
repository's root (after `make demo` or `make test` built the venv and the library), and prints
what the text says it prints. The venv is not activated: a snippet that needs it names
.venv/bin/python."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from readme_snippets import parse

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = [README] + sorted((ROOT / "docs").glob("*.md"))
SNIPPETS = [s for doc in DOCS for s in parse(doc)]


def user_env() -> dict:
    """The environment of a user's shell: no venv on PATH, no make of ours around."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES")}
    venv_bin = str(ROOT / ".venv" / "bin")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if p and Path(p).resolve() != Path(venv_bin).resolve())
    return env


def test_readme_has_snippets_to_run():
    own = parse(README)
    assert any(s.skip is None for s in own), "README.md has no runnable sh snippet"
    assert any(s.expected is not None for s in own), "README.md shows no expected output"


@pytest.mark.parametrize("snippet", SNIPPETS, ids=[f"{s.where}:{s.line}" for s in SNIPPETS])
def test_snippet(snippet):
    if snippet.skip:
        pytest.skip(snippet.skip)
    r = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", snippet.code], cwd=ROOT,
                       env=user_env(), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, (
        f"{snippet.where}:{snippet.line} failed ({r.returncode}):\n{snippet.code}\n"
        f"--- stdout\n{r.stdout[-3000:]}\n--- stderr\n{r.stderr[-3000:]}")
    if snippet.expected is not None:
        assert r.stdout == snippet.expected, (
            f"{snippet.where}:{snippet.line} printed\n{r.stdout}\ninstead of\n{snippet.expected}")


def test_marks_are_read(tmp_path):
    md = tmp_path / "x.md"
    md.write_text("<!-- snippet: skip, takes an hour -->\n\n```sh\nmake slow\n```\n"
                  "```sh\necho hi\n```\n<!-- snippet: output -->\n```text\nhi\n```\n"
                  "<!-- snippet: skip -->\nsome prose\n```sh\ntrue\n```\n")
    a, b, c = parse(md)
    assert (a.skip, a.code, a.expected) == ("takes an hour", "make slow\n", None)
    assert (b.skip, b.code, b.expected) == (None, "echo hi\n", "hi\n")
    assert c.skip is None, "a mark applies to the next fence only if nothing else comes between"
    md.write_text("<!-- snippet: skip -->\n```sh\ntrue\n```\n")
    with pytest.raises(ValueError, match="says why"):
        parse(md)
