"""A stiff-safe integrator: the linearly implicit Rosenbrock method Rodas4, error-controlled.

Why a Rosenbrock method
-----------------------
The explicit Dormand-Prince 5(4) (`integrators.dp54_step`) must keep h |lambda|
inside its stability region (about 3.3 on the negative real axis), and the arm
has fast, heavily damped modes: a curvature's D_k / M_kk grows as the section
gets short (M_kk ~ d^5), and penalty contact adds k_c / m. At the stiff corners
of the live app's input box the explicit step shrinks to microseconds although
the motion is slow. A Rosenbrock method solves one linear system per stage
with the matrix E = I / (gamma h) - J, J = df/dy, and so has no such limit;
it needs no Newton iteration (one LU per step), which keeps its cost per step
predictable, as a live engine needs.

Why Rodas4 (Hairer and Wanner, "Solving ODEs II", VI.4; the coefficients of
their code RODAS, METH = 1) rather than the W-method ROS34PW2: Rodas4 is of
order 4 with an embedded order-3 solution, L-stable and stiffly accurate (the
solution is the last stage's, so the infinitely stiff modes are damped out
exactly, not merely bounded), and has its own order-3 dense output, so the
recording grid costs no extra steps. Its order needs the exact Jacobian,
which a forward difference gives to about sqrt(eps) relative, far below the
tolerances used here; ROS34PW2 would tolerate a stale Jacobian but is only of
order 3(2) and would take more steps at the tolerances of the live engine.

The Jacobian
------------
df/dy = [[0, I], [d q''/dq, d q''/dq']]: the upper half is exact; the lower
half comes from 12 forward differences of `integrators.state_rate`, column j
with the step sqrt(eps) * max(|y_j|, `TYPICAL[j]`) (made exact in binary by
rounding y_j + step back). Not the complex step: the right-hand side runs on
float64 arrays, and the contact and friction forces (penalty depth, max(0, .),
tanh of a slip velocity, point forces switched on by geometry) are not
analytic functions of the state, so a complex-step derivative would be
undefined exactly where the stiffness comes from. One Jacobian per accepted
step (the rejected tries at the same point reuse it, refactoring E only). Carrying a
Jacobian over to the next step (`ros_advance`'s ``reuse``) saves 12 of the
about 18 right-hand sides per step; it is measured in benchmarks/bench_implicit.py
and off by default, because Rodas4 is not a W-method: with a stale Jacobian its
order and its error estimate degrade, and the controller then rejects more.

Time-dependent inputs
---------------------
Steps end exactly on the schedule's breakpoints (``breaks``), as the DP5(4)
steps do, and the rate y'(t) is evaluated afresh after each step (with the
inputs from the right). Within a segment the problem is treated as
autonomous when the schedule table holds constant segments only (df/dt = 0
exactly); otherwise df/dt comes from a forward difference in t, its step
kept inside the segment.

The state between steps is a walk (`ros_walk`), so a run can be advanced
sample range by sample range with the same steps as in one call (`simulate`'s
progress chunks, the live engine's ticks). Status codes as the other
integrators (`layout.STATUS_*`). Compiled with `_jit.kernel`: strict IEEE 754.
"""

import math

import numpy as np

from ._jit import inlined_kernel, kernel
from .integrators import state_rate, state_status, tau_at
from .layout import (
    COL_KIND,
    KIND_CONSTANT,
    N_DOF,
    N_STATE,
    STATUS_NOT_SPD,
    STATUS_OK,
    STATUS_STEP_BUDGET,
    STATUS_STEP_COLLAPSE,
)

