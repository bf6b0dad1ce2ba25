"""The model's public functions: checked inputs in, NumPy arrays out.

Each function validates its arguments (`arguments`: shape, finiteness,
section lengths above ``params.min_length``) and calls the Numba kernel of `kernels.arm`
that implements the equation; MODEL.md and `docs/model.md` give the maths.
"""

from __future__ import annotations

import numpy as np

from ..kernels import arm
from ..kernels._jit import as_python
from .arguments import check_configuration, vector6
from .params import ArmParams

__all__ = [
    "backbone",
    "bias_forces",
    "check_configuration",
    "coriolis_matrix",
    "energy",
    "forward_dynamics",
    "generalized_forces",
    "mass_matrix",
    "mass_matrix_derivatives",
    "section_samples",
    "tip_pose",
    "vector6",
]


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
    """Mass matrix M(q) of the kinetic energy K = 1/2 q'^T M(q) q'.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        greater than ``params.min_length``, and curvatures [1/m].
    params : ArmParams
        Physical parameters of the arm.

    Returns
    -------
    numpy.ndarray, shape (6, 6)
        M(q), symmetric positive definite. Units by block: [kg] between two
        lengths, [kg m^2] between a length and a curvature, [kg m^4] between
        two curvatures.

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers, or a section length is not
        greater than ``params.min_length``; the message names the argument.
    """
    return _terms(q, np.zeros(6), params)[3]


def bias_forces(q, qd, params: ArmParams) -> np.ndarray:
    """Coriolis and centripetal forces h = V(q, q') q'.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        greater than ``params.min_length``, and curvatures [1/m].
    qd : array_like, shape (6,)
        Rates q' of the lengths [m/s] and of the curvatures [1/(m s)].
    params : ArmParams
        Physical parameters of the arm.

    Returns
    -------
    numpy.ndarray, shape (6,)
        h: forces on the lengths [N] and generalized forces on the
        curvatures [N m^2].

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers, or a section length is not
        greater than ``params.min_length``; the message names the argument.
    """
    return _terms(q, qd, params)[4]


def coriolis_matrix(q, qd, params: ArmParams) -> np.ndarray:
    """Coriolis matrix V(q, q') in Christoffel form (MODEL.md, Energy).

    M' - 2V is skew-symmetric, and ``coriolis_matrix(q, qd, params) @ qd``
    equals `bias_forces` to rounding.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        greater than ``params.min_length``, and curvatures [1/m].
    qd : array_like, shape (6,)
        Rates q' of the lengths [m/s] and of the curvatures [1/(m s)].
    params : ArmParams
        Physical parameters of the arm.

    Returns
    -------
    numpy.ndarray, shape (6, 6)
        V(q, q'), in the units of M per second ([kg/s], [kg m^2/s] and
        [kg m^4/s] blocks, as in `mass_matrix`), so that V q' is in [N] and
        [N m^2].

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers, or a section length is not
        greater than ``params.min_length``; the message names the argument.
    """
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    V = np.empty((6, 6))
    arm.coriolis_kernel(q, qd, params.to_vector(), V)
    return V


def mass_matrix_derivatives(q, params: ArmParams) -> np.ndarray:
    """Partial derivatives dM/dq of the mass matrix, exact to rounding (complex step).

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        greater than ``params.min_length``, and curvatures [1/m].
    params : ArmParams
        Physical parameters of the arm.

    Returns
    -------
    numpy.ndarray, shape (6, 6, 6)
        Entry [l] is dM/dq_l: the units of `mass_matrix` divided by [m] for
        l = 0, 1, 2 (lengths) and by [1/m] for l = 3, 4, 5 (curvatures).

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers, or a section length is not
        greater than ``params.min_length``; the message names the argument.
    """
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    dM = np.empty((6, 6, 6))
    arm.mass_matrix_derivatives(q, params.to_vector(), dM)
    return dM


def generalized_forces(q, qd, params: ArmParams) -> np.ndarray:
    """Damping, spring and gravity forces D q' + K (q - q0) + G(q).

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        greater than ``params.min_length``, and curvatures [1/m].
    qd : array_like, shape (6,)
        Rates q' of the lengths [m/s] and of the curvatures [1/(m s)].
    params : ArmParams
        Physical parameters of the arm.

    Returns
    -------
    numpy.ndarray, shape (6,)
        Forces on the lengths [N] and generalized forces on the
        curvatures [N m^2].

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers, or a section length is not
        greater than ``params.min_length``; the message names the argument.
    """
    q, qd, params, _, _, G, _ = _terms(q, qd, params)
    return (
        np.asarray(params.damping) * qd
        + np.asarray(params.stiffness) * (q - np.asarray(params.rest_pose))
        + G
    )


