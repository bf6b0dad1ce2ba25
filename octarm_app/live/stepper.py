"""One tick of live physics: `Stepper.advance` integrates outside the engine's lock, then publishes.

The error-controlled Dormand-Prince 5(4) of `kernels.integrators.dp54_advance`
(or, under a controller, `kernels.control.controlled_advance`), sampled by
its dense output on the 1 kHz physics grid (`PHYSICS_DT`), its step size
carried from one tick to the next. The kernel runs ``nogil`` on the engine
thread's own copies of the state; only the result is written into the
`LiveState` under the lock, with the recorded rows, so a viewer never waits
for physics.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from ..core.control import held_torque_table
from ..core.schedule import Schedule
from ..core.trajectory import describe_status
from ..kernels import control as kc
from ..kernels import integrators as ki
from ..kernels import layout
from .pacing import Pacer
from .state import PHYSICS_DT, RECORD_EVERY, LiveState

LIVE_RTOL = 1e-7  # relative tolerance of the live integrator
LIVE_ATOL = 1e-9  # absolute tolerance [m, 1/m, m/s, 1/(m s)]
MAX_STEPS_PER_TICK = 1000  # physics samples per tick at most (1 s of simulated time)


def tick_step_budget(samples: int) -> int:
    """Step budget of one tick; a tick that spends it ends early and the next one carries on."""
    return 100 + 200 * samples


@dataclass(frozen=True)
class TickResult:
    """What one call of `Stepper.advance` did."""

    advanced: int  # physics samples advanced
    failure: str | None  # why the simulation must pause (the state left the model's domain)


class Stepper:
    """The engine thread's integration scratch and its measured cost; one per engine."""

    def __init__(self) -> None:
        self.seconds_per_sample = 1e-5  # [s] wall time per physics sample, running average
        self._grid = np.empty(MAX_STEPS_PER_TICK + 1)
        self._out_y = np.empty((MAX_STEPS_PER_TICK + 1, layout.N_STATE))
        self._out_tau = np.empty((MAX_STEPS_PER_TICK + 1, 6))
        self._out_ctrl = np.empty((MAX_STEPS_PER_TICK + 1, layout.N_CONTROL_COLUMNS))
        self._held, self._held_view = held_torque_table()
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
        out_ctrl = self._out_ctrl[: n + 1] if control.controller is not None else None
        h_min = ki.min_step(grid[-1])
        started = time.perf_counter()
        if out_ctrl is None:
            table, breaks = self._input_table(state)
            written, status = ki.dp54_advance(
                state.y, grid, breaks, state.pvec, table, LIVE_RTOL, LIVE_ATOL,
                state.step_size, h_min, tick_step_budget(n), out_y, out_tau, self._stats, self._last,
            )  # fmt: skip
        else:  # the controller at every sample, its torque held to the next (as `simulate` runs it)
            written, status = kc.controlled_advance(
                kc.METHOD_DP54, state.y, grid, state.pvec, control.cvec, control.cstate, LIVE_RTOL,
                LIVE_ATOL, state.step_size, h_min, tick_step_budget(n), out_y, out_tau, out_ctrl,
                self._stats, self._last, self._held, self._held_view,
            )  # fmt: skip
        elapsed = time.perf_counter() - started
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
        if status == layout.STATUS_STEP_BUDGET and (written > 1 or state.partial_t is not None):
            return TickResult(written - 1, None)  # progress was made; the next call carries on
        if status != layout.STATUS_OK:
            t_fail = (first + written) * PHYSICS_DT
            return TickResult(written - 1, describe_status(status, t_fail, state.y, state.params))
        return TickResult(written - 1, None)

    def _input_table(self, state: LiveState) -> tuple[np.ndarray, np.ndarray]:
        """The schedule table the kernel evaluates, and its breakpoints (kept until the inputs change)."""
        key = (state.input_source, state.preset_seq, state.tau_sliders.tobytes())
        if self._inputs_cache[0] != key:
            if state.input_source == "schedule":
                schedule = state.preset.schedule
            else:
                schedule = Schedule.constant(state.tau_sliders)
            self._inputs_cache = (key, schedule.table, schedule.breakpoints())
        return self._inputs_cache[1], self._inputs_cache[2]