# Rodas4 (Hairer and Wanner, RODAS, METH = 1), in the form E k_i = f(t + c_i h, y + sum a_ij k_j)
# + sum (c_ij / h) k_j + h d_i df/dt, E = I / (gamma h) - J, so that the k_i are increments of y.
GAMMA = 0.25
_C = np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0])
_D = np.array([0.25, -0.1043, 0.1035, -0.3620000000000023e-01, 0.0, 0.0])
_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [0.1544000000000000e01, 0.0, 0.0, 0.0, 0.0],
        [0.9466785280815826e00, 0.2557011698983284e00, 0.0, 0.0, 0.0],
        [0.3314825187068521e01, 0.2896124015972201e01, 0.9986419139977817e00, 0.0, 0.0],
        [0.1221224509226641e01, 0.6019134481288629e01, 0.1253708332932087e02, -0.6878860361058950e00, 0.0],
        [0.1221224509226641e01, 0.6019134481288629e01, 0.1253708332932087e02, -0.6878860361058950e00, 1.0],
    ]
)
_G = np.array(  # the c_ij
    [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [-0.5668800000000000e01, 0.0, 0.0, 0.0, 0.0],
        [-0.2430093356833875e01, -0.2063599157091915e00, 0.0, 0.0, 0.0],
        [-0.1073529058151375e00, -0.9594562251023355e01, -0.2047028614809616e02, 0.0, 0.0],
        [0.7496443313967647e01, -0.1024680431464352e02, -0.3399990352819905e02, 0.1170890893206160e02, 0.0],
        [
            0.8083246795921522e01,
            -0.7981132988064893e01,
            -0.3152159432874371e02,
            0.1631930543123136e02,
            -0.6058818238834054e01,
        ],
    ]
)
# Dense output: y(t + s h) = (1 - s) y0 + s (y1 + (1 - s) (w1 + s w2)), w = _W @ k[0:5].
_W = np.array(
    [
        [
            0.1012623508344586e02,
            -0.7487995877610167e01,
            -0.3480091861555747e02,
            -0.7992771707568823e01,
            0.1025137723295662e01,
        ],
        [
            -0.6762803392801253e00,
            0.6087714651680015e01,
            0.1643084320892478e02,
            0.2476722511418386e02,
            -0.6594389125716872e01,
        ],
    ]
)
N_STAGES = 6
# Scale below which an entry's difference step stops shrinking with |y_j|: [m] x3, [1/m] x3, their rates.
TYPICAL = np.array([0.1, 0.1, 0.1, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 1.0, 1.0, 1.0])
SQRT_EPS = 1.4901161193847656e-08
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 6.0
MAX_JACOBIAN_AGE = 8  # steps a carried-over Jacobian may serve (``reuse``)
JACOBIAN_REUSE = 0.0  # the default ``reuse``: a fresh Jacobian every step (see the module docstring)


@kernel
def lu_factor(a, piv):
    """LU with partial pivoting of the square a, in place (L unit lower, U upper); False if singular."""
    n = a.shape[0]
    for c in range(n):
        p = c
        big = abs(a[c, c])
        for r in range(c + 1, n):
            if abs(a[r, c]) > big:
                big = abs(a[r, c])
                p = r
        piv[c] = p
        if not big > 0.0:  # zero or NaN
            return False
        if p != c:
            for j in range(n):
                tmp = a[c, j]
                a[c, j] = a[p, j]
                a[p, j] = tmp
        inv = 1.0 / a[c, c]
        for r in range(c + 1, n):
            f = a[r, c] * inv
            a[r, c] = f
            if f != 0.0:
                for j in range(c + 1, n):
                    a[r, j] -= f * a[c, j]
    return True


@kernel
def lu_solve(a, piv, b):
    """Solve A x = b in place (b becomes x) with the factors of `lu_factor`."""
    n = a.shape[0]
    for c in range(n):
        p = piv[c]
        if p != c:
            tmp = b[c]
            b[c] = b[p]
            b[p] = tmp
    for r in range(1, n):
        acc = b[r]
        for j in range(r):
            acc -= a[r, j] * b[j]
        b[r] = acc
    for r in range(n - 1, -1, -1):
        acc = b[r]
        for j in range(r + 1, n):
            acc -= a[r, j] * b[j]
        b[r] = acc / a[r, r]


@kernel
def table_is_constant(table):
    """True if every segment of the schedule table is constant in time (df/dt = 0 within segments)."""
    varying = 0
    for r in range(table.shape[0]):
        varying += int(table[r, COL_KIND]) != KIND_CONSTANT
    return varying == 0


