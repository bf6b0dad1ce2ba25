"""Batches of runs in one call: the kernels behind sweeps (`octarm_app.sweeps`).

Each run of a batch has its own initial state, parameter vector and input
schedule table (all tables of a batch have the same rows; the breakpoints are
shared) and leaves one summary row (`ROW_*` below) and, if asked, every
``stride``-th sample of its trajectory. Nothing returns to Python between runs.

A run is the same computation as `octarm_app.sim.simulate` makes with the same
arguments, to the bit:

- "rk4" calls `integrators.rk4_integrate` over the whole grid, as `simulate` does;
- "adaptive" runs `dp54_summary`, the stepping of `integrators.dp54_advance`
  (same stages, error norm, step control and breakpoints, same expressions)
  whose dense output evaluates only what a summary needs: the three section
  lengths at every output time (for their minimum), the whole state at the
  last sample of each step and at the samples a trajectory keeps. Evaluating
  all twelve entries and the inputs at all 5001 samples of a 5 s run would
  more than double its cost (0.33 instead of 0.14 ms).

tests/test_sweep_runs.py checks both against single `simulate` runs, bit for bit.
"""

import math

import numpy as np
from numba import prange

from ._jit import kernel, parallel_kernel
from .arm import energy_kernel, tip_pose_kernel
from .integrators import (
    MAX_FACTOR,
    MIN_FACTOR,
    SAFETY,
    dp54_attempt,
    dp54_dense,
    dp54_interpolate,
    first_step,
    min_step,
    rk4_integrate,
    state_rate,
    state_status,
    tau_at,
)
from .layout import N_DOF, N_STATE, STATUS_NOT_SPD, STATUS_OK, STATUS_STEP_BUDGET, STATUS_STEP_COLLAPSE

METHOD_RK4, METHOD_ADAPTIVE = 0, 1  # the ``method`` argument of the batch kernels

# One summary row per run (float64).
ROW_WRITTEN = 0  # valid samples (the grid's length when the run completed)
ROW_STATUS = 1  # integrator status code (`layout.STATUS_*`)
ROW_MIN_LENGTH = 2  # smallest section length over the valid samples [m]
ROW_MIN_INDEX = 3  # the first sample where it occurs
ROW_Y = 4  # 12 entries: [q, q'] of the last valid sample
ROW_TIP = 16  # 3 entries: tip x, z [m], heading [rad] there
ROW_KINETIC = 19  # kinetic energy there [J]
ROW_POTENTIAL = 20  # potential energy there (springs + gravity) [J]
ROW_STEPS = 21  # accepted steps
ROW_REJECTED = 22  # rejected steps (adaptive)
ROW_RHS = 23  # right-hand-side evaluations
N_ROW = 24


@kernel
def dp54_summary(
    y0, t_out, breaks, pvec, table, rtol, atol, h_init, h_min, max_steps, stride, traj_y, traj_tau, row
):
    """`integrators.dp54_integrate` over t_out, keeping a summary instead of every sample.

    row (N_ROW) receives the written count, status, minimum section length
    and its sample, the last valid sample and the step counts. With stride > 0,
    traj_y (m, 12) and traj_tau (m, 6) receive samples 0, stride, 2 stride, ...
    Returns (samples written, status), as `dp54_integrate` does.
    """
    M = np.empty((N_DOF, N_DOF))
    h = np.empty(N_DOF)
    G = np.empty(N_DOF)
    rhs = np.empty(N_DOF)
    tau = np.empty(N_DOF)
    k = np.empty((7, N_STATE))
    dense = np.empty((4, N_STATE))
    y = y0.copy()
    ytmp = np.empty(N_STATE)
    n_out = t_out.shape[0]
    t_final = t_out[n_out - 1]
    n_acc = 0
    n_rej = 0
    n_f = 0
    t = t_out[0]
    min_len = min(y[0], y[1], y[2])
    i_min = 0
    for j in range(N_STATE):
        row[ROW_Y + j] = y[j]
    if stride > 0:
        for j in range(N_STATE):
            traj_y[0, j] = y[j]
        tau_at(t, table, traj_tau[0])
    i_out = 1
    row[ROW_MIN_LENGTH] = min_len
    row[ROW_MIN_INDEX] = 0
    row[ROW_STEPS] = row[ROW_REJECTED] = row[ROW_RHS] = 0.0
    status = state_status(y, pvec)
    if status != STATUS_OK:
        return 1, status
    if not state_rate(t, y, pvec, table, False, tau, k[0], M, h, G, rhs):
        return 1, STATUS_NOT_SPD
    n_f += 1
    step = h_init
    i_break = 0
    while i_break < breaks.shape[0] and breaks[i_break] <= t:
        i_break += 1
    budget_spent = False
    while i_out < n_out:
        if n_acc + n_rej >= max_steps:
            budget_spent = True
            break
        t_stop = t_final
        if i_break < breaks.shape[0] and breaks[i_break] < t_stop:
            t_stop = breaks[i_break]
        hit = False
        step_now = step
        if t + step_now >= t_stop - 1e-12 * max(1.0, abs(t_stop)):
            step_now = t_stop - t
            hit = True
        err = dp54_attempt(t, step_now, y, k, ytmp, pvec, table, rtol, atol, tau, M, h, G, rhs)
        n_f += 6
        if err > 1.0:
            n_rej += 1
            step = step_now * max(MIN_FACTOR, SAFETY * err**-0.2)
            if step < h_min:
                break
            continue
        n_acc += 1
        status = state_status(ytmp, pvec)
        if status != STATUS_OK:
            row[ROW_STEPS], row[ROW_REJECTED], row[ROW_RHS] = n_acc, n_rej, n_f
            return i_out, status
        t_new = t_stop if hit else t + step_now
        dp54_dense(y, ytmp, k, step_now, dense)
        first = i_out
        while i_out < n_out and t_out[i_out] <= t_new:
            theta = (t_out[i_out] - t) / step_now
            shortest = min(
                dp54_interpolate(y, dense, theta, 0),
                dp54_interpolate(y, dense, theta, 1),
                dp54_interpolate(y, dense, theta, 2),
            )
            if shortest < min_len:
                min_len = shortest
                i_min = i_out
            if stride > 0 and i_out % stride == 0:
                m = i_out // stride
                for j in range(N_STATE):
                    traj_y[m, j] = dp54_interpolate(y, dense, theta, j)
                tau_at(t_out[i_out], table, traj_tau[m])
            i_out += 1
        if i_out > first:  # the last sample of this step, whole
            theta = (t_out[i_out - 1] - t) / step_now
            for j in range(N_STATE):
                row[ROW_Y + j] = dp54_interpolate(y, dense, theta, j)
            row[ROW_MIN_LENGTH] = min_len
            row[ROW_MIN_INDEX] = i_min
        t = t_new
        for j in range(N_STATE):
            y[j] = ytmp[j]
            k[0, j] = k[6, j]
        if i_break < breaks.shape[0] and t >= breaks[i_break]:
            while i_break < breaks.shape[0] and breaks[i_break] <= t:
                i_break += 1
            state_rate(t, y, pvec, table, False, tau, k[0], M, h, G, rhs)
            n_f += 1
        factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err**-0.2)
        step = max(step, step_now * factor) if hit else step_now * factor
    row[ROW_STEPS], row[ROW_REJECTED], row[ROW_RHS] = n_acc, n_rej, n_f
    if i_out < n_out:
        return i_out, STATUS_STEP_BUDGET if budget_spent else STATUS_STEP_COLLAPSE
    return n_out, STATUS_OK


