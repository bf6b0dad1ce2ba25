"""Trajectories: energy conservation and balance, integrators against the SciPy reference, inputs.

The SciPy path (method="scipy", DOP853 at rtol 1e-12, atol 1e-14) is the
reference for the Numba integrators; its own accuracy is checked by the energy
balance test (which it passes to ~1e-12).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import octarm_app as oa
from octarm_app import Schedule, Segment, SimulationError
from octarm_app.kernels import layout

REF_TOL = dict(rtol=1e-12, atol=1e-14)

# A generic bent state with motion in every coordinate (the paper never passes through straight).
Q0 = np.array([0.3, 0.4, 0.35, 1.0, -2.0, 1.5])
QD0 = np.array([0.05, -0.04, 0.03, 0.8, -0.6, 1.2])


def _scaled_rate(traj):
    """Largest rate of the run in natural units [1/s]: |d_i'| / d_i and |theta_i'| = |k_i' d_i + k_i d_i'|."""
    d = traj.q[:, :3]
    theta_rate = traj.qd[:, 3:] * d + traj.q[:, 3:] * traj.qd[:, :3]
    return float(max(np.max(np.abs(traj.qd[:, :3]) / d), np.max(np.abs(theta_rate))))


def _state_error(a, b):
    return float(max(np.max(np.abs(a.q - b.q)), np.max(np.abs(a.qd - b.qd))))


# --------------------------------------------------------------------------- 4a. kinetic energy conserved

# tau = D = K = g = 0, with both mass distributions.
FREE = {
    "uniform": oa.ArmParams(mass=1.0, radius=0.03),
    "per_section": oa.ArmParams(
        mass=1.0, radius=0.03, mass_distribution="per_section", section_masses=(0.5, 0.3, 0.2)
    ),
}


@pytest.mark.parametrize("distribution", list(FREE))
def test_free_motion_conserves_kinetic_energy_rk4(distribution, errlog, record_property):
    """With tau = D = K = g = 0, K is constant along a 10 s RK4 trajectory (dt = 1e-3).

    RK4's global error is ~ C T omega^5 dt^4 with omega the rate of the motion:
    C = 1/120 for the phase of a linear oscillator (its energy error is smaller
    still); in this nonlinear flow harmonics and lever arms make the effective
    constant larger (~0.08, from the dt = 8 ms run). omega is taken as the largest
    rate of the run in natural units (|d_i'| / d_i, |theta_i'|; computed from the
    samples, ~0.7 /s here) and the tolerance as T omega^5 dt^4 (C = 1) plus a
    rounding floor 1e-13 (~ sqrt(10^4 steps) eps). A bias force that is not the
    Euler-Lagrange one of M does work (h . q' != 1/2 q'^T M' q') and drifts K at
    first order in its error. That the drift is RK4's truncation error is checked
    where it dominates rounding: from dt = 4 ms to 8 ms it must grow by a factor
    in [12, 20] (ideal 2^4 = 16).
    """
    T = 10.0
    p = FREE[distribution]
    runs = {dt: oa.simulate(p, Q0, QD0, None, t_end=T, dt=dt, method="rk4") for dt in (1e-3, 4e-3, 8e-3)}
    drift = {}
    for dt, tr in runs.items():
        K = tr.kinetic_energy
        drift[dt] = float(np.max(np.abs(K - K[0])) / K[0])
    omega = _scaled_rate(runs[1e-3])
    tol = T * omega**5 * 1e-3**4 + 1e-13
    record_property("kinetic_energy_drift_rk4", drift[1e-3])
    print(f"RK4 dt=1e-3 relative drift of K over 10 s: {drift[1e-3]:.3e} (omega {omega:.3g}, tol {tol:.2e})")
    errlog.check(f"K drift, free motion, RK4 dt=1e-3 (rel), {distribution}", drift[1e-3], tol)
    errlog.note("K drift ratio dt 8 ms / 4 ms (RK4 order)", drift[8e-3] / drift[4e-3])
    assert 12.0 <= drift[8e-3] / drift[4e-3] <= 20.0, drift


@pytest.mark.parametrize("distribution", list(FREE))
def test_free_motion_conserves_kinetic_energy_adaptive(distribution, errlog, record_property):
    """With tau = D = K = g = 0, K is constant along a 10 s adaptive DP5(4) run (rtol 1e-8).

    Each accepted step commits a local error below rtol (relative, RMS norm);
    these add at most linearly, and K is quadratic in the state, so the drift is
    bounded by ~2 n_steps rtol (n_steps from the run's info, ~120). The same run
    at rtol 1e-10 must drift less (tolerance proportionality).
    """
    p = FREE[distribution]
    tr = oa.simulate(p, Q0, QD0, None, t_end=10.0, dt=1e-2, method="adaptive", rtol=1e-8)
    K = tr.kinetic_energy
    drift = float(np.max(np.abs(K - K[0])) / K[0])
    tol = 2.0 * tr.info["steps"] * 1e-8
    record_property("kinetic_energy_drift_adaptive", drift)
    print(f"adaptive rtol=1e-8 relative drift of K over 10 s: {drift:.3e} ({tr.info['steps']} steps)")
    errlog.check(f"K drift, free motion, adaptive rtol=1e-8 (rel), {distribution}", drift, tol)
    tight = oa.simulate(p, Q0, QD0, None, t_end=10.0, dt=1e-2, method="adaptive", rtol=1e-10)
    Kt = tight.kinetic_energy
    assert np.max(np.abs(Kt - Kt[0])) / Kt[0] < drift


# --------------------------------------------------------------------------- 4b. energy balance

BALANCE_PARAMS = oa.ArmParams(
    mass=1.0,
    radius=0.08,
    stiffness=(20.0, 20.0, 20.0, 0.01, 0.01, 0.01),
    damping=(0.5, 0.5, 0.5, 1e-3, 1e-3, 1e-3),
    rest_pose=(0.3, 0.3, 0.3, 0.5, 0.5, 0.5),
    gravity=(0.0, -9.81),
)
BALANCE_TAU = Schedule(
    (
        (Segment("sine", 0.0, amplitude=1.5, frequency=0.7),),
        (),
        (Segment("sine", 0.2, amplitude=1.0, frequency=1.3, phase=0.4),),
        (Segment("sine", 0.0, amplitude=0.02, frequency=0.5),),
        (),
        (Segment("sine", 0.0, amplitude=0.01, frequency=1.1),),
    )
)


def _simpson_cumulative(f, h):
    """Composite Simpson integral of samples f (uniform step h) from 0 to every even sample."""
    pieces = h / 3.0 * (f[0:-2:2] + 4.0 * f[1:-1:2] + f[2::2])
    return np.concatenate([[0.0], np.cumsum(pieces)])


@pytest.mark.parametrize("distribution", ["uniform", "per_section"])
def test_energy_balance_with_springs_damping_gravity_and_inputs(distribution, errlog, record_property):
    """K + U changes by exactly the work of tau minus the damping loss (MODEL.md invariant 3).

    E(t) - E(0) = int_0^t (tau - D q') . q' dt, along a SciPy reference run
    (DOP853, rtol 1e-12, atol 1e-14, samples every 1 ms over 4 s) with springs,
    damping, gravity and smooth time-varying inputs on all channel types.
    E = K + U from energy(); the work integral is computed here from the samples
    by composite Simpson (h = 1 ms), independently of the package's checks module.

    Tolerances: Simpson's error is <= T h^4 max|P''''| / 180; max|P''''| is
    estimated from 4th differences of the sampled power P (times 2 for safety),
    plus a floor 1e-10 relative for the reference's own error (rtol 1e-12). The
    Richardson-extrapolated quadrature (S_h + (S_h - S_2h) / 15, error O(h^6))
    must balance to 1e-10 relative: that checks the model's energy balance far
    below the quadrature error of plain Simpson.
    """
    dt, T = 1e-3, 4.0
    p = BALANCE_PARAMS
    if distribution == "per_section":
        p = p.replace(mass_distribution="per_section", section_masses=(0.45, 0.35, 0.2))
    tr = oa.simulate(p, Q0, QD0, BALANCE_TAU, t_end=T, dt=dt, method="scipy", **REF_TOL)
    E = tr.kinetic_energy + tr.potential_energy
    power = np.einsum("ij,ij->i", tr.tau - np.asarray(p.damping) * tr.qd, tr.qd)
    W = _simpson_cumulative(power, dt)  # at t[::2]
    W2 = _simpson_cumulative(power[::2], 2 * dt)  # at t[::4]
    scale = max(np.max(np.abs(E - E[0])), np.max(np.abs(W)), np.max(tr.kinetic_energy))
    p4 = np.max(np.abs(np.diff(power, 4))) / dt**4
    simpson_bound = 2.0 * T * dt**4 * p4 / 180.0 / scale + 1e-10
    balance = np.max(np.abs(E[::2] - E[0] - W)) / scale
    rich = np.max(np.abs(E[::4] - E[0] - (W[::2] + (W[::2] - W2) / 15.0))) / scale
    record_property("energy_balance_simpson", balance)
    record_property("energy_balance_richardson", rich)
    print(f"energy balance: Simpson {balance:.3e} (bound {simpson_bound:.2e}), Richardson {rich:.3e}")
    errlog.check(f"energy balance, Simpson (rel), {distribution}", balance, simpson_bound)
    errlog.check(f"energy balance, Richardson-Simpson (rel), {distribution}", rich, 1e-10)


# --------------------------------------------------------------------------- 8. integrators vs SciPy

PAPER = oa.ArmParams(mass=1.0, radius=0.03)
PAPER_Q0 = np.array([0.3, 0.3, 0.3, 1.0, 1.0, 1.0])
PAPER_TAU = np.array([0.0, 0.0, 1e-4, 0.0, 0.0, 0.0])  # tau_3 = 1e-4 N over the whole 5 s run

# Springs and damping chosen non-stiff for RK4 at dt = 1 ms (modes up to ~16 rad/s, decay rates up
# to ~50 /s, so omega dt, lambda dt <= 0.05): a correct RK4 reaches ~2e-8 here (see
# test_rk4_with_left_limit_inputs_meets_the_tolerance).
SPRINGY = oa.ArmParams(
    mass=1.0,
    radius=0.03,
    stiffness=(2.0, 2.0, 2.0, 0.005, 0.005, 0.005),
    damping=(0.5, 0.5, 0.5, 1e-3, 1e-3, 1e-3),
    rest_pose=(0.3, 0.3, 0.3, 1.0, 1.0, 1.0),
)
STEP_ON_OFF = Schedule(
    (
        (),
        (),
        (Segment("step", 0.2, start=1.0, end=3.0),),
        (),
        (),
        (Segment("step", 1e-3, start=1.0, end=3.0),),
    )
)
# The paper's step extension written as a preset would write it: a step that ends at t_end = 5 s.
PAPER_PRESET_TAU = Schedule(((), (), (Segment("step", 1e-4, start=0.0, end=5.0),), (), (), ()))

INTEGRATORS = {"rk4": dict(method="rk4"), "adaptive": dict(method="adaptive", rtol=1e-8)}
SCENARIOS = {
    "paper_step_extension": (PAPER, PAPER_Q0, PAPER_TAU),
    "paper_step_extension_preset": (PAPER, PAPER_Q0, PAPER_PRESET_TAU),
    "step_on_1_off_3_springs": (SPRINGY, PAPER_Q0, STEP_ON_OFF),
}


@pytest.fixture(scope="module")
def scipy_reference():
    cache = {}

    def get(name):
        if name not in cache:
            p, q0, tau = SCENARIOS[name]
            cache[name] = oa.simulate(p, q0, None, tau, t_end=5.0, dt=1e-3, method="scipy", **REF_TOL)
        return cache[name]

    return get


@pytest.mark.parametrize(
    "scenario,integrator",
    [
        ("paper_step_extension", "rk4"),
        ("paper_step_extension", "adaptive"),
        ("paper_step_extension_preset", "rk4"),
        ("paper_step_extension_preset", "adaptive"),
        ("step_on_1_off_3_springs", "rk4"),
        ("step_on_1_off_3_springs", "adaptive"),
    ],
)
def test_integrators_match_scipy_reference(scenario, integrator, scipy_reference, errlog, record_property):
    """RK4 (dt = 1e-3) and adaptive DP5(4) (rtol 1e-8) track the DOP853 reference to 1e-7 (max |state| error).

    Scenarios: the paper's 5 s step extension (tau_3 = 1e-4 N, all else zero,
    q0 = [0.3]*3 + [1]*3: bent, never straight) with the input on for the whole
    run, the same written as a preset (a step ending at t = 5 s), and a schedule
    with discontinuities (steps on at t = 1 s, off at t = 3 s on tau_3 and tau_6)
    with springs and damping. Errors over every sample of q and q'.
    1e-7 is the required tolerance: RK4's error at dt = 1e-3 is ~1e-12 for the
    paper scenario and ~2e-8 for the springy one when the inputs are handled
    correctly (test_rk4_with_left_limit_inputs_meets_the_tolerance), the adaptive
    run's ~3e-9 (rtol 1e-8), the reference's < 1e-9 (an rtol 1e-11 rerun
    differs from it by 6.5e-10).
    """
    p, q0, tau = SCENARIOS[scenario]
    ref = scipy_reference(scenario)
    tr = oa.simulate(p, q0, None, tau, t_end=5.0, dt=1e-3, **INTEGRATORS[integrator])
    assert np.array_equal(tr.t, ref.t)
    err = _state_error(tr, ref)
    record_property("max_state_error", err)
    print(f"{scenario} / {integrator}: max state error vs DOP853 {err:.3e}")
    errlog.check(f"{integrator} vs DOP853: {scenario}", err, 1e-7)


def _rk4_left_limit(p, q0, schedule, t_end, dt):
    """Plain-Python classical RK4 over forward_dynamics; the k4 stage of each step takes the input's
    left limit at the step end (tau(t_(n+1) - 0)), as the input is on [t_n, t_(n+1)) only."""
    n = round(t_end / dt)
    breaks = set(schedule.breakpoints(t_end + dt).tolist())

    def f(y, tau):
        return np.concatenate([y[6:], oa.forward_dynamics(y[:6], y[6:], tau, p)])

    y = np.concatenate([q0, np.zeros(6)])
    out = [y]
    for j in range(n):
        t = j * dt
        t1 = (j + 1) * dt
        tau_end = schedule(np.nextafter(t1, 0.0)) if t1 in breaks else schedule(t1)
        k1 = f(y, schedule(t))
        k2 = f(y + 0.5 * dt * k1, schedule(t + 0.5 * dt))
        k3 = f(y + 0.5 * dt * k2, schedule(t + 0.5 * dt))
        k4 = f(y + dt * k3, tau_end)
        y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(y)
    return np.array(out)


def test_rk4_with_left_limit_inputs_meets_the_tolerance(scipy_reference, errlog):
    """An independent RK4 with left-limit inputs at breaks meets 1e-7, and the package's RK4 is that method.

    A plain-Python RK4 (over the package's forward_dynamics) that evaluates its
    last stage with the input's left limit at a break tracks the DOP853
    reference of the step on/off scenario to < 1e-7 (so the tolerance of
    test_integrators_match_scipy_reference is reachable at dt = 1 ms), and the
    package's rk4 run equals it to 1e-11 (rounding over 5000 steps; same method).
    Regression (fails on commit 10c0f54 and earlier): the package's RK4 took the input after the jump
    in the k4 stage of the step ending at a break (first order there), and was
    off by 9e-3 in this scenario.
    """
    p, q0, tau = SCENARIOS["step_on_1_off_3_springs"]
    ref = scipy_reference("step_on_1_off_3_springs")
    y = _rk4_left_limit(p, q0, tau, 5.0, 1e-3)
    err = float(max(np.max(np.abs(y[:, :6] - ref.q)), np.max(np.abs(y[:, 6:] - ref.qd))))
    errlog.check("left-limit RK4 (test's own) vs DOP853: step on/off", err, 1e-7)
    tr = oa.simulate(p, q0, None, tau, t_end=5.0, dt=1e-3, method="rk4")
    same = float(max(np.max(np.abs(y[:, :6] - tr.q)), np.max(np.abs(y[:, 6:] - tr.qd))))
    errlog.check("package rk4 vs test's own left-limit RK4", same, 1e-11)


def test_rk4_is_fourth_order_on_smooth_inputs(errlog):
    """RK4's error against the reference falls by ~16 when dt halves (smooth inputs, springs, damping).

    Errors at dt = 4 ms and 2 ms over 2 s vs DOP853 (rtol 1e-12); the ratio must
    be in [12, 20] (ideal 2^4 = 16; higher-order terms shift it by ~(omega dt)^2).
    """
    p = BALANCE_PARAMS
    ref = oa.simulate(p, Q0, QD0, BALANCE_TAU, t_end=2.0, dt=4e-3, method="scipy", **REF_TOL)
    errs = []
    for dt in (4e-3, 2e-3):
        tr = oa.simulate(p, Q0, QD0, BALANCE_TAU, t_end=2.0, dt=dt, method="rk4")
        s = round(4e-3 / dt)
        errs.append(max(np.max(np.abs(tr.q[::s] - ref.q)), np.max(np.abs(tr.qd[::s] - ref.qd))))
    ratio = errs[0] / errs[1]
    errlog.note("RK4 error ratio dt -> dt/2 (smooth)", ratio)
    assert 12.0 <= ratio <= 20.0, (errs, ratio)


# --------------------------------------------------------------------------- 9. leaving the domain


COLLAPSE_TAU = [-5.0, 0, 0, 0, 0, 0]  # pulls section 1 shut: d1 ~ 0.3 - 11 t^2 [m]


@pytest.mark.parametrize(
    "method,min_length,t_end",
    [
        ("rk4", 0.01, 2.0),
        ("adaptive", 0.01, 2.0),
        ("scipy", 0.01, 2.0),
        # A large min_length, reached well before the singular d1 -> 0 and before t_end.
        ("rk4", 0.2, 0.12),
        ("adaptive", 0.2, 0.12),
        ("scipy", 0.2, 0.12),
    ],
)
def test_collapse_raises_simulation_error_with_valid_samples(method, min_length, t_end):
    """A large negative tau_1 collapses section 1: SimulationError, valid samples kept (MODEL.md, Validity).

    The error says which section and why (status STATUS_MIN_LENGTH, message names
    d1); .trajectory holds the samples up to the stop: a prefix of the time grid,
    all finite (state, inputs, tip, energies), every d_i > min_length, and it
    stops at the collapse (d1 shrinking, within 0.1 m of min_length) before t_end.
    """
    p = oa.ArmParams(mass=1.0, radius=0.03, min_length=min_length)
    kwargs = dict(rtol=1e-8) if method != "rk4" else {}
    with pytest.raises(SimulationError) as exc:
        oa.simulate(p, PAPER_Q0, None, COLLAPSE_TAU, t_end=t_end, dt=1e-3, method=method, **kwargs)
    err = exc.value
    assert err.status == layout.STATUS_MIN_LENGTH
    assert "d1" in str(err)
    tr = err.trajectory
    n = len(tr)
    assert 2 <= n < round(t_end / 1e-3) + 1
    assert np.array_equal(tr.t, np.arange(n) * 1e-3)
    for arr in (tr.t, tr.q, tr.qd, tr.tau, tr.tip, tr.kinetic_energy, tr.potential_energy):
        assert np.all(np.isfinite(arr))
    assert np.all(tr.q[:, :3] > p.min_length)
    assert tr.qd[-1, 0] < 0 and tr.q[-1, 0] < min_length + 0.1
    assert tr.info["status"] == str(err)


class _AbortError(Exception):
    pass


def test_scipy_path_stops_at_the_domain_boundary(monkeypatch):
    """method="scipy" stops integrating soon after a section reaches min_length.

    The model is evaluated through octarm_app.kernels.integrators.state_rate; a wrapper
    counts evaluations at states with some d_i <= min_length (outside the model's
    domain). A terminal event needs at most a few steps' stages there (<= 1000);
    the wrapper aborts the run after 20000 such evaluations so that the test
    stays cheap. Regression (fails on commit 10c0f54 and earlier): solve_ivp integrated the collapsed,
    singular model on (M not SPD; the RHS silently reused a stale q'') to the
    end of the piece: ~8e6 RHS calls, ~80 s, for this 2 s run.
    """
    from octarm_app.kernels import integrators as ki

    p = oa.ArmParams(mass=1.0, radius=0.03)
    real = ki.state_rate
    outside = [0]

    def counting_rhs(t, y, *rest):
        if np.min(y[:3]) <= p.min_length:
            outside[0] += 1
            if outside[0] > 20000:
                raise _AbortError(f"{outside[0]} evaluations outside the domain, d = {y[:3]}")
        return real(t, y, *rest)

    monkeypatch.setattr(ki, "state_rate", counting_rhs)
    with pytest.raises(SimulationError) as exc:
        oa.simulate(p, PAPER_Q0, None, COLLAPSE_TAU, t_end=2.0, dt=1e-3, method="scipy", rtol=1e-8)
    assert exc.value.status == layout.STATUS_MIN_LENGTH
    assert outside[0] <= 1000


# --------------------------------------------------------------------------- inputs


@given(t=st.floats(0.0, 6.0))
@settings(max_examples=80)
def test_schedule_values(t):
    """Schedule(t) equals the Segment formulas written out here (each segment acts on [start, end))."""
    sched = Schedule(
        (
            (Segment("constant", 0.7),),
            (Segment("step", -1.5, start=1.0, end=3.0),),
            (Segment("ramp", 0.5, start=0.5, end=2.5, end_value=-1.0),),
            (Segment("sine", 0.1, start=1.0, end=5.0, amplitude=0.3, frequency=0.8, phase=0.2),),
            (Segment("smooth_pulse", 2.0, start=1.0, end=4.0, rise=0.5),),
            (Segment("step", 1.0, start=0.0, end=2.0), Segment("step", 3.0, start=2.0, end=4.0)),
        )
    )
    expected = np.zeros(6)
    expected[0] = 0.7
    expected[1] = -1.5 if 1.0 <= t < 3.0 else 0.0
    expected[2] = 0.5 + (-1.0 - 0.5) * (t - 0.5) / 2.0 if 0.5 <= t < 2.5 else 0.0
    expected[3] = 0.1 + 0.3 * math.sin(2 * math.pi * 0.8 * (t - 1.0) + 0.2) if 1.0 <= t < 5.0 else 0.0
    if 1.0 <= t < 4.0:
        x = min((t - 1.0) / 0.5, (4.0 - t) / 0.5, 1.0)
        expected[4] = 2.0 * (3 * x**2 - 2 * x**3)
    expected[5] = 1.0 if t < 2.0 else (3.0 if t < 4.0 else 0.0)
    np.testing.assert_allclose(sched(t), expected, rtol=1e-14, atol=1e-15)
    assert sorted(sched.breakpoints(10.0)) == [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0]


def test_trajectory_records_schedule_samples_and_outputs():
    """Trajectory.tau is the schedule at the sample times; tip and energies are those of each sample."""
    tr = oa.simulate(SPRINGY, PAPER_Q0, QD0, STEP_ON_OFF, t_end=4.0, dt=1e-3, method="rk4")
    np.testing.assert_array_equal(tr.tau, np.array([STEP_ON_OFF(t) for t in tr.t]))
    for j in range(0, len(tr), 397):
        assert tr.tip[j].tolist() == list(oa.tip_pose(tr.q[j]))
        kin, pot = oa.energy(tr.q[j], tr.qd[j], SPRINGY)
        assert (tr.kinetic_energy[j], tr.potential_energy[j]) == (kin, pot)


def test_callable_input_is_a_zero_order_hold():
    """A callable tau(t, q, qd) is sampled at each output time and held over the interval.

    The recorded tau at every sample equals the callable evaluated at that
    sample's state (a PD controller here); a callable returning a constant gives
    the constant-input trajectory to rounding (1e-13 relative).
    """
    target = np.array([0.35, 0.3, 0.32, 0.8, 1.0, 1.2])

    def pd(t, q, qd):
        return (
            -np.array([2, 2, 2, 0.02, 0.02, 0.02]) * (q - target)
            - 0.1 * np.array([1, 1, 1, 0.01, 0.01, 0.01]) * qd
        )

    tr = oa.simulate(PAPER, PAPER_Q0, None, pd, t_end=0.5, dt=1e-3, method="rk4")
    expected = np.array([pd(t, q, qd) for t, q, qd in zip(tr.t, tr.q, tr.qd)])
    np.testing.assert_array_equal(tr.tau, expected)
    const = oa.simulate(PAPER, PAPER_Q0, QD0, lambda t, q, qd: PAPER_TAU, t_end=0.5, dt=1e-3, method="rk4")
    plain = oa.simulate(PAPER, PAPER_Q0, QD0, PAPER_TAU, t_end=0.5, dt=1e-3, method="rk4")
    np.testing.assert_allclose(const.q, plain.q, rtol=1e-13, atol=0)
    np.testing.assert_allclose(const.qd, plain.qd, rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("method", ["rk4", "adaptive"])
def test_progress_callback(method):
    """progress(t_done, t_end) is called after each chunk with increasing times ending at t_end.

    The chunked run is the same arithmetic as the unchunked one (bit-identical): RK4 restarts
    from the last sample, the adaptive method carries its steps over (tests/test_progress_invariance.py).
    """
    calls = []
    kw = INTEGRATORS[method]
    tr = oa.simulate(
        SPRINGY,
        PAPER_Q0,
        QD0,
        STEP_ON_OFF,
        t_end=3.0,
        dt=1e-3,
        progress=lambda a, b: calls.append((a, b)),
        **kw,
    )
    plain = oa.simulate(SPRINGY, PAPER_Q0, QD0, STEP_ON_OFF, t_end=3.0, dt=1e-3, **kw)
    done = [a for a, _ in calls]
    assert len(calls) >= 2
    assert all(b == 3.0 for _, b in calls)
    assert done == sorted(done) and done[-1] == 3.0
    assert np.array_equal(tr.q, plain.q) and np.array_equal(tr.qd, plain.qd)
    assert _state_error(tr, plain) < 1e-7


def test_check_trajectory_reports_model_checks(errlog):
    """octarm_app.core.checks.check_trajectory on a damped, forced run: det M > 0, lengths, energy balance.

    Its energy balance uses the trapezoidal rule (error <= T h^2 max|P''| / 12,
    estimated here from 2nd differences of the power, x2, relative to the
    energy scale, plus 1e-9 for the adaptive run's rtol 1e-10).
    """
    from octarm_app.core.checks import check_trajectory

    p, dt, T = BALANCE_PARAMS, 2e-3, 2.0
    tr = oa.simulate(p, Q0, QD0, BALANCE_TAU, t_end=T, dt=dt, method="adaptive", rtol=1e-10, atol=1e-12)
    ch = check_trajectory(tr, max_samples=50)
    assert ch.min_det_mass_matrix > 0
    assert ch.min_section_length == float(np.min(tr.q[:, :3]))
    assert ch.samples_checked == 50
    power = np.einsum("ij,ij->i", tr.tau - np.asarray(p.damping) * tr.qd, tr.qd)
    E = tr.kinetic_energy + tr.potential_energy
    scale = max(np.max(np.abs(tr.kinetic_energy)), np.max(np.abs(E - E[0])))
    bound = 2 * T * dt**2 * np.max(np.abs(np.diff(power, 2))) / dt**2 / 12 / scale + 1e-9
    errlog.check("checks.energy_balance_error (trapezoid)", ch.energy_balance_error, bound)