@kernel
def rate_jacobian(t, y, f0, pvec, table, jac, yp, fp, tau, M, bias, G, rhs):
    """jac (6, 12) = d q''/dy at (t, y) by forward differences, f0 = y'(t, y) given; False if a
    perturbed state's M was not positive definite. yp, fp (12): scratch."""
    for j in range(N_STATE):
        yp[j] = y[j]
    for j in range(N_STATE):
        delta = SQRT_EPS * max(abs(y[j]), TYPICAL[j])
        yp[j] = y[j] + delta
        delta = yp[j] - y[j]  # the step as represented
        if not state_rate(t, yp, pvec, table, bool(False), tau, fp, M, bias, G, rhs):
            return False
        for i in range(N_DOF):
            jac[i, j] = (fp[N_DOF + i] - f0[N_DOF + i]) / delta
        yp[j] = y[j]
    return True


@kernel
def time_derivative(t, t_stop, y, f0, pvec, table, fx, fp, tau, M, bias, G, rhs):
    """fx (12) = df/dt at (t, y) by a forward difference that stays before t_stop (the next break)."""
    delta = min(SQRT_EPS * max(abs(t), 1e-3), 0.5 * (t_stop - t))
    tp = t + delta
    delta = tp - t
    state_rate(tp, y, pvec, table, bool(False), tau, fp, M, bias, G, rhs)
    for j in range(N_STATE):
        fx[j] = (fp[j] - f0[j]) / delta


@kernel
def stage_matrix(jac, step, e, piv):
    """e = I / (gamma step) - J with J = [[0, I], [jac]], LU-factored in place; False if singular."""
    diag = 1.0 / (GAMMA * step)
    for i in range(N_STATE):
        for j in range(N_STATE):
            e[i, j] = 0.0
        e[i, i] = diag
    for i in range(N_DOF):
        e[i, N_DOF + i] = -1.0
        for j in range(N_STATE):
            e[N_DOF + i, j] -= jac[i, j]
    return lu_factor(e, piv)


@kernel
def ros_attempt(t, step, y, f0, fx, e, piv, k, ynew, fp, pvec, table, rtol, atol, tau, M, bias, G, rhs):
    """One Rodas4 step of size ``step`` from (t, y) with y'(t) = f0, df/dt = fx and E factored in e.

    Fills k (6, 12) and ynew (the order-4 solution); returns the RMS of the
    embedded error k[5] / (atol + rtol max(|y|, |ynew|)), or 1e10 (reject,
    shrink, retry) if a stage's M was not positive definite or the norm is not
    finite. fp, tau, M, bias, G, rhs: scratch.
    """
    ok = True
    for s in range(N_STAGES):
        if s == 0:
            for j in range(N_STATE):
                fp[j] = f0[j]
        else:
            for j in range(N_STATE):
                acc = y[j]
                for r in range(s):
                    acc += _A[s, r] * k[r, j]
                ynew[j] = acc
            # Stages at the step's end (c = 1) see the input from the left, as in dp54_attempt.
            ok &= state_rate(t + _C[s] * step, ynew, pvec, table, _C[s] == 1.0, tau, fp, M, bias, G, rhs)
        for j in range(N_STATE):
            acc = fp[j] + step * _D[s] * fx[j]
            for r in range(s):
                acc += _G[s, r] / step * k[r, j]
            k[s, j] = acc
        lu_solve(e, piv, k[s])
    err = 0.0
    for j in range(N_STATE):
        ynew[j] += k[5, j]  # stiffly accurate: the last stage's argument plus its increment
        scale = atol + rtol * max(abs(y[j]), abs(ynew[j]))
        err += (k[5, j] / scale) ** 2
    err = math.sqrt(err / N_STATE)
    if not ok or not math.isfinite(err):
        return 1e10
    return err


@kernel
def ros_dense(k, dense):
    """dense (2, 12): the accepted step's dense-output coefficients w1, w2 (see _W)."""
    for j in range(N_STATE):
        for c in range(2):
            acc = 0.0
            for s in range(5):
                acc += _W[c, s] * k[s, j]
            dense[c, j] = acc