def forward_dynamics(q, qd, tau, params: ArmParams) -> np.ndarray:
    """Accelerations q'' from M q'' + V q' + D q' + K (q - q0) + G = tau.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        greater than ``params.min_length``, and curvatures [1/m].
    qd : array_like, shape (6,)
        Rates q' of the lengths [m/s] and of the curvatures [1/(m s)].
    tau : array_like, shape (6,)
        Inputs: forces on the lengths [N] and generalized forces on the
        curvatures [N m^2].
    params : ArmParams
        Physical parameters of the arm.

    Returns
    -------
    numpy.ndarray, shape (6,)
        q'': accelerations of the lengths [m/s^2] and of the curvatures
        [1/(m s^2)].

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers, a section length is not
        greater than ``params.min_length``, or M(q) is not positive definite.
    """
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    tau = vector6("tau", tau)
    qdd = np.empty(6)
    if not arm.forward_dynamics_kernel(q, qd, tau, params.to_vector(), qdd):
        raise ValueError(f"mass matrix is not positive definite at q = {q.tolist()}")
    return qdd


def energy(q, qd, params: ArmParams) -> tuple[float, float]:
    """Kinetic and potential energy of the arm.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        greater than ``params.min_length``, and curvatures [1/m].
    qd : array_like, shape (6,)
        Rates q' of the lengths [m/s] and of the curvatures [1/(m s)].
    params : ArmParams
        Physical parameters of the arm.

    Returns
    -------
    kinetic : float
        K = 1/2 q'^T M(q) q' [J].
    potential : float
        Springs plus gravity [J]; the gravity part is zero at the base height.

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If an argument is not 6 finite numbers, or a section length is not
        greater than ``params.min_length``; the message names the argument.
    """
    params = _check_params(params)
    q = check_configuration(q, params.min_length)
    qd = vector6("qd", qd)
    return arm.energy_kernel(q, qd, params.to_vector())


def tip_pose(q) -> tuple[float, float, float]:
    """Pose of the tip in the base frame.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        > 0, and curvatures [1/m].

    Returns
    -------
    x, z : float
        Tip position [m].
    heading : float
        Tangent angle at the tip [rad], from +x toward +z (the sum of the
        bending angles k_i d_i).

    Raises
    ------
    ValueError
        If ``q`` is not 6 finite numbers, or a section length is not > 0.
    """
    q = check_configuration(q, 0.0)
    return arm.tip_pose_kernel(q)


def backbone(q, n: int = 64, *, interpreted: bool = False) -> np.ndarray:
    """Points along the backbone, base to tip, equally spaced in arc length.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        > 0, and curvatures [1/m].
    n : int, optional
        Number of points, at least 2 (default 64).
    interpreted : bool, optional
        Run the kernel as plain Python (`kernels._jit.as_python`): the same
        points, in milliseconds, with nothing compiled (a first start's page).

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Rows (x, y, z) in the base frame [m], with y = 0 (the bending axis).

    Raises
    ------
    ValueError
        If ``q`` is not 6 finite numbers, a section length is not > 0, or
        ``n`` is not an integer >= 2.
    """
    q = check_configuration(q, 0.0)
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    out = np.empty((int(n), 3))
    (as_python(arm.backbone_kernel) if interpreted else arm.backbone_kernel)(q, out)
    return out


def section_samples(q, n: int = 16, *, interpreted: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Points and tangent headings at u = j / (n - 1), j = 0 .. n - 1, of each section.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration [d1, d2, d3, k1, k2, k3]: section lengths [m], each
        > 0, and curvatures [1/m].
    n : int, optional
        Samples per section, at least 2 (default 16).
    interpreted : bool, optional
        As in `backbone`.

    Returns
    -------
    xyz : numpy.ndarray, shape (3, n, 3)
        Points (x, 0, z) in the base frame [m], section by section.
    heading : numpy.ndarray, shape (3, n)
        Tangent angles at those points [rad], from +x toward +z.

    Raises
    ------
    ValueError
        If ``q`` is not 6 finite numbers, a section length is not > 0, or
        ``n`` is not an integer >= 2.
    """
    q = check_configuration(q, 0.0)
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    xyz = np.empty((3, int(n), 3))
    heading = np.empty((3, int(n)))
    (as_python(arm.section_samples_kernel) if interpreted else arm.section_samples_kernel)(q, xyz, heading)
    return xyz, heading
