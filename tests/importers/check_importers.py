"""The paper's scenario (both targets, 62 s, 1 ms) through importers built from source, checked
against fmpy: `make test-importers` runs it.

    .venv/bin/python tests/importers/check_importers.py --fmu-dir target/fmu --work target/importers/run \
        [--fmusim-loop BIN --fmusim BIN] [--oms-loop BIN --ssp PaperSystem.ssp]

Runs, each compared with an fmpy run of the same master:

* fmusim, by hand (`fmusim_loop`): the two FMUs in a Gauss–Seidel loop over fmusim's FMI 2.0
  import layer; must equal tests/python/cosim.py's Gauss–Seidel run to 1e-9 m.
* fmusim, its CLI on each FMU (open loop): fmusim cannot connect two FMUs, so each one is fed,
  as fmusim's --input-file, the signals that the other produced in the fmpy run; the arm's y and
  the allocator's tau must come out as in that run. Both together are the closed loop.
* OMSimulator, by hand and from the SSP (`oms_loop`): its fixed-step master oms-ma steps every
  FMU from the same communication point and exchanges afterwards (Jacobi), so it is compared with
  `jacobi_run` below, fmpy's FMU2Slave stepped the way oms-ma steps. fmpy's own Jacobi master,
  fmpy.ssp.simulate_ssp, reads no target change and so cannot run the second movement;
  `simulate_ssp_matches` shows that jacobi_run, stepped as simulate_ssp steps, is simulate_ssp
  to the bit over the first one. OMSimulator trims its last step to the stop time: that step
  may be refused after an fmi2Warning (OMSimulator takes a warning as a failure) or succeed, and
  then it must change nothing.

Every run must reach both targets within 3e-4 m. The figures are printed as one table; any
failed check makes the exit status 1.
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT / "tests" / "python"), str(ROOT / "packaging")]
import cosim  # noqa: E402

TOL_TARGET = cosim.PAPER_TOL     # the paper's accuracy claim, 3e-4 m
TOL_MATCH = 1e-9                 # agreement with the fmpy run of the same master (m, rad)
STATE = cosim.arr("q", 3) + cosim.arr("qd", 3)


class Scenario:
    """The paper's experiment as the fmpy Gauss–Seidel master runs it, and its parameters."""

    def __init__(self, fmu_dir: Path):
        self.fmu_dir = fmu_dir
        self.alloc = cosim.Unit(cosim.fmu_path(cosim.ALLOCATOR, fmu_dir))
        self.arm = cosim.Unit(cosim.fmu_path(cosim.ARM, fmu_dir))
        self.h = self.alloc.start("Ts")
        self.segments = cosim.paper_segments([self.arm.start(n) for n in cosim.arr("l", 3)])
        (self.t_switch, self.target_a), (self.t_stop, self.target_b) = self.segments
        self.n = int(round(self.t_stop / self.h))
        self.k_switch = int(round(self.t_switch / self.h))
        self.gs = cosim.run(fmu_dir, progress=False)
        # rows k = 0..n: the state at t_k (q, qd, y), as every runner writes it
        self.gs_state = np.column_stack([self.gs.q, self.gs.qd, self.gs.y])

    def errors(self, t, y) -> tuple[float, float]:
        """Distance to the target in force at the end of each movement, from rows (t, y)."""
        out = []
        for t_end, target in self.segments:
            i = int(np.argmin(np.abs(t - t_end)))
            if abs(t[i] - t_end) > 0.5 * self.h:
                return (math.nan, math.nan)
            out.append(float(np.hypot(*(y[i] - np.asarray(target)))))
        return tuple(out)


