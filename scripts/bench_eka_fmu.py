"""The cost of a robot's FMUs without a compiler (issue 19), measured, not asserted:

* `eka-fmu robot` writing both FMUs of the shipped Panda (wall time of the whole process, from
  its spawn to its exit, RUNS runs into a fresh directory each);
* fmi2Instantiate of PandaAllocator and PandaArm from their unpacked FMUs, through ctypes, each in
  a fresh process: the first call reads resources/, parses the URDF, builds the tables and
  derives the GUID (cold); a second call in the same process finds the robot built (warm: the
  files are still read and hashed). time.perf_counter_ns around the call alone.

    python scripts/bench_eka_fmu.py [--runs 20] [--markdown docs/benchmarks.md]
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EKA_FMU = ROOT / "target" / "release" / "eka-fmu"
URDF = ROOT / "packaging" / "robots" / "panda.urdf"

CHILD = r"""
import ctypes, json, pathlib, re, sys, time
d = pathlib.Path(sys.argv[1]); ident = sys.argv[2]
guid = re.search(r'guid="([^"]+)"', (d / "modelDescription.xml").read_text()).group(1)
lib = ctypes.CDLL(str(d / "binaries" / "linux64" / f"{ident}.so"))
class Callbacks(ctypes.Structure):
    _fields_ = [("logger", ctypes.c_void_p), ("allocateMemory", ctypes.c_void_p),
                ("freeMemory", ctypes.c_void_p), ("stepFinished", ctypes.c_void_p),
                ("componentEnvironment", ctypes.c_void_p)]
cb = Callbacks()
lib.fmi2Instantiate.restype = ctypes.c_void_p
lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
uri = (d / "resources").resolve().as_uri().encode()
out = []
for _ in range(2):
    t = time.perf_counter_ns()
    c = lib.fmi2Instantiate(b"i", 1, guid.encode(), uri, ctypes.byref(cb), 0, 0)
    out.append((time.perf_counter_ns() - t) / 1e6)
    assert c, "fmi2Instantiate refused"
    lib.fmi2FreeInstance(c)
print(json.dumps(out))
"""


def median_max(xs):
    return statistics.median(xs), max(xs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--markdown", action="append", default=[])
    o = ap.parse_args()
    gen, inst = [], {"PandaAllocator": ([], []), "PandaArm": ([], [])}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(o.runs):
            out = Path(tmp) / str(k)
            t = time.perf_counter_ns()
            subprocess.run([str(EKA_FMU), "robot", "--urdf", str(URDF), "--tip", "panda_hand_tcp",
                            "--task", "pose", "--name", "Panda", "--out", str(out)],
                           capture_output=True, check=True)
            gen.append((time.perf_counter_ns() - t) / 1e6)
            for ident, (cold, warm) in inst.items():
                c, w = json.loads(subprocess.run([sys.executable, "-c", CHILD, str(out / ident), ident],
                                                 capture_output=True, text=True, check=True).stdout)
                cold.append(c)
                warm.append(w)
    rows = [("eka-fmu robot (both Panda FMUs, the whole process)", *median_max(gen))]
    for ident, (cold, warm) in inst.items():
        rows.append((f"fmi2Instantiate {ident}, cold (URDF parsed, tables built)", *median_max(cold)))
        rows.append((f"fmi2Instantiate {ident}, warm (the same robot again)", *median_max(warm)))
    md = f"{o.runs} runs each, ms (median, max):\n\n| what | median | max |\n| --- | --- | --- |\n"
    md += "".join(f"| {w} | {m:.2f} | {x:.2f} |\n" for w, m, x in rows)
    print(md)
    for path in o.markdown:
        write_block(Path(path), "bench-eka-fmu", md)


def write_block(path, name, md):
    """The text between <!-- name:begin --> and <!-- name:end --> replaced by md."""
    text = path.read_text()
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    a, b = text.index(begin), text.index(end)
    path.write_text(text[:a + len(begin)] + "\n" + md + text[b:])


if __name__ == "__main__":
    main()
