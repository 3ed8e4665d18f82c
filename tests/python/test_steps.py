"""Communication steps h ≠ Ts on the packaged allocator (README, "Semantics"): the allocator
samples on its own grid t0 + k Ts; a step that holds no unsampled grid instant holds `tau`, a
step that holds several samples once, and every step returns fmi2OK."""

import ctypes

import numpy as np
import pytest

import cosim

OK = 0


@pytest.fixture
def alloc(fmu_paths):
    u = cosim.Unit(fmu_paths[cosim.ALLOCATOR])
    u.instantiate(0.0, None)
    u.slave.enterInitializationMode()
    u.slave.exitInitializationMode()
    yield u
    u.close()


def step(u, t, h, k):
    """Set inputs that change with k, step the raw fmi2DoStep, return (status, tau)."""
    # qd enters tau = Kw (dq/Ts - qd) directly: every sample changes tau, even a saturated dq
    u.set({"q[1]": 0.01 * k, "q[2]": 3.0 - 1e-3 * k, "q[3]": 3.1, "qd[1]": 1e-3 * (k + 1),
           "y_ref[1]": -1.2})
    status = u.raw("fmi2DoStep")(u.slave.component, ctypes.c_double(t), ctypes.c_double(h), 1)
    return status, np.array(u.get_real(cosim.arr("tau", 3)))


def run(u, hs, ts):
    t, out = 0.0, []
    for k, h in enumerate(hs):
        status, tau = step(u, t, h * ts, k)
        assert status == OK, f"step {k} (t = {t!r}, h = {h} Ts) returned {status}"
        out.append(tau)
        t += h * ts  # accumulated, as OMSimulator and ecos do
    return t, out


def test_the_flag_says_any_step_is_handled(alloc_unit):
    assert alloc_unit.md.coSimulation.canHandleVariableCommunicationStepSize is True


def test_a_trimmed_last_step_holds_tau_and_returns_ok(alloc):
    ts = alloc.start("Ts")
    n = round(cosim.STOP_TIME / ts)  # 62,000
    t, taus = run(alloc, [1.0] * n, ts)
    trim = cosim.STOP_TIME - t  # OMSimulator's last step: 5.4e-11 s
    assert 0 < trim < 1e-9
    status, tau = step(alloc, t, trim, n)
    assert status == OK
    assert np.array_equal(tau, taus[-1]), "the trimmed step sampled again"
    assert all(not np.array_equal(a, b) for a, b in zip(taus[-5:], taus[-4:]))  # each step sampled


def test_steps_of_two_ts_and_variable_steps_sample_once_per_grid_instant(alloc):
    ts = alloc.start("Ts")
    hs = [2.0, 2.0, 0.5, 0.5, 0.7, 0.3, 3.0, 0.25, 0.25, 0.25, 0.25, 1.0]
    # grid instants: 0,1 2,3  4    -   5    -   6,7,8  9    -     -     -    10
    sampled = [True, True, True, False, True, False, True, True, False, False, False, True]
    _, taus = run(alloc, hs, ts)
    held = [np.array_equal(a, b) for a, b in zip(taus, taus[1:])]
    assert [not h for h in held] == sampled[1:]
