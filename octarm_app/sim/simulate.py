"""Runs of the arm: `simulate` returns a `Trajectory` (`octarm_app.core.trajectory`).

A run holds at most `MAX_SAMPLES` (5,000,000) samples, round(t_end / dt) + 1:
while it runs its arrays take about 0.5 kB per sample (2.5 GB at the limit),
and its CSV about 440 bytes per sample. `simulate` refuses a longer grid with
a ValueError naming t_end, dt and the limit, before allocating anything.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np

from ..core.control import Controller, control_vector, held_torque_table, new_state
from ..core.model import check_configuration, vector6
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.schedule import Schedule
from ..core.trajectory import SimulationError, Trajectory, describe_status
from ..kernels import control as kc
from ..kernels import integrators as ki
from ..kernels import layout
from ..kernels.layout import METHODS, Method

TauInput = (
    Schedule
    | Controller
    | Callable[[float, np.ndarray, np.ndarray], np.ndarray]
    | np.ndarray
    | list
    | tuple
    | None
)

DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-10
DEFAULT_MAX_STEPS = 10_000_000
MAX_SAMPLES = 5_000_000  # samples per run, round(t_end / dt) + 1


def _as_schedule(tau: TauInput) -> Schedule | Callable:
    if tau is None:
        return Schedule()
    if isinstance(tau, Schedule) or callable(tau):
        return tau
    return Schedule.constant(vector6("tau", tau))


class TimeGridError(ValueError):
    """A t_end / dt pair that gives no grid; ``key`` names the one at fault ("t_end" or "dt")."""

    def __init__(self, message: str, key: str):
        super().__init__(message)
        self.key = key


def grid_intervals(t_end: float, dt: float) -> int:
    """The number of dt intervals in [0, t_end], checked: the one rule for a run's time grid.

    Raises `TimeGridError` unless both are finite numbers > 0 [s], dt <= t_end,
    t_end is a whole multiple of dt (to 1e-9 relative) and the grid has at most
    `MAX_SAMPLES` samples. Preset files are checked with it too.
    """
    for name, x in (("t_end", t_end), ("dt", dt)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
            raise TimeGridError(f"{name} must be a finite number > 0 s, got {x!r}", name)
    if dt > t_end:
        raise TimeGridError(f"dt = {dt} s is longer than t_end = {t_end} s", "dt")
    ratio = t_end / dt  # may be inf for a tiny dt
    if not ratio < MAX_SAMPLES - 0.5:  # i.e. round(ratio) + 1 > MAX_SAMPLES
        samples = f"{round(ratio) + 1:,}" if ratio < 1e15 else f"about {ratio:.3g}"
        samples = samples if math.isfinite(ratio) else "too many"
        raise TimeGridError(
            f"t_end = {t_end} s with dt = {dt} s gives {samples} samples, more than "
            f"MAX_SAMPLES = {MAX_SAMPLES:,}: raise dt or shorten t_end",
            "t_end",
        )
    n = round(ratio)
    if abs(n * dt - t_end) > 1e-9 * t_end:
        raise TimeGridError(f"t_end = {t_end} s is not a whole multiple of dt = {dt} s", "t_end")
    return n


def _time_grid(t_end: float, dt: float) -> np.ndarray:
    return np.arange(grid_intervals(t_end, dt) + 1) * dt


def _run_table(method, y0, t_grid, schedule_table, breaks, pvec, rtol, atol, max_steps):
    """Integrate over t_grid with a schedule table; returns (samples, status, y, tau, stats)."""
    n = t_grid.shape[0]
    out_y = np.zeros((n, layout.N_STATE))
    out_tau = np.zeros((n, 6))
    stats = np.zeros(3, dtype=np.int64)
    if method == "rk4":
        written, status = ki.rk4_integrate(y0, t_grid, pvec, schedule_table, out_y, out_tau)
        stats[0] = written - 1
        stats[2] = 4 * (written - 1)
    elif method == "adaptive":
        h_init = ki.first_step(t_grid[0], t_grid[-1])
        h_min = ki.min_step(t_grid[-1])
        written, status = ki.dp54_integrate(
            y0,
            t_grid,
            breaks,
            pvec,
            schedule_table,
            rtol,
            atol,
            h_init,
            h_min,
            max_steps,
            out_y,
            out_tau,
            stats,
        )
    else:
        written, status = _run_scipy(
            y0, t_grid, schedule_table, breaks, pvec, rtol, atol, out_y, out_tau, stats
        )
    return written, status, out_y, out_tau, stats


class _NotPositiveDefiniteError(Exception):
    pass


class _LengthEvent:
    """solve_ivp's terminal event of section i reaching min_length while it shortens."""

    terminal = True
    direction = -1

    def __init__(self, i: int, min_length: float):
        self.i, self.min_length = i, min_length

    def __call__(self, t: float, y: np.ndarray) -> float:
        return y[self.i] - self.min_length


