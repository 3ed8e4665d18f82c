"""The shell snippets of README.md and docs/*.md, as their readers see them.

A snippet is a fenced block whose info string is `sh`. The HTML comment on the line before a
fence (blank lines between are allowed) marks it:

    <!-- snippet: skip, <why> -->    the test does not run it (long, or writes outside the tree)
    <!-- snippet: output -->          (on a `text` block) the exact stdout of the sh snippet above
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

FENCE = re.compile(r"^```(\S*)\s*$")
MARK = re.compile(r"^<!--\s*snippet:\s*(.*?)\s*-->\s*$")


@dataclass
class Snippet:
    line: int  # 1-based line of the opening fence
    code: str
    skip: str | None = None  # the reason, when marked skip
    expected: str | None = None  # its stdout, when a marked text block follows
    where: str = ""  # the file, as README.md or docs/fmus.md


def parse(path: Path) -> list[Snippet]:
    lines = path.read_text(encoding="utf-8").splitlines()
    where = f"{path.parent.name}/{path.name}" if path.parent.name == "docs" else path.name
    snippets: list[Snippet] = []
    mark = None
    i = 0
    while i < len(lines):
        m = MARK.match(lines[i])
        if m:
            mark = m.group(1)
            i += 1
            continue
        f = FENCE.match(lines[i])
        if f and f.group(1):
            j = i + 1
            while j < len(lines) and lines[j].rstrip() != "```":
                j += 1
            body = "\n".join(lines[i + 1 : j]) + "\n"
            if f.group(1) == "sh":
                s = Snippet(line=i + 1, code=body, where=where)
                if mark is not None:
                    if not mark.startswith("skip"):
                        raise ValueError(f"{path.name}:{i}: unknown snippet mark {mark!r}")
                    s.skip = mark[len("skip"):].lstrip(" ,:—-") or None
                    if not s.skip:
                        raise ValueError(f"{path.name}:{i}: a skipped snippet says why")
                snippets.append(s)
            elif mark == "output":
                if not snippets or snippets[-1].expected is not None:
                    raise ValueError(f"{path.name}:{i}: an output block follows no sh snippet")
                snippets[-1].expected = body
            elif mark is not None:
                raise ValueError(f"{path.name}:{i}: mark {mark!r} on a {f.group(1)} block")
            mark = None
            i = j + 1
            continue
        if lines[i].strip():
            mark = None
        i += 1
    return snippets
