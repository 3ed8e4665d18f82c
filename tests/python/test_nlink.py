"""The n-link pair (issue 9): the 5-link planar allocator and arm, generated from the same
generic models as the paper's pair, closed through fmpy to reachable targets."""

import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy import extract

import cosim

PAIR = ("PlanarAllocator5", "PlanarArm5")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    paths = [cosim.fmu_path(p) for p in PAIR]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        pytest.fail(f"FMUs missing: {missing}; run `make fmus`", pytrace=False)
    return paths


def vrs(md, names):
    by = {v.name: v for v in md.modelVariables}
    return [by[n].valueReference for n in names]


def n_links(md) -> int:
    return sum(1 for v in md.modelVariables if v.name.startswith("tau["))


def close_loop(paths, target, seconds, q0=None):
    """Gauss–Seidel at Ts, as cosim.run does for the paper's pair; returns (t, y, qd) rows."""
    mds = [read_model_description(str(p)) for p in paths]
    n = n_links(mds[1])
    assert n == n_links(mds[0]) == 5
    units, dirs = [], [extract(str(p)) for p in paths]
    for p, md, d in zip(paths, mds, dirs):
        s = FMU2Slave(guid=md.guid, unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=p.stem)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        units.append(s)
    alloc, arm = units
    amd, rmd = mds
    q, qd = cosim.arr("q", n), cosim.arr("qd", n)
    try:
        if q0 is not None:
            arm.setReal(vrs(rmd, cosim.arr("q0", n)), list(q0))
        arm.enterInitializationMode()
        arm.exitInitializationMode()
        state = arm.getReal(vrs(rmd, q + qd))
        alloc.enterInitializationMode()
        alloc.setReal(vrs(amd, q + qd + cosim.arr("y_ref", 2)), state + list(target))
        alloc.exitInitializationMode()
        h = alloc.getReal(vrs(amd, ["Ts"]))[0]
        qd_sat = alloc.getReal(vrs(amd, ["qd_sat"]))[0]
        a_in, a_tau = vrs(amd, q + qd + cosim.arr("y_ref", 2)), vrs(amd, cosim.arr("tau", n))
        r_tau, r_state, r_y = vrs(rmd, cosim.arr("tau", n)), vrs(rmd, q + qd), vrs(rmd, ["y[1]", "y[2]"])
        rows = []
        for k in range(int(round(seconds / h))):
            t = k * h
            alloc.setReal(a_in, state + list(target))
            alloc.doStep(t, h)  # fmpy raises on a status above fmi2Warning
            arm.setReal(r_tau, alloc.getReal(a_tau))
            arm.doStep(t, h)
            state = arm.getReal(r_state)
            rows.append([t + h] + arm.getReal(r_y) + state[n:])
    finally:
        cosim.release(units, dirs)
    return np.array(rows), qd_sat


@pytest.mark.parametrize("target,q0", [
    ((-1.5, 0.5), None),                            # from the folded start (0, π, π, π, π)
    ((1.2, 1.1), (0.3, 0.4, -0.2, 0.5, 0.1)),       # from a generic start
])
def test_five_link_pair_reaches_a_reachable_target(pair, target, q0):
    rows, qd_sat = close_loop(pair, target, 12.0, q0)
    err = np.hypot(rows[:, 1] - target[0], rows[:, 2] - target[1])
    assert math.hypot(*target) < 5 * 0.4
    assert err[-1] < cosim.PAPER_TOL, f"final error {err[-1]:.3g} m"
    assert err[0] > 100 * cosim.PAPER_TOL, "the run starts away from the target"
    # the rate bound holds (with the velocity loop's small overshoot, as for the paper's arm)
    assert np.nanmax(np.abs(rows[:, 3:])) < 1.5 * qd_sat


def test_five_link_models_declare_five_links(pair):
    for p in pair:
        md = read_model_description(str(p))
        names = {v.name for v in md.modelVariables}
        assert {f"tau[{i}]" for i in range(1, 6)} <= names and "tau[6]" not in names
        if "Allocator" in p.stem:
            assert {f"l[{i}]" for i in range(1, 6)} <= names
            assert md.modelVariables[[v.name for v in md.modelVariables].index("method")].type == "Enumeration"
