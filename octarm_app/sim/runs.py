"""The integration loops behind `simulate`: schedule-driven, callable-driven and closed-loop runs.

Each returns the output arrays of the whole grid and where it stopped;
`finish` turns them into a `Trajectory` (or raises a `SimulationError`).
A progress callback only decides where Python regains control between
pieces of a run: the steps, and so the results, are the same without it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..core.control import Controller, control_vector, held_torque_table, new_state
from ..core.loads import PointForce, load_breakpoints, load_schedule_table, with_load_rows
from ..core.model import vector6
from ..core.params import ArmParams
from ..core.schedule import constant_table
from ..core.trajectory import SimulationError, Trajectory, describe_status
from ..kernels import control as kc
from ..kernels import implicit as kim
from ..kernels import integrators as ki
from ..kernels import layout
from .scipy_run import run_scipy

PROGRESS_CHUNK = 500  # samples per chunk when a progress callback is given
CONTROLLED_METHODS = ("rk4", "adaptive", "implicit")  # what a `Controller`'s closed loop runs with

Progress = Callable[[float, float], None] | None
RunResult = tuple[int, int, np.ndarray, np.ndarray, np.ndarray]  # written, status, out_y, out_tau, stats


def _outputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zeroed out_y (n, 12), out_tau (n, 6) and stats [accepted, rejected, rhs calls]."""
    return np.zeros((n, layout.N_STATE)), np.zeros((n, 6)), np.zeros(3, dtype=np.int64)


def _one_of(names: tuple[str, ...]) -> str:
    """'a', 'b' or 'c'."""
    quoted = [repr(x) for x in names]
    return ", ".join(quoted[:-1]) + " or " + quoted[-1]


def _chunks(n: int, progress: Progress) -> range:
    """The first sample of each piece of an n-sample grid: `PROGRESS_CHUNK` apart with progress."""
    return range(0, n - 1, PROGRESS_CHUNK if progress is not None else n - 1)


def run_schedule(
    method, y0, t_grid, table, breaks, pvec, rtol, atol, max_steps, progress: Progress
) -> RunResult:
    """A run driven by a schedule table: (samples written, status, out_y, out_tau, stats).

    With ``progress``, ``progress(t_done, t_end)`` [s, s] follows every
    `PROGRESS_CHUNK` samples: "rk4" integrates chunk after chunk from the last
    sample (the same steps as one call); "adaptive" advances one walk
    (`kernels.integrators.dp54_samples`) chunk by chunk, so that its step size,
    step budget and smallest step carry over and no step ends at a chunk's
    edge, and "implicit" its Rodas4 walk (`kernels.implicit.ros_samples`) the
    same way; "scipy" runs in one piece and reports from inside the solver.
    """
    n = t_grid.shape[0]
    out_y, out_tau, stats = _outputs(n)
    t_end = float(t_grid[-1])
    chunks = _chunks(n, progress)
    if method == "scipy":
        report_times = t_grid[chunks.step : n - 1 : chunks.step]
        written, status = run_scipy(
            y0, t_grid, table, breaks, pvec, rtol, atol, out_y, out_tau, stats, progress, report_times
        )
        return written, status, out_y, out_tau, stats
    if method == "rk4":
        out_y[0] = y0
        written, status = 1, layout.STATUS_OK
        for a in chunks:
            b = min(a + chunks.step, n - 1)
            y = out_y[a].copy()
            got, status = ki.rk4_integrate(y, t_grid[a : b + 1], pvec, table, out_y[a:], out_tau[a:])
            written = a + got
            if status != layout.STATUS_OK:
                break
            if progress is not None:
                progress(float(t_grid[b]), t_end)
        stats[0] = written - 1
        stats[2] = 4 * (written - 1)
        return written, status, out_y, out_tau, stats
    h_init = ki.first_step(t_grid[0], t_grid[-1])
    h_min = ki.min_step(t_grid[-1])
    if method == "implicit":
        return _run_implicit(y0, t_grid, table, breaks, pvec, rtol, atol, max_steps, progress, h_init, h_min)
    walk = ki.dp54_walk()
    written = 1
    status = ki.dp54_start(y0, t_grid, breaks, pvec, table, h_init, out_y, out_tau, walk)
    for a in chunks:
        if status != layout.STATUS_OK:
            break
        b = min(a + chunks.step, n - 1)
        written, status = ki.dp54_samples(
            t_grid, a + 1, b + 1, breaks, pvec, table, rtol, atol, h_min, max_steps, out_y, out_tau, walk
        )
        if status == layout.STATUS_OK and progress is not None:
            progress(float(t_grid[b]), t_end)
    stats[:] = walk[1][:3]
    return written, status, out_y, out_tau, stats


