"""A scenario: `Preset`, what a preset file holds once read and checked (`io.presets`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.layout import Method
from .control import Controller
from .params import ArmParams
from .schedule import Schedule


@dataclass(frozen=True, eq=False)
class Preset:
    """A scenario read from a preset file (all SI units).

    tau_range: six slider half-ranges, slider i going from -tau_range[i] to
    +tau_range[i] [N for tau1-3, N m^2 for tau4-6].
    source: the file's path, or "builtin:NAME" for a shipped preset.
    controller: the closed loop that drives the arm instead of the schedule
    (None: open loop), its torque limits the sliders' ranges unless it sets its own.
    """

    name: str
    description: str
    params: ArmParams
    q0: np.ndarray
    qd0: np.ndarray
    t_end: float
    dt: float
    method: Method
    schedule: Schedule
    tau_range: tuple[float, ...]
    source: str
    controller: Controller | None = None
