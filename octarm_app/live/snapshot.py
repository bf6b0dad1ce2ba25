"""`Snapshot`: a consistent copy of the live engine's state, safe to read from any thread."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.checks import Diagnostics
from ..core.params import ArmParams
from .inputs import CONTROL_OMEGA, CONTROL_ZETA, NumberInput
from .pacing import Pacer
from .state import PHYSICS_DT, LiveState
from .world import WorldReadout


@dataclass(frozen=True)
class Snapshot:
    """A consistent copy of the engine's state, safe to read from any thread."""

    t: float  # [s] simulated time since the last reset
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray  # inputs acting now [N, N m^2]
    tau_sliders: np.ndarray  # slider values (used when input_source == "sliders")
    tau_inputs: tuple[NumberInput, ...]  # the torque sliders' declared ranges for this preset
    params: ArmParams
    preset_name: str
    input_source: str
    running: bool
    speed: float
    realtime_factor: float  # achieved over the last RTF_WINDOW_SECONDS
    failure: str | None  # why the simulation paused itself, if it did
    failure_seq: int  # increments on every failure
    notice: str | None  # a refused command, shown to the users without pausing
    notice_seq: int
    notice_command: int  # sequence number of the command the notice is about
    applied_seq: int  # sequence number of the last applied command
    preset_seq: int  # increments on every LoadPreset
    recorded: int
    recorder_capacity: int
    recorder_dropped: int
    resyncs: int
    integrator_steps: int  # accepted steps since the last reset
    rejected_steps: int
    diagnostics: Diagnostics | None = field(default=None)
    control_mode: str = "manual"  # "manual" (the sliders) or a controller's kind
    control_gains: tuple[float, float] = (CONTROL_OMEGA.default, CONTROL_ZETA.default)  # omega, zeta
    target: tuple[float, float] | None = None  # [m] the tip target now (None: no controller)
    control: np.ndarray | None = None  # the controller's last row (`layout.CONTROL_COLUMNS`)
    controllers_compiling: bool = False  # `warm_up_controllers` is running (a first start)
    python_controller: str | None = None  # ``FILE.py:NAME`` of the command line's Python controller, if any
    world: WorldReadout = field(default_factory=WorldReadout)  # contact per obstacle, the pull (`live.world`)
    pull_stiffness: float = 0.0  # [N/m] the pull's spring (`world_inputs.PULL_STIFFNESS`)


def snapshot_of(state: LiveState, pacer: Pacer, applied_seq: int, compiling: bool) -> Snapshot:
    """A `Snapshot` of ``state``; call with the engine's lock held."""
    control = state.control
    return Snapshot(
        t=state.t,
        q=state.y[:6].copy(),
        qd=state.y[6:].copy(),
        tau=state.current_tau(),
        tau_sliders=state.tau_sliders.copy(),
        tau_inputs=state.tau_inputs,
        params=state.params,
        preset_name=state.preset.name,
        input_source=state.input_source,
        running=state.running,
        speed=state.speed,
        realtime_factor=pacer.realtime_factor() if state.running else 0.0,
        failure=state.failure,
        failure_seq=state.failure_seq,
        notice=state.notice,
        notice_seq=state.notice_seq,
        notice_command=state.notice_command,
        applied_seq=applied_seq,
        preset_seq=state.preset_seq,
        recorded=len(state.recorder),
        recorder_capacity=state.recorder.capacity,
        recorder_dropped=state.recorder.dropped,
        resyncs=pacer.resyncs,
        integrator_steps=state.steps_accepted,
        rejected_steps=state.steps_rejected,
        diagnostics=state.diagnostics,
        control_mode=control.mode,
        control_gains=control.gains,
        target=control.target_at(state.step * PHYSICS_DT),
        control=control.row.copy() if control.driving else None,
        controllers_compiling=compiling,
        python_controller=None if control.user is None else control.user.label,
        world=state.world,
        pull_stiffness=state.pull_stiffness,
    )
