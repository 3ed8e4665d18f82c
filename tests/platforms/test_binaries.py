"""What every shipped binary needs from the machine that loads it (`make check-binaries`).

Every `binaries/<platform>/*` member of every FMU in $FMU_DIR (default target/fmu: FMI 2.0, the
platforms of $PLATFORMS) and in $FMU3_DIR (default target/fmu3: FMI 3.0, the platform tuples of
$PLATFORMS3, aarch64-linux among them):

- a Linux `.so` (x86-64 or aarch64) may need no `GLIBC_` symbol version newer than 2.17
  (manylinux2014, so that it loads on RHEL 7/8, Debian 11, Ubuntu 20.04), and only the libraries
  that policy allows;
- a win64 `.dll` may import only Windows system DLLs (static linking: no libgcc_s_seh-1.dll,
  libwinpthread-1.dll or libstdc++-6.dll to ship beside it).

The checker is shown to fail on a library from a plain `cargo build --release` (built against
the build machine's glibc) and on a DLL linked dynamically to mingw's libwinpthread.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = Path(os.environ.get("FMU_DIR", REPO_ROOT / "target" / "fmu"))
FMU3_DIR = Path(os.environ.get("FMU3_DIR", REPO_ROOT / "target" / "fmu3"))
PLATFORMS = os.environ.get("PLATFORMS", "linux64 win64").split()
PLATFORMS3 = os.environ.get("PLATFORMS3", "linux64 win64 aarch64-linux").split()
# The FMI 3.0 platform tuple of each platform.
TUPLES = {"linux64": "x86_64-linux", "win64": "x86_64-windows", "darwin64": "x86_64-darwin",
          "aarch64-linux": "aarch64-linux"}
EXTENSIONS = {"linux64": ".so", "win64": ".dll", "darwin64": ".dylib", "aarch64-linux": ".so",
              "x86_64-linux": ".so", "x86_64-windows": ".dll", "x86_64-darwin": ".dylib"}
OBJDUMP = os.environ.get("OBJDUMP", "objdump")
# binutils for aarch64 (gcc-aarch64-linux-gnu brings them; make test-aarch64 installs it).
OBJDUMP_AARCH64 = os.environ.get("OBJDUMP_AARCH64", "aarch64-linux-gnu-objdump")
OBJDUMP_PE = os.environ.get("OBJDUMP_PE", "x86_64-w64-mingw32-objdump")
MINGW_CC = os.environ.get("MINGW_CC", "x86_64-w64-mingw32-gcc")
PLAIN_CARGO_LIB = REPO_ROOT / "target" / "release" / "libekf_allocator.so"

GLIBC_MAX = (2, 17)
# PEP 599 (manylinux2014), the libraries a binary may take from the system, less X11's.
LINUX_LIBS = {
    "libgcc_s.so.1", "libstdc++.so.6", "libm.so.6", "libdl.so.2", "librt.so.1", "libc.so.6",
    "libnsl.so.1", "libutil.so.1", "libpthread.so.0", "libresolv.so.2", "ld-linux-x86-64.so.2",
    "ld-linux-aarch64.so.1",
}
# Part of every Windows (10 and later) installation; api-ms-win-* are API sets that resolve to
# them.
WINDOWS_DLLS = {
    "kernel32.dll", "ntdll.dll", "msvcrt.dll", "ucrtbase.dll", "advapi32.dll", "bcrypt.dll",
    "bcryptprimitives.dll", "userenv.dll", "ws2_32.dll", "user32.dll", "ole32.dll",
    "shell32.dll", "secur32.dll", "crypt32.dll",
}


def objdump(tool: str, flag: str, path: Path) -> str:
    exe = shutil.which(tool)
    assert exe, f"{tool} is not installed (make fmus installs it with the win64 platform)"
    return subprocess.run([exe, flag, str(path)], check=True, capture_output=True, text=True).stdout


def problems(path: Path, tool: str = OBJDUMP) -> tuple[list[str], str]:
    """(what is wrong with the binary at `path`, a one-line account of what it needs); `tool`
    the objdump of its processor."""
    if path.suffix == ".so":
        versions = sorted(
            {tuple(map(int, v.split("."))) for v in
             re.findall(r"\bGLIBC_(\d+(?:\.\d+)+)", objdump(tool, "-T", path))}
        )
        needed = re.findall(r"^\s*NEEDED\s+(\S+)", objdump(tool, "-p", path), re.M)
        bad = [f"needs GLIBC_{'.'.join(map(str, v))}" for v in versions if v > GLIBC_MAX]
        bad += [f"needs {lib}, outside manylinux2014" for lib in needed if lib not in LINUX_LIBS]
        newest = ".".join(map(str, versions[-1])) if versions else "none"
        return bad, f"newest GLIBC_{newest}; needs {', '.join(needed)}"
    if path.suffix == ".dll":
        dlls = re.findall(r"DLL Name:\s*(\S+)", objdump(OBJDUMP_PE, "-p", path))
        bad = [
            f"imports {d}, not a Windows system DLL"
            for d in dlls
            if d.lower() not in WINDOWS_DLLS and not d.lower().startswith("api-ms-win-")
        ]
        return bad, f"imports {', '.join(dlls)}"
    return [f"unknown kind of binary {path.name}"], ""


def shipped() -> list[tuple[Path, str]]:
    """(fmu, member) for every binary in every FMU of FMU_DIR and FMU3_DIR."""
    return [
        (fmu, name)
        for d in (FMU_DIR, FMU3_DIR)
        for fmu in sorted(d.glob("*.fmu"))
        for name in zipfile.ZipFile(fmu).namelist()
        if name.startswith("binaries/") and not name.endswith("/")
    ]


def test_there_are_fmus():
    assert shipped(), f"no FMU in {FMU_DIR}: run `make fmus`"
    assert list(FMU3_DIR.glob("*.fmu")), f"no FMU in {FMU3_DIR}: run `make fmus`"


@pytest.mark.parametrize("fmu", [p.relative_to(p.parents[1]) for d in (FMU_DIR, FMU3_DIR)
                                 for p in sorted(d.glob("*.fmu"))], ids=str)
def test_every_platform_is_shipped(fmu):
    """binaries/<platform>/<modelIdentifier>.<ext> for each platform of PLATFORMS (FMI 2.0) or
    each tuple of PLATFORMS3 (FMI 3.0), nothing else (in particular not the test-only
    bcryptprimitives shim)."""
    path = (FMU_DIR if fmu.parts[0] == FMU_DIR.name else FMU3_DIR) / fmu.name
    members = {n for n in zipfile.ZipFile(path).namelist() if n.startswith("binaries/")}
    stem = path.name.removesuffix(".fmu")
    folders = PLATFORMS if path.parent == FMU_DIR else [TUPLES[p] for p in PLATFORMS3]
    assert members == {f"binaries/{p}/{stem}{EXTENSIONS[p]}" for p in folders}


@pytest.mark.parametrize("fmu,member", shipped(),
                         ids=[f"{f.parent.name}/{f.name}:{m}" for f, m in shipped()])
def test_shipped_binary_needs_only_the_baseline(fmu, member, tmp_path):
    path = tmp_path / Path(member).name
    path.write_bytes(zipfile.ZipFile(fmu).read(member))
    tool = OBJDUMP_AARCH64 if member.startswith("binaries/aarch64-") else OBJDUMP
    bad, needs = problems(path, tool)
    print(f"{fmu.parent.name}/{fmu.name}:{member}: {needs}")
    assert not bad, f"{fmu.name}:{member}: {'; '.join(bad)}"


def test_checker_rejects_a_plain_cargo_build():
    """The host build links against the build machine's glibc (2.36 on Debian 12)."""
    assert PLAIN_CARGO_LIB.is_file(), "make fmus builds it (the `lib` target)"
    bad, needs = problems(PLAIN_CARGO_LIB)
    print(f"{PLAIN_CARGO_LIB.name}: {needs}")
    assert any(b.startswith("needs GLIBC_2.") for b in bad)


@pytest.mark.skipif("win64" not in PLATFORMS, reason="win64 is not in PLATFORMS")
def test_checker_rejects_a_dll_linked_to_mingw_runtime(tmp_path):
    src = tmp_path / "uses_pthread.c"
    src.write_text("#include <pthread.h>\n"
                   "__declspec(dllexport) unsigned long f(void) { return (unsigned long)pthread_self(); }\n")
    dll = tmp_path / "uses_pthread.dll"
    subprocess.run([MINGW_CC, "-shared", "-o", str(dll), str(src), "-lwinpthread"], check=True)
    bad, needs = problems(dll)
    print(f"{dll.name}: {needs}")
    assert bad == ["imports libwinpthread-1.dll, not a Windows system DLL"]