def jacobi_run(sc: Scenario, like: str = "oms-ma", n: int | None = None) -> np.ndarray:
    """The scenario under OMSimulator's oms-ma master, through fmpy: in initialization the arm's
    q, qd go to the allocator and the allocator's tau to the arm; then every step both FMUs step
    from the same point with the inputs of the previous exchange, and exchange afterwards. The
    clock is accumulated (t += h) and each step is the difference of two clock readings, as
    oms-ma computes them. Rows k = 0..n: the arm's q, qd, y after k steps.

    like="simulate_ssp" is fmpy's own Jacobi master instead: its connectors start at 0.0, so the
    first step sees q = qd = 0 and tau = 0, and every step is h itself (`simulate_ssp_matches`
    checks that the two are the same to the bit)."""
    oms = {"oms-ma": True, "simulate_ssp": False}[like]
    alloc, arm = (cosim.Unit(cosim.fmu_path(n, sc.fmu_dir)) for n in (cosim.ALLOCATOR, cosim.ARM))
    n = sc.n if n is None else n
    rows = np.full((n + 1, 8), np.nan)
    try:
        for u in (alloc, arm):
            u.instantiate(0.0, sc.t_stop)
        arm.set(dict(zip(cosim.arr("q0", 3), cosim.Q0)))
        alloc.set(dict(zip(cosim.arr("y_ref", 2), sc.target_a)))
        for u in (alloc, arm):
            u.slave.enterInitializationMode()

        def exchange():
            alloc.set(dict(zip(STATE, arm.get_real(STATE))))
            arm.set(dict(zip(cosim.arr("tau", 3), alloc.get_real(cosim.arr("tau", 3)))))

        if oms:
            exchange()
        else:
            alloc.set(dict.fromkeys(STATE, 0.0))
            arm.set(dict.fromkeys(cosim.arr("tau", 3), 0.0))
        for u in (alloc, arm):
            u.slave.exitInitializationMode()
        t = 0.0
        for k in range(n + 1):
            rows[k] = arm.get_real(STATE + cosim.arr("y", 2))
            if k == n:
                break
            if k == sc.k_switch:
                alloc.set(dict(zip(cosim.arr("y_ref", 2), sc.target_b)))
            t_next = t + sc.h
            for u in (alloc, arm):  # fmpy raises on fmi2Discard and worse
                u.slave.doStep(currentCommunicationPoint=t,
                               communicationStepSize=t_next - t if oms else sc.h)
            exchange()
            t = t_next
    finally:
        alloc.close()
        arm.close()
    return rows


def read_rows(path: Path):
    """A runner's CSV (t, q1..3, qd1..3, y1, y2) as (t, state rows)."""
    d = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return d[:, 0], d[:, 1:9]


class Report:
    def __init__(self):
        self.rows, self.failures = [], []

    def check(self, ok: bool, what: str):
        if not ok:
            self.failures.append(what)
        return ok

    def run_result(self, sc: Scenario, name: str, master: str, t, state, ref, ref_name: str,
                   note: str = ""):
        """Errors at 31 s and 62 s, largest difference from the fmpy reference over all rows."""
        n = min(len(state), len(ref))
        e31, e62 = sc.errors(t, state[:, 6:8])
        dy = float(np.abs(state[:n, 6:8] - ref[:n, 6:8]).max())
        dq = float(np.abs(state[:n, 0:3] - ref[:n, 0:3]).max())
        self.rows.append(dict(run=name, master=master, err31=e31, err62=e62, vs=ref_name,
                              dy=dy, dq=dq, rows=len(state), note=note))
        self.check(len(state) >= sc.n + 1, f"{name}: {len(state)} rows, expected {sc.n + 1}")
        for t_end, e in zip((sc.t_switch, sc.t_stop), (e31, e62)):
            self.check(e < TOL_TARGET,
                       f"{name}: error at {t_end:g} s is {e:.3g} m (> {TOL_TARGET:g})")
        self.check(dy <= TOL_MATCH and dq <= TOL_MATCH,
                   f"{name}: differs from {ref_name} by {dy:.3g} m in y, {dq:.3g} rad in q "
                   f"(> {TOL_MATCH:g})")

    def print(self):
        print(f"\n{'run':<28} {'master':<13} {'err@31s (m)':>12} {'err@62s (m)':>12}  "
              f"{'vs fmpy run':<14} {'max|dy| (m)':>11} {'max|dq| (rad)':>13}")
        for r in self.rows:
            print(f"{r['run']:<28} {r['master']:<13} {r['err31']:>12.3g} {r['err62']:>12.3g}  "
                  f"{r['vs']:<14} {r['dy']:>11.2g} {r['dq']:>13.2g}")
            if r["note"]:
                print(f"{'':<28} {r['note']}")
        for f in self.failures:
            print("FAILED:", f)


