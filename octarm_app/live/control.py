"""What drives the live arm when the sliders do not: `LiveControl`, the engine's controller state.

The engine thread owns it (no locking of its own). It holds the running
`octarm_app.core.control.Controller` (None: the sliders drive), the vector its
kernel reads, the kernel's carried state (the reference), and the last
torque and controller row the kernel produced. Changing the law starts the
reference afresh at the arm; changing the target or the gains, or the arm's
parameters, keeps it running from where it is (so a dragged target is
followed smoothly).

The Python controller of ``serve --controller FILE.py:NAME``
(`octarm_app.core.user_controller.UserController`), if the command line gave
one, is one more mode (`inputs.PYTHON_MODE`): the stepper calls it every
``python_samples`` physics samples with the dragged target, holds its
saturated torque in between, and switches it off (`switch_off`) when it
fails. A browser only chooses the mode: the controller itself is fixed when
the server starts.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..core.control import Controller, make_controller, new_state
from ..core.model import tip_pose
from ..core.user_controller import CallBudget, UserController
from ..kernels import layout
from .inputs import CONTROL_OMEGA, CONTROL_ZETA, PYTHON_MODE, InvalidCommandError


def python_period_samples(user: UserController, physics_dt: float) -> int:
    """Physics samples [of physics_dt s] per control period of ``user``; InvalidCommandError unless whole."""
    samples = round(user.period / physics_dt)
    if samples < 1 or abs(samples * physics_dt - user.period) > 1e-9 * user.period:
        raise InvalidCommandError(
            f"{user.label}: control_period = {user.period:g} s must be a whole number of the live "
            f"engine's {1e3 * physics_dt:g} ms samples"
        )
    return samples


class LiveControl:
    """The engine's controller; ``vector_for(controller)`` gives the kernel's vector for the current arm."""

    def __init__(
        self,
        vector_for: Callable[[Controller], np.ndarray],
        user: UserController | None = None,
        python_samples: int = 1,
    ) -> None:
        self._vector_for = vector_for
        self.controller: Controller | None = None
        self.gains = (CONTROL_OMEGA.default, CONTROL_ZETA.default)  # omega [rad/s], zeta
        self.cvec = np.zeros(layout.C_SIZE)
        self.cstate = new_state()
        self.row = np.full(layout.N_CONTROL_COLUMNS, np.nan)  # the kernel's last row
        self.last_tau = np.zeros(6)  # [N, N m^2] the torque held now
        self.ever = False  # a controller ran since the last reset
        self.user = user  # the command line's Python controller, if any
        self.python_samples = python_samples  # physics samples per call of it
        self.python_on = False
        self.python_target = (0.0, 0.0)  # [m] its tip target
        self.python_needs_reset = False  # call its reset() before its next call
        self.python_called_step = -1  # the physics sample it was last called at
        self.budget = CallBudget(user.period if user is not None else 1.0)

    @property
    def mode(self) -> str:
        if self.python_on:
            return PYTHON_MODE
        return "manual" if self.controller is None else self.controller.kind

    @property
    def driving(self) -> bool:
        """A controller (a built-in law or the Python one) sets the torques, not the sliders."""
        return self.python_on or self.controller is not None

    def start(self, controller: Controller | None) -> None:
        """Drive by ``controller`` (None: the sliders); its reference starts afresh at the arm."""
        self.controller = controller
        self.python_on = False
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
        python = self.python_on and preset_controller is None
        self.start(preset_controller if preset_controller is not None else self.controller)
        if python:
            self._start_python(self.python_target)
        self.ever = self.driving
        self.row = np.full(layout.N_CONTROL_COLUMNS, np.nan)
        self.last_tau = np.array(tau, dtype=float)

    def choose(self, mode: str, q: np.ndarray) -> None:
        """Switch to ``mode`` ("manual", a law or the Python controller); a controller switched on
        targets where the tip is, or where the one it replaces was aiming."""
        current = self.controller
        aim = self._aim(q)
        if mode == PYTHON_MODE:
            if self.user is None:
                raise InvalidCommandError(
                    "no Python controller was given: start the app with "
                    "`octarm-app serve --controller FILE.py:NAME`"
                )
            self._start_python(aim)
        elif mode == "manual":
            self.start(None)
        elif current is None:
            omega, zeta = self.gains
            self.start(make_controller(mode, target=aim, omega=omega, zeta=zeta))
        elif mode == "tip_impedance" and current.q_target is not None:
            self.start(current.replace(kind=mode, q_target=None, target=aim))
        else:
            self.start(current.replace(kind=mode))

    def _aim(self, q: np.ndarray) -> tuple[float, float]:
        """[m] where a controller switched on now should take the tip: the running one's target point,
        else where the tip is (switching on moves nothing)."""
        if self.python_on:
            return self.python_target
        current = self.controller
        if current is not None and current.q_target is not None:
            x, z, _ = tip_pose(np.asarray(current.q_target))
            return (x, z)
        if current is not None and current.target is not None:
            return (float(current.target[0]), float(current.target[1]))
        x, z, _ = tip_pose(q)
        return (x, z)

    def _start_python(self, target: tuple[float, float]) -> None:
        self.start(None)
        self.python_on = True
        self.python_target = target
        self.python_needs_reset = True
        self.python_called_step = -1
        self.budget.restart()
        self.ever = True

    def restart(self) -> None:
        """The arm was put in a new state: the running controller starts afresh there."""
        if self.python_on:
            self._start_python(self.python_target)
        else:
            self.start(self.controller)

    def switch_off(self) -> None:
        """The Python controller failed: the sliders drive (the engine sets them to its last torque)."""
        self.python_on = False

    def move_target(self, x: float, z: float) -> None:
        """A tip target at (x, z) [m]: it replaces a path or a joint set point."""
        if self.python_on:
            self.python_target = (x, z)
            return
        assert self.controller is not None
        self.retune(self.controller.replace(target=(x, z), path=None, q_target=None))

    def set_gains(self, omega: float, zeta: float) -> None:
        self.gains = (omega, zeta)
        if self.controller is not None:
            self.retune(self.controller.replace(omega=omega, zeta=zeta))

    def target_at(self, t: float) -> tuple[float, float] | None:
        """The tip target at time t [s] (a joint set point's tip); None in manual."""
        if self.python_on:
            return self.python_target
        if self.controller is None:
            return None
        target = self.controller.target_at(t)
        if target is None:
            x, z, _ = tip_pose(np.asarray(self.controller.q_target))
            return (x, z)
        return (float(target[0]), float(target[1]))
