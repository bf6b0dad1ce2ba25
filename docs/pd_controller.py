"""An example controller file: a tip PD (with a slow integral) in plain NumPy.

Run it live, dragging the red target in the scene:

    octarm-app serve --controller docs/pd_controller.py:tip_pd

or headless on a preset (its tip target is the preset controller's, else where the tip starts):

    octarm-app simulate octarm_interactive -o out.csv --controller docs/pd_controller.py:tip_pd

The law (docs/control.md, "Your own controller"): a spring-damper pulls the tip
p(q) toward the target, mapped to the six inputs by the transpose of the tip
Jacobian J = dp/dq (by central differences),

    F = kp (target - p) + ki integral(target - p) dt - kd J q',     tau = J^T F,

so tau_1..3 [N] act on the lengths and tau_4..6 [N m^2] on the curvatures. The
arm's own springs hold the redundant directions (six inputs, a 2-D tip); the
integral removes the offset they leave. Nothing here knows the arm's dynamics: only
numpy is imported.
"""

import numpy as np

JACOBIAN_STEP = 1e-6  # [m or 1/m] central-difference step


def tip_positions(q: np.ndarray) -> np.ndarray:
    """Tip positions (x, z) [m] of configurations q (..., 6): constant-curvature sections, base along +x.

    Section i turns by theta_i = k_i d_i; its chord is d_i (sin(theta)/theta, (1 - cos(theta))/theta)
    in the frame of its start, whose heading is the sum of the angles before it (docs/model.md).
    """
    d, k = q[..., :3], q[..., 3:]
    theta = k * d
    along = d * np.sinc(theta / np.pi)  # d sin(theta) / theta, finite at theta = 0
    across = d * 0.5 * theta * np.sinc(theta / (2 * np.pi)) ** 2  # d (1 - cos(theta)) / theta
    heading = np.cumsum(theta, axis=-1) - theta  # at each section's start
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([(c * along - s * across).sum(-1), (s * along + c * across).sum(-1)], -1)


def tip_and_jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tip (x, z) [m] and its Jacobian dp/dq (2, 6), by central differences in one batch."""
    step = JACOBIAN_STEP * np.eye(6)
    p = tip_positions(np.vstack([q, q + step, q - step]))
    return p[0], (p[1:7] - p[7:]).T / (2 * JACOBIAN_STEP)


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
        tip, J = tip_and_jacobian(q)
        error = np.asarray(target) - tip  # [m]
        self.integral += error * self.control_period
        held = self.integral_limit / self.ki  # anti-windup: the integral's force stays bounded
        self.integral = np.clip(self.integral, -held, held)
        force = self.kp * error + self.ki * self.integral - self.kd * (J @ qd)  # [N]
        return J.T @ force


tip_pd = TipPD()
