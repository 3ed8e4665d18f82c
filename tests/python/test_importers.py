"""The paper's scenario through libcosim and ecos (tests/python/importers.py), by hand and from
the project's SSP file as it is: both targets within the paper's 3e-4 m, and the same run as
fmpy's. Both importers' default masters are Jacobi (they step every FMU at the same t and
transfer afterwards), so the reference is fmpy's Jacobi run (importers.jacobi, which
test_ssp.py ties to simulate_ssp); they must agree with it to 1e-9 m at every step, and must
differ from the Gauss–Seidel run (evidence that they are not Gauss–Seidel masters).

Each run prints its figures: the errors at 31 s and 62 s, the largest difference from the fmpy
run at any step, and the wall time (README, "In other tools", quotes them).
"""

import zipfile

import numpy as np
import pytest
from lxml import etree

import cosim
import importers

# The paper's scenario through libcosim and ecos: deep (make pytest-deep, in make test-deep).
pytestmark = pytest.mark.deep

AGREE = 1e-9  # m, largest |Δy| from fmpy's run of the same master, at any step


@pytest.fixture(scope="module")
def segments(fmu_paths):
    return importers.targets(fmu_paths[cosim.ALLOCATOR].parent)


@pytest.fixture(scope="module")
def fmpy_jacobi(fmu_paths):
    return importers.jacobi(fmu_paths[cosim.ALLOCATOR].parent)


def gauss_seidel_y(paper_run):
    """cosim.run's y after each step (rows 1 … n), the layout of importers.Run.y."""
    return paper_run.y[1:]


def report(run, segments, ref, paper_run):
    e31, e62 = run.errors(segments)
    d_ref = float(np.abs(run.y - ref.y).max())
    d_gs = float(np.abs(run.y - gauss_seidel_y(paper_run)).max())
    print(f"\n  {run.importer} {run.version}, {run.how}, {run.algorithm}: error at 31 s "
          f"{e31:.4g} m, at 62 s {e62:.3g} m; max |Δy| from fmpy {ref.algorithm} {d_ref:.3g} m "
          f"(from Gauss–Seidel {d_gs:.3g} m); wall {run.wall_time:.2f} s "
          f"(real-time factor {cosim.STOP_TIME / run.wall_time:.0f})")
    return e31, e62, d_ref, d_gs


def test_fmpy_jacobi_reaches_both_targets(fmpy_jacobi, segments, paper_run, capsys):
    with capsys.disabled():
        e31, e62, _, d_gs = report(fmpy_jacobi, segments, fmpy_jacobi, paper_run)
    assert max(e31, e62) < cosim.PAPER_TOL
    assert d_gs > AGREE  # a one-step delay in the loop: another trajectory


@pytest.mark.parametrize("how", ["by hand", "SSP"])
@pytest.mark.parametrize("importer", ["libcosim", "ecos"])
def test_importer_runs_the_paper_scenario(importer, how, fmu_paths, ssp_path, segments,
                                          fmpy_jacobi, paper_run, capsys):
    runner = getattr(importers, importer)
    run = runner(fmu_paths[cosim.ALLOCATOR].parent, ssp=ssp_path if how == "SSP" else None)
    assert run.y.shape == fmpy_jacobi.y.shape and np.isfinite(run.y).all()
    with capsys.disabled():
        e31, e62, d_ref, d_gs = report(run, segments, fmpy_jacobi, paper_run)
    assert e31 < cosim.PAPER_TOL, f"{importer} ({how}) misses the first target by {e31:.3g} m"
    assert e62 < cosim.PAPER_TOL, f"{importer} ({how}) misses the second target by {e62:.3g} m"
    assert run.algorithm == "Jacobi"
    assert d_ref <= AGREE, f"{importer} ({how}) differs from fmpy's Jacobi run by {d_ref:.3g} m"
    assert d_gs > AGREE, f"{importer} ({how}) follows the Gauss–Seidel run: not a Jacobi master"


def _ssd(path) -> bytes:
    with zipfile.ZipFile(path) as z:
        return z.read("SystemStructure.ssd")


def test_ssp_declares_the_step_in_each_importers_form(ssp_path, alloc_unit):
    """The forms read in the importers' sources (src/tools/src/ssp.rs says where)."""
    raw = _ssd(ssp_path)
    root = etree.fromstring(raw)
    ts = alloc_unit.start("Ts")
    system = root.find("ssd:System", cosim.SSP_NS)
    # OMSimulator: the system's last child; pugixml matches the prefixes, not the namespaces
    last = system[-1]
    assert last.tag == f"{{{cosim.SSP_NS['ssd']}}}Annotations"
    fsm = last.find("ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                    "oms:SimulationInformation/oms:FixedStepMaster", cosim.SSP_NS)
    assert fsm is not None and fsm.get("description") == "oms-ma"
    assert float(fsm.get("stepSize")) == ts
    for prefix in ("ssd:System", "ssd:Annotations", "ssc:Annotation", "oms:Annotations",
                   "oms:SimulationInformation", "oms:FixedStepMaster"):
        assert f"<{prefix}".encode() in raw, prefix
    # libcosim
    alg = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation"
                    "[@type='com.opensimulationplatform']/osp:Algorithm/osp:FixedStepAlgorithm",
                    cosim.SSP_NS)
    assert float(alg.get("baseStepSize")) == ts


def test_ssp_bindings_reach_ecos_on_a_plain_init(ssp_path, segments, tmp_path):
    """ecos applies a parameter set only when init names it; the SSP repeats the bound inputs
    as an ecos scenario at the start time. Without that annotation a plain init() leaves y_ref
    at 0."""
    from ecospy import EcosSimulation

    stripped = tmp_path / "no-ecos-scenario.ssp"
    root = etree.fromstring(_ssd(ssp_path))
    for a in root.iterfind(".//ssc:Annotation[@type='com.github.ecos-platform.scenario']",
                           cosim.SSP_NS):
        a.getparent().remove(a)
    with zipfile.ZipFile(ssp_path) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.namelist():
            data = etree.tostring(root) if item == "SystemStructure.ssd" else src.read(item)
            dst.writestr(item, data)
    seen = {}
    for name, path, pset in (("as made", ssp_path, None), ("stripped", stripped, None),
                             ("stripped, set named", stripped, cosim.PAPER_SYSTEM)):
        with importers.removing_ecos_unpacked(), \
                EcosSimulation(ssp_path=str(path), step_size=importers.STEP) as sim:
            assert sim.init(parameter_set=pset)
            sim.step()
            seen[name] = [sim.get_real(f"{cosim.ALLOCATOR}::{n}") for n in importers.Y_REF]
            sim.terminate()
    assert seen["as made"] == list(segments[0][1])
    assert seen["stripped"] == [0.0, 0.0]
    # every component's set has the one name, which ecos merges: naming it applies them all
    assert seen["stripped, set named"] == list(segments[0][1])

