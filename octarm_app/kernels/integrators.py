"""Numba integrator loops: fixed-step RK4 and adaptive Dormand-Prince 5(4).

Every call passes the flag ``left`` of `tau_at` and `state_rate` as
``bool(...)``, never a bare ``True`` or ``False``: Numba compiles a separate
copy of a kernel for each literal value it is called with, and each copy of
`state_rate` holds the whole dynamics (`arm.arm_terms` inlined), so literal
flags cost a first start three compiles of it instead of one. Rows are
copied with loops rather than slice assignments (``out[i, :] = y``), whose
shape check brings in Numba's error-message formatting: seconds of compile
for a kernel that never raises.

The state is y = [q, q'] (12 entries). The inputs tau(t) come from a schedule
table (`octarm_app.core.schedule.Schedule.table`), evaluated by `inputs.inputs_at`, so a
whole trajectory runs without returning to Python. Each loop stops at the
first sample where the state fails `state_status` and reports why.

The adaptive method has one step-size controller, `dp54_step`, which moves a
walk (`dp54_walk`: the state, stages, dense output, clock and counts) by one
accepted step; `dp54_samples` (behind `dp54_advance`: `simulate`, the closed
loop, the live engine) and `batch.dp54_summary` (the sweeps) only sample its
steps. A walk can be advanced sample range by sample range and takes the
same steps as in one call.
Compiled with the options of `_jit`: nogil, and no fastmath, since
`state_status` and the step control rely on NaN and inf behaving as IEEE 754
says.
"""

import math

import numpy as np

from ._jit import inlined_kernel, kernel
from .arm import forward_dynamics_into
from .inputs import inputs_at, tau_at
from .layout import (
    N_DOF,
    N_STATE,
    P_MIN_LENGTH,
    STATUS_MIN_LENGTH,
    STATUS_NONFINITE,
    STATUS_NOT_SPD,
    STATUS_OK,
    STATUS_STEP_BUDGET,
    STATUS_STEP_COLLAPSE,
)


@kernel
def state_status(y, pvec):
    """STATUS_OK, or why the state y = [q, q'] cannot be integrated further."""
    for j in range(N_STATE):
        if not math.isfinite(y[j]):
            return STATUS_NONFINITE
    for j in range(3):
        if y[j] <= pvec[P_MIN_LENGTH]:
            return STATUS_MIN_LENGTH
    return STATUS_OK


@kernel
def state_rate(t, y, pvec, table, left, tau, ydot, M, bias, G, rhs):
    """y' = [q', q''] at time t (inputs from the left if ``left``); False if M is not positive definite.

    The inputs come from `inputs.inputs_at`, which also writes the point forces in effect at t into
    pvec's load rows (a schedule can drive them). tau (6), M (6, 6), bias (6: the bias forces
    h(q, q')), G (6) and rhs (6): scratch.
    """
    inputs_at(t, table, tau, left, pvec)
    for j in range(N_DOF):
        ydot[j] = y[N_DOF + j]
    return forward_dynamics_into(y[:N_DOF], y[N_DOF:], tau, pvec, ydot[N_DOF:], M, bias, G, rhs)


@kernel
def rk4_integrate(y0, t_grid, pvec, table, out_y, out_tau):
    """Classical RK4 stepping from sample to sample of t_grid (fixed step in practice).

    out_y (n, 12) and out_tau (n, 6) receive the samples, the initial one
    first. Returns (samples written, status); the samples are valid up to the
    first state that fails `state_status`, which is not written.
    """
    M = np.empty((N_DOF, N_DOF))
    bias = np.empty(N_DOF)
    G = np.empty(N_DOF)
    rhs = np.empty(N_DOF)
    tau = np.empty(N_DOF)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    y = y0.copy()
    ytmp = np.empty(N_STATE)
    status = state_status(y, pvec)
    for j in range(N_STATE):  # a loop, not a slice: see the module docstring
        out_y[0, j] = y[j]
    tau_at(t_grid[0], table, out_tau[0], bool(False))
    if status != STATUS_OK:
        return 1, status
    n_steps = t_grid.shape[0] - 1
    for n in range(n_steps):
        t = t_grid[n]
        dt = t_grid[n + 1] - t
        ok = state_rate(t, y, pvec, table, bool(False), tau, k1, M, bias, G, rhs)
        for j in range(N_STATE):
            ytmp[j] = y[j] + 0.5 * dt * k1[j]
        ok &= state_rate(t + 0.5 * dt, ytmp, pvec, table, bool(False), tau, k2, M, bias, G, rhs)
        for j in range(N_STATE):
            ytmp[j] = y[j] + 0.5 * dt * k2[j]
        ok &= state_rate(t + 0.5 * dt, ytmp, pvec, table, bool(False), tau, k3, M, bias, G, rhs)
        for j in range(N_STATE):
            ytmp[j] = y[j] + dt * k3[j]
        ok &= state_rate(t_grid[n + 1], ytmp, pvec, table, bool(True), tau, k4, M, bias, G, rhs)
        if not ok:
            return n + 1, STATUS_NOT_SPD
        for j in range(N_STATE):
            y[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        status = state_status(y, pvec)
        if status != STATUS_OK:
            return n + 1, status
        for j in range(N_STATE):
            out_y[n + 1, j] = y[j]
        tau_at(t_grid[n + 1], table, out_tau[n + 1], bool(False))
    return n_steps + 1, STATUS_OK


# Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner, "Solving ODEs I", II.5).
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
        [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
    ]
)
# Difference between the 5th-order weights (row 6 of _A, FSAL) and the 4th-order ones.
_E = np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])