def run(cmd, log: Path) -> subprocess.CompletedProcess:
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    log.write_text(f"$ {' '.join(map(str, cmd))}\n--- stdout\n{p.stdout}\n--- stderr\n{p.stderr}")
    return p


def succeeded(rep: Report, p: subprocess.CompletedProcess, what: str) -> bool:
    tail = (p.stdout + p.stderr).strip()[-300:]
    return rep.check(p.returncode == 0, f"{what} exited {p.returncode}: {tail}")


def oms_complaints(stdout: str) -> str:
    """The warnings and errors that OMSimulator logged (oms_loop prints them as `message ...`)."""
    return " | ".join(l[8:] for l in stdout.splitlines()
                      if l.startswith("message ") and ("error" in l or "warning" in l))


def fmusim_loop(sc: Scenario, rep: Report, binary: Path, work: Path):
    vr = sc.alloc.vrs(STATE + cosim.arr("y_ref", 2) + cosim.arr("tau", 3)) + \
        sc.arm.vrs(cosim.arr("q0", 3) + cosim.arr("tau", 3) + STATE + cosim.arr("y", 2))
    out = work / "fmusim_loop.csv"
    p = run([binary, sc.fmu_dir / cosim.ALLOCATOR, sc.alloc.md.guid, sc.fmu_dir / cosim.ARM,
             sc.arm.md.guid, ",".join(map(str, vr)), repr(sc.h), sc.k_switch, sc.n,
             *map(repr, cosim.Q0), *map(repr, sc.target_a), *map(repr, sc.target_b), out],
            work / "fmusim_loop.log")
    if not succeeded(rep, p, "fmusim_loop"):
        return
    t, state = read_rows(out)
    rep.run_result(sc, "fmusim layer, by hand", "Gauss-Seidel", t, state, sc.gs_state,
                   "Gauss-Seidel", p.stdout.strip())


def _write_csv(path: Path, t, columns: dict):
    with open(path, "w") as f:
        f.write(",".join(['"time"'] + [f'"{n}"' for n in columns]) + "\n")
        data = np.column_stack([t] + list(columns.values()))
        np.savetxt(f, data, delimiter=",", fmt="%.17g")


