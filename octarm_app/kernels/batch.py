"""Batches of runs in one call: the kernels behind sweeps (`octarm_app.sweeps`).

Each run of a batch has its own initial state, parameter vector and input
schedule table (all tables of a batch have the same rows; the breakpoints are
shared) and leaves one summary row (`ROW_*` below) and, if asked, every
``stride``-th sample of its trajectory. Nothing returns to Python between runs.

A run is the same computation as `octarm_app.sim.simulate` makes with the same
arguments, to the bit:

- "rk4" calls `integrators.rk4_integrate` over consecutive blocks of the grid
  (the same steps as one call over the whole grid, as `simulate` makes it);
- "adaptive" runs `dp54_summary`: the steps of `integrators.dp54_step`, the one
  step-size controller that `simulate` uses too, sampled by a dense output
  that evaluates only what a summary needs: the three section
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
    CLOCK_STEP_TAKEN,
    CLOCK_T,
    CLOCK_T_PREV,
    COUNT_ACCEPTED,
    COUNT_REJECTED,
    COUNT_RHS,
    dp54_begin,
    dp54_interpolate,
    dp54_step,
    dp54_walk,
    first_step,
    min_step,
    rk4_integrate,
    tau_at,
)
from .layout import N_DOF, N_STATE, STATUS_OK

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

    The steps are `integrators.dp54_step`'s, as in `dp54_integrate`; only the
    sampling of each accepted step differs. row (N_ROW) receives the written
    count, status, minimum section length and its sample, the last valid
    sample and the step counts. With stride > 0, traj_y (m, 12) and traj_tau
    (m, 6) receive samples 0, stride, 2 stride, ...
    Returns (samples written, status), as `dp54_integrate` does.
    """
    walk = dp54_walk()
    clock, counts, y_prev, dense = walk[0], walk[1], walk[3], walk[6]
    n_out = t_out.shape[0]
    t_final = t_out[n_out - 1]
    min_len = min(y0[0], y0[1], y0[2])
    i_min = 0
    for j in range(N_STATE):
        row[ROW_Y + j] = y0[j]
    if stride > 0:
        for j in range(N_STATE):
            traj_y[0, j] = y0[j]
        tau_at(t_out[0], table, traj_tau[0], bool(False))
    row[ROW_MIN_LENGTH] = min_len
    row[ROW_MIN_INDEX] = 0
    row[ROW_STEPS] = row[ROW_REJECTED] = row[ROW_RHS] = 0.0
    status = dp54_begin(t_out[0], y0, breaks, pvec, table, h_init, walk)
    if status != STATUS_OK:
        return 1, status
    i_out = 1
    while True:
        first = i_out
        while i_out < n_out and t_out[i_out] <= clock[CLOCK_T]:  # inside the last accepted step
            theta = (t_out[i_out] - clock[CLOCK_T_PREV]) / clock[CLOCK_STEP_TAKEN]
            shortest = min(
                dp54_interpolate(y_prev, dense, theta, 0),
                dp54_interpolate(y_prev, dense, theta, 1),
                dp54_interpolate(y_prev, dense, theta, 2),
            )
            if shortest < min_len:
                min_len = shortest
                i_min = i_out
            if stride > 0 and i_out % stride == 0:
                m = i_out // stride
                for j in range(N_STATE):
                    traj_y[m, j] = dp54_interpolate(y_prev, dense, theta, j)
                tau_at(t_out[i_out], table, traj_tau[m], bool(False))
            i_out += 1
        if i_out > first:  # the last sample of this step, whole
            theta = (t_out[i_out - 1] - clock[CLOCK_T_PREV]) / clock[CLOCK_STEP_TAKEN]
            for j in range(N_STATE):
                row[ROW_Y + j] = dp54_interpolate(y_prev, dense, theta, j)
            row[ROW_MIN_LENGTH] = min_len
            row[ROW_MIN_INDEX] = i_min
        if i_out >= n_out:
            break
        status = dp54_step(t_final, breaks, pvec, table, rtol, atol, h_min, max_steps, walk)
        if status != STATUS_OK:
            break
    row[ROW_STEPS] = counts[COUNT_ACCEPTED]
    row[ROW_REJECTED] = counts[COUNT_REJECTED]
    row[ROW_RHS] = counts[COUNT_RHS]
    return i_out, status


RK4_BLOCK = 256  # samples per `rk4_integrate` call in `rk4_summary`: its scratch is (257, 18) floats


@kernel
def rk4_summary(y0, t_grid, pvec, table, stride, traj_y, traj_tau, row):
    """`integrators.rk4_integrate` over t_grid, reduced to a summary row as `dp54_summary` does.

    The grid is integrated in blocks of `RK4_BLOCK` intervals, each block
    starting from the last sample of the one before: the same steps, to the
    bit, as one call over the whole grid, in a fixed amount of memory (the
    whole trajectory of a 5,000,000-sample run would take 720 MB per run).
    """
    n = t_grid.shape[0]
    out_y = np.empty((RK4_BLOCK + 1, N_STATE))
    out_tau = np.empty((RK4_BLOCK + 1, N_DOF))
    y = y0.copy()  # the state at the block's first sample
    min_len = y0[0]
    i_min = 0
    a = 0  # the block's first sample in t_grid
    while True:
        b = min(a + RK4_BLOCK, n - 1)
        got, status = rk4_integrate(y, t_grid[a : b + 1], pvec, table, out_y, out_tau)
        for i in range(0 if a == 0 else 1, got):  # a block's first sample is the last one's end
            for j in range(3):
                if out_y[i, j] < min_len:
                    min_len = out_y[i, j]
                    i_min = a + i
            if stride > 0 and (a + i) % stride == 0:
                m = (a + i) // stride
                for j in range(N_STATE):
                    traj_y[m, j] = out_y[i, j]
                for j in range(N_DOF):
                    traj_tau[m, j] = out_tau[i, j]
        written = a + got
        if status != STATUS_OK or b == n - 1:
            break
        for j in range(N_STATE):
            y[j] = out_y[got - 1, j]
        a = b
    for j in range(N_STATE):
        row[ROW_Y + j] = out_y[got - 1, j]
    row[ROW_MIN_LENGTH] = min_len
    row[ROW_MIN_INDEX] = i_min
    row[ROW_STEPS] = written - 1
    row[ROW_REJECTED] = 0.0
    row[ROW_RHS] = 4 * (written - 1)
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