def _run_implicit(y0, t_grid, table, breaks, pvec, rtol, atol, max_steps, progress, h_init, h_min):
    """`run_schedule`'s "implicit": one Rodas4 walk advanced chunk by chunk."""
    n = t_grid.shape[0]
    out_y, out_tau, stats = _outputs(n)
    t_end = float(t_grid[-1])
    chunks = _chunks(n, progress)
    walk = kim.ros_walk()
    written = 1
    status = kim.ros_start(y0, t_grid, breaks, pvec, table, h_init, out_y, out_tau, walk)
    for a in chunks:
        if status != layout.STATUS_OK:
            break
        b = min(a + chunks.step, n - 1)
        written, status = kim.ros_samples(
            t_grid, a + 1, b + 1, breaks, pvec, table, rtol, atol, h_min, max_steps, kim.JACOBIAN_REUSE,
            out_y, out_tau, walk,
        )  # fmt: skip
        if status == layout.STATUS_OK and progress is not None:
            progress(float(t_grid[b]), t_end)
    stats[:] = walk[1][:3]
    return written, status, out_y, out_tau, stats


def run_callable(
    method, y0, t_grid, schedule, pvec, rtol, atol, max_steps, progress: Progress, every: int = 1,
    loads: tuple[PointForce, ...] = (),
) -> RunResult:  # fmt: skip
    """A run driven by ``schedule(t, q, qd) -> (6,)``, sampled every ``every`` output intervals and held.

    Each control period (``every`` intervals of the grid; the last one may be
    shorter) is a run of its own: one kernel call (`run_schedule` over its
    samples, its first step a thousandth of the period), so the callable costs
    one call per period and ``progress`` follows every period at no cost to
    the results. Scheduled point forces (``loads``) follow their schedule within each period.
    """
    n = t_grid.shape[0]
    out_y, out_tau, stats = _outputs(n)
    load_rows, load_breaks = load_schedule_table(loads), load_breakpoints(loads, float(t_grid[-1]))
    out_y[0] = y0
    for a in range(0, n - 1, every):
        b = min(a + every, n - 1)
        y = out_y[a].copy()
        tau_held = vector6(f"tau({t_grid[a]:.6g} s)", schedule(t_grid[a], y[:6].copy(), y[6:].copy()))
        table = with_load_rows(constant_table(tau_held), load_rows)  # Schedule.constant(tau_held)'s, + rows
        breaks = load_breaks[(load_breaks > t_grid[a]) & (load_breaks < t_grid[b])]
        got, status, piece_y, piece_tau, piece_stats = run_schedule(
            method, y, t_grid[a : b + 1], table, breaks, pvec, rtol, atol, max_steps, None
        )
        out_y[a : a + got] = piece_y[:got]
        out_tau[a : a + got] = piece_tau[:got]
        stats += piece_stats
        if status != layout.STATUS_OK:
            return a + got, status, out_y, out_tau, stats
        if progress is not None:
            progress(float(t_grid[b]), float(t_grid[-1]))
    out_tau[-1] = vector6("tau", schedule(t_grid[-1], out_y[-1, :6].copy(), out_y[-1, 6:].copy()))
    return n, layout.STATUS_OK, out_y, out_tau, stats