def fmusim_cli(sc: Scenario, rep: Report, binary: Path, work: Path):
    """Each FMU alone under fmusim, fed the other's signals from the Gauss–Seidel run."""
    gs, n, h = sc.gs, sc.n, sc.h
    t_in = gs.t[:n]
    common = ["--interface-type", "cs", "--stop-time", repr(sc.t_stop),
              "--output-interval", repr(h)]
    # the arm: tau held over [t_k, t_k + h], from the allocator's step at t_k
    _write_csv(work / "arm_in.csv", t_in,
               {v: gs.tau[:n, i] for i, v in enumerate(cosim.arr("tau", 3))})
    starts = [a for v, x in zip(cosim.arr("q0", 3), cosim.Q0) for a in ("--start-value", v, repr(x))]
    outs = [a for v in STATE + cosim.arr("y", 2) for a in ("--output-variable", v)]
    p = run([binary, *common, *starts, *outs, "--input-file", work / "arm_in.csv",
             "--output-file", work / "arm_out.csv", cosim.fmu_path(cosim.ARM, sc.fmu_dir)],
            work / "fmusim_arm.log")
    if succeeded(rep, p, "fmusim PlanarArm"):
        d = np.loadtxt(work / "arm_out.csv", delimiter=",", skiprows=1, ndmin=2)
        rep.run_result(sc, "fmusim CLI, PlanarArm", "open loop", d[:, 0], d[:, 1:9],
                       sc.gs_state, "Gauss-Seidel", "input: tau of the fmpy run")
    # the allocator: q, qd and the target sampled at t_k; its tau after the step from t_k
    ins = {n_: gs.data[:n, cosim.COL[c]] for n_, c in zip(
        STATE + cosim.arr("y_ref", 2), ["q1", "q2", "q3", "qd1", "qd2", "qd3", "yref1", "yref2"])}
    _write_csv(work / "alloc_in.csv", t_in, ins)
    outs = [a for v in cosim.arr("tau", 3) for a in ("--output-variable", v)]
    p = run([binary, *common, *outs, "--input-file", work / "alloc_in.csv",
             "--output-file", work / "alloc_out.csv", cosim.fmu_path(cosim.ALLOCATOR, sc.fmu_dir)],
            work / "fmusim_alloc.log")
    if not succeeded(rep, p, "fmusim EkfAllocator"):
        return
    d = np.loadtxt(work / "alloc_out.csv", delimiter=",", skiprows=1, ndmin=2)
    # row k + 1 of fmusim's output is after the step from t_k: the tau for [t_k, t_k + h]
    m = min(len(d) - 1, n)
    dtau = float(np.abs(d[1:m + 1, 1:4] - gs.tau[:m]).max())
    rep.rows.append(dict(run="fmusim CLI, EkfAllocator", master="open loop", err31=math.nan,
                         err62=math.nan, vs="Gauss-Seidel", dy=math.nan, dq=math.nan, rows=len(d),
                         note=f"input: q, qd, y_ref of the fmpy run; max |dtau| = {dtau:.2g} N.m "
                              f"over {m} steps"))
    rep.check(m == n, f"fmusim EkfAllocator: {m} steps, expected {n}")
    # tau is printed with %.16g by fmusim: agreement to rounding of the print, relative
    rep.check(dtau <= 1e-12 * max(1.0, float(np.abs(gs.tau[:n]).max())),
              f"fmusim EkfAllocator: tau differs from the fmpy run by {dtau:.3g} N.m")


def _fmusim_rows(path: Path) -> np.ndarray:
    """fmusim's CSV as numbers, an FMI 3.0 array's elements (space-separated in one column)
    spread into columns of their own, so that FMI 2.0 and 3.0 outputs line up."""
    rows = []
    for line in path.read_text().splitlines()[1:]:
        rows.append([float(x) for cell in line.split(",") for x in cell.split()])
    return np.array(rows)


def fmusim_fmi3(rep: Report, binary: Path, work: Path, fmu_dir: Path, fmu3_dir: Path):
    """fmusim's FMI 3.0 CS on every FMI 3.0 FMU, alone with its defaults for 1 s: each plain one
    runs and gives the outputs of its FMI 2.0 twin under fmusim (to the rounding of fmusim's
    print); the clocked allocator is refused with its reason, since fmusim does not drive input
    clocks (its --event-mode-used handles the FMU's own events, never a tick of `sample`)."""
    common = ["--interface-type", "cs", "--stop-time", "1", "--output-interval", "0.001"]
    for fmu3 in sorted(fmu3_dir.glob("*.fmu")):
        id = fmu3.stem
        if id.endswith("Clocked"):
            p = run([binary, *common, "--event-mode-used", "--output-file", work / f"fmu3_{id}.csv",
                     fmu3], work / f"fmusim3_{id}.log")
            refused = p.returncode != 0 and "must be handled in Event Mode" in (work / f"fmusim3_{id}.log").read_text()
            rep.rows.append(dict(run=f"fmusim FMI 3.0, {id}", master="fmusim", err31=math.nan,
                                 err62=math.nan, vs="-", dy=math.nan, dq=math.nan, rows=0,
                                 note="refused: fmusim does not drive the input clock (as expected)"
                                 if refused else f"unexpected: exit {p.returncode}"))
            rep.check(refused, f"fmusim FMI 3.0 {id}: expected a refusal naming the unhandled tick")
            continue
        p3 = run([binary, *common, "--output-file", work / f"fmu3_{id}.csv", fmu3],
                 work / f"fmusim3_{id}.log")
        p2 = run([binary, *common, "--output-file", work / f"fmu2_{id}.csv", fmu_dir / f"{id}.fmu"],
                 work / f"fmusim2_{id}.log")
        if not (succeeded(rep, p3, f"fmusim FMI 3.0 {id}") and succeeded(rep, p2, f"fmusim FMI 2.0 {id}")):
            continue
        d3, d2 = _fmusim_rows(work / f"fmu3_{id}.csv"), _fmusim_rows(work / f"fmu2_{id}.csv")
        same_shape = d3.shape == d2.shape
        diff = float(np.abs(d3 - d2).max()) if same_shape else math.inf
        scale = max(1.0, float(np.abs(d2).max())) if same_shape else 1.0
        rep.rows.append(dict(run=f"fmusim FMI 3.0, {id}", master="fmusim", err31=math.nan,
                             err62=math.nan, vs="its FMI 2.0", dy=diff, dq=math.nan, rows=len(d3),
                             note=f"{d3.shape[1] if d3.ndim == 2 else 0} columns, 1 s at 1 ms, "
                                  f"defaults; max |FMI 3.0 - FMI 2.0| = {diff:.2g}"))
        rep.check(same_shape and len(d3) == 1001, f"fmusim FMI 3.0 {id}: {d3.shape} rows/columns against {d2.shape}")
        rep.check(diff <= 1e-15 * scale, f"fmusim FMI 3.0 {id}: differs from FMI 2.0 by {diff:.3g}")


