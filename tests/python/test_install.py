"""`make install` into a temporary prefix gives a C user what a C library gives: the header, the
library with a versioned soname and its links, a pkg-config file and a CMake package. The C
quickstart builds against it both ways and runs; `make uninstall` then removes exactly what
install put there."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "examples" / "c" / "quickstart.c"
# The CMake user's whole project, as docs/c-api.md shows it.
CMAKELISTS = (ROOT / "docs" / "c-api.md").read_text(encoding="utf-8").split("```cmake\n", 1)[1] \
    .split("```", 1)[0]


def run(cmd, **kw):
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    env.update(kw.pop("env", {}))
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{r.stdout}\n{r.stderr}"
    return r.stdout


def files(prefix: Path) -> set[str]:
    return {str(p.relative_to(prefix)) for p in prefix.rglob("*") if not p.is_dir()}


def make(*args):
    return run(["make", "--no-print-directory", "-C", str(ROOT), *args])


@pytest.fixture(scope="module")
def prefix(tmp_path_factory):
    prefix = tmp_path_factory.mktemp("prefix")
    # Something of another package's in the prefix, which uninstall must leave alone.
    (prefix / "lib" / "pkgconfig").mkdir(parents=True)
    (prefix / "lib" / "pkgconfig" / "other.pc").write_text("Name: other\n")
    before = files(prefix)
    make("install", f"PREFIX={prefix}")
    yield prefix
    make("uninstall", f"PREFIX={prefix}")
    assert files(prefix) == before, "uninstall left or removed files"
    assert not (prefix / "lib" / "cmake" / "ekf_allocator").exists()


def test_installed_files(prefix):
    lib = prefix / "lib"
    for header in ("ekf_allocator.h", "ekf_allocator.hpp"):  # the C API and its C++ wrapper
        assert (prefix / "include" / header).read_text() == \
            (ROOT / "include" / header).read_text(), header
    real = [p for p in lib.glob("libekf_allocator.so.*") if not p.is_symlink()]
    assert len(real) == 1, sorted(p.name for p in lib.iterdir())
    dynamic = run(["readelf", "-d", str(real[0])])
    soname = dynamic.split("Library soname: [", 1)[1].split("]", 1)[0]
    assert soname.startswith("libekf_allocator.so."), soname
    # the usual chain: libekf_allocator.so -> soname -> the versioned file
    assert os.readlink(lib / soname) == real[0].name
    assert os.readlink(lib / "libekf_allocator.so") == soname
    assert (lib / "pkgconfig" / "ekf_allocator.pc").is_file()
    assert (lib / "cmake" / "ekf_allocator" / "ekf_allocatorConfig.cmake").is_file()


def quickstart_output(exe: Path, env=None) -> str:
    out = run([str(exe)], env=env or {})
    assert out.startswith("EKA_OK: tau = ("), out
    return out


def test_quickstart_with_pkg_config(prefix, tmp_path):
    assert shutil.which("pkg-config"), "pkg-config is missing (make pytest installs it)"
    env = {"PKG_CONFIG_PATH": str(prefix / "lib" / "pkgconfig")}
    flags = run(["pkg-config", "--cflags", "--libs", "ekf_allocator"], env=env).split()
    exe = tmp_path / "quickstart"
    run(["cc", "-std=c99", "-Wall", "-Werror", str(QUICKSTART), *flags, "-o", str(exe)])
    # a prefix outside the loader's directories: LD_LIBRARY_PATH, as its user would set it
    quickstart_output(exe, env={"LD_LIBRARY_PATH": str(prefix / "lib")})


def test_quickstart_with_cmake_find_package(prefix, tmp_path):
    cmake = Path(sys.executable).parent / "cmake"  # requirements.txt pins cmake into the venv
    assert cmake.is_file(), f"{cmake} missing: make venv"
    src, build = tmp_path / "src", tmp_path / "build"
    src.mkdir()
    (src / "CMakeLists.txt").write_text(CMAKELISTS)
    shutil.copy(QUICKSTART, src / "quickstart.c")
    run([str(cmake), "-S", str(src), "-B", str(build), f"-DCMAKE_PREFIX_PATH={prefix}"])
    run([str(cmake), "--build", str(build)])
    # CMake's build tree has the rpath of the imported library: no environment needed
    quickstart_output(build / "quickstart")
