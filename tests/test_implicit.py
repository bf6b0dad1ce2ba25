"""The Rodas4 integrator (`octarm_app.kernels.implicit`, ``simulate(method="implicit")``).

Its order against a tight DOP853 reference (fixed steps, forced by breakpoints
on a uniform grid), its accuracy at the live engine's tolerances against
fixed-step RK4, its step count at the stiff corner of the live input box
against DP5(4)'s, its status codes and its dense output, and how its Jacobian
depends on the torque (why a closed loop takes a fresh one at every step).
"""

from __future__ import annotations

import numpy as np
import pytest

from octarm_app import simulate
from octarm_app.core.schedule import Schedule
from octarm_app.core.trajectory import SimulationError
from octarm_app.io.presets import load_preset
from octarm_app.kernels import implicit as kim
from octarm_app.kernels import integrators as ki
from octarm_app.kernels import layout
from octarm_app.live import inputs
from octarm_app.live.stepper import LIVE_ATOL, LIVE_RTOL

REF_RTOL, REF_ATOL = 1e-12, 1e-14  # the DOP853 reference


@pytest.fixture(scope="module")
def preset():
    return load_preset("octarm_interactive")


def _advance(y0, t_out, schedule, pvec, rtol, atol, h_init, max_steps=10**6, breaks=None, h_min=None):
    """ros_advance over t_out: (samples written, status, out_y, stats)."""
    out_y = np.zeros((t_out.shape[0], layout.N_STATE))
    out_tau = np.zeros((t_out.shape[0], layout.N_DOF))
    stats = np.zeros(4, dtype=np.int64)
    brk = schedule.breakpoints(float(t_out[-1])) if breaks is None else breaks
    h_min = ki.min_step(t_out[-1]) if h_min is None else h_min
    written, status = kim.ros_advance(
        y0, t_out, brk, pvec, schedule.table, rtol, atol, np.array([h_init]), h_min, max_steps,
        out_y, out_tau, stats, np.empty(layout.N_STATE + 1), kim.JACOBIAN_REUSE,
    )  # fmt: skip
    return written, status, out_y, stats


def _reference(params, y0, schedule, t_end, dt):
    ref = simulate(params, y0[:6], y0[6:], tau=schedule, t_end=t_end, dt=dt, method="scipy",
                   rtol=REF_RTOL, atol=REF_ATOL)  # fmt: skip
    return np.hstack([ref.q, ref.qd])


def _corner(preset):
    """The costliest corner of the live box: lightest, thinnest, no springs, most damping, -max torques."""
    params = preset.params.replace(
        mass=inputs.MASS.min,
        radius=inputs.RADIUS.min,
        stiffness=tuple(s.min for s in inputs.STIFFNESS),
        damping=tuple(s.max for s in inputs.DAMPING),
    )
    tau = [-spec.max for spec in inputs.tau_inputs(preset.torque_limits, preset.schedule(0.0))]
    return params, Schedule.constant(tau)


