"""Applying engine commands (`octarm_app.live.commands`) to the `LiveState`, under the engine's lock.

A command has checked its own values when it was built; what only the
current state can judge (a torque beyond this preset's slider range, Play
after a failure, a parameter set that does not add up) raises
`InvalidCommandError` here and leaves the state as it was: the engine turns
it into a notice. A `Step` is not integrated here: `Dispatcher.apply`
returns the physics samples it asks for, and the engine integrates them
after releasing the lock, like a tick of the play loop.
"""

from __future__ import annotations

import threading

import numpy as np

from ..core.control import CONTROLLER_KINDS
from ..core.limits import short_section, short_section_message
from .commands import (
    Command,
    EndPull,
    InvalidCommandError,
    LoadPreset,
    MovePull,
    Pause,
    Play,
    Reset,
    SetControlGains,
    SetControlMode,
    SetInputSource,
    SetPullStiffness,
    SetSpeed,
    SetState,
    SetTarget,
    SetTau,
    SetTauVector,
    StartPull,
    Step,
    UpdateParams,
)
from .diagnostics import DiagnosticsClock
from .pacing import Pacer
from .state import PHYSICS_DT, LiveState
from .world import Pull

# Set while `warmup.warm_up_controllers` runs: a first start compiles the controllers for ~10-20 s after
# the arm is live, and choosing a law meanwhile is refused with a notice instead of stalling the engine.
CONTROLLERS_COMPILING = threading.Event()


class Dispatcher:
    """Applies commands to one engine's state; call `apply` with the engine's lock held."""

    def __init__(
        self, state: LiveState, pacer: Pacer, diagnostics: DiagnosticsClock, lock: threading.RLock
    ) -> None:
        self._state = state
        self._pacer = pacer
        self._diagnostics = diagnostics
        self._lock = lock

    def apply(self, command: Command) -> int:
        """Apply one command; returns the physics samples a `Step` asks for (0 for the others).

        An `InvalidCommandError` leaves the state as it was.
        """
        s = self._state
        match command:
            case SetTau(index=index, value=value):
                self._check_tau(index, value)
                s.tau_sliders[index] = value
            case SetTauVector(values=values):
                for i, v in enumerate(values):
                    self._check_tau(i, v)
                s.tau_sliders[:] = values
            case UpdateParams(changes=changes):
                self._update_params(changes)
            case SetSpeed(factor=factor):
                s.speed = factor
                self._pacer.restart()
            case SetInputSource(source=source):
                s.input_source = source
                s.event("input source", source=source)
            case SetControlMode(mode=mode):
                self._set_control_mode(mode)
            case SetTarget(x=x, z=z):
                if not s.control.driving:
                    raise InvalidCommandError("no controller is running: choose a control mode first")
                s.control.move_target(x, z)
            case SetState(q=q, qd=qd):
                self._set_state(q, qd)
            case SetControlGains(omega=omega, zeta=zeta):
                s.control.set_gains(omega, zeta)
                s.event("control gains", omega=omega, zeta=zeta)
            case StartPull(section=section, u=u, x=x, z=z):
                s.set_pull(Pull(section, u, (x, z)))
                s.event("pull", section=section + 1, u=u, anchor=[x, z], stiffness=s.pull_stiffness)
            case MovePull(x=x, z=z):
                if s.pull is None:
                    raise InvalidCommandError("no pull is acting: click a point of the arm first")
                s.set_pull(Pull(s.pull.section, s.pull.u, (x, z)))
            case EndPull():
                if s.pull is not None:
                    s.set_pull(None)
                    s.event("pull released")
            case SetPullStiffness(stiffness=stiffness):
                s.pull_stiffness = stiffness
                s.set_pull(s.pull)
            case Play():
                self._refuse_after_a_failure()
                s.running = True
                self._pacer.restart()
            case Pause():
                s.running = False
            case Step(seconds=seconds):
                self._refuse_after_a_failure()
                s.running = False
                return max(1, round(seconds / PHYSICS_DT))
            case Reset():
                s.running = False
                s.reset()
                self._restarted()
            case LoadPreset(preset=preset):
                s.running = False
                s.load(preset)
                self._restarted()
            case _:
                raise InvalidCommandError(f"unknown command {command!r}")
        return 0

    def _check_tau(self, index: int, value: float) -> None:
        spec = self._state.tau_inputs[index]
        if not spec.min <= value <= spec.max:
            raise InvalidCommandError(
                f"{spec.key} = {value:g} {spec.unit} is outside this preset's slider range "
                f"[{spec.min:g}, {spec.max:g}] {spec.unit}"
            )

    def _refuse_after_a_failure(self) -> None:
        if self._state.failure is not None:
            raise InvalidCommandError(
                f"the simulation stopped ({self._state.failure}); press Reset to start again"
            )

    def _update_params(self, changes) -> None:
        s = self._state
        try:
            params = s.params.replace(**changes)
        except (TypeError, ValueError) as exc:  # e.g. section masses that no longer sum up
            raise InvalidCommandError(f"parameters not changed: {exc}") from None
        s.set_params(params)
        s.control.arm_changed()
        s.param_log.change(s.step, params)
        s.event("params", changes=_plain(changes))
        self._diagnostics.update(s, self._lock, force=True)

    def _set_control_mode(self, mode: str) -> None:
        s = self._state
        if mode in CONTROLLER_KINDS and CONTROLLERS_COMPILING.is_set():
            raise InvalidCommandError(
                "the controllers are still being compiled (a first start only, 10-20 s); "
                "choose the mode again in a moment"
            )
        if mode == "manual" and s.control.driving:
            # The sliders take over the controller's last torques: the arm holds its pose. They
            # are drawn over the preset's torque limits, so this clip only guards their rounding.
            low, high = s.tau_bounds()
            s.tau_sliders[:] = np.clip(s.control.last_tau, low, high)
        s.control.choose(mode, s.y[:6])
        s.event("control mode", mode=mode)

    def _set_state(self, q: tuple[float, ...], qd: tuple[float, ...]) -> None:
        s = self._state
        short = short_section(q, s.params.min_length)
        if short is not None:
            message = short_section_message(q, short, "min_length", s.params.min_length)
            raise InvalidCommandError(f"state not set: {message}")
        s.y = np.array(q + qd, dtype=float)
        s.partial_t = None
        s.failure = None
        s.control.restart()  # the reference (or the Python controller) restarts at the new state
        s.refresh_world()
        # Recorded from the next sample on (a sample now could repeat the last one's time).
        s.event("state set", q=list(q), qd=list(qd))
        self._diagnostics.update(s, self._lock, force=True)

    def _restarted(self) -> None:
        """After a reset or a new preset: pacing and the measured real-time factor start afresh."""
        self._pacer.clear()
        self._diagnostics.update(self._state, self._lock, force=True)


def _plain(changes) -> dict:
    """The changes as plain data (JSON-ready, for the sidecar's events)."""

    def plain(v):
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v.to_dict() if hasattr(v, "to_dict") else v

    return {k: plain(v) for k, v in dict(changes).items()}
