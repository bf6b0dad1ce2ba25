"""The model's public functions: checked inputs in, NumPy arrays out.

Each function validates its arguments (shape, finiteness, section lengths
above ``params.min_length``) and calls the Numba kernel of `kernels.arm`
that implements the equation; MODEL.md and `docs/model.md` give the maths.
"""

from __future__ import annotations

import numpy as np

from .kernels import arm
from .params import ArmParams


def vector6(name: str, value) -> np.ndarray:
    """``value`` as 6 finite floats, or a ValueError naming ``name``."""
    try:
        x = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 6 numbers, got {value!r}") from None
    if x.shape != (6,):
        raise ValueError(f"{name} must have shape (6,), got {x.shape}")
    bad = ~np.isfinite(x)
    if bad.any():
        raise ValueError(f"{name} must be finite; entry {int(np.argmax(bad))} is {x[bad][0]}")
    return x


def check_configuration(q, min_length: float, name: str = "q") -> np.ndarray:
    """q as a float array, or ValueError if it is not a valid configuration."""
    q = vector6(name, q)
    short = q[:3] <= min_length
    if short.any():
        i = int(np.argmax(short))
        raise ValueError(f"{name}: section length d{i + 1} = {q[i]} m must be > min_length = {min_length} m")
    return q


def _check_params(params) -> ArmParams:
    if not isinstance(params, ArmParams):
        raise TypeError(f"params must be an ArmParams, got {type(params).__name__}")
    return params


def _terms(q, qd, params):
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    M = np.empty((6, 6))
    h = np.empty(6)
    G = np.empty(6)
    potential = arm.arm_terms(q, qd, params.to_vector(), M, h, G)
    return q, qd, params, M, h, G, potential


def mass_matrix(q, params: ArmParams) -> np.ndarray:
    """M(q) (6x6, symmetric positive definite) [kg, kg m, kg m^2 blocks]."""
    return _terms(q, np.zeros(6), params)[3]


def bias_forces(q, qd, params: ArmParams) -> np.ndarray:
    """h = V(q, q') q', the Coriolis and centripetal forces (6) [N, N m^2]."""
    return _terms(q, qd, params)[4]


def coriolis_matrix(q, qd, params: ArmParams) -> np.ndarray:
    """V(q, q') in Christoffel form (6x6): M' - 2V is skew-symmetric (MODEL.md, Energy)."""
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    V = np.empty((6, 6))
    arm.coriolis_kernel(q, qd, params.to_vector(), V)
    return V


def mass_matrix_derivatives(q, params: ArmParams) -> np.ndarray:
    """dM/dq (6x6x6), index [l] = dM/dq_l, exact to rounding (complex step)."""
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    dM = np.empty((6, 6, 6))
    arm.mass_matrix_derivatives(q, params.to_vector(), dM)
    return dM


def generalized_forces(q, qd, params: ArmParams) -> np.ndarray:
    """D q' + K (q - q0) + G(q): damping, springs and gravity (6) [N, N m^2]."""
    q, qd, params, _, _, G, _ = _terms(q, qd, params)
    return (
        np.asarray(params.damping) * qd
        + np.asarray(params.stiffness) * (q - np.asarray(params.rest_pose))
        + G
    )


def forward_dynamics(q, qd, tau, params: ArmParams) -> np.ndarray:
    """q'' from M q'' + V q' + D q' + K (q - q0) + G = tau (6) [m/s^2, 1/(m s^2)]."""
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    tau = vector6("tau", tau)
    qdd = np.empty(6)
    if not arm.forward_dynamics_kernel(q, qd, tau, params.to_vector(), qdd):
        raise ValueError(f"mass matrix is not positive definite at q = {q.tolist()}")
    return qdd


def energy(q, qd, params: ArmParams) -> tuple[float, float]:
    """(kinetic, potential) energy [J]; potential = springs + gravity (zero at the base height)."""
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    return arm.energy_kernel(q, qd, params.to_vector())


def tip_pose(q) -> tuple[float, float, float]:
    """(x, z, heading) of the tip in the base frame [m, m, rad]."""
    q = check_configuration(q, 0.0)
    return arm.tip_pose_kernel(q)


def backbone(q, n: int = 64) -> np.ndarray:
    """n >= 2 backbone points (n, 3), base to tip, equally spaced in arc length [m].

    Rows are (x, y, z) in the base frame with y = 0 (the bending axis).
    """
    q = check_configuration(q, 0.0)
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    out = np.empty((int(n), 3))
    arm.backbone_kernel(q, out)
    return out


def section_samples(q, n: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Points (3, n, 3) [m] and tangent headings (3, n) [rad] at u = j/(n-1) of each section."""
    q = check_configuration(q, 0.0)
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    xyz = np.empty((3, int(n), 3))
    heading = np.empty((3, int(n)))
    arm.section_samples_kernel(q, xyz, heading)
    return xyz, heading