@pytest.mark.parametrize("driven", ["constant", "sine"])
def test_fixed_step_error_falls_at_order_four(preset, driven):
    """Steps forced onto a uniform grid (breakpoints, a tolerance never reached): error ~ h^4.

    The sine input makes the problem non-autonomous, so the df/dt terms of the
    method take part (a wrong d_i would leave it first order). The steps keep
    h |lambda| below about 3 for the arm's fastest mode (|lambda| ~ 600 / s):
    beyond, a Rosenbrock method shows the order reduction of stiff problems
    (about 3 here at 40 ms).
    """
    schedule = preset.schedule
    if driven == "sine":
        schedule = Schedule.from_dict(
            {"tau4": [{"kind": "sine", "value": 0.3, "amplitude": 0.4, "frequency": 3.0}],
             "tau1": [{"kind": "sine", "value": 0.0, "amplitude": 2.0, "frequency": 2.0, "phase": 0.5}]}
        )  # fmt: skip
    t_end = 0.4
    y0 = np.concatenate([preset.q0, preset.qd0 + 0.05])
    pvec = preset.params.to_vector()
    ref = _reference(preset.params, y0, schedule, t_end, t_end)[-1]
    errors = []
    steps = (0.005, 0.0025, 0.00125)
    for h in steps:
        n = round(t_end / h)
        grid = np.arange(n + 1) * h
        _, status, out_y, stats = _advance(
            y0, np.array([0.0, t_end]), schedule, pvec, 1e6, 1e6, h, breaks=grid[1:-1]
        )
        assert status == layout.STATUS_OK and stats[0] == n and stats[1] == 0
        errors.append(np.max(np.abs(out_y[1] - ref)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.5) and np.all(orders < 5.0), (errors, orders)


def test_error_follows_the_tolerance(preset):
    """Adaptive: a tolerance 100x tighter gives an error at least 10x smaller, below the tolerance scale."""
    t_end = 1.0
    y0 = np.concatenate([preset.q0, preset.qd0])
    t_out = np.arange(1001) * 1e-3
    ref = _reference(preset.params, y0, preset.schedule, t_end, 1e-3)
    pvec = preset.params.to_vector()
    err = []
    for rtol in (1e-5, 1e-7):
        written, status, out_y, _ = _advance(y0, t_out, preset.schedule, pvec, rtol, rtol * 1e-2, 1e-3)
        assert status == layout.STATUS_OK and written == t_out.shape[0]
        err.append(np.max(np.abs(out_y[:, :6] - ref[:, :6])))
    assert err[1] < err[0] / 10.0
    assert err[1] < 100 * 1e-7 * np.max(np.abs(ref[:, :6]))


def test_default_preset_is_at_least_as_accurate_as_rk4_at_1ms(preset):
    """At the live engine's tolerances, every sample of a 2 s run, against DOP853."""
    t_end, dt = 2.0, 1e-3
    ref = _reference(preset.params, np.concatenate([preset.q0, preset.qd0]), preset.schedule, t_end, dt)
    rk4 = simulate(preset.params, preset.q0, preset.qd0, tau=preset.schedule, t_end=t_end, dt=dt)
    imp = simulate(preset.params, preset.q0, preset.qd0, tau=preset.schedule, t_end=t_end, dt=dt,
                   method="implicit", rtol=LIVE_RTOL, atol=LIVE_ATOL)  # fmt: skip
    for name, traj in (("rk4", rk4), ("implicit", imp)):
        assert traj.q.shape == ref[:, :6].shape, name
    err_rk4 = np.abs(np.hstack([rk4.q, rk4.qd]) - ref).max(axis=0)
    err_imp = np.abs(np.hstack([imp.q, imp.qd]) - ref).max(axis=0)
    assert np.all(err_imp <= err_rk4), (err_imp, err_rk4)


def test_stiff_corner_takes_few_steps_where_dp54_takes_many(preset):
    """2 s at the costliest corner: Rodas4 within a small budget, DP5(4) spends 50x that budget early."""
    params, schedule = _corner(preset)
    y0 = np.concatenate([preset.q0, preset.qd0])
    pvec = params.to_vector()
    t_out = np.arange(2001) * 1e-3
    budget = 2000
    written, status, _, stats = _advance(y0, t_out, schedule, pvec, LIVE_RTOL, LIVE_ATOL, 1e-3, budget)
    # The -max torques press the sections to their minimum length: a physical stop, after a while.
    assert status in (layout.STATUS_OK, layout.STATUS_MIN_LENGTH)
    t_reached = t_out[written - 1]
    assert t_reached > 1.0
    out_y = np.zeros((t_out.shape[0], layout.N_STATE))
    dp_stats = np.zeros(3, dtype=np.int64)
    _, dp_status = ki.dp54_advance(
        y0, t_out, schedule.breakpoints(2.0), pvec, schedule.table, LIVE_RTOL, LIVE_ATOL,
        np.array([1e-3]), ki.min_step(2.0), 50 * budget, out_y, np.zeros((2001, 6)), dp_stats,
        np.empty(layout.N_STATE + 1),
    )  # fmt: skip
    assert dp_status == layout.STATUS_STEP_BUDGET  # 100,000 steps do not reach t_reached
    assert stats[0] + stats[1] < budget


def test_status_codes(preset):
    pvec = preset.params.to_vector()
    t_out = np.arange(101) * 1e-3
    y0 = np.concatenate([preset.q0, preset.qd0])
    bad = y0.copy()
    bad[7] = np.nan
    assert _advance(bad, t_out, preset.schedule, pvec, 1e-7, 1e-9, 1e-3)[:2] == (1, layout.STATUS_NONFINITE)
    short = y0.copy()
    short[1] = preset.params.min_length
    stopped = _advance(short, t_out, preset.schedule, pvec, 1e-7, 1e-9, 1e-3)
    assert stopped[:2] == (1, layout.STATUS_MIN_LENGTH)
    assert _advance(y0, t_out, preset.schedule, pvec, 1e-7, 1e-9, 1e-3, max_steps=3)[1] == (
        layout.STATUS_STEP_BUDGET
    )
    collapse = _advance(y0, t_out, preset.schedule, pvec, 1e-14, 1e-16, 1e-3, h_min=1e-3)
    assert collapse[1] == layout.STATUS_STEP_COLLAPSE
    # A section pressed to its minimum length: the physical stop, every sample before it valid.
    params, schedule = _corner(preset)
    with pytest.raises(SimulationError) as info:
        simulate(params, preset.q0, tau=schedule, t_end=3.0, method="implicit", rtol=1e-7, atol=1e-9)
    traj = info.value.trajectory
    assert info.value.status == layout.STATUS_MIN_LENGTH
    assert np.all(traj.q[:, :3] > params.min_length) and 0.5 < traj.t[-1] < 3.0


def test_dense_output_matches_the_step_ends(preset):
    """The order-3 polynomial of each accepted step equals the step's start and end states."""
    pvec = preset.params.to_vector()
    schedule = preset.schedule
    walk = kim.ros_walk()
    y0 = np.concatenate([preset.q0, preset.qd0])
    assert kim.ros_begin(0.0, y0, np.empty(0), pvec, schedule.table, 1e-2, walk) == layout.STATUS_OK
    y, y_prev, dense = walk[2], walk[3], walk[9]
    for _ in range(20):
        status = kim.ros_step(1.0, np.empty(0), pvec, schedule.table, 1e-6, 1e-8, 1e-14, 1000, 0.0, walk)
        assert status == layout.STATUS_OK
        start = np.array([kim.ros_interpolate(y_prev, y, dense, 0.0, j) for j in range(12)])
        end = np.array([kim.ros_interpolate(y_prev, y, dense, 1.0, j) for j in range(12)])
        np.testing.assert_allclose(start, y_prev, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(end, y, rtol=1e-14, atol=1e-15)
    # Between the ends, the samples keep the accuracy of the steps (against DOP853).
    t_end = 0.5
    ref = _reference(preset.params, y0, schedule, t_end, 1e-3)
    _, status, out_y, stats = _advance(y0, np.arange(501) * 1e-3, schedule, pvec, 1e-6, 1e-8, 1e-3)
    assert status == layout.STATUS_OK and stats[0] < 250  # most samples come from the polynomial
    assert np.max(np.abs(out_y[:, :6] - ref[:, :6])) < 100 * 1e-6 * np.max(np.abs(ref[:, :6]))


def test_progress_chunks_take_the_same_steps(preset):
    def run(progress):
        return simulate(preset.params, preset.q0, preset.qd0, tau=preset.schedule, t_end=1.2,
                        method="implicit", progress=progress)  # fmt: skip

    runs = [run(None), run(lambda done, end: None)]
    assert np.array_equal(runs[0].q, runs[1].q) and np.array_equal(runs[0].qd, runs[1].qd)
    assert runs[0].info["steps"] == runs[1].info["steps"] and runs[0].info["method"] == "implicit"


def test_lu_solves_a_pivoting_system():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(12, 12))
    a[0, 0] = 0.0  # the first column needs a row exchange
    x = rng.normal(size=12)
    b = a @ x
    lu, piv = a.copy(), np.empty(12, dtype=np.int64)
    assert kim.lu_factor(lu, piv)
    kim.lu_solve(lu, piv, b)
    np.testing.assert_allclose(b, x, rtol=1e-10)
    singular = np.zeros((12, 12))
    assert not kim.lu_factor(singular, piv)


def test_the_engine_probes_rodas4_when_dp54_is_costly_but_not_while_it_compiles():
    from octarm_app.live import integrator_choice as ic

    choice = ic.IntegratorChoice()
    choice.update(ic.ADAPTIVE, rhs=600_000, steps=100_000, advanced=0.01, t=0.01)  # a stiff tick
    assert choice.pick(0.01, 0.01)[0] == ic.IMPLICIT  # never measured: probe it
    ic.IMPLICIT_COMPILING.set()
    try:
        assert choice.pick(0.01, 0.01) == (ic.ADAPTIVE, None)
    finally:
        ic.IMPLICIT_COMPILING.clear()
    choice.update(ic.IMPLICIT, rhs=2_000, steps=100, advanced=0.01, t=0.02)  # the probe wins
    assert choice.current == ic.IMPLICIT


def test_the_jacobian_depends_on_the_torque_through_m_inverse(preset):
    """Why a closed loop cannot keep one Jacobian across its samples for free: q'' = M(q)^-1 (tau - ...),
    so a torque change dtau changes d q''/dq_l by -M^-1 (dM/dq_l) M^-1 dtau, and d q''/dq' not at all.
    `rate_jacobian` (forward differences) against that, dM/dq from `mass_matrix_derivatives` (complex
    step, an independent route)."""
    from octarm_app.core.model import mass_matrix, mass_matrix_derivatives
    from octarm_app.core.schedule import constant_table

    params = preset.params
    pvec = params.to_vector()
    y = np.array([0.3, 0.25, 0.2, 1.0, -2.0, 3.0, 0.1, 0.0, -0.1, 0.5, 0.2, -0.3])
    tau_a = np.array([0.1, -0.2, 0.3, 1e-3, -2e-3, 1e-3])
    dtau = np.array([0.5, 0.3, -0.4, 2e-3, 1e-3, -1e-3])

    def jacobian(tau):
        table = constant_table(tau)
        f0, yp, fp = np.empty(12), np.empty(12), np.empty(12)
        scratch = (np.empty(6), np.empty((6, 6)), np.empty(6), np.empty(6), np.empty(6))
        assert ki.state_rate(0.0, y, pvec, table, False, scratch[0], f0, *scratch[1:])
        jac = np.empty((6, 12))
        assert kim.rate_jacobian(0.0, y, f0, pvec, table, jac, yp, fp, *scratch)
        return jac

    jac_a = jacobian(tau_a)
    change = jacobian(tau_a + dtau) - jac_a
    m_inv = np.linalg.inv(mass_matrix(y[:6], params))
    dM = mass_matrix_derivatives(y[:6], params)
    expected = np.stack([-m_inv @ dM[l] @ m_inv @ dtau for l in range(6)], axis=1)
    # Forward differences with steps of sqrt(eps) |y_j| round to about sqrt(eps) = 1.5e-8 of the
    # Jacobian's largest entries (measured 0.4e-8 on the q block, 1.8e-8 on the q' block's zero):
    # 1e-7 of them, which is 5e-5 of the expected change (a wrong formula misses by all of it).
    noise = 1e-7 * np.abs(jac_a).max()
    assert np.abs(expected).max() > 1e4 * noise
    np.testing.assert_allclose(change[:, :6], expected, rtol=0, atol=noise)
    np.testing.assert_allclose(change[:, 6:], 0.0, rtol=0, atol=noise)
