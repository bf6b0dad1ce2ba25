"""Runs of the arm: `simulate` returns a `Trajectory` (`octarm_app.core.trajectory`).

A run holds at most `MAX_SAMPLES` (5,000,000) samples, round(t_end / dt) + 1:
while it runs its arrays take about 0.5 kB per sample (2.5 GB at the limit),
and its CSV about 440 bytes per sample. `simulate` refuses a longer grid with
a ValueError naming t_end, dt and the limit, before allocating anything.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..core.control import Controller
from ..core.loads import scheduled_inputs
from ..core.model import check_configuration, vector6
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.schedule import Schedule
from ..core.trajectory import SimulationError, Trajectory
from ..kernels.layout import METHODS, Method
from .grid import MAX_SAMPLES, TimeGridError, grid_intervals, time_grid
from .runs import PROGRESS_CHUNK, finish, run_callable, run_controlled, run_schedule

# Re-exported: the names other modules import from here.
__all__ = [
    "DEFAULT_ATOL",
    "DEFAULT_MAX_STEPS",
    "DEFAULT_RTOL",
    "MAX_SAMPLES",
    "PROGRESS_CHUNK",
    "SimulationError",
    "TauInput",
    "TimeGridError",
    "grid_intervals",
    "preset_inputs",
    "simulate",
    "simulate_preset",
]

_time_grid = time_grid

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


def _as_schedule(tau: TauInput) -> Schedule | Callable:
    if tau is None:
        return Schedule()
    if isinstance(tau, Schedule) or callable(tau):
        return tau
    return Schedule.constant(vector6("tau", tau))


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
    control_period: float | None = None,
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
        interval; "rk4", "adaptive" or "implicit"; the trajectory's ``control``
        holds its target, reference and flags), or a callable
        ``tau(t, q, qd) -> (6,)`` of the time [s] and the state, sampled and
        held the same way (a digital controller running at 1/dt, or at
        1/``control_period``).
    t_end : float, optional
        Duration [s], > 0 and a whole multiple of ``dt`` (default 5.0).
    dt : float, optional
        Sample spacing [s], > 0 (default 1e-3); also the step of "rk4".
    method : {"rk4", "adaptive", "implicit", "scipy"}, optional
        "rk4" (classical Runge-Kutta, fixed step dt; the default), "adaptive"
        (Dormand-Prince 5(4) with error control; dt is only the output
        spacing), "implicit" (the linearly implicit Rosenbrock method Rodas4,
        error-controlled, for stiff arms: short sections, strong damping,
        contact; `octarm_app.kernels.implicit`) or "scipy" (``scipy.integrate.solve_ivp`` DOP853 over the same
        right-hand side, the validation reference).
    rtol, atol : float, optional
        Relative and absolute tolerances, > 0, of "adaptive", "implicit" and "scipy"
        (defaults `DEFAULT_RTOL` = 1e-8 and `DEFAULT_ATOL` = 1e-10). The error
        of each state entry is measured against atol + rtol |y|, so atol is in
        the entry's units ([m], [1/m], [m/s], [1/(m s)]).
    max_steps : int, optional
        Step budget of "adaptive" and "implicit", accepted plus rejected steps (default
        `DEFAULT_MAX_STEPS` = 10,000,000).
    progress : callable, optional
        ``progress(t_done, t_end)`` [s, s]. If given, it is called after
        every `PROGRESS_CHUNK` (500) samples (every sample with a callable
        ``tau``; for "scipy", as the solver passes them), and a
        KeyboardInterrupt takes effect there. The result is the same, bit
        for bit, with or without it: the integrator's steps, step size and
        step budget carry over from chunk to chunk.
    control_period : float, optional
        Only with a callable ``tau``: the period [s] at which it is called,
        a whole multiple of ``dt`` (None, the default: ``dt``). Its torque is
        held over each period (zero-order hold) and each period is integrated
        by one kernel call, so the callable costs one call per period; the
        samples between calls hold the torque applied. ``info`` records it as
        ``control_period``.

    Returns
    -------
    Trajectory
        The samples at t = 0, dt, ..., t_end. Its ``info`` records the method,
        dt, t_end, the tolerances, the input schedule, the step counts
        (``steps``, ``rejected_steps``, ``rhs_evaluations``; for "scipy" the
        solver's accepted steps and its ``nfev``, rejected steps not being
        reported by solve_ivp) and ``status`` ("ok").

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
        numbers, or ``control_period`` is given without a callable ``tau``, or
        is not a whole multiple of ``dt`` (at least one).
    SimulationError
        If the state leaves the model's domain (MODEL.md, Validity): a section
        reaches ``params.min_length``, the state stops being finite or M stops
        being positive definite; or if "adaptive" or "implicit" spends ``max_steps`` or its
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
    t_grid = time_grid(t_end, dt)
    y0 = np.concatenate([q0, qd0])
    info = {"method": method, "dt": dt, "t_end": float(t_grid[-1])}
    if method != "rk4":
        info.update(rtol=rtol, atol=atol)
    if control_period is not None and (isinstance(tau, (Schedule, Controller)) or not callable(tau)):
        raise ValueError("control_period applies to a callable tau(t, q, qd) only")
    if isinstance(tau, Controller):
        return run_controlled(params, tau, y0, t_grid, method, rtol, atol, max_steps, progress, info)
    schedule = _as_schedule(tau)
    pvec = params.to_vector()
    if isinstance(schedule, Schedule):
        info["schedule"] = schedule.to_dict()
        table, breaks = scheduled_inputs(
            schedule.table, schedule.breakpoints(t_grid[-1]), params.loads, float(t_grid[-1])
        )
        result = run_schedule(method, y0, t_grid, table, breaks, pvec, rtol, atol, max_steps, progress)
    else:
        info["schedule"] = {"callable": getattr(schedule, "__qualname__", repr(schedule))}
        info["input_hold"] = "zero-order"
        every = control_samples(control_period, dt)
        info["control_period"] = every * dt
        result = run_callable(
            method, y0, t_grid, schedule, pvec, rtol, atol, max_steps, progress, every, params.loads
        )
    written, status, out_y, out_tau, stats = result
    info.update(steps=int(stats[0]), rejected_steps=int(stats[1]), rhs_evaluations=int(stats[2]))
    return finish(params, info, t_grid, written, status, out_y, out_tau)


def control_samples(control_period: float | None, dt: float) -> int:
    """How many samples of spacing dt [s] one control period [s] spans (None: one); ValueError unless a
    whole number >= 1."""
    if control_period is None:
        return 1
    ok = isinstance(control_period, (int, float)) and not isinstance(control_period, bool)
    ratio = control_period / dt if ok and math.isfinite(control_period) else math.nan
    every = round(ratio) if math.isfinite(ratio) else 0
    if every < 1 or abs(ratio - every) > 1e-9 * every:
        raise ValueError(
            f"control_period must be a whole multiple of dt = {dt:g} s (at least dt), got {control_period!r}"
        )
    return every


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
    method : {"rk4", "adaptive", "implicit", "scipy"}, optional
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