# Continuous extension of order 4 (Hairer's DOPRI5 code, CONTD5); k2 has weight 0.
_D = np.array(
    [
        -12715105075 / 11282082432,
        0.0,
        87487479700 / 32700410799,
        -10690763975 / 1880347072,
        701980252875 / 199316789632,
        -1453857185 / 822651844,
        69997945 / 29380423,
    ]
)


@kernel
def first_step(t_start, t_end):
    """The adaptive integrator's first trial step [s]: a thousandth of the run's span."""
    return 1e-3 * (t_end - t_start)


@kernel
def min_step(t_last):
    """The smallest step [s] the adaptive integrator may take before it reports a collapse: 1e-14 of
    the latest time it reaches (at least 1 s), a few ulps, where the step no longer advances t."""
    return 1e-14 * max(1.0, abs(t_last))


SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 5.0


@kernel
def dp54_attempt(t, step, y, k, ytmp, pvec, table, rtol, atol, tau, M, bias, G, rhs):
    """One Dormand-Prince 5(4) step of size ``step`` from (t, y), k[0] = y'(t) given; its error norm.

    Fills k[1..6] and ytmp (the 5th-order solution, whose rate k[6] is the next
    step's k[0]: FSAL). The norm is the RMS of err / (atol + rtol |y|); 1e10
    (reject, shrink, retry) if a stage's M was not positive definite or the norm
    is not finite. M, bias, G, rhs, tau: scratch (`state_rate`).
    """
    ok = True
    for s in range(1, 7):
        for j in range(N_STATE):
            acc = y[j]
            for r in range(s):
                acc += step * _A[s, r] * k[r, j]
            ytmp[j] = acc
        # Stages at the step's end (c = 1) see the input from the left.
        ok &= state_rate(t + _C[s] * step, ytmp, pvec, table, _C[s] == 1.0, tau, k[s], M, bias, G, rhs)
    err = 0.0
    for j in range(N_STATE):
        e = 0.0
        for s in range(7):
            e += _E[s] * k[s, j]
        scale = atol + rtol * max(abs(y[j]), abs(ytmp[j]))
        err += (step * e / scale) ** 2
    err = math.sqrt(err / N_STATE)
    if not ok or not math.isfinite(err):
        return 1e10
    return err


@kernel
def dp54_dense(y, ytmp, k, step, dense):
    """dense (4, 12): the coefficients of the accepted step's 4th-order continuous extension."""
    for j in range(N_STATE):
        ydiff = ytmp[j] - y[j]
        bspl = step * k[0, j] - ydiff
        dense[0, j] = ydiff
        dense[1, j] = bspl
        dense[2, j] = ydiff - step * k[6, j] - bspl
        d5 = 0.0
        for s in range(7):
            d5 += _D[s] * k[s, j]
        dense[3, j] = step * d5


@kernel
def dp54_interpolate(y, dense, theta, j):
    """Entry j of the continuous extension at theta in [0, 1] of the step from y (`dp54_dense`)."""
    th1 = 1.0 - theta
    return y[j] + theta * (dense[0, j] + th1 * (dense[1, j] + theta * (dense[2, j] + th1 * dense[3, j])))


# The adaptive integrator's state between steps, a tuple of arrays (`dp54_walk`), so that a run
# can be advanced sample range by sample range (progress chunks) exactly as it runs in one piece.
# clock (4,) float64 [s]:
CLOCK_T_PREV = 0  # start of the last accepted step
CLOCK_T = 1  # time of the current state (end of the last accepted step)
CLOCK_STEP_TAKEN = 2  # length of the last accepted step (the dense output's scale)
CLOCK_STEP_NEXT = 3  # the step the controller proposes next
# counts (4,) int64:
COUNT_ACCEPTED = 0
COUNT_REJECTED = 1
COUNT_RHS = 2  # right-hand-side evaluations
COUNT_BREAK = 3  # index of the first break after the current time