@kernel
def ros_interpolate(y_prev, y, dense, theta, j):
    """Entry j of the order-3 dense output at theta in [0, 1] of the step from y_prev to y."""
    th1 = 1.0 - theta
    return th1 * y_prev[j] + theta * (y[j] + th1 * (dense[0, j] + theta * dense[1, j]))


# The walk's clock (4,) [s] and counts: as `integrators.dp54_walk`'s, with more counts.
CLOCK_T_PREV = 0  # start of the last accepted step
CLOCK_T = 1  # time of the current state
CLOCK_STEP_TAKEN = 2  # length of the last accepted step
CLOCK_STEP_NEXT = 3  # the step the controller proposes next
COUNT_ACCEPTED = 0
COUNT_REJECTED = 1
COUNT_RHS = 2  # right-hand-side evaluations, the Jacobian's differences included
COUNT_BREAK = 3  # index of the first break after the current time
COUNT_JACOBIANS = 4  # Jacobians evaluated
COUNT_JAC_AGE = 5  # steps since the Jacobian in use was evaluated (0: it is the current state's)
COUNT_JAC_VALID = 6  # 1 if the walk holds a Jacobian usable for the next step
COUNT_REJECTED_LAST = 7  # 1 if the last try was rejected (the next accepted step does not grow)
N_COUNTS = 8


@kernel
def ros_walk():
    """A fresh Rodas4 walk: (clock, counts, y, y_prev, ynew, f0, fx, fp, k, dense, jac, e, piv, tau,
    M, bias, G, rhs); y at clock[CLOCK_T] with y'(t) = f0, y_prev at clock[CLOCK_T_PREV]."""
    return (
        np.zeros(4),
        np.zeros(N_COUNTS, dtype=np.int64),
        np.empty(N_STATE),
        np.empty(N_STATE),
        np.empty(N_STATE),
        np.empty(N_STATE),
        np.zeros(N_STATE),
        np.empty(N_STATE),
        np.empty((N_STAGES, N_STATE)),
        np.empty((2, N_STATE)),
        np.empty((N_DOF, N_STATE)),
        np.empty((N_STATE, N_STATE)),
        np.empty(N_STATE, dtype=np.int64),
        np.empty(N_DOF),
        np.empty((N_DOF, N_DOF)),
        np.empty(N_DOF),
        np.empty(N_DOF),
        np.empty(N_DOF),
    )


@inlined_kernel
def ros_begin(t, y0, breaks, pvec, table, step, walk):
    """Start the walk at (t [s], y0) with a first trial step [s]; STATUS_OK or why y0 cannot start."""
    clock, counts, y, _, _, f0, _, _, _, _, _, _, _, tau, M, bias, G, rhs = walk
    for j in range(N_STATE):
        y[j] = y0[j]
    clock[CLOCK_T_PREV] = clock[CLOCK_T] = t
    clock[CLOCK_STEP_TAKEN] = 0.0
    clock[CLOCK_STEP_NEXT] = step
    for c in range(N_COUNTS):
        counts[c] = 0
    status = state_status(y, pvec)
    if status != STATUS_OK:
        return status
    if not state_rate(t, y, pvec, table, bool(False), tau, f0, M, bias, G, rhs):
        return STATUS_NOT_SPD
    counts[COUNT_RHS] = 1
    i_break = 0
    while i_break < breaks.shape[0] and breaks[i_break] <= t:
        i_break += 1
    counts[COUNT_BREAK] = i_break
    return STATUS_OK


