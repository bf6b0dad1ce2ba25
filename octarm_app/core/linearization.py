"""The arm's equations linearized about a state: `linearize` (A, B) and `static_stiffness` K_s.

With x = [q, q'] and u = tau, the equations of motion (docs/model.md) are
x' = f(x, u) = [q', M(q)^-1 r(q, q', tau)], r = tau - h - D q' - K (q - q0) - G.
Their Jacobians (docs/analysis.md, Linearization) need dM/dq, dh/dq, dh/dq'
and dG/dq, which `kernels.linearize` computes exactly by complex steps: no
finite differences.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..kernels.linearize import terms_jacobians
from ..kernels.world import load_stiffness
from .arguments import check_configuration, vector6
from .params import ArmParams

__all__ = ["StateSpace", "TermJacobians", "linearize", "static_stiffness", "term_jacobians"]


class TermJacobians(NamedTuple):
    """M, h, G at (q, q') and their partial derivatives (units of the term per unit of q or q')."""

    mass: np.ndarray  # (6, 6) M(q)
    bias: np.ndarray  # (6,) h = V(q, q') q' [N, N m^2]
    gravity: np.ndarray  # (6,) G(q) - sum J^T F: gravity and the constant point forces [N, N m^2]
    d_mass: np.ndarray  # (6, 6, 6): [l] = dM/dq_l
    d_bias_dq: np.ndarray  # (6, 6): [a, l] = dh_a/dq_l
    d_bias_dqd: np.ndarray  # (6, 6): [a, l] = dh_a/dq'_l
    d_gravity_dq: np.ndarray  # (6, 6): [a, l] = dG_a/dq_l (with the point forces')


class StateSpace(NamedTuple):
    """x' = A x + B u about a state, x = [q, q'] (12), u = tau (6); SI units of x' per unit of x or u."""

    A: np.ndarray  # (12, 12) [1/s, 1/s^2 blocks]
    B: np.ndarray  # (12, 6): [0; M^-1]


def static_stiffness_of(jac: TermJacobians, params: ArmParams) -> np.ndarray:
    """K_s = K + dG/dq (6, 6) [N, N m^2 per m or 1/m] from the term Jacobians at a pose (docs/analysis.md)."""
    return np.diag(params.stiffness) + jac.d_gravity_dq


def check_params(params) -> ArmParams:
    """``params`` if it is an `ArmParams`, else a TypeError naming it."""
    if not isinstance(params, ArmParams):
        raise TypeError(f"params must be an ArmParams, got {type(params).__name__}")
    if params.obstacles:
        raise ValueError(
            f"params.obstacles: {len(params.obstacles)} obstacle(s), but equilibria and linearizations "
            "model no contact (its forces are not smooth); remove the obstacles, or find a resting "
            "pose by simulating with damping"
        )
    return params


def term_jacobians(q: np.ndarray, qd: np.ndarray, params: ArmParams) -> TermJacobians:
    """`TermJacobians` at a checked (q, q'): one call of `kernels.linearize.terms_jacobians`."""
    out = TermJacobians(
        np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6, 6)),
        np.empty((6, 6)), np.empty((6, 6)), np.empty((6, 6)),
    )  # fmt: skip
    pvec = params.to_vector()
    terms_jacobians(q, qd, pvec, *out)
    if params.loads:
        # A constant point force is conservative (potential -F . p): it joins gravity's static force.
        forces, stiffness = np.empty(6), np.empty((6, 6))
        load_stiffness(q, pvec, forces, stiffness)
        out.gravity[:] -= forces
        out.d_gravity_dq[:] -= stiffness
    return out


def static_stiffness(params: ArmParams, q) -> np.ndarray:
    """K_s = d/dq [K (q - q0) + G(q)] = K + dG/dq, the stiffness of the static equations (6x6).

    Parameters
    ----------
    params : ArmParams
        Physical parameters of the arm.
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3] [m, 1/m], each length greater
        than ``params.min_length``.

    Returns
    -------
    numpy.ndarray, shape (6, 6)
        K_s, symmetric to rounding (G is the gradient of a potential): the
        units of the forces [N, N m^2] per unit of q [m, 1/m].

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If ``q`` is not 6 finite numbers with lengths above ``params.min_length``.
    """
    params = check_params(params)
    q = check_configuration(q, params.min_length)
    return static_stiffness_of(term_jacobians(q, np.zeros(6), params), params)


def linearize(params: ArmParams, q, qd, tau) -> StateSpace:
    """The continuous-time linear model x' = A x + B u of the arm about (q, q', tau).

    x = [q, q'] and u = tau are deviations from the state and input given;
    A = [[0, I], [dq''/dq, dq''/dq']], B = [[0], [M^-1]] with
    dq''/dq_l = M^-1 (dr/dq_l - dM/dq_l q''), dq''/dq' = -M^-1 (dh/dq' + D)
    (docs/analysis.md, Linearization). Exact to rounding: the derivatives of
    M, h and G are complex steps through the kernels.

    Parameters
    ----------
    params : ArmParams
        Physical parameters of the arm.
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3] [m, 1/m], each length greater
        than ``params.min_length``.
    qd : array_like, shape (6,)
        Rates [m/s, 1/(m s)].
    tau : array_like, shape (6,)
        Inputs [N, N, N, N m^2, N m^2, N m^2].

    Returns
    -------
    StateSpace
        ``(A, B)``, A of shape (12, 12), B of shape (12, 6).

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers (the message names it), a
        length is not above ``params.min_length``, or M(q) is not positive definite.
    """
    import scipy.linalg  # here, not at the top: the app's start never needs it

    params = check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    tau = vector6("tau", tau)
    jac = term_jacobians(q, qd, params)
    stiffness = np.asarray(params.stiffness)
    damping = np.asarray(params.damping)
    rhs = tau - jac.bias - damping * qd - stiffness * (q - np.asarray(params.rest_pose)) - jac.gravity
    try:
        factor = scipy.linalg.cho_factor(jac.mass)
    except np.linalg.LinAlgError:
        raise ValueError(f"mass matrix is not positive definite at q = {q.tolist()}") from None
    qdd = scipy.linalg.cho_solve(factor, rhs)
    # dr/dq - (dM/dq_l) q'' column by column: [a, l] = -dh_a/dq_l - K_a delta_al - dG_a/dq_l - (dM_l q'')_a
    dr_dq = -jac.d_bias_dq - np.diag(stiffness) - jac.d_gravity_dq - np.einsum("lab,b->al", jac.d_mass, qdd)
    dr_dqd = -jac.d_bias_dqd - np.diag(damping)
    A = np.zeros((12, 12))
    A[:6, 6:] = np.eye(6)
    A[6:, :6] = scipy.linalg.cho_solve(factor, dr_dq)
    A[6:, 6:] = scipy.linalg.cho_solve(factor, dr_dqd)
    B = np.zeros((12, 6))
    B[6:] = scipy.linalg.cho_solve(factor, np.eye(6))
    return StateSpace(A, B)
