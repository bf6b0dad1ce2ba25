"""An example controller file: a tip PD (with a slow integral) in plain NumPy.

Run it live, dragging the red target in the scene:

    octarm-app serve --controller docs/pd_controller.py:tip_pd

or headless on a preset (its tip target is the preset controller's, else where the tip starts):

    octarm-app simulate octarm_interactive -o out.csv --controller docs/pd_controller.py:tip_pd

The law (docs/control.md, "Your own controller"): a spring-damper pulls the tip
p(q) toward the target, mapped to the six inputs by the transpose of the tip
Jacobian J = dp/dq (by central differences of `tip_pose`),

    F = kp (target - p) + ki integral(target - p) dt - kd J q',     tau = J^T F,

so tau_1..3 [N] act on the lengths and tau_4..6 [N m^2] on the curvatures. The
arm's own springs hold the redundant directions (six inputs, a 2-D tip); the
integral removes the offset they leave. Nothing here knows the arm's model.
"""

import numpy as np

from octarm_app.core.model import tip_pose

JACOBIAN_STEP = 1e-6  # [m or 1/m] central-difference step


def tip_jacobian(q: np.ndarray) -> np.ndarray:
    """dp/dq of the tip position (x, z) [m]: shape (2, 6), by central differences."""
    J = np.empty((2, 6))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = JACOBIAN_STEP
        plus, minus = tip_pose(q + dq), tip_pose(q - dq)
        J[0, j] = (plus[0] - minus[0]) / (2 * JACOBIAN_STEP)
        J[1, j] = (plus[1] - minus[1]) / (2 * JACOBIAN_STEP)
    return J


class TipPD:
    """tau = J^T (kp e + ki int e - kd p'): gains in N/m, N/(m s), N s/m; the integral held to
    ``integral_limit`` [N] of force."""

    control_period = 1e-3  # [s] called every 1 ms, its torque held in between

    def __init__(self, kp=40.0, kd=6.0, ki=200.0, integral_limit=8.0):
        self.kp, self.kd, self.ki, self.integral_limit = kp, kd, ki, integral_limit
        self.integral = np.zeros(2)  # [m s]

    def reset(self):
        """Called before the first call of every run (and after the app's Reset)."""
        self.integral = np.zeros(2)

    def __call__(self, t, q, qd, target):
        x, z, _ = tip_pose(q)
        error = np.array(target) - (x, z)  # [m]
        J = tip_jacobian(q)
        self.integral += error * self.control_period
        held = self.integral_limit / self.ki  # anti-windup: the integral's force stays bounded
        self.integral = np.clip(self.integral, -held, held)
        force = self.kp * error + self.ki * self.integral - self.kd * (J @ qd)  # [N]
        return J.T @ force


tip_pd = TipPD()