def _run_scipy(y0, t_grid, schedule_table, breaks, pvec, rtol, atol, out_y, out_tau, stats):
    """Reference path: scipy's DOP853 over the same right-hand side, restarted at breaks.

    Within a piece (a, b) between input discontinuities the input is smooth;
    at t = b the right-hand side takes the input's limit from the left. A
    terminal event stops the run where a section reaches the minimum length.
    """
    from scipy.integrate import solve_ivp

    ydot = np.empty(layout.N_STATE)
    tau = np.empty(6)
    scratch = (np.empty((6, 6)), np.empty(6), np.empty(6), np.empty(6))
    min_length = pvec[layout.P_MIN_LENGTH]

    events = [_LengthEvent(i, min_length) for i in range(3)]
    inner = breaks[(breaks > t_grid[0]) & (breaks < t_grid[-1])]
    edges = np.unique(np.concatenate([t_grid[:1], inner, t_grid[-1:]]))
    y = y0.copy()
    written = 0
    for a, b in itertools.pairwise(edges):

        def fun(t, y, b=b):
            if not ki.state_rate(
                t, np.ascontiguousarray(y), pvec, schedule_table, t >= b, tau, ydot, *scratch
            ):
                raise _NotPositiveDefiniteError
            return ydot.copy()

        sel = np.nonzero(((t_grid > a) | ((t_grid == a) & (written == 0))) & (t_grid <= b))[0]
        try:
            sol = solve_ivp(
                fun,
                (a, b),
                y,
                method="DOP853",
                t_eval=t_grid[sel],
                rtol=rtol,
                atol=atol,
                dense_output=True,
                events=events,
            )
        except _NotPositiveDefiniteError:
            return written, layout.STATUS_NOT_SPD
        stats[0] += sol.t.shape[0]
        stats[2] += sol.nfev
        for j in range(sol.t.shape[0]):
            yj = np.ascontiguousarray(sol.y[:, j])
            status = ki.state_status(yj, pvec)
            if status != layout.STATUS_OK:
                return written, status
            out_y[sel[j]] = yj
            ki.tau_at(t_grid[sel[j]], schedule_table, out_tau[sel[j]])
            written = sel[j] + 1
        if sol.status == 1:  # a length event fired
            return written, layout.STATUS_MIN_LENGTH
        if sol.status != 0:
            return written, layout.STATUS_NONFINITE
        y = np.ascontiguousarray(sol.sol(b))  # the last step ends exactly at b
    return written, layout.STATUS_OK