@kernel
def dp54_walk():
    """A fresh adaptive walk: (clock, counts, y, y_prev, ytmp, k, dense, tau, M, bias, G, rhs).

    y is the state at clock[CLOCK_T], y_prev the one at clock[CLOCK_T_PREV];
    k (7, 12) holds the stages (k[0] = y'(t)), dense (4, 12) the last accepted
    step's continuous extension (`dp54_dense`); ytmp, tau, M, bias, G and rhs
    are scratch (`state_rate`).
    """
    return (
        np.zeros(4),
        np.zeros(4, dtype=np.int64),
        np.empty(N_STATE),
        np.empty(N_STATE),
        np.empty(N_STATE),
        np.empty((7, N_STATE)),
        np.empty((4, N_STATE)),
        np.empty(N_DOF),
        np.empty((N_DOF, N_DOF)),
        np.empty(N_DOF),
        np.empty(N_DOF),
        np.empty(N_DOF),
    )


@inlined_kernel
def dp54_begin(t, y0, breaks, pvec, table, step, walk):
    """Start the walk at (t [s], y0) with a first trial step [s]; STATUS_OK or why y0 cannot start."""
    clock, counts, y, _, _, k, _, tau, M, bias, G, rhs = walk
    for j in range(N_STATE):
        y[j] = y0[j]
    clock[CLOCK_T_PREV] = clock[CLOCK_T] = t
    clock[CLOCK_STEP_TAKEN] = 0.0
    clock[CLOCK_STEP_NEXT] = step
    for c in range(4):
        counts[c] = 0
    status = state_status(y, pvec)
    if status != STATUS_OK:
        return status
    if not state_rate(t, y, pvec, table, bool(False), tau, k[0], M, bias, G, rhs):
        return STATUS_NOT_SPD
    counts[COUNT_RHS] = 1
    i_break = 0
    while i_break < breaks.shape[0] and breaks[i_break] <= t:
        i_break += 1
    counts[COUNT_BREAK] = i_break
    return STATUS_OK


@kernel
def dp54_step(t_final, breaks, pvec, table, rtol, atol, h_min, max_steps, walk):
    """Try steps from the walk's current state until one is accepted: the one step-size controller.

    The step size follows the error estimate alone. Steps end exactly at each
    time in ``breaks`` (input discontinuities, sorted) and at t_final [s]; the
    FSAL stage is re-evaluated after a break. Returns STATUS_OK with the walk
    moved to the step's end (y_prev, dense and the clock describe the step, for
    sampling), STATUS_STEP_BUDGET once accepted plus rejected steps reach
    max_steps, STATUS_STEP_COLLAPSE if the step falls below h_min [s], or the
    `state_status` of an accepted step's end state (the walk not moved).
    """
    clock, counts, y, y_prev, ytmp, k, dense, tau, M, bias, G, rhs = walk
    while True:
        if counts[COUNT_ACCEPTED] + counts[COUNT_REJECTED] >= max_steps:
            return STATUS_STEP_BUDGET
        t = clock[CLOCK_T]
        step = clock[CLOCK_STEP_NEXT]
        i_break = counts[COUNT_BREAK]
        t_stop = t_final
        if i_break < breaks.shape[0] and breaks[i_break] < t_stop:
            t_stop = breaks[i_break]
        hit = False
        step_now = step
        if t + step_now >= t_stop - 1e-12 * max(1.0, abs(t_stop)):
            step_now = t_stop - t
            hit = True
        err = dp54_attempt(t, step_now, y, k, ytmp, pvec, table, rtol, atol, tau, M, bias, G, rhs)
        counts[COUNT_RHS] += 6
        if err > 1.0:
            counts[COUNT_REJECTED] += 1
            clock[CLOCK_STEP_NEXT] = step_now * max(MIN_FACTOR, SAFETY * err**-0.2)
            if clock[CLOCK_STEP_NEXT] < h_min:
                return STATUS_STEP_COLLAPSE
            continue
        counts[COUNT_ACCEPTED] += 1
        status = state_status(ytmp, pvec)
        if status != STATUS_OK:
            return status
        t_new = t_stop if hit else t + step_now
        dp54_dense(y, ytmp, k, step_now, dense)
        clock[CLOCK_T_PREV] = t
        clock[CLOCK_T] = t_new
        clock[CLOCK_STEP_TAKEN] = step_now
        for j in range(N_STATE):
            y_prev[j] = y[j]
            y[j] = ytmp[j]
            k[0, j] = k[6, j]
        if i_break < breaks.shape[0] and t_new >= breaks[i_break]:
            while i_break < breaks.shape[0] and breaks[i_break] <= t_new:
                i_break += 1
            counts[COUNT_BREAK] = i_break
            state_rate(t_new, y, pvec, table, bool(False), tau, k[0], M, bias, G, rhs)  # the input jumps here
            counts[COUNT_RHS] += 1
        factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err**-0.2)
        # A step shortened to land on a break says nothing about the next one.
        clock[CLOCK_STEP_NEXT] = max(step, step_now * factor) if hit else step_now * factor
        return STATUS_OK