@kernel
def ros_step(t_final, breaks, pvec, table, rtol, atol, h_min, max_steps, reuse, walk):
    """Try Rodas4 steps from the walk's current state until one is accepted (cf. `integrators.dp54_step`).

    Steps end exactly at each time in ``breaks`` and at t_final [s]. A fresh
    Jacobian is evaluated at the start of each step, unless ``reuse`` > 0 and
    the last step was accepted with an error norm below ``reuse`` (then the
    previous one serves, at most `MAX_JACOBIAN_AGE` steps and never across a
    break). Returns STATUS_OK with the walk moved to the step's end,
    STATUS_STEP_BUDGET once accepted plus rejected steps reach max_steps,
    STATUS_STEP_COLLAPSE if the step falls below h_min [s], STATUS_NOT_SPD if
    M at a state of the Jacobian's differences is not positive definite, or
    the `state_status` of an accepted step's end state (the walk not moved).
    """
    clock, counts, y, y_prev, ynew, f0, fx, fp, k, dense, jac, e, piv, tau, M, bias, G, rhs = walk
    t = clock[CLOCK_T]
    i_break = counts[COUNT_BREAK]
    t_stop = t_final
    if i_break < breaks.shape[0] and breaks[i_break] < t_stop:
        t_stop = breaks[i_break]
    age = counts[COUNT_JAC_AGE]
    current = counts[COUNT_JAC_VALID] == 1 and (age == 0 or (reuse > 0.0 and age < MAX_JACOBIAN_AGE))
    if not current:
        if not rate_jacobian(t, y, f0, pvec, table, jac, ynew, fp, tau, M, bias, G, rhs):
            return STATUS_NOT_SPD
        counts[COUNT_RHS] += N_STATE
        counts[COUNT_JACOBIANS] += 1
        counts[COUNT_JAC_AGE] = 0
        counts[COUNT_JAC_VALID] = 1
        if not table_is_constant(table):
            time_derivative(t, t_stop, y, f0, pvec, table, fx, fp, tau, M, bias, G, rhs)
            counts[COUNT_RHS] += 1
    while True:
        if counts[COUNT_ACCEPTED] + counts[COUNT_REJECTED] >= max_steps:
            return STATUS_STEP_BUDGET
        step = clock[CLOCK_STEP_NEXT]
        hit = False
        step_now = step
        if t + step_now >= t_stop - 1e-12 * max(1.0, abs(t_stop)):
            step_now = t_stop - t
            hit = True
        err = 1e10
        if stage_matrix(jac, step_now, e, piv):
            err = ros_attempt(t, step_now, y, f0, fx, e, piv, k, ynew, fp, pvec, table, rtol, atol,
                              tau, M, bias, G, rhs)  # fmt: skip
            counts[COUNT_RHS] += N_STAGES - 1
        t_new = t_stop if hit else t + step_now
        if err <= 1.0:  # the next step's rate, from the right (the input may jump at a break)
            if state_rate(t_new, ynew, pvec, table, bool(False), tau, fp, M, bias, G, rhs):
                counts[COUNT_RHS] += 1
            else:
                err = 1e10
        if err > 1.0:
            counts[COUNT_REJECTED] += 1
            counts[COUNT_REJECTED_LAST] = 1
            clock[CLOCK_STEP_NEXT] = step_now * max(MIN_FACTOR, SAFETY * err**-0.25)
            if clock[CLOCK_STEP_NEXT] < h_min:
                return STATUS_STEP_COLLAPSE
            continue
        counts[COUNT_ACCEPTED] += 1
        status = state_status(ynew, pvec)
        if status != STATUS_OK:
            return status
        ros_dense(k, dense)
        clock[CLOCK_T_PREV] = t
        clock[CLOCK_T] = t_new
        clock[CLOCK_STEP_TAKEN] = step_now
        for j in range(N_STATE):
            y_prev[j] = y[j]
            y[j] = ynew[j]
            f0[j] = fp[j]
        counts[COUNT_JAC_AGE] += 1
        if not err < reuse:
            counts[COUNT_JAC_VALID] = 0
        if i_break < breaks.shape[0] and t_new >= breaks[i_break]:
            while i_break < breaks.shape[0] and breaks[i_break] <= t_new:
                i_break += 1
            counts[COUNT_BREAK] = i_break
            counts[COUNT_JAC_VALID] = 0
        factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err**-0.25)
        if counts[COUNT_REJECTED_LAST] == 1:
            factor = min(factor, 1.0)
        counts[COUNT_REJECTED_LAST] = 0
        # A step shortened to land on a break says nothing about the next one.
        clock[CLOCK_STEP_NEXT] = max(step, step_now * factor) if hit else step_now * factor
        return STATUS_OK


