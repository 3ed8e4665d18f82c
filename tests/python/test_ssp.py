"""The SSP 1.0 package: structure, names taken from the FMUs, and fmpy's own SSP runner.

fmpy.ssp.simulation.simulate_ssp (0.3.32) steps every component at the same communication
point and only then copies outputs to inputs (Jacobi): the allocator sees the arm's state one
step late, and at t = 0 it sees the connectors' initial value 0.0 instead of the folded start.
It ignores the SSD's ParameterBindings and DefaultExperiment, so `ssp_run_args` reads them from
the SSD (with fmpy's own parser) and passes them as its `parameter_set`, `stop_time` and
`step_size` arguments.
"""

import zipfile

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd
from lxml import etree

import cosim

# Acceptance band for the Jacobi run at the first target, justified in test_ssp_jacobi_vs_gauss_seidel.
SSP_TARGET_TOL = cosim.PAPER_TOL


def ssp_run_args(path):
    """What simulate_ssp needs but does not read from the SSD itself."""
    ssd = read_ssd(str(path), validate=True)
    params = ParameterSet(name="bindings")
    for comp in find_components(ssd.system):
        for binding in comp.parameterBindings:
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    params.parameters.append(
                        Parameter(name=f"{comp.name}.{p.name}", type=p.type, value=p.value))
    with zipfile.ZipFile(path) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    de = root.find("ssd:DefaultExperiment", cosim.SSP_NS)
    # the step as OMSimulator reads it: the system's oms:FixedStepMaster
    step = root.find("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/"
                     "oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", cosim.SSP_NS)
    return dict(start_time=float(de.get("startTime")), stop_time=float(de.get("stopTime")),
                step_size=float(step.get("stepSize")), parameter_set=params)


def test_ssp_layout_and_names_come_from_the_fmus(ssp_path, alloc_unit, arm_unit, fmu_paths,
                                                 paper_run):
    with zipfile.ZipFile(ssp_path) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd", "resources/EkfAllocator.fmu", "resources/PlanarArm.fmu"} <= names
        for n in (cosim.ALLOCATOR, cosim.ARM):
            assert z.read(f"resources/{n}.fmu") == fmu_paths[n].read_bytes()
    ssd = read_ssd(str(ssp_path), validate=True)   # validates against the SSP 1.0 schema
    comps = {c.name: c for c in find_components(ssd.system)}
    assert set(comps) == {cosim.ALLOCATOR, cosim.ARM}
    units = {cosim.ALLOCATOR: alloc_unit, cosim.ARM: arm_unit}
    for name, comp in comps.items():
        for con in comp.connectors:
            var = units[name].var(con.name)          # KeyError if typed wrong
            assert var.causality == con.kind, (name, con.name)
    links = {(c.startElement, c.startConnector, c.endElement, c.endConnector)
             for c in ssd.system.connections}
    expected = {(cosim.ARM, n, cosim.ALLOCATOR, n) for n in cosim.arr("q", 3) + cosim.arr("qd", 3)} | \
               {(cosim.ALLOCATOR, n, cosim.ARM, n) for n in cosim.arr("tau", 3)}
    assert links == expected
    args = ssp_run_args(ssp_path)
    bound = {p.name: p.value for p in args["parameter_set"].parameters}
    # y_ref is bound to the first target, bit for bit the one the Gauss–Seidel master uses
    assert float(bound["EkfAllocator.y_ref[1]"]) == paper_run.segments[0][1][0]
    assert float(bound["EkfAllocator.y_ref[2]"]) == paper_run.segments[0][1][1]
    assert [float(bound[f"PlanarArm.q0[{i}]"]) for i in (1, 2, 3)] == list(cosim.Q0)
    assert args["step_size"] == float(bound["EkfAllocator.Ts"]) == alloc_unit.start("Ts")


@pytest.fixture(scope="module")
def ssp_result(ssp_path):
    args = ssp_run_args(ssp_path)
    return simulate_ssp(str(ssp_path), **args), args


def test_ssp_jacobi_vs_gauss_seidel(ssp_result, paper_run, alloc_unit, arm_unit, capsys):
    res, args = ssp_result
    h, t_end = args["step_size"], args["stop_time"]
    target = paper_run.segments[0][1]
    # row i of simulate_ssp holds the outputs after the step from res['time'][i], i.e. at t + h
    t = res["time"] + h
    q = np.column_stack([res[f"{cosim.ARM}.q[{i}]"] for i in (1, 2, 3)])
    y = np.column_stack([res[f"{cosim.ARM}.y[{i}]"] for i in (1, 2)])
    k = np.rint(t / h).astype(int)
    ok = k < len(paper_run.t)
    dq = np.abs(q[ok] - paper_run.q[k[ok]]).max()
    dy = np.abs(y[ok] - paper_run.y[k[ok]]).max()
    i_end = int(np.argmin(np.abs(t - t_end)))
    err_ssp = float(np.hypot(*(y[i_end] - target)))
    err_gs = paper_run.error_at(t_end, target)
    with capsys.disabled():
        print(f"\n  SSP (Jacobi, 1-step delay) vs Gauss–Seidel over 0–{t_end:g} s: "
              f"max |Δq| = {dq:.3g} rad, max |Δy| = {dy:.3g} m; "
              f"error at {t_end:g} s: SSP {err_ssp:.3g} m, GS {err_gs:.3g} m")
    assert np.isfinite(q).all()
    # The delay changes the loop (a different trajectory, not a rounding difference) ...
    assert dq > 1e-9
    # ... but it is one 1 ms sample in a velocity loop whose time constant (link inertia / Kw)
    # is tens of ms, so the Jacobi run must still settle on the first target to the paper's
    # accuracy by the end of the first movement.
    assert err_ssp < SSP_TARGET_TOL, f"SSP run misses the first target by {err_ssp:.3g} m"


def test_fmpy_jacobi_master_is_simulate_ssp(ssp_result, fmu_paths):
    """importers.jacobi, started as simulate_ssp starts (every connector at 0), is its loop to
    the bit: the Jacobi reference of tests/python/test_importers.py is fmpy's Jacobi run."""
    import importers

    res, args = ssp_result
    run = importers.jacobi(fmu_paths[cosim.ALLOCATOR].parent, transfer_initial_outputs=False,
                           stop_time=args["stop_time"])
    y = np.column_stack([res[f"{cosim.ARM}.y[{i}]"] for i in (1, 2)])
    assert y.shape == run.y.shape
    assert np.array_equal(y, run.y)
