"""Commands to the live engine: small frozen dataclasses that check themselves when built.

GUI callbacks (and API users) build a command and `SimEngine.post` it; the
engine thread applies it. A command with a wrong type, a non-finite number,
a value outside its declared input (`octarm_app.live.inputs`) or an unknown
option raises `InvalidCommandError` in the thread that builds it, so it never
reaches the engine. What only the engine can judge (a torque beyond the
current preset's slider range, Play after a failure) becomes a notice there,
never a pause.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from ..core.limits import MAX_MAGNITUDE
from ..core.preset import Preset
from .inputs import (
    CONTROL_MODE,
    CONTROL_OMEGA,
    CONTROL_ZETA,
    INPUT_SOURCE,
    SPEED,
    TARGET_X,
    TARGET_Z,
    TAU_LIMIT,
    InvalidCommandError,
    check_params,
)
from .world_inputs import PULL_STIFFNESS

STEP_SECONDS = 0.01  # [s] simulated time advanced by one `Step` command
MAX_STEP_SECONDS = 1.0  # [s] longest `Step`

__all__ = [
    "Command",
    "EndPull",
    "InvalidCommandError",
    "LoadPreset",
    "MovePull",
    "Pause",
    "Play",
    "Reset",
    "SetControlGains",
    "SetControlMode",
    "SetInputSource",
    "SetPullStiffness",
    "SetSpeed",
    "SetTarget",
    "SetTau",
    "SetTauVector",
    "StartPull",
    "Step",
    "UpdateParams",
]


def _torque(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidCommandError(f"{name} must be a number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and abs(x) <= TAU_LIMIT):
        raise InvalidCommandError(
            f"{name} must be a finite number in [-{TAU_LIMIT:g}, {TAU_LIMIT:g}], got {x!r}"
        )
    return x + 0.0


@dataclass(frozen=True)
class SetTau:
    """Set one torque slider: index 0..5, value [N] for 0-2, [N m^2] for 3-5."""

    index: int
    value: float

    def __post_init__(self) -> None:
        if isinstance(self.index, bool) or not isinstance(self.index, int) or not 0 <= self.index < 6:
            raise InvalidCommandError(f"tau index must be an integer in 0..5, got {self.index!r}")
        object.__setattr__(self, "value", _torque(f"tau{self.index + 1}", self.value))


@dataclass(frozen=True)
class SetTauVector:
    """Set all six torque sliders [N x3, N m^2 x3]."""

    values: tuple[float, ...]

    def __post_init__(self) -> None:
        try:
            values = tuple(self.values)
        except TypeError:
            raise InvalidCommandError(f"tau must be 6 numbers, got {self.values!r}") from None
        if len(values) != 6:
            raise InvalidCommandError(f"tau must be 6 numbers, got {len(values)}")
        object.__setattr__(self, "values", tuple(_torque(f"tau{i + 1}", v) for i, v in enumerate(values)))


@dataclass(frozen=True)
class UpdateParams:
    """Change some live `ArmParams` fields (`inputs.PARAM_INPUTS`), each within its declared range."""

    changes: Mapping

    def __post_init__(self) -> None:
        if not isinstance(self.changes, Mapping) or not self.changes:
            raise InvalidCommandError(f"parameter changes must be a non-empty mapping, got {self.changes!r}")
        object.__setattr__(self, "changes", MappingProxyType(check_params(dict(self.changes))))


@dataclass(frozen=True)
class SetSpeed:
    """Paced speed factor (`inputs.SPEED`), or math.inf to run unpaced (benchmarks, tests)."""

    factor: float

    def __post_init__(self) -> None:
        factor = self.factor
        if not (isinstance(factor, float) and factor == math.inf):
            factor = SPEED.check(factor)
        object.__setattr__(self, "factor", factor)


@dataclass(frozen=True)
class SetInputSource:
    """Drive the inputs by the sliders or by the preset's schedule (`inputs.INPUT_SOURCE`)."""

    source: str

    def __post_init__(self) -> None:
        INPUT_SOURCE.check(self.source)


@dataclass(frozen=True)
class SetControlMode:
    """Drive the arm by the torque sliders ("manual") or by a controller (`inputs.CONTROL_MODE`)."""

    mode: str

    def __post_init__(self) -> None:
        CONTROL_MODE.check(self.mode)


@dataclass(frozen=True)
class SetTarget:
    """Move the controller's tip target to (x, z) [m] (`inputs.TARGET_X`, `inputs.TARGET_Z`)."""

    x: float
    z: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", TARGET_X.check(self.x))
        object.__setattr__(self, "z", TARGET_Z.check(self.z))


