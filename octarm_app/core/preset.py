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
    (None: open loop); its torque limits are `torque_limits`.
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

    @property
    def torque_limits(self) -> tuple[float, ...]:
        """The six torque limits [N x3, N m^2 x3] every controller of this arm saturates at.

        The preset's controller's own ``tau_limit`` if it sets one, else the
        slider half-ranges ``tau_range``. `simulate_preset` runs the preset's
        controller with them, and the live engine every law a user chooses.
        The app's torque sliders are drawn over at least these: each half-range
        is rounded up to a whole number of slider steps and widened to cover
        the initial torque (`octarm_app.live.inputs.tau_inputs`), so the
        torques a controller leaves behind always fit on the sliders when the
        user takes over by hand.
        """
        own = None if self.controller is None else self.controller.tau_limit
        return tuple(float(x) for x in (own if own is not None else self.tau_range))
