"""Each FMU on its own: the interface contract, fmpy's validator, and fmpy.simulate_fmu."""

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

import cosim

arr = cosim.arr


@pytest.mark.parametrize("name", [cosim.ALLOCATOR, cosim.ARM])
def test_validate_fmu_reports_no_problems(fmu_paths, name):
    problems = validate_fmu(str(fmu_paths[name]))
    assert problems == [], "\n".join(problems)


def _causality(unit, names, causality, type_="Real"):
    for n in names:
        v = unit.var(n)
        assert (v.causality, v.type) == (causality, type_), f"{n}: {v.causality} {v.type}"


def test_allocator_interface_contract(alloc_unit):
    u = alloc_unit
    assert u.md.coSimulation.modelIdentifier == cosim.ALLOCATOR
    _causality(u, arr("y_ref", 2) + arr("q", 3) + arr("qd", 3), "input")
    _causality(u, arr("tau", 3) + arr("dq", 3), "output")
    paper = {"Ts": 0.001, "Kw": 3.0, "qd_sat": 10.0, **{n: 0.4 for n in arr("l", 3)}}
    for n, value in paper.items():
        assert u.var(n).causality == "parameter", n
        assert u.start(n) == pytest.approx(value, rel=1e-12), n
    # w_sat: the paper's 0.015 m (by norm) is replaced by the core's working default (per
    # component, see docs/paper-notes.md); only its kind is part of the contract here.
    assert u.var("w_sat").causality == "parameter" and u.start("w_sat") > 0
    assert u.var("method").causality == "parameter"


def test_arm_interface_contract(arm_unit):
    u = arm_unit
    assert u.md.coSimulation.modelIdentifier == cosim.ARM
    _causality(u, arr("tau", 3), "input")
    _causality(u, arr("q", 3) + arr("qd", 3) + arr("y", 2), "output")
    paper = {"rho": 3.39, **{n: 0.4 for n in arr("l", 3)},
             **dict(zip(arr("q0", 3), (0.0, math.pi, math.pi))), **{n: 0.0 for n in arr("qd0", 3)}}
    for n, value in paper.items():
        assert u.var(n).causality == "parameter", n
        assert u.start(n) == pytest.approx(value, rel=1e-12, abs=1e-15), n


# --- the arm alone -------------------------------------------------------------------------
def _energy_and_momentum(q, qd, lengths, rho):
    """Kinetic energy and angular momentum about the base of a chain of uniform rods in the
    plane, from first principles (independent of the Rust dynamics)."""
    q, qd = np.atleast_2d(q), np.atleast_2d(qd)
    theta, omega = np.cumsum(q, axis=1), np.cumsum(qd, axis=1)
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)          # (N, n, 2)
    ep = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    ke = np.zeros(len(q))
    lz = np.zeros(len(q))
    p = np.zeros((len(q), 2))
    v = np.zeros((len(q), 2))
    for i, li in enumerate(lengths):
        m, inertia = rho * li, rho * li ** 3 / 12.0
        c = p + 0.5 * li * e[:, i]
        vc = v + 0.5 * li * omega[:, i, None] * ep[:, i]
        ke += 0.5 * m * np.sum(vc ** 2, axis=1) + 0.5 * inertia * omega[:, i] ** 2
        lz += m * (c[:, 0] * vc[:, 1] - c[:, 1] * vc[:, 0]) + inertia * omega[:, i]
        p = p + li * e[:, i]
        v = v + li * omega[:, i, None] * ep[:, i]
    return ke, lz


def _simulate_arm(path, start_values, stop_time=2.0, dt=0.01):
    names = arr("q", 3) + arr("qd", 3) + arr("y", 2)
    return simulate_fmu(str(path), start_values=start_values, stop_time=stop_time,
                        output_interval=dt, output=names), names


