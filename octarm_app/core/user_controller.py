"""A controller written in Python by the user: `UserController`, its output checks and its time budget.

The interface (docs/control.md, "Your own controller"): a callable
``NAME(t, q, qd, target) -> tau`` of the time [s], the configuration q
[m x3, 1/m x3], its rates qd [m/s x3, 1/(m s) x3] and the tip target
(x, z) [m], returning six torques [N x3, N m^2 x3]; or an object with such a
``__call__`` and a ``reset()`` (called before the first call of every run).
Its control period [s] is its ``control_period`` attribute (default
`DEFAULT_CONTROL_PERIOD`, within `CONTROL_PERIOD_RANGE`); its torque is held
between calls (zero-order hold) and scaled into the torque limits by the rule
of the built-in laws (`kernels.control.saturate`).

`octarm_app.io.controller_file` loads one from a file the command line names;
`simulate` runs it through `held_torque_function`, the live engine through
`UserController.torque` and `CallBudget`. Anything wrong with an output (an
exception, a wrong shape, a non-finite entry) raises `ControllerError`, whose
message names what went wrong.
"""

from __future__ import annotations

import statistics
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..kernels import control as kc
from ..kernels.layout import CHANNEL_UNITS, N_DOF

DEFAULT_CONTROL_PERIOD = 1e-3  # [s]
CONTROL_PERIOD_RANGE = (1e-4, 1.0)  # [s] the periods a controller may declare
BUDGET_FRACTION = 0.5  # a controller's median call may take this fraction of its period ...
BUDGET_WINDOW = 50  # ... over its last this many calls (the first call after a reset is not counted)
MAX_CALL_SECONDS = 1.0  # [s] any one call longer than this is an overrun (it stalled the engine)


class ControllerError(Exception):
    """A user controller's call failed: the message says how (for the notice that switches it off)."""


def check_period(value: object, where: str = "control_period") -> float:
    """A control period [s] within `CONTROL_PERIOD_RANGE`, or ValueError naming ``where`` and the range."""
    lo, hi = CONTROL_PERIOD_RANGE
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
        raise ValueError(f"{where} must be a number of seconds in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class UserController:
    """A Python controller and what names it: ``file`` (a file name, not a path) and ``name`` in it."""

    function: Callable
    file: str
    name: str
    period: float = DEFAULT_CONTROL_PERIOD  # [s]
    resets: bool = False  # it has a reset() to call before each run

    def __post_init__(self) -> None:
        if not callable(self.function):
            raise ValueError(f"{self.label} is not callable")
        object.__setattr__(self, "period", check_period(self.period, f"{self.label}: control_period"))

    @property
    def label(self) -> str:
        """``FILE.py:NAME``, how the command line and the Control folder name it."""
        return f"{self.file}:{self.name}"

    def describe(self) -> dict:
        """What a CSV sidecar records of it: where it came from and its period, not its code."""
        return {"kind": "python", "file": self.file, "name": self.name, "control_period": self.period}

    def reset(self) -> None:
        """Call its ``reset()`` if it has one; ControllerError if that raises."""
        if self.resets:
            try:
                self.function.reset()  # pyright: ignore[reportFunctionMemberAccess]
            except Exception as exc:
                raise ControllerError(f"reset() raised {type(exc).__name__}: {exc}") from exc

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray, target: tuple[float, float]) -> np.ndarray:
        """Its torque [N x3, N m^2 x3] at time t [s] and state (q, qd) with this tip target [m].

        It gets copies (it cannot change the simulation's state); raises ControllerError if it
        raises, or returns anything but 6 finite numbers.
        """
        try:
            raw = self.function(float(t), q.copy(), qd.copy(), (float(target[0]), float(target[1])))
        except Exception as exc:
            raise ControllerError(f"it raised {type(exc).__name__}: {exc}") from exc
        return checked_torque(raw)


def checked_torque(raw: object) -> np.ndarray:
    """``raw`` as 6 finite floats, or ControllerError saying what it was."""
    try:
        tau = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise ControllerError(f"it returned {type(raw).__name__}, not 6 numbers") from None
    if tau.shape != (N_DOF,):
        raise ControllerError(f"it returned an array of shape {tau.shape}, not 6 torques (shape (6,))")
    bad = np.flatnonzero(~np.isfinite(tau))
    if bad.size:
        j = int(bad[0])
        raise ControllerError(f"it returned a non-finite torque: tau_{j + 1} = {tau[j]} {CHANNEL_UNITS[j]}")
    return tau


def saturate(tau: np.ndarray, limits) -> tuple[np.ndarray, bool]:
    """``tau`` scaled into ``|tau_j| <= limits[j]`` as the built-in laws do; (torque, whether it was)."""
    out = np.array(tau, dtype=float)
    limit = np.array(limits, dtype=float)
    return out, bool(kc.saturate(out, limit))


def held_torque_function(
    controller: UserController, target_at: Callable[[float], tuple[float, float]], limits
) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
    """``tau(t, q, qd)`` for `simulate`: the controller with the target at time t [s], saturated.

    A fault raises ValueError (``simulate`` reports a callable's bad output that way).
    """

    def tau(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        try:
            raw = controller.torque(t, q, qd, target_at(t))
        except ControllerError as exc:
            raise ValueError(f"controller {controller.label} at t = {t:.6g} s: {exc}") from None
        return saturate(raw, limits)[0]

    tau.__qualname__ = controller.label
    return tau


@dataclass
class CallBudget:
    """The time a controller may take: its median call over the last `BUDGET_WINDOW` calls at most
    `BUDGET_FRACTION` of its period, and no call longer than `MAX_CALL_SECONDS`.

    The median, not the mean, and a generous limit for one call: on a loaded machine the operating
    system and the other threads wanting the GIL (the web server, the scene publisher) now and then
    hold the engine thread back, for tens and once for hundreds of milliseconds (454 ms seen with
    Chromium rendering in software on the same 2 cores), which says nothing about the controller.
    `overrun` says when it went over.
    """

    period: float  # [s]
    calls: deque = field(default_factory=lambda: deque(maxlen=BUDGET_WINDOW))
    skip_next: bool = True  # the first call after a reset may import or compile: not counted

    def restart(self) -> None:
        self.calls.clear()
        self.skip_next = True

    def timed(self, call: Callable[[], np.ndarray]) -> np.ndarray:
        """Run ``call`` and count its wall time; ControllerError if the budget is overrun."""
        started = time.perf_counter()
        out = call()
        seconds = time.perf_counter() - started
        if self.skip_next:
            self.skip_next = False
            return out
        self.calls.append(seconds)
        problem = self.overrun(seconds)
        if problem is not None:
            raise ControllerError(problem)
        return out

    def overrun(self, last: float) -> str | None:
        if last > MAX_CALL_SECONDS:
            return f"one call took {1e3 * last:.0f} ms (at most {1e3 * MAX_CALL_SECONDS:.0f} ms)"
        if len(self.calls) == BUDGET_WINDOW:
            median = statistics.median(self.calls)
            if median > BUDGET_FRACTION * self.period:
                return (
                    f"its calls took {1e3 * median:.3g} ms (median of its last {BUDGET_WINDOW}), more "
                    f"than {100 * BUDGET_FRACTION:.0f} % of its {1e3 * self.period:g} ms control period"
                )
        return None
