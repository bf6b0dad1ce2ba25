"""An LQR holds the arm upright where it would fall: equilibrium -> linearize -> Riccati -> simulate.

The default arm's springs are softened in bending and gravity points down
along the base's axis, so the arm stands straight up, compressed by its weight:
a static pose (`equilibrium`) that is unstable (K_s has a negative eigenvalue;
`modes` gives that direction no frequency). Its linear model (`linearize`) is
controllable through the six inputs; the gain of
``scipy.linalg.solve_continuous_are`` on it, applied as
tau = tau_eq - K_lqr (x - x_eq), runs closed loop through
``simulate(tau=callable)`` (sampled and held at 1 kHz) and brings the arm back
upright from a push that makes the open loop fall. docs/analysis.md explains
each step.

    python docs/lqr_example.py
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from octarm_app import ArmParams, Equilibrium, Trajectory, equilibrium, linearize, modes, simulate

# Bryson's rule: each state and input weighted by one over the square of the size it may reach.
STATE_SCALE = np.array([0.02] * 3 + [0.5] * 3 + [1.0] * 3 + [10.0] * 3)  # [m, 1/m, m/s, 1/(m s)]
INPUT_SCALE = np.array([2.0] * 3 + [0.2] * 3)  # [N, N m^2]
PUSH = np.array([0.0, 0.0, 0.0, 0.3, -0.2, 0.2])  # initial offset from the upright pose [m, 1/m]


def upright_arm() -> ArmParams:
    """The default arm (1.5 kg, three 0.3 m sections) standing up: gravity along -x, soft bending springs."""
    return ArmParams(
        mass=1.5, radius=0.03, stiffness=(300.0, 300.0, 300.0, 0.2, 0.1, 0.05),
        damping=(17.3, 13.1, 6.5, 0.233, 0.0687, 0.00726), gravity=(-9.81, 0.0),
    )  # fmt: skip


def design_lqr(params: ArmParams, eq: Equilibrium) -> np.ndarray:
    """The LQR gain K (6x12) about ``eq``: u = -K x minimises int x^T Q x + u^T R u dt on x' = A x + B u."""
    A, B = linearize(params, eq.q, np.zeros(6), eq.tau)
    Q = np.diag(1.0 / STATE_SCALE**2)
    R = np.diag(1.0 / INPUT_SCALE**2)
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def lqr_controller(eq: Equilibrium, gain: np.ndarray):
    """tau(t, q, q') = tau_eq - K [q - q_eq, q'], the form `simulate` samples and holds at each dt."""
    x_eq = np.concatenate([eq.q, np.zeros(6)])

    def tau(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return eq.tau - gain @ (np.concatenate([q, qd]) - x_eq)

    return tau


def closed_loop_poles(params: ArmParams, eq: Equilibrium, gain: np.ndarray) -> np.ndarray:
    """Eigenvalues of A - B K [1/s]: all with negative real parts when the gain stabilises."""
    A, B = linearize(params, eq.q, np.zeros(6), eq.tau)
    return np.linalg.eigvals(A - B @ gain)


def run(params: ArmParams, eq: Equilibrium, gain: np.ndarray | None, t_end: float) -> Trajectory:
    """From the upright pose pushed by `PUSH`: closed loop with ``gain``, open loop (tau_eq) for None."""
    tau = eq.tau if gain is None else lqr_controller(eq, gain)
    return simulate(params, eq.q + PUSH, tau=tau, t_end=t_end, dt=1e-3, method="adaptive")


def main() -> None:
    params = upright_arm()
    eq = equilibrium(params, np.zeros(6))
    print(f"upright pose q = {np.round(eq.q, 4).tolist()}: {eq.stability}")
    print(f"  K_s eigenvalues {np.round(eq.stiffness_eigenvalues, 4).tolist()}")
    frequencies = np.round(modes(params, eq.q).frequencies_hz, 3).tolist()
    print(f"  undamped frequencies [Hz] {frequencies} (nan: the direction it falls in)")
    gain = design_lqr(params, eq)
    poles = closed_loop_poles(params, eq, gain)
    print(f"closed-loop poles: slowest real part {poles.real.max():.3f} 1/s")
    for label, g in (("open loop ", None), ("LQR       ", gain)):
        traj = run(params, eq, g, t_end=5.0)
        error = np.abs(traj.q - eq.q).max(axis=1)
        print(f"{label}: max |q - q_eq| {error[0]:.3f} at t = 0, {error[-1]:.2e} at t = {traj.t[-1]:g} s")


if __name__ == "__main__":
    main()