@inlined_kernel
def ros_start(y0, t_out, breaks, pvec, table, h_init, out_y, out_tau, walk):
    """Write sample 0 (y0 and the inputs at t_out[0]) and start the walk there (`ros_begin`)."""
    for j in range(N_STATE):
        out_y[0, j] = y0[j]
    tau_at(t_out[0], table, out_tau[0], bool(False))
    return ros_begin(t_out[0], y0, breaks, pvec, table, h_init, walk)


@inlined_kernel
def ros_samples(
    t_out, i_out, i_end, breaks, pvec, table, rtol, atol, h_min, max_steps, reuse, out_y, out_tau, walk
):
    """Samples i_out .. i_end - 1 of t_out from the steps' dense output (cf. `integrators.dp54_samples`).

    Returns (next sample to write, status): STATUS_OK once i_end is reached, else as `ros_step`.
    """
    clock, y, y_prev, dense = walk[0], walk[2], walk[3], walk[9]
    t_final = t_out[t_out.shape[0] - 1]
    while True:
        while i_out < i_end and t_out[i_out] <= clock[CLOCK_T]:  # inside the last accepted step
            if t_out[i_out] == clock[CLOCK_T]:  # the step's end: its value, not the polynomial's
                for j in range(N_STATE):
                    out_y[i_out, j] = y[j]
            else:
                theta = (t_out[i_out] - clock[CLOCK_T_PREV]) / clock[CLOCK_STEP_TAKEN]
                for j in range(N_STATE):
                    out_y[i_out, j] = ros_interpolate(y_prev, y, dense, theta, j)
            tau_at(t_out[i_out], table, out_tau[i_out], bool(False))
            i_out += 1
        if i_out >= i_end:
            return i_out, STATUS_OK
        status = ros_step(t_final, breaks, pvec, table, rtol, atol, h_min, max_steps, reuse, walk)
        if status != STATUS_OK:
            return i_out, status


@kernel
def ros_advance(
    y0, t_out, breaks, pvec, table, rtol, atol, step_io, h_min, max_steps, out_y, out_tau, stats, last, reuse
):
    """Rodas4 with error control, sampled at times t_out: the arguments of `integrators.dp54_advance`.

    stats receives [accepted steps, rejected steps, right-hand-side calls,
    Jacobians]; step_io[0] the first step to try [s] and, on return, the next
    one; last (13,) [t, y] of the last accepted step. ``reuse``: see
    `ros_step` (0: a fresh Jacobian every step). Returns (samples written, status).
    """
    walk = ros_walk()
    status = ros_start(y0, t_out, breaks, pvec, table, step_io[0], out_y, out_tau, walk)
    written = 1
    if status == STATUS_OK:
        written, status = ros_samples(
            t_out, 1, t_out.shape[0], breaks, pvec, table, rtol, atol, h_min, max_steps, reuse,
            out_y, out_tau, walk,
        )  # fmt: skip
    ros_finish(walk, status, stats, step_io, last)
    return written, status


@inlined_kernel
def ros_finish(walk, status, stats, step_io, last):
    """A Rodas4 run's outputs from its walk: stats [accepted, rejected, right-hand sides(, Jacobians)],
    and where the walk is valid (its status OK, or a budget or step-size stop) the next step to try
    (step_io[0]) and the last accepted step's [t, y] (last)."""
    clock, counts, y = walk[0], walk[1], walk[2]
    for c in range(min(stats.shape[0], 3)):
        stats[c] = counts[c]
    if stats.shape[0] > 3:
        stats[3] = counts[COUNT_JACOBIANS]
    if status in (STATUS_OK, STATUS_STEP_BUDGET, STATUS_STEP_COLLAPSE):
        step_io[0] = clock[CLOCK_STEP_NEXT]
        last[0] = clock[CLOCK_T]
        for j in range(N_STATE):
            last[1 + j] = y[j]
