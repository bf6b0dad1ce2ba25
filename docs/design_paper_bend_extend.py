"""Design the inputs of the `paper_bend_extend` preset (run once, offline; prints the [inputs] table).

The paper's second experiment (Section V, Figs. 4-7) drives all six inputs so
that section 3 extends and bends to a radius of curvature of about 0.85 m while
sections 1 and 2 stay near a radius of 10 m; the paper does not give the input
waveforms. With the paper's model (no springs, no damping, no gravity) a
constant input gives a constant acceleration, not a pose, so we design a
rest-to-rest manoeuvre by feedforward:

    tau_i(t) = a_i * pulse(t; 0 s, 4.5 s) + b_i * pulse(t; 4.5 s, 9 s)

with C1 smooth pulses (0.5 s edges): an accelerating pulse and a braking pulse
on every channel. The 12 amplitudes (a_i, b_i) are found by shooting (Newton's
method with a finite-difference Jacobian on the full nonlinear model, RK4 at
dt = 1 ms) so that at t = 9 s the arm is at rest, q' = 0, in the target pose

    q_target = [0.3, 0.3, 0.4 m, 0.1, 0.1 1/m, 1/0.85 = 1.176 1/m]

from q0 = [0.3, 0.3, 0.3 m, 0.1, 0.1, 0.1 1/m]. Between the pulses the
coupling through M moves d1, d2, k1 and k2 away from their targets (the
"coupling between the sections" the paper mentions) and the braking pulses
bring them back. From 9 s to 10 s the inputs are zero and the arm stays put.

Usage: python docs/design_paper_bend_extend.py   (prints the TOML to paste)
"""

from __future__ import annotations

import numpy as np

from octarm_app import ArmParams, Schedule, Segment, simulate

PARAMS = ArmParams(mass=1.5, radius=0.03)  # the preset's [params]
Q0 = np.array([0.3, 0.3, 0.3, 0.1, 0.1, 0.1])
Q_TARGET = np.array([0.3, 0.3, 0.4, 0.1, 0.1, 1.0 / 0.85])
T_SWITCH, T_STOP, T_END, RISE, DT = 4.5, 9.0, 10.0, 0.5, 1e-3
STATE_SCALE = np.array([0.1, 0.1, 0.1, 1.0, 1.0, 1.0] * 2)  # m, 1/m (and per s) for the residual


def schedule(x: np.ndarray) -> Schedule:
    channels = []
    for a, b in zip(x[:6], x[6:]):
        channels.append(
            (
                Segment("smooth_pulse", float(a), 0.0, T_SWITCH, rise=RISE),
                Segment("smooth_pulse", float(b), T_SWITCH, T_STOP, rise=RISE),
            )
        )
    return Schedule(tuple(channels))


def final_state(x: np.ndarray) -> np.ndarray:
    traj = simulate(PARAMS, Q0, tau=schedule(x), t_end=T_STOP, dt=DT)
    return np.concatenate([traj.q[-1], traj.qd[-1]])


def residual(x: np.ndarray, target: np.ndarray) -> np.ndarray:
    return (final_state(x) - np.concatenate([target, np.zeros(6)])) / STATE_SCALE


def newton(x: np.ndarray, target: np.ndarray, tol: float = 1e-10, max_iter: int = 20) -> np.ndarray:
    for _ in range(max_iter):
        r = residual(x, target)
        if np.max(np.abs(r)) < tol:
            return x
        J = np.empty((12, 12))
        for j in range(12):
            h = 1e-6 * max(np.max(np.abs(x[j::6][:2])), 1e-9)
            xp = x.copy()
            xp[j] += h
            J[:, j] = (residual(xp, target) - r) / h
        x = x - np.linalg.solve(J, r)
    raise RuntimeError(f"shooting did not converge: residual {np.max(np.abs(r)):.3g}")


def solve() -> np.ndarray:
    """Newton's method, continued from a small manoeuvre to the full one."""
    from octarm_app import mass_matrix

    # First guess: the linearised arm M(q0) q'' = tau, +a then -a: dq ~ M^-1 a T^2.
    M = mass_matrix(Q0, PARAMS)
    x = None
    for fraction in (0.25, 0.5, 0.75, 1.0):
        target = Q0 + fraction * (Q_TARGET - Q0)
        if x is None:
            a = M @ (target - Q0) / (0.8 * T_SWITCH**2)
            x = np.concatenate([a, -a])
        x = newton(x, target)
    return x


def main() -> None:
    x = solve()
    rounded = np.array([float(f"{v:.6g}") for v in x])
    traj = simulate(PARAMS, Q0, tau=schedule(rounded), t_end=T_END, dt=DT)
    q, qd = traj.q[-1], traj.qd[-1]
    print("# final q  :", np.array2string(q, precision=5))
    print("# final qd :", np.array2string(qd, precision=3))
    print("# radii [m]:", np.array2string(1.0 / q[3:], precision=4))
    print("[inputs]")
    units = ["N"] * 3 + ["N m^2"] * 3
    for i in range(6):
        a, b = rounded[i], rounded[6 + i]
        print(
            f"tau{i + 1} = [  # [{units[i]}]\n"
            f'  {{kind = "smooth_pulse", value = {a:.6g}, start = 0.0, end = {T_SWITCH}, '
            f"rise = {RISE}}},\n"
            f'  {{kind = "smooth_pulse", value = {b:.6g}, start = {T_SWITCH}, end = {T_STOP}, '
            f"rise = {RISE}}},\n"
            "]"
        )


if __name__ == "__main__":
    main()