@inlined_kernel
def dp54_start(y0, t_out, breaks, pvec, table, h_init, out_y, out_tau, walk):
    """Write sample 0 (y0 and the inputs at t_out[0]) and start the walk there (`dp54_begin`)."""
    for j in range(N_STATE):
        out_y[0, j] = y0[j]
    tau_at(t_out[0], table, out_tau[0], bool(False))
    return dp54_begin(t_out[0], y0, breaks, pvec, table, h_init, walk)


@inlined_kernel
def dp54_samples(
    t_out, i_out, i_end, breaks, pvec, table, rtol, atol, h_min, max_steps, out_y, out_tau, walk
):
    """Samples i_out .. i_end - 1 of t_out into out_y and out_tau, stepping toward t_out[-1] as needed.

    The samples come from each accepted step's 4th-order continuous extension,
    so a fine output grid costs no extra steps, and a run advanced in several
    calls (consecutive sample ranges, the same walk) takes the same steps as
    in one. max_steps counts the steps of the whole walk. Returns (next sample
    to write, status): STATUS_OK once i_end is reached, else as `dp54_step`.
    """
    clock, y_prev, dense = walk[0], walk[3], walk[6]
    t_final = t_out[t_out.shape[0] - 1]
    while True:
        while i_out < i_end and t_out[i_out] <= clock[CLOCK_T]:  # inside the last accepted step
            theta = (t_out[i_out] - clock[CLOCK_T_PREV]) / clock[CLOCK_STEP_TAKEN]
            for j in range(N_STATE):
                out_y[i_out, j] = dp54_interpolate(y_prev, dense, theta, j)
            tau_at(t_out[i_out], table, out_tau[i_out], bool(False))
            i_out += 1
        if i_out >= i_end:
            return i_out, STATUS_OK
        status = dp54_step(t_final, breaks, pvec, table, rtol, atol, h_min, max_steps, walk)
        if status != STATUS_OK:
            return i_out, status


@kernel
def dp54_integrate(
    y0, t_out, breaks, pvec, table, rtol, atol, h_init, h_min, max_steps, out_y, out_tau, stats
):
    """Adaptive Dormand-Prince 5(4) with error control, sampled at times t_out (see `dp54_advance`)."""
    step_io = np.array([h_init])
    last = np.empty(N_STATE + 1)
    return dp54_advance(
        y0, t_out, breaks, pvec, table, rtol, atol, step_io, h_min, max_steps, out_y, out_tau, stats, last
    )


@kernel
def dp54_advance(
    y0, t_out, breaks, pvec, table, rtol, atol, step_io, h_min, max_steps, out_y, out_tau, stats, last
):
    """Adaptive Dormand-Prince 5(4) with error control, sampled at times t_out.

    The stepping is `dp54_step`'s, with t_final = t_out[-1]; the samples come
    from the continuous extension (`dp54_samples`). The error norm is the RMS
    of err / (atol + rtol |y|). stats receives [accepted steps, rejected steps,
    right-hand-side calls]. A run that needs more than max_steps steps stops
    with STATUS_STEP_BUDGET (the samples so far are valid); one whose step
    falls below h_min [s] with STATUS_STEP_COLLAPSE.
    step_io[0] is the first step size to try [s], and receives the step the
    controller proposes next, so that consecutive calls over adjacent pieces
    of a run (the live engine's ticks) continue with the step it had found.
    last (13,) receives [t, y] of the last accepted step, from which a run
    stopped by its step budget between two samples can continue.
    Returns (samples written, status).
    """
    walk = dp54_walk()
    clock, counts, y = walk[0], walk[1], walk[2]
    status = dp54_start(y0, t_out, breaks, pvec, table, step_io[0], out_y, out_tau, walk)
    written = 1
    if status == STATUS_OK:
        written, status = dp54_samples(
            t_out, 1, t_out.shape[0], breaks, pvec, table, rtol, atol, h_min, max_steps, out_y, out_tau, walk
        )
    for c in range(3):
        stats[c] = counts[c]
    if status in (STATUS_OK, STATUS_STEP_BUDGET, STATUS_STEP_COLLAPSE):  # the walk is valid
        step_io[0] = clock[CLOCK_STEP_NEXT]
        last[0] = clock[CLOCK_T]
        for j in range(N_STATE):
            last[1 + j] = y[j]
    return written, status