@dataclass(frozen=True)
class SetControlGains:
    """The controller's bandwidth [rad/s] and damping ratio (`inputs.CONTROL_OMEGA`, `CONTROL_ZETA`)."""

    omega: float
    zeta: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", CONTROL_OMEGA.check(self.omega))
        object.__setattr__(self, "zeta", CONTROL_ZETA.check(self.zeta))


@dataclass(frozen=True)
class StartPull:
    """Pull the material point (section 0..2, u in [0, 1]) toward the anchor (x, z) [m] with a spring
    (`SetPullStiffness`) whose force is capped (`world_inputs.PULL_MAX_FORCE`); the anchor within the
    target's range (`inputs.TARGET_X`, `inputs.TARGET_Z`). Replaces a pull already acting."""

    section: int
    u: float
    x: float
    z: float

    def __post_init__(self) -> None:
        s = self.section
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= 2:
            raise InvalidCommandError(f"pull section must be an integer in 0..2 (0-based), got {s!r}")
        u = self.u
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not 0.0 <= u <= 1.0:  # NaN fails too
            raise InvalidCommandError(f"pull u must be a number in [0, 1], got {u!r}")
        object.__setattr__(self, "u", float(u) + 0.0)
        object.__setattr__(self, "x", TARGET_X.check(self.x))
        object.__setattr__(self, "z", TARGET_Z.check(self.z))


@dataclass(frozen=True)
class MovePull:
    """Move the acting pull's anchor to (x, z) [m] (within `inputs.TARGET_X`, `inputs.TARGET_Z`)."""

    x: float
    z: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", TARGET_X.check(self.x))
        object.__setattr__(self, "z", TARGET_Z.check(self.z))


@dataclass(frozen=True)
class EndPull:
    """Release the pull (nothing happens if none acts)."""


@dataclass(frozen=True)
class SetPullStiffness:
    """The pull's spring [N/m] (`world_inputs.PULL_STIFFNESS`), now and for the pulls to come."""

    stiffness: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "stiffness", PULL_STIFFNESS.check(self.stiffness))


STATE_LIMIT = MAX_MAGNITUDE  # largest |q_i| or |q'_i| a command may carry


@dataclass(frozen=True)
class SetState:
    """Put the live arm in state (q, q') [m, 1/m; m/s, 1/(m s)]: e.g. a loaded run's at its slider's time."""

    q: tuple[float, ...]
    qd: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("q", "qd"):
            try:
                values = tuple(getattr(self, name))
            except TypeError:
                raise InvalidCommandError(f"{name} must be 6 numbers, got {getattr(self, name)!r}") from None
            if len(values) != 6 or not all(
                not isinstance(v, bool) and isinstance(v, (int, float)) and abs(v) <= STATE_LIMIT
                for v in values
            ):  # NaN fails the comparison too
                raise InvalidCommandError(f"{name} must be 6 finite numbers of magnitude <= {STATE_LIMIT:g}")
            object.__setattr__(self, name, tuple(float(v) + 0.0 for v in values))


@dataclass(frozen=True)
class Play:
    pass


@dataclass(frozen=True)
class Pause:
    pass


@dataclass(frozen=True)
class Step:
    """Advance ``seconds`` of simulated time, then stay paused."""

    seconds: float = STEP_SECONDS

    def __post_init__(self) -> None:
        s = self.seconds
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (0 < s <= MAX_STEP_SECONDS):
            raise InvalidCommandError(
                f"step must be a number of seconds in (0, {MAX_STEP_SECONDS:g}], got {s!r}"
            )
        object.__setattr__(self, "seconds", float(s))


@dataclass(frozen=True)
class Reset:
    pass


@dataclass(frozen=True)
class LoadPreset:
    preset: Preset

    def __post_init__(self) -> None:
        if not isinstance(self.preset, Preset):
            raise InvalidCommandError(f"LoadPreset needs a Preset, got {type(self.preset).__name__}")


Command = (
    SetTau
    | SetTauVector
    | UpdateParams
    | SetSpeed
    | SetInputSource
    | SetControlMode
    | SetTarget
    | SetControlGains
    | SetState
    | Play
    | Pause
    | Step
    | Reset
    | LoadPreset
    | StartPull
    | MovePull
    | EndPull
    | SetPullStiffness
)
COMMAND_TYPES = (
    SetTau,
    SetTauVector,
    UpdateParams,
    SetSpeed,
    SetInputSource,
    SetControlMode,
    SetTarget,
    SetControlGains,
    SetState,
    Play,
    Pause,
    Step,
    Reset,
    StartPull,
    MovePull,
    EndPull,
    SetPullStiffness,
    LoadPreset,
)
