"""One tick of live physics: `Stepper.advance` integrates outside the engine's lock, then publishes.

The error-controlled Dormand-Prince 5(4) of `kernels.integrators.dp54_advance`
or the Rosenbrock method Rodas4 of `kernels.implicit.ros_advance`, whichever
costs less at the time (`integrator_choice`: DP5(4) at the presets, Rodas4
where the arm is stiff), or, under a built-in controller, DP5(4) in
`kernels.control.controlled_advance`; sampled by the dense output on the
1 kHz physics grid (`PHYSICS_DT`), each method's step size carried from one
tick to the next. The kernel runs ``nogil`` on the engine
thread's own copies of the state; only the result is written into the
`LiveState` under the lock, with the recorded rows, so a viewer never waits
for physics.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..core.control import held_torque_table
from ..core.loads import load_schedule_table, scheduled_inputs, with_load_rows
from ..core.model import tip_pose
from ..core.schedule import Schedule, constant_table
from ..core.trajectory import describe_status
from ..core.user_controller import ControllerError, saturate
from ..kernels import control as kc
from ..kernels import implicit as kim
from ..kernels import integrators as ki
from ..kernels import layout
from .integrator_choice import IMPLICIT
from .pacing import Pacer
from .state import PHYSICS_DT, RECORD_EVERY, LiveState

LIVE_RTOL = 1e-7  # relative tolerance of the live integrator
LIVE_ATOL = 1e-9  # absolute tolerance [m, 1/m, m/s, 1/(m s)]
MAX_STEPS_PER_TICK = 1000  # physics samples per tick at most (1 s of simulated time)
_NO_BREAKS = np.empty(0)  # a held torque has no breakpoints inside its period


def _ros_advance(y0, t_out, breaks, pvec, table, rtol, atol, step_io, h_min, max_steps, out_y, out_tau,
                 stats, last):  # fmt: skip
    """`kernels.implicit.ros_advance` with the arguments of `kernels.integrators.dp54_advance`."""
    return kim.ros_advance(y0, t_out, breaks, pvec, table, rtol, atol, step_io, h_min, max_steps, out_y,
                           out_tau, stats, last, kim.JACOBIAN_REUSE)  # fmt: skip


def tick_step_budget(samples: int) -> int:
    """Step budget of one tick; a tick that spends it ends early and the next one carries on."""
    return 100 + 200 * samples


@dataclass(frozen=True)
class TickResult:
    """What one call of `Stepper.advance` did."""

    advanced: int  # physics samples advanced
    failure: str | None  # why the simulation must pause (the state left the model's domain)
    notice: str | None = None  # the Python controller was switched off: why (for every browser)


class Stepper:
    """The engine thread's integration scratch and its measured cost; one per engine."""

    def __init__(self) -> None:
        self.seconds_per_sample = 1e-5  # [s] wall time per physics sample, running average
        self._grid = np.empty(MAX_STEPS_PER_TICK + 1)
        self._out_y = np.empty((MAX_STEPS_PER_TICK + 1, layout.N_STATE))
        self._out_tau = np.empty((MAX_STEPS_PER_TICK + 1, 6))
        self._out_ctrl = np.empty((MAX_STEPS_PER_TICK + 1, layout.N_CONTROL_COLUMNS))
        self._held: tuple = (None, *held_torque_table(), load_schedule_table(()))  # `_held_for`
        self._stats = np.zeros(3, dtype=np.int64)
        self._last = np.empty(layout.N_STATE + 1)  # [t, y] of the integrator's last accepted step
        self._inputs_cache: tuple = (None, None, None)  # (key, schedule table, breakpoints)

    def advance(self, state: LiveState, n: int, lock: threading.RLock, pacer: Pacer) -> TickResult:
        """Advance up to n physics samples, record them and note the time reached in ``pacer``.

        Advances fewer than n when the tick's step budget ran out in a stiff
        stretch (the next call carries on) or when the state left the domain
        (``failure`` says why; the samples before are kept, the state after
        the last valid one is not). Called on the engine thread only.
        """
        if n <= 0:
            return TickResult(0, None)
        n = min(n, MAX_STEPS_PER_TICK)
        grid = self._grid[: n + 1]
        grid[:] = (state.step + np.arange(n + 1)) * PHYSICS_DT
        if state.partial_t is not None:  # the last tick stopped between two samples
            grid[0] = state.partial_t
        out_y = self._out_y[: n + 1]
        out_tau = self._out_tau[: n + 1]
        control = state.control
        out_ctrl = self._out_ctrl[: n + 1] if control.driving else None
        h_min = ki.min_step(grid[-1])
        started = time.perf_counter()
        fault = None
        method, budget = state.integrator.pick(float(grid[0]), float(grid[-1] - grid[0]))
        probe = budget is not None and budget < tick_step_budget(n)  # the other method, on trial
        budget = tick_step_budget(n) if budget is None else min(budget, tick_step_budget(n))
        advance, step_io = (_ros_advance, state.implicit_step) if method == IMPLICIT else (
            ki.dp54_advance, state.step_size)  # fmt: skip
        if control.python_on:
            assert out_ctrl is not None
            written, status, fault = self._advance_python(
                state, grid, h_min, out_y, out_tau, out_ctrl, advance, step_io, budget
            )
        elif out_ctrl is None:
            table, breaks = self._input_table(state)
            written, status = advance(
                state.y, grid, breaks, state.pvec, table, LIVE_RTOL, LIVE_ATOL,
                step_io, h_min, budget, out_y, out_tau, self._stats, self._last,
            )  # fmt: skip
        else:  # the controller at every sample, its torque held to the next (as `simulate` runs it)
            written, status = kc.controlled_advance(
                kc.METHOD_DP54, state.y, grid, state.pvec, control.cvec, control.cstate, LIVE_RTOL,
                LIVE_ATOL, state.step_size, h_min, tick_step_budget(n), out_y, out_tau, out_ctrl,
                self._stats, self._last, *self._held_table(state),
            )  # fmt: skip
        elapsed = time.perf_counter() - started
        if not control.driving or control.python_on:
            stopped_between = status == layout.STATUS_STEP_BUDGET and self._last[0] > grid[written - 1]
            reached = float(self._last[0]) if stopped_between else float(grid[written - 1])
            state.integrator.update(
                method, int(self._stats[2]), int(self._stats[0]), reached - float(grid[0]), reached
            )
        self.seconds_per_sample = 0.8 * self.seconds_per_sample + 0.2 * elapsed / max(written - 1, 1)
        first = state.step
        keep = [j for j in range(1, written) if (first + j) % RECORD_EVERY == 0]
        with lock:
            state.steps_accepted += int(self._stats[0])
            state.steps_rejected += int(self._stats[1])
            state.step = first + written - 1
            state.y = out_y[written - 1].copy()
            state.partial_t = None
            if status == layout.STATUS_STEP_BUDGET and self._last[0] > grid[written - 1]:
                # A stiff stretch used the tick's step budget between two samples: keep the
                # state reached, so the next tick carries on from it instead of starting over.
                state.partial_t = float(self._last[0])
                state.y = self._last[1:].copy()
            if out_ctrl is not None:
                control.last_tau = out_tau[written - 1].copy()
                control.row = out_ctrl[written - 1].copy()
            if keep:
                state.record(
                    grid[keep], out_y[keep], out_tau[keep], None if out_ctrl is None else out_ctrl[keep]
                )
            pacer.record(time.monotonic(), state.step * PHYSICS_DT)
            state.refresh_world()
            notice = None if fault is None else self._switch_off(state, fault)
        if status == layout.STATUS_STEP_BUDGET and (written > 1 or state.partial_t is not None or probe):
            return TickResult(written - 1, None, notice)  # progress was made; the next call carries on
        if status != layout.STATUS_OK:
            t_fail = (first + written) * PHYSICS_DT
            return TickResult(written - 1, describe_status(status, t_fail, state.y, state.params), notice)
        return TickResult(written - 1, None, notice)

    def _advance_python(
        self, state: LiveState, grid: np.ndarray, h_min: float, out_y, out_tau, out_ctrl, advance, step_io,
        budget: int,
    ) -> tuple[int, int, str | None]:  # fmt: skip
        """Integrate ``grid`` under the Python controller: (samples written, status, fault or None).

        It is called at every ``python_samples``-th physics sample (counted from the reset) with
        the state there and the tip target, checked (`UserController.torque`, `CallBudget`) and
        saturated at `Preset.torque_limits` like the built-in laws; its torque is held up to the
        next call, each period one call of ``advance`` (`kernels.integrators.dp54_advance` or
        its Rodas4 twin; the torque jumps at its ends), within a step budget of ``budget``. A
        fault stops the tick at the sample where it happened (the torque held before it stays the
        last valid one).
        """
        control = state.control
        user = control.user
        assert user is not None
        every = control.python_samples
        n = grid.shape[0] - 1
        first = state.step
        out_y[0] = state.y
        out_tau[0] = control.last_tau
        out_ctrl[0] = control.row
        tau, row = control.last_tau, control.row
        total = np.zeros(3, dtype=np.int64)
        j0, status = 0, layout.STATUS_OK
        while True:
            step = first + j0
            due = step % every == 0 and control.python_called_step != step
            if due and not (j0 == 0 and state.partial_t is not None):
                try:
                    tau, row = self._call_python(state, float(grid[j0]), out_y[j0])
                except ControllerError as exc:
                    self._stats[:] = total
                    return j0 + 1, layout.STATUS_OK, str(exc)
                control.python_called_step = step
                out_tau[j0], out_ctrl[j0] = tau, row
            if j0 == n:  # a tick ending on a control instant calls it there, like `simulate`'s last sample
                break
            j1 = min(n, j0 + every - step % every)
            got, status = advance(
                out_y[j0].copy(), grid[j0 : j1 + 1], _NO_BREAKS, state.pvec,
                with_load_rows(constant_table(tau), self._load_rows(state)),
                LIVE_RTOL, LIVE_ATOL, step_io, h_min, budget - total[0] - total[1], out_y[j0:],
                out_tau[j0:], self._stats, self._last,
            )  # fmt: skip
            out_ctrl[j0 : j0 + got] = row
            total += self._stats
            if status != layout.STATUS_OK:
                self._stats[:] = total
                return j0 + got, status, None
            j0 = j1
        self._stats[:] = total
        return n + 1, status, None

    def _call_python(self, state: LiveState, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One call of the Python controller at time t [s], state y: (saturated torque, its row)."""
        control = state.control
        user = control.user
        assert user is not None
        if control.python_needs_reset:
            control.python_needs_reset = False
            user.reset()
        target = control.python_target
        raw = control.budget.timed(lambda: user.torque(t, y[:6], y[6:], target))
        tau, saturated = saturate(raw, state.preset.torque_limits)
        row = np.full(layout.N_CONTROL_COLUMNS, np.nan)
        x, z, _ = tip_pose(y[:6])
        row[layout.K_TARGET] = target
        row[layout.K_TIP_ERROR] = math.hypot(target[0] - x, target[1] - z)
        row[layout.K_SATURATED] = 1.0 if saturated else 0.0
        return tau, row

    def _switch_off(self, state: LiveState, fault: str) -> str:
        """Manual mode after a fault (call under the lock): the sliders hold the last valid torque."""
        control = state.control
        label = control.user.label if control.user is not None else "the Python controller"
        low, high = state.tau_bounds()
        state.tau_sliders[:] = np.clip(control.last_tau, low, high)
        control.switch_off()
        state.event("control mode", mode="manual", reason=f"{label}: {fault}")
        return (
            f"Python controller {label} switched off at t = {state.t:.3f} s: {fault}. "
            "Manual mode: the torque sliders hold its last torque."
        )

    def _held_table(self, state: LiveState) -> tuple[np.ndarray, np.ndarray]:
        """The closed loop's held-torque scratch table and its view, with the scheduled point forces' rows."""
        return self._held_for(state.params.loads)[1:3]

    def _load_rows(self, state: LiveState) -> np.ndarray:
        """The scheduled point forces' rows of a schedule table (`core.loads.load_schedule_table`)."""
        return self._held_for(state.params.loads)[3]

    def _held_for(self, loads: tuple) -> tuple:
        """(loads, held table, its view, the loads' rows), rebuilt when the loads change."""
        if self._held[0] != loads:
            self._held = (loads, *held_torque_table(loads), load_schedule_table(loads))
        return self._held

    def _input_table(self, state: LiveState) -> tuple[np.ndarray, np.ndarray]:
        """The schedule table the kernel evaluates, and its breakpoints (kept until the inputs change)."""
        key = (state.input_source, state.preset_seq, state.tau_sliders.tobytes(), state.params.loads)
        if self._inputs_cache[0] != key:
            if state.input_source == "schedule":
                schedule = state.preset.schedule
            else:
                schedule = Schedule.constant(state.tau_sliders)
            # Scheduled point forces follow the simulated time whatever drives the torques.
            table, breaks = scheduled_inputs(schedule.table, schedule.breakpoints(), state.params.loads)
            self._inputs_cache = (key, table, breaks)
        return self._inputs_cache[1], self._inputs_cache[2]