def simulate(
    params: ArmParams,
    q0,
    qd0=None,
    tau: TauInput = None,
    t_end: float = 5.0,
    dt: float = 1e-3,
    method: Method = "rk4",
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_steps: int = DEFAULT_MAX_STEPS,
    progress: Callable[[float, float], None] | None = None,
) -> Trajectory:
    """Integrate the arm from (q0, qd0) over [0, t_end], sampled every dt.

    Parameters
    ----------
    params : ArmParams
        Physical parameters of the arm.
    q0 : array_like, shape (6,)
        Initial configuration [d1, d2, d3, k1, k2, k3]: section lengths [m],
        each greater than ``params.min_length``, and curvatures [1/m].
    qd0 : array_like, shape (6,), optional
        Initial rates [m/s] and [1/(m s)]; None (default) starts at rest.
    tau : Schedule, Controller, array_like of shape (6,), callable or None, optional
        Inputs: forces on the lengths [N] and generalized forces on the
        curvatures [N m^2]. A `Schedule`, a constant 6-vector, None (zero, the
        default), a `octarm_app.core.control.Controller` (`JointPD`,
        `ComputedTorque`, `TipImpedance`: the closed loop runs in Numba, the
        controller sampled at each output time and its torque held over the
        interval; "rk4" or "adaptive" only; the trajectory's ``control``
        holds its target, reference and flags), or a callable
        ``tau(t, q, qd) -> (6,)`` of the time [s] and the state, sampled and
        held the same way (a digital controller running at 1/dt).
    t_end : float, optional
        Duration [s], > 0 and a whole multiple of ``dt`` (default 5.0).
    dt : float, optional
        Sample spacing [s], > 0 (default 1e-3); also the step of "rk4".
    method : {"rk4", "adaptive", "scipy"}, optional
        "rk4" (classical Runge-Kutta, fixed step dt; the default), "adaptive"
        (Dormand-Prince 5(4) with error control; dt is only the output
        spacing) or "scipy" (``scipy.integrate.solve_ivp`` DOP853 over the same
        right-hand side, the validation reference).
    rtol, atol : float, optional
        Relative and absolute tolerances, > 0, of "adaptive" and "scipy"
        (defaults `DEFAULT_RTOL` = 1e-8 and `DEFAULT_ATOL` = 1e-10). The error
        of each state entry is measured against atol + rtol |y|, so atol is in
        the entry's units ([m], [1/m], [m/s], [1/(m s)]).
    max_steps : int, optional
        Step budget of "adaptive", accepted plus rejected steps (default
        `DEFAULT_MAX_STEPS` = 10,000,000).
    progress : callable, optional
        ``progress(t_done, t_end)`` [s, s]. If given, the run is split into
        chunks of `PROGRESS_CHUNK` (500) samples (single samples with a
        callable ``tau``) and ``progress`` is called after each one; a
        KeyboardInterrupt takes effect between chunks.

    Returns
    -------
    Trajectory
        The samples at t = 0, dt, ..., t_end. Its ``info`` records the method,
        dt, t_end, the tolerances, the input schedule, the step counts
        (``steps``, ``rejected_steps``, ``rhs_evaluations``) and ``status``
        ("ok").

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If ``method`` is unknown, rtol or atol is not > 0, q0, qd0 or a
        constant tau is not 6 finite numbers (or a section of q0 is not longer
        than ``params.min_length``), t_end or dt is not a finite number > 0,
        t_end is not a whole multiple of dt, the grid has more than
        `MAX_SAMPLES` (5,000,000) samples (checked before anything is
        allocated), or a callable tau returns something else than 6 finite
        numbers.
    SimulationError
        If the state leaves the model's domain (MODEL.md, Validity): a section
        reaches ``params.min_length``, the state stops being finite or M stops
        being positive definite; or if "adaptive" spends ``max_steps`` or its
        step collapses. Its ``trajectory`` holds every valid sample up to the
        stop, its ``status`` the reason's code (`kernels.layout`), and its
        message says what to do.
    """
    if not isinstance(params, ArmParams):
        raise TypeError(f"params must be an ArmParams, got {type(params).__name__}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    for name, x in (("rtol", rtol), ("atol", atol)):
        if not isinstance(x, (int, float)) or not x > 0:
            raise ValueError(f"{name} must be > 0, got {x!r}")
    q0 = check_configuration(q0, params.min_length, "q0")
    qd0 = np.zeros(6) if qd0 is None else vector6("qd0", qd0)
    t_grid = _time_grid(t_end, dt)
    y0 = np.concatenate([q0, qd0])
    info = {"method": method, "dt": dt, "t_end": float(t_grid[-1])}
    if method != "rk4":
        info.update(rtol=rtol, atol=atol)
    if isinstance(tau, Controller):
        return _simulate_controlled(params, tau, y0, t_grid, method, rtol, atol, max_steps, progress, info)
    schedule = _as_schedule(tau)
    pvec = params.to_vector()

    if isinstance(schedule, Schedule):
        info["schedule"] = schedule.to_dict()
        table = schedule.table
        breaks = schedule.breakpoints(t_grid[-1])

        def run_piece(y, grid):
            return _run_table(method, y, grid, table, breaks, pvec, rtol, atol, max_steps)

        chunk = PROGRESS_CHUNK if progress is not None else len(t_grid) - 1
    else:
        info["schedule"] = {"callable": getattr(schedule, "__qualname__", repr(schedule))}
        info["input_hold"] = "zero-order"
        no_breaks = np.empty(0)

        def run_piece(y, grid):  # the callable's value held over one output interval
            tau_held = vector6(f"tau({grid[0]:.6g} s)", schedule(grid[0], y[:6].copy(), y[6:].copy()))
            return _run_table(
                method, y, grid, Schedule.constant(tau_held).table, no_breaks, pvec, rtol, atol, max_steps
            )

        chunk = 1
    written, status, out_y, out_tau, stats = _run_in_chunks(run_piece, y0, t_grid, chunk, progress)
    if status == layout.STATUS_OK and not isinstance(schedule, Schedule):
        out_tau[-1] = vector6("tau", schedule(t_grid[-1], out_y[-1, :6].copy(), out_y[-1, 6:].copy()))
    info.update(steps=int(stats[0]), rejected_steps=int(stats[1]), rhs_evaluations=int(stats[2]))
    return _finish(params, info, t_grid, written, status, out_y, out_tau)


PROGRESS_CHUNK = 500  # samples per chunk when a progress callback is given


def _finish(params, info, t_grid, written, status, out_y, out_tau, out_ctrl=None) -> Trajectory:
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


def _simulate_controlled(params, controller, y0, t_grid, method, rtol, atol, max_steps, progress, info):
    """The closed loop of `simulate` with a `Controller`: `kernels.control.controlled_advance`."""
    if method not in ("rk4", "adaptive"):
        raise ValueError(f"a controller runs with method 'rk4' or 'adaptive', got {method!r}")
    cvec = control_vector(controller, params, y0[:6])
    cstate = new_state()
    pvec = params.to_vector()
    n = t_grid.shape[0]
    out_y = np.zeros((n, layout.N_STATE))
    out_tau = np.zeros((n, 6))
    out_ctrl = np.full((n, layout.N_CONTROL_COLUMNS), np.nan)
    total = np.zeros(3, dtype=np.int64)
    stats = np.zeros(3, dtype=np.int64)
    last = np.empty(layout.N_STATE + 1)
    step_io = np.array([min(ki.first_step(t_grid[0], t_grid[-1]), t_grid[1] - t_grid[0])])
    code = kc.METHOD_RK4 if method == "rk4" else kc.METHOD_DP54
    chunk = PROGRESS_CHUNK if progress is not None else n - 1
    held, held_view = held_torque_table()
    out_y[0] = y0
    written, status = 1, layout.STATUS_OK
    for a in range(0, n - 1, chunk):
        b = min(a + chunk, n - 1)
        h_min = ki.min_step(t_grid[b])
        budget = max_steps - total[0] - total[1]
        got, status = kc.controlled_advance(
            code, out_y[a].copy(), t_grid[a : b + 1], pvec, cvec, cstate, rtol, atol, step_io, h_min,
            budget, out_y[a:], out_tau[a:], out_ctrl[a:], stats, last, held, held_view,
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
    return _finish(params, info, t_grid, written, status, out_y, out_tau, out_ctrl)


def _run_in_chunks(run_piece, y0, t_grid, chunk, progress):
    """Run ``run_piece(y, grid)`` over consecutive pieces of t_grid of ``chunk`` intervals."""
    n = t_grid.shape[0]
    out_y = np.zeros((n, layout.N_STATE))
    out_tau = np.zeros((n, 6))
    stats = np.zeros(3, dtype=np.int64)
    out_y[0] = y0
    for a in range(0, n - 1, chunk):
        b = min(a + chunk, n - 1)
        written, status, piece_y, piece_tau, piece_stats = run_piece(out_y[a].copy(), t_grid[a : b + 1])
        out_y[a : a + written] = piece_y[:written]
        out_tau[a : a + written] = piece_tau[:written]
        stats += piece_stats
        if status != layout.STATUS_OK:
            return a + written, status, out_y, out_tau, stats
        if progress is not None:
            progress(float(t_grid[b]), float(t_grid[-1]))
    return n, layout.STATUS_OK, out_y, out_tau, stats


def simulate_preset(
    preset: Preset, t_end: float | None = None, dt: float | None = None, method: Method | None = None, **kw
) -> Trajectory:
    """Run a preset's scenario, optionally with another t_end, dt or method.

    Parameters
    ----------
    preset : Preset
        The arm, its initial state, its inputs and its run settings.
    t_end : float, optional
        Duration [s]; None (default) takes the preset's.
    dt : float, optional
        Sample spacing [s]; None (default) takes the preset's.
    method : {"rk4", "adaptive", "scipy"}, optional
        Integrator; None (default) takes the preset's.
    **kw
        ``rtol``, ``atol``, ``max_steps`` and ``progress``, passed to `simulate`.

    A preset with a ``[controller]`` runs its closed loop (`preset_inputs`).

    Returns
    -------
    Trajectory
        As `simulate` returns it.

    Raises
    ------
    ValueError, SimulationError
        As `simulate` raises them.
    """
    return simulate(
        preset.params,
        preset.q0,
        preset.qd0,
        tau=preset_inputs(preset),
        t_end=preset.t_end if t_end is None else t_end,
        dt=preset.dt if dt is None else dt,
        method=preset.method if method is None else method,
        **kw,
    )


def preset_inputs(preset: Preset) -> Schedule | Controller:
    """What drives a preset's run: its controller, saturating at `Preset.torque_limits`, else its
    schedule."""
    controller = preset.controller
    if controller is None:
        return preset.schedule
    if controller.tau_limit is None:
        controller = controller.replace(tau_limit=preset.torque_limits)
    return controller