def test_arm_at_rest_without_torque_stays_put(fmu_paths):
    q0 = (0.3, -1.1, 2.0)
    res, _ = _simulate_arm(fmu_paths[cosim.ARM], dict(zip(arr("q0", 3), q0)))
    q = np.column_stack([res[n] for n in arr("q", 3)])
    qd = np.column_stack([res[n] for n in arr("qd", 3)])
    assert len(res) > 100
    np.testing.assert_allclose(q, np.broadcast_to(q0, q.shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, rtol=0, atol=1e-12)


def test_arm_free_motion_keeps_energy_and_momentum(fmu_paths, arm_unit):
    lengths = [arm_unit.start(n) for n in arr("l", 3)]
    rho = arm_unit.start("rho")
    start = {**dict(zip(arr("q0", 3), (0.2, 1.0, -0.7))), **dict(zip(arr("qd0", 3), (1.5, -2.0, 3.0)))}
    res, _ = _simulate_arm(fmu_paths[cosim.ARM], start)
    q = np.column_stack([res[n] for n in arr("q", 3)])
    qd = np.column_stack([res[n] for n in arr("qd", 3)])
    assert np.ptp(q, axis=0).min() > 0.1, "the arm should be moving"
    ke, lz = _energy_and_momentum(q, qd, lengths, rho)
    assert np.max(np.abs(ke / ke[0] - 1)) < 1e-6, f"energy drift {np.max(np.abs(ke / ke[0] - 1)):.3g}"
    assert np.max(np.abs(lz - lz[0])) < 1e-6 * abs(lz[0]) + 1e-12, "angular momentum not conserved"
    # the y outputs are the forward kinematics of the q outputs
    theta = np.cumsum(q, axis=1)
    y = np.column_stack([np.cos(theta) @ lengths, np.sin(theta) @ lengths])
    np.testing.assert_allclose(np.column_stack([res["y[1]"], res["y[2]"]]), y, atol=1e-12)


# --- the allocator alone -------------------------------------------------------------------
def test_allocator_alone_with_fixed_inputs_is_finite_and_bounded(fmu_paths, alloc_unit):
    ts, kw, qd_sat = (alloc_unit.start(n) for n in ("Ts", "Kw", "qd_sat"))
    q, target = (0.3, 0.6, 0.9), (0.2, 0.5)
    start = {**dict(zip(arr("q", 3), q)), **dict(zip(arr("y_ref", 2), target)),
             **{n: 0.0 for n in arr("qd", 3)}}
    res = simulate_fmu(str(fmu_paths[cosim.ALLOCATOR]), start_values=start, stop_time=0.5,
                       output_interval=ts, output=arr("tau", 3) + arr("dq", 3))
    tau = np.column_stack([res[n] for n in arr("tau", 3)])
    dq = np.column_stack([res[n] for n in arr("dq", 3)])
    assert len(res) >= 400
    assert np.isfinite(tau).all() and np.isfinite(dq).all()
    assert np.max(np.abs(dq[1:])) > 0, "allocator produced no motion towards a distant target"
    # Δq per sample stays within the rate saturation q̇sat·Ts
    assert np.max(np.abs(dq)) <= qd_sat * ts * (1 + 1e-9), f"max |Δq| = {np.max(np.abs(dq)):.3g}"
    # with q̇m = 0 the torque is Kw Δq / Ts
    np.testing.assert_allclose(tau, kw * dq / ts, rtol=1e-12, atol=1e-12)


def test_arm_outputs_in_initialization_mode_are_the_initial_values(fmu_paths):
    """y and kinetic_energy are InitialUnknowns: read in initialization mode they are the values
    the parameters imply (FMI 2.0 §2.2.7), the same as after fmi2ExitInitializationMode."""
    u = cosim.Unit(fmu_paths[cosim.ARM], "init-outputs")
    names = arr("y", 2) + ["kinetic_energy"]
    try:
        u.instantiate(0.0, None)
        u.set({**dict(zip(arr("q0", 3), (0.3, 0.2, 0.1))), "qd0[1]": 0.5})
        u.slave.enterInitializationMode()
        during = u.get_real(names)
        u.slave.exitInitializationMode()
        after = u.get_real(names)
    finally:
        u.close()
    assert during == after
    theta = np.cumsum([0.3, 0.2, 0.1])
    assert during[0] == pytest.approx(0.4 * np.cos(theta).sum(), abs=1e-15)
    assert during[1] == pytest.approx(0.4 * np.sin(theta).sum(), abs=1e-15)
    assert during[2] > 0.0