def simulate_ssp_matches(sc: Scenario, rep: Report, ssp: Path):
    """fmpy's Jacobi master on the project's SSP (first movement, its own experiment) against
    jacobi_run(like="simulate_ssp"): the same master, so the same numbers to the bit.
    This ties the Jacobi reference to fmpy.ssp.simulate_ssp."""
    from fmpy.ssp.simulation import simulate_ssp
    from test_ssp import ssp_run_args

    args = ssp_run_args(ssp)
    res = simulate_ssp(str(ssp), **args)
    n = len(res)   # row i: the outputs after the step from res['time'][i]
    ours = jacobi_run(sc, like="simulate_ssp", n=n)
    theirs = np.column_stack([res[f"{cosim.ARM}.{v}"] for v in STATE + cosim.arr("y", 2)])
    d = float(np.abs(theirs - ours[1:]).max())
    t = np.concatenate([[0.0], res["time"] + args["step_size"]])
    state = np.vstack([ours[:1], theirs])
    e31 = float(np.hypot(*(state[-1, 6:8] - np.asarray(sc.target_a))))
    rep.rows.append(dict(run="fmpy simulate_ssp (SSP)", master="Jacobi", err31=e31, err62=math.nan,
                         vs="Jacobi, as it", dy=d, dq=d, rows=len(state),
                         note=f"{n} steps to {t[-1]:.15g} s; its connectors start at 0.0, "
                              "and its step is h: the Jacobi reference run that way"))
    rep.check(d == 0.0, f"simulate_ssp differs from jacobi_run(like='simulate_ssp') by {d:.3g}")
    rep.check(e31 < TOL_TARGET, f"simulate_ssp: error at {sc.t_switch:g} s is {e31:.3g} m")