@kernel
def rk4_summary(y0, t_grid, pvec, table, stride, traj_y, traj_tau, row):
    """`integrators.rk4_integrate` over t_grid, reduced to a summary row as `dp54_summary` does."""
    n = t_grid.shape[0]
    out_y = np.empty((n, N_STATE))
    out_tau = np.empty((n, N_DOF))
    written, status = rk4_integrate(y0, t_grid, pvec, table, out_y, out_tau)
    min_len = out_y[0, 0]
    i_min = 0
    for i in range(written):
        for j in range(3):
            if out_y[i, j] < min_len:
                min_len = out_y[i, j]
                i_min = i
    for j in range(N_STATE):
        row[ROW_Y + j] = out_y[written - 1, j]
    row[ROW_MIN_LENGTH] = min_len
    row[ROW_MIN_INDEX] = i_min
    row[ROW_STEPS] = written - 1
    row[ROW_REJECTED] = 0.0
    row[ROW_RHS] = 4 * (written - 1)
    if stride > 0:
        for i in range(0, written, stride):
            for j in range(N_STATE):
                traj_y[i // stride, j] = out_y[i, j]
            for j in range(N_DOF):
                traj_tau[i // stride, j] = out_tau[i, j]
    return written, status


@kernel
def run_summary(
    method, y0, t_grid, breaks, pvec, table, rtol, atol, max_steps, stride, traj_y, traj_tau, row
):
    """One run into its summary row; the step settings are those of `octarm_app.sim.simulate`."""
    if method == METHOD_RK4:
        written, status = rk4_summary(y0, t_grid, pvec, table, stride, traj_y, traj_tau, row)
    else:
        h_init = first_step(t_grid[0], t_grid[-1])
        h_min = min_step(t_grid[-1])
        written, status = dp54_summary(
            y0,
            t_grid,
            breaks,
            pvec,
            table,
            rtol,
            atol,
            h_init,
            h_min,
            max_steps,
            stride,
            traj_y,
            traj_tau,
            row,
        )
    row[ROW_WRITTEN] = written
    row[ROW_STATUS] = status
    q = row[ROW_Y : ROW_Y + N_DOF]
    qd = row[ROW_Y + N_DOF : ROW_Y + N_STATE]
    if status == STATUS_OK or math.isfinite(row[ROW_Y : ROW_Y + N_STATE].sum()):
        row[ROW_TIP], row[ROW_TIP + 1], row[ROW_TIP + 2] = tip_pose_kernel(q)
        row[ROW_KINETIC], row[ROW_POTENTIAL] = energy_kernel(q, qd, pvec)
    else:
        for j in range(ROW_TIP, ROW_POTENTIAL + 1):
            row[j] = math.nan


@kernel
def run_batch(
    method, y0s, t_grid, breaks, pvecs, tables, rtol, atol, max_steps, stride, traj_y, traj_tau, rows
):
    """Runs r = 0 .. n-1 one after the other: y0s (n, 12), pvecs (n, P_SIZE), tables (n, rows, N_COLS),
    traj_y (n, m, 12) and traj_tau (n, m, 6) (m = 0 without trajectories), rows (n, N_ROW)."""
    for r in range(y0s.shape[0]):
        run_summary(
            method, y0s[r], t_grid, breaks, pvecs[r], tables[r], rtol, atol, max_steps, stride,
            traj_y[r], traj_tau[r], rows[r],
        )  # fmt: skip


@parallel_kernel
def run_batch_parallel(
    method, y0s, t_grid, breaks, pvecs, tables, rtol, atol, max_steps, stride, traj_y, traj_tau, rows
):
    """`run_batch` with the runs spread over Numba's threads (``numba.set_num_threads``)."""
    for r in prange(y0s.shape[0]):
        run_summary(
            method, y0s[r], t_grid, breaks, pvecs[r], tables[r], rtol, atol, max_steps, stride,
            traj_y[r], traj_tau[r], rows[r],
        )  # fmt: skip
