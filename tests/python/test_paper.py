"""The paper's numbers (§IV-B) through fmpy on the packaged FMUs."""

import numpy as np
import pytest

import cosim


def test_run_is_complete_and_finite(paper_run):
    assert paper_run.h == pytest.approx(1e-3)
    assert len(paper_run.t) == round(cosim.STOP_TIME / paper_run.h) + 1
    assert np.isfinite(paper_run.data[:-1]).all(), "NaN/inf in the recorded closed loop"
    assert np.allclose(paper_run.q[0], cosim.Q0, atol=0, rtol=0), "arm did not start folded"


@pytest.mark.parametrize("segment", range(len(cosim.SEGMENT_ENDS)))
def test_reaches_each_target_within_paper_tolerance(paper_run, segment):
    t_end, target = paper_run.segments[segment]
    err = paper_run.error_at(t_end, target)
    assert err < cosim.PAPER_TOL, f"|y({t_end:g} s) - {target}| = {err:.3g} m ≥ 3e-4 m"


def test_joint_rates_within_qd_sat(paper_run, alloc_unit):
    qd_sat = alloc_unit.start("qd_sat")
    worst = float(np.max(np.abs(paper_run.qd)))
    assert worst <= qd_sat, f"max |q̇| = {worst:.4g} rad/s exceeds q̇sat = {qd_sat:g}"


def test_vr_excursion_below_one_cm(paper_run):
    # "The maximal error of the end-effector along the vr-axis is less than 1 cm."
    assert float(np.max(np.abs(paper_run["y2"]))) < 0.01


def test_torque_law_at_every_sample(paper_run, alloc_unit):
    # §IV-B: u = Kw (Δq/Ts − q̇m), with the q̇m the allocator sampled and the Δq it output.
    kw, ts = alloc_unit.start("Kw"), alloc_unit.start("Ts")
    tau = paper_run.tau[:-1]
    expected = kw * (paper_run.dq[:-1] / ts - paper_run.qd[:-1])
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-9)


def test_method_parameter_changes_the_allocator(alloc_unit, fmu_paths):
    methods = cosim.allocator_methods(alloc_unit)
    assert len(methods) >= 2, f"`method` offers only {methods}"
    assert alloc_unit.start("method") in [m for m, _ in methods]
    # two variants from the same start must allocate differently within a second
    a, b = (cosim.run(fmu_paths[cosim.ALLOCATOR].parent, method=m, stop_time=1.0, progress=False)
            for m, _ in methods[:2])
    assert np.max(np.abs(a.q - b.q)) > 1e-6
