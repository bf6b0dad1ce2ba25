"""The live simulation's state: `LiveState`, what the engine thread changes and the viewers copy.

Like MuJoCo's ``mjData`` in its passive viewer, one object holds everything
the simulation is: the preset, the arm's parameters and state, the inputs,
the controller, the recording and the logs the sidecar needs. Only the
engine thread writes it, under the engine's lock; the integration kernel
reads it without the lock (no other thread writes it) and updates in place
only what no viewer reads (the carried step size, the controller's
reference). Viewers copy from it under the lock (`octarm_app.live.snapshot`).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..core.checks import Diagnostics
from ..core.control import Controller, control_vector
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.user_controller import UserController
from ..kernels.layout import SAMPLE_T
from .control import LiveControl, python_period_samples
from .inputs import tau_inputs
from .integrator_choice import IntegratorChoice
from .param_log import ParamLog
from .recorder import Recorder, sample_rows
from .world import NO_PULL, Pull, PullSlots, WorldReadout, pull_slots, world_readout, write_pull
from .world_inputs import PULL_STIFFNESS

PHYSICS_DT = 1e-3  # [s] physics grid: the integrator's dense output is sampled every PHYSICS_DT
RECORD_EVERY = 5  # physics samples per recorded sample (200 Hz recording)
MAX_EVENTS = 1000  # events (parameter, input-source, mode changes) kept for the CSV sidecar (newest)


def input_source_for(preset: Preset) -> str:
    """Sliders for a preset whose inputs never change in time, its schedule otherwise."""
    constant = all(
        seg.kind in ("constant", "step") and seg.start == 0.0 and math.isinf(seg.end)
        for segments in preset.schedule.channels
        for seg in segments
    )
    return "sliders" if constant else "schedule"


class LiveState:
    """One live simulation's state, at ``preset``'s initial state to begin with."""

    def __init__(
        self, preset: Preset, recorder: Recorder, user: UserController | None = None, record_now: bool = True
    ) -> None:
        """``user``: the command line's Python controller, one more control mode (`LiveControl`);
        ``record_now=False``: no first sample until `record_initial` (no kernel runs)."""
        self.recorder = recorder
        self.user = user
        self.python_samples = 1 if user is None else python_period_samples(user, PHYSICS_DT)
        self.running = False
        self.speed = 1.0  # paced speed factor (math.inf: unpaced)
        self.failure: str | None = None  # why the simulation paused itself, if it did
        self.failure_seq = 0  # increments on every failure
        self.notice: str | None = None  # a refused command, shown to the users without pausing
        self.notice_seq = 0
        self.notice_command = 0  # sequence number of the command the notice is about
        self.diagnostics: Diagnostics | None = None
        self.preset_seq = 0  # increments on every preset loaded
        self.pull_stiffness = PULL_STIFFNESS.default  # [N/m] the pull's spring, kept across resets
        self.pull: Pull | None = None  # the pull acting, if any (written into pvec: `write_pull`)
        self.world = WorldReadout()  # contact and pull at the last published state (`refresh_world`)
        self.load(preset, record_now)

    @property
    def t(self) -> float:
        """[s] simulated time since the last reset."""
        return self.step * PHYSICS_DT if self.partial_t is None else self.partial_t

    def load(self, preset: Preset, record_now: bool = True) -> None:
        """Take ``preset``'s arm, inputs and controller, and reset to its initial state."""
        self.preset = preset
        self.params: ArmParams = preset.params  # in force now
        self.pvec = preset.params.to_vector()  # the same, as the kernels read them
        self.input_source = input_source_for(preset)
        self.tau_sliders = preset.schedule(0.0)  # [N x3, N m^2 x3] the torque sliders' values
        self.tau_inputs = tau_inputs(preset.torque_limits, self.tau_sliders)  # the sliders' ranges
        self.preset_seq += 1
        self.control = LiveControl(self.control_vector, self.user, self.python_samples)
        self.reset(record_now)

    def reset(self, record_now: bool = True) -> None:
        """Back to the preset's initial state with the parameters now in force; a new recording.

        ``record_now=False`` leaves the recording empty until `record_initial` (no kernel runs).
        """
        preset = self.preset
        self.y = np.concatenate([preset.q0, preset.qd0]).astype(float)
        self.control.reset(preset.controller, self.tau_sliders)
        self.step = 0  # physics samples since the reset
        self.partial_t: float | None = None  # [s] time of a state between two samples, if any
        self.failure = None
        self.events: deque[dict] = deque(maxlen=MAX_EVENTS)
        self.param_log = ParamLog(self.params, PHYSICS_DT, RECORD_EVERY)
        # The pull is not in `params`: its own log says which pull acted at each row (the CSV's pull_fx).
        self.pull_log: ParamLog[PullSlots] = ParamLog(NO_PULL, PHYSICS_DT, RECORD_EVERY)
        self.recorder.clear()
        self.step_size = np.array([PHYSICS_DT])  # [s] DP5(4)'s step, carried from tick to tick
        self.implicit_step = np.array([PHYSICS_DT])  # [s] Rodas4's
        self.integrator = IntegratorChoice()  # which of the two the next tick runs (the engine thread's)
        self.steps_accepted = 0
        self.steps_rejected = 0
        self.set_pull(None, refresh=record_now)  # a reset lets go
        if record_now:
            self.record_initial()

    def set_params(self, params: ArmParams) -> None:
        """Put ``params`` in force (the parameter vector rebuilt, the pull kept)."""
        self.params = params
        self.pvec = params.to_vector()
        self.set_pull(self.pull)

    def set_pull(self, pull: Pull | None, refresh: bool = True) -> None:
        """Start, move (a new anchor) or end (None) the pull; ``refresh``: recompute `world` (kernels)."""
        self.pull = pull
        write_pull(self.pvec, pull, self.pull_stiffness)
        slots = pull_slots(self.pvec)
        if slots != self.pull_log.last:
            self.pull_log.change(self.step, slots)
        if refresh:
            self.refresh_world()

    def refresh_world(self) -> None:
        """Recompute the contact summaries and the pull's force at the current state."""
        if self.params.obstacles or self.pull is not None:
            self.world = world_readout(self.y, self.pvec, self.pull)
        elif self.world.pull is not None or self.world.contact.shape[0]:
            self.world = WorldReadout()

    def record_initial(self) -> None:
        """Record the state at the reset, the recording's first sample."""
        self.record(np.array([self.t]), self.y[None, :], self.current_tau()[None, :], None)

    def control_vector(self, controller: Controller) -> np.ndarray:
        """The kernel's vector: posture the preset's initial pose, torque limits the preset's."""
        return control_vector(controller, self.params, self.preset.q0, self.preset.torque_limits)

    def current_tau(self) -> np.ndarray:
        """[N x3, N m^2 x3] the inputs acting now."""
        if self.control.driving:
            return self.control.last_tau.copy()
        if self.input_source == "schedule":
            return self.preset.schedule(self.step * PHYSICS_DT)
        return self.tau_sliders.copy()

    def tau_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The torque sliders' lower and upper ends [N x3, N m^2 x3]."""
        return (
            np.array([spec.min for spec in self.tau_inputs]),
            np.array([spec.max for spec in self.tau_inputs]),
        )

    def event(self, what: str, **details) -> None:
        """Note a change for the sidecar, at the simulated time of the last sample."""
        self.events.append({"t": self.step * PHYSICS_DT, "event": what, **details})

    def fail(self, message: str) -> None:
        """Pause with ``message`` until a reset."""
        self.running = False
        self.failure = message
        self.failure_seq += 1

    def record(self, t: np.ndarray, y: np.ndarray, tau: np.ndarray, control: np.ndarray | None) -> None:
        """Record samples (`recorder.sample_rows`); forget the parameters only overwritten rows needed."""
        recorder = self.recorder
        recorder.append(sample_rows(t, y, tau, control, self.pvec))
        if recorder.dropped:
            t_oldest = recorder.row_at(recorder.bounds()[0])[SAMPLE_T]
            self.param_log.trim(t_oldest)
            self.pull_log.trim(t_oldest)