def oms(sc: Scenario, rep: Report, binary: Path, work: Path, ssps: list[Path], jacobi):
    fmus = [cosim.fmu_path(n, sc.fmu_dir) for n in (cosim.ALLOCATOR, cosim.ARM)]
    runs = [("hand", "by hand", fmus,
             [repr(sc.h), repr(sc.t_switch), repr(sc.t_stop), *map(repr, cosim.Q0),
              *map(repr, sc.target_a), *map(repr, sc.target_b)])]
    for i, ssp in enumerate(ssps):
        runs.append(("ssp", f"SSP {ssp.name}" if i else "SSP", [ssp],
                     [repr(sc.h), repr(sc.t_switch), repr(sc.t_stop), *map(repr, sc.target_b)]))
    for i, (mode, label, files, args) in enumerate(runs):
        tmp = work / f"oms_{i}_tmp"
        tmp.mkdir(parents=True, exist_ok=True)
        out = work / f"oms_{i}_{mode}.csv"
        out.unlink(missing_ok=True)
        p = run([binary, mode, *files, *args, tmp, out], work / f"oms_{i}_{mode}.log")
        name = f"OMSimulator, {label}"
        said = oms_complaints(p.stdout)
        if not rep.check(p.returncode == 0 and out.exists(),
                         f"{name}: oms_loop exited {p.returncode}; OMSimulator said: {said[-600:]}"):
            continue
        final = re.search(r"final_step status=(\d+) time=(\S+)", p.stdout)
        t, state = read_rows(out)
        note = ""
        if rep.check(final is not None, f"{name}: oms_loop reported no last step"):
            status, t_final = int(final.group(1)), float(final.group(2))
            trimmed = sc.t_stop - t[sc.n] if len(t) > sc.n else math.nan
            if status == 0:
                # a trimmed step (a fraction of Ts) that succeeds must change nothing: the
                # allocator samples nothing twice, and the arm moves for 5e-11 s
                drift = (float(np.abs(state[-1] - state[sc.n]).max())
                         if len(state) > sc.n + 1 else math.nan)
                note = (f"last step of {trimmed:.2g} s to {t_final:.17g}: OK, state moved by "
                        f"{drift:.2g}")
                rep.check(drift < TOL_MATCH,
                          f"{name}: the trimmed last step moved the state by {drift:.3g}")
                state, t = state[: sc.n + 1], t[: sc.n + 1]
            else:
                # OMSimulator takes any status but fmi2OK as a failure; FMI 2.0 lets an FMU
                # answer fmi2Warning, so that is the only reason accepted here
                rep.check("fmi2Warning" in said,
                          f"{name}: the last, trimmed step failed: {said[-400:]}")
                note = (f"last step of {trimmed:.2g} s refused (oms status {status}), clock at "
                        f"{t_final:.17g}: {said[-400:]}")
        rep.run_result(sc, name, "Jacobi", t, state, jacobi(), "Jacobi (fmpy)", note)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", type=Path, default=cosim.fmu_dir())
    ap.add_argument("--fmu3-dir", type=Path, default=Path("target/fmu3"),
                    help="the FMI 3.0 FMUs (make fmus), run by fmusim's FMI 3.0 CS")
    ap.add_argument("--work", type=Path, default=Path("target/importers/run"))
    ap.add_argument("--fmusim-loop", type=Path)
    ap.add_argument("--fmusim", type=Path)
    ap.add_argument("--oms-loop", type=Path)
    ap.add_argument("--ssp", type=Path, action="append", default=[],
                    help="an SSP for OMSimulator to import (repeatable)")
    a = ap.parse_args(argv)
    a.work.mkdir(parents=True, exist_ok=True)
    sc = Scenario(a.fmu_dir)
    rep = Report()
    gs_e31, gs_e62 = sc.errors(sc.gs.t, sc.gs.y)
    print(f"fmpy Gauss-Seidel: error {gs_e31:.3g} m at {sc.t_switch:g} s, "
          f"{gs_e62:.3g} m at {sc.t_stop:g} s")
    if a.fmusim_loop:
        fmusim_loop(sc, rep, a.fmusim_loop, a.work)
    if a.fmusim:
        fmusim_cli(sc, rep, a.fmusim, a.work)
        if a.fmu3_dir.is_dir():
            fmusim_fmi3(rep, a.fmusim, a.work, a.fmu_dir, a.fmu3_dir)
    if a.oms_loop:
        cache = {}

        def jacobi():
            if "rows" not in cache:
                cache["rows"] = jacobi_run(sc)
                e31, e62 = sc.errors(np.arange(sc.n + 1) * sc.h, cache["rows"][:, 6:8])
                print(f"fmpy Jacobi (oms-ma's order): error {e31:.3g} m at {sc.t_switch:g} s, "
                      f"{e62:.3g} m at {sc.t_stop:g} s")
            return cache["rows"]

        oms(sc, rep, a.oms_loop, a.work, a.ssp, jacobi)
        if a.ssp:
            simulate_ssp_matches(sc, rep, a.ssp[0])
    rep.print()
    print(f"\nlogs and CSVs in {a.work}")
    return 1 if rep.failures else 0


if __name__ == "__main__":
    sys.exit(main())