def run_controlled(
    params: ArmParams,
    controller: Controller,
    y0,
    t_grid,
    method,
    rtol,
    atol,
    max_steps,
    progress: Progress,
    info: dict,
) -> Trajectory:
    """The closed loop of `simulate` with a `Controller`: `kernels.control.controlled_advance`
    ("rk4", "adaptive") or `kernels.control.controlled_advance_implicit` ("implicit").

    The step size (step_io), the remaining step budget and the smallest step
    (that of the whole run) carry over from chunk to chunk, and so does the
    Rodas4 walk (its Jacobian): a run with progress takes the same steps.
    """
    if method not in CONTROLLED_METHODS:
        raise ValueError(f"a controller runs with method {_one_of(CONTROLLED_METHODS)}, got {method!r}")
    cvec = control_vector(controller, params, y0[:6])
    cstate = new_state()
    pvec = params.to_vector()
    n = t_grid.shape[0]
    out_y, out_tau, _ = _outputs(n)
    out_ctrl = np.full((n, layout.N_CONTROL_COLUMNS), np.nan)
    total = np.zeros(4, dtype=np.int64)  # accepted, rejected, rhs calls, Jacobians
    stats = np.zeros(4, dtype=np.int64)
    last = np.empty(layout.N_STATE + 1)
    step_io = np.array([min(ki.first_step(t_grid[0], t_grid[-1]), t_grid[1] - t_grid[0])])
    h_min = ki.min_step(t_grid[-1])
    held, held_view = held_torque_table(params.loads)
    walk = kim.ros_walk() if method == "implicit" else None
    out_y[0] = y0
    written, status = 1, layout.STATUS_OK
    chunks = _chunks(n, progress)
    for a in chunks:
        b = min(a + chunks.step, n - 1)
        budget = max_steps - total[0] - total[1]
        if walk is not None:
            got, status = kc.controlled_advance_implicit(
                out_y[a].copy(), t_grid[a : b + 1], pvec, cvec, cstate, rtol, atol, step_io, h_min,
                budget, kc.CONTROL_JACOBIAN_REUSE, out_y[a:], out_tau[a:], out_ctrl[a:], stats, last,
                held, held_view, walk,
            )  # fmt: skip
        else:
            code = kc.METHOD_RK4 if method == "rk4" else kc.METHOD_DP54
            got, status = kc.controlled_advance(
                code, out_y[a].copy(), t_grid[a : b + 1], pvec, cvec, cstate, rtol, atol, step_io, h_min,
                budget, out_y[a:], out_tau[a:], out_ctrl[a:], stats[:3], last, held, held_view,
            )  # fmt: skip
        total += stats
        written = a + got
        if status != layout.STATUS_OK:
            break
        if progress is not None:
            progress(float(t_grid[b]), float(t_grid[-1]))
    info.update(
        input_hold="zero-order",
        controller=controller.to_dict(),
        tau_limit=[x if math.isfinite(x) else None for x in cvec[layout.C_TAU_LIMIT :][:6].tolist()],
        steps=int(total[0]),
        rejected_steps=int(total[1]),
        rhs_evaluations=int(total[2]),
    )
    if method == "implicit":
        info["jacobians"] = int(total[3])
    return finish(params, info, t_grid, written, status, out_y, out_tau, out_ctrl)


def finish(params, info, t_grid, written, status, out_y, out_tau, out_ctrl=None) -> Trajectory:
    """The first ``written`` samples as a Trajectory with its status; raises SimulationError (holding
    it) if the run stopped early."""
    traj = Trajectory(
        t=t_grid[:written].copy(),
        q=np.ascontiguousarray(out_y[:written, :6]),
        qd=np.ascontiguousarray(out_y[:written, 6:]),
        tau=out_tau[:written].copy(),
        params=params,
        info=info,
        control=None if out_ctrl is None else out_ctrl[:written].copy(),
    )
    if status != layout.STATUS_OK:
        t_stop = t_grid[min(written, len(t_grid) - 1)]
        message = describe_status(status, t_stop, out_y[max(written - 1, 0)], params)
        traj.info["status"] = message
        raise SimulationError(message, traj, status)
    traj.info["status"] = "ok"
    return traj
