"""What drives the live arm when the sliders do not: `LiveControl`, the engine's controller state.

The engine thread owns it (no locking of its own). It holds the running
`octarm_app.core.control.Controller` (None: the sliders drive), the vector its
kernel reads, the kernel's carried state (the reference), and the last
torque and controller row the kernel produced. Changing the law starts the
reference afresh at the arm; changing the target or the gains, or the arm's
parameters, keeps it running from where it is (so a dragged target is
followed smoothly).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..core.control import Controller, make_controller, new_state
from ..core.model import tip_pose
from ..kernels import layout
from .inputs import CONTROL_OMEGA, CONTROL_ZETA


class LiveControl:
    """The engine's controller; ``vector_for(controller)`` gives the kernel's vector for the current arm."""

    def __init__(self, vector_for: Callable[[Controller], np.ndarray]) -> None:
        self._vector_for = vector_for
        self.controller: Controller | None = None
        self.gains = (CONTROL_OMEGA.default, CONTROL_ZETA.default)  # omega [rad/s], zeta
        self.cvec = np.zeros(layout.C_SIZE)
        self.cstate = new_state()
        self.row = np.full(layout.N_CONTROL_COLUMNS, np.nan)  # the kernel's last row
        self.last_tau = np.zeros(6)  # [N, N m^2] the torque held now
        self.ever = False  # a controller ran since the last reset

    @property
    def mode(self) -> str:
        return "manual" if self.controller is None else self.controller.kind

    def start(self, controller: Controller | None) -> None:
        """Drive by ``controller`` (None: the sliders); its reference starts afresh at the arm."""
        self.controller = controller
        self.cstate = new_state()
        if controller is not None:
            self.gains = (controller.omega, controller.zeta)
            self.cvec = self._vector_for(controller)
            self.ever = True

    def retune(self, controller: Controller) -> None:
        """Change the running controller's target or gains; the reference carries on."""
        self.controller = controller
        self.gains = (controller.omega, controller.zeta)
        self.cvec = self._vector_for(controller)

    def arm_changed(self) -> None:
        """The arm's parameters changed: the gains follow its mass matrix."""
        if self.controller is not None:
            self.cvec = self._vector_for(self.controller)

    def reset(self, preset_controller: Controller | None, tau: np.ndarray) -> None:
        """A reset: a preset's own controller comes back, else the running one restarts."""
        self.start(preset_controller if preset_controller is not None else self.controller)
        self.ever = self.controller is not None
        self.row = np.full(layout.N_CONTROL_COLUMNS, np.nan)
        self.last_tau = np.array(tau, dtype=float)

    def choose(self, mode: str, q: np.ndarray) -> None:
        """Switch to ``mode`` ("manual" or a law); a law switched on targets where the tip is."""
        current = self.controller
        if mode == "manual":
            self.start(None)
        elif current is None:
            x, z, _ = tip_pose(q)  # switching on moves nothing
            omega, zeta = self.gains
            self.start(make_controller(mode, target=(x, z), omega=omega, zeta=zeta))
        elif mode == "tip_impedance" and current.q_target is not None:
            x, z, _ = tip_pose(np.asarray(current.q_target))
            self.start(current.replace(kind=mode, q_target=None, target=(x, z)))
        else:
            self.start(current.replace(kind=mode))

    def move_target(self, x: float, z: float) -> None:
        """A tip target at (x, z) [m]: it replaces a path or a joint set point."""
        assert self.controller is not None
        self.retune(self.controller.replace(target=(x, z), path=None, q_target=None))

    def set_gains(self, omega: float, zeta: float) -> None:
        self.gains = (omega, zeta)
        if self.controller is not None:
            self.retune(self.controller.replace(omega=omega, zeta=zeta))

    def target_at(self, t: float) -> tuple[float, float] | None:
        """The tip target at time t [s] (a joint set point's tip); None in manual."""
        if self.controller is None:
            return None
        target = self.controller.target_at(t)
        if target is None:
            x, z, _ = tip_pose(np.asarray(self.controller.q_target))
            return (x, z)
        return (float(target[0]), float(target[1]))
