"""Static poses of the arm: `equilibrium` solves K (q - q0) + G(q) = tau (docs/analysis.md, Equilibria).

At rest (q' = q'' = 0) the equations of motion reduce to the static balance
F(q) = K (q - q0) + G(q) = tau, the forces of `model.generalized_forces` at
q' = 0. The pose is found by `scipy.optimize.least_squares` (trust region,
with the lengths kept above ``params.min_length``) on the exact Jacobian
K_s = K + dG/dq, with tolerances at rounding level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arguments import check_configuration, vector6
from .linearization import check_params, static_stiffness_of, term_jacobians
from .params import ArmParams

__all__ = ["Equilibrium", "NoEquilibriumError", "equilibrium", "stability_of"]

RESIDUAL_RTOL = 1e-12
"""Largest residual of an equilibrium, relative to max(1, the largest term in the balance: K q, K q0, G, tau
[N, N m^2])."""
MARGINAL_RTOL = 1e-12  # |eigenvalue of K_s| below this times the largest: marginal, neither sign


class NoEquilibriumError(RuntimeError):
    """No static pose balances the given inputs from the given guess (the message says how close it came)."""


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """A static pose of the arm under constant inputs.

    q: the pose [d1, d2, d3 in m, k1, k2, k3 in 1/m].
    tau: the inputs it balances [N x3, N m^2 x3].
    residual: max |K (q - q0) + G(q) - tau| [N or N m^2].
    stiffness: K_s = K + dG/dq (6x6), the Jacobian of the static forces
        [N/m, N, N m^2 ... per unit of q].
    stiffness_eigenvalues: the eigenvalues of K_s, ascending (mixed units:
        their signs, not their sizes, are comparable).
    stability: "stable" (K_s positive definite: a strict minimum of the
        potential U(q) - tau . q; asymptotically stable when every
        coordinate is damped),
        "unstable" (an eigenvalue < 0: a saddle or maximum) or "marginal"
        (an eigenvalue zero to rounding, e.g. a coordinate with no spring).
    evaluations: how many times the solver evaluated the static forces or K_s
        (0: the guess was already in balance).
    """

    q: np.ndarray
    tau: np.ndarray
    residual: float
    stiffness: np.ndarray
    stiffness_eigenvalues: np.ndarray
    stability: str
    evaluations: int

    @property
    def stable(self) -> bool:
        """Whether the pose is a strict minimum of the potential (``stability == "stable"``)."""
        return self.stability == "stable"


def stability_of(eigenvalues: np.ndarray) -> str:
    """ "stable", "unstable" or "marginal" from the eigenvalues of K_s (see `Equilibrium`)."""
    scale = float(np.max(np.abs(eigenvalues)))
    tol = MARGINAL_RTOL * scale
    if scale == 0.0 or np.any(np.abs(eigenvalues) <= tol):
        return "marginal" if not np.any(eigenvalues < -tol) else "unstable"
    return "stable" if np.all(eigenvalues > 0) else "unstable"


def _static(q: np.ndarray, tau: np.ndarray, params: ArmParams) -> tuple[np.ndarray, np.ndarray, float]:
    """(F(q) - tau, K_s, the largest force in the balance) at a pose inside the domain."""
    jac = term_jacobians(q, np.zeros(6), params)
    stiffness = np.asarray(params.stiffness)
    spring = stiffness * (q - np.asarray(params.rest_pose))
    # K q and K q0 are terms of the balance too: a stiff spring's rounding, eps K |q|, must pass.
    held = stiffness * np.maximum(np.abs(q), np.abs(params.rest_pose))
    terms = np.concatenate([spring, held, jac.gravity, tau])
    scale = max(1.0, float(np.max(np.abs(terms))))
    return spring + jac.gravity - tau, static_stiffness_of(jac, params), scale


def equilibrium(params: ArmParams, tau, q_guess=None) -> Equilibrium:
    """The static pose q with K (q - q0) + G(q) = tau nearest (for the solver) to ``q_guess``.

    Parameters
    ----------
    params : ArmParams
        Physical parameters of the arm.
    tau : array_like, shape (6,)
        Constant inputs [N, N, N, N m^2, N m^2, N m^2].
    q_guess : array_like, shape (6,), optional
        Where the search starts [m, 1/m], each length above
        ``params.min_length`` (default ``params.rest_pose``).

    Returns
    -------
    Equilibrium
        The pose, its residual (at most `RESIDUAL_RTOL` times the largest
        force in the balance), K_s and its eigenvalues, and its stability.

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If ``tau`` or ``q_guess`` is not 6 finite numbers, or a length of
        ``q_guess`` is not above ``params.min_length`` (the message names it).
    NoEquilibriumError
        If the solver ends without balancing ``tau`` (no springs or gravity
        to hold the pose, or a pose beyond the minimum length).
    """
    params = check_params(params)
    tau = vector6("tau", tau)
    guess = params.rest_pose if q_guess is None else q_guess
    q = check_configuration(guess, params.min_length, "q_guess")
    evaluations = 0

    def residual(x: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        return _static(x, tau, params)[0]

    def jacobian(x: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        return _static(x, tau, params)[1]

    import scipy.optimize  # here, not at the top: the app's start (and most runs) never need it (0.3 s)

    lower = np.concatenate([np.full(3, params.min_length), np.full(3, -np.inf)])
    r, Ks, scale = _static(q, tau, params)
    if np.max(np.abs(r)) > RESIDUAL_RTOL * scale:
        # pyright infers jac's type from its default ("2-point"); scipy takes a callable there.
        sol = scipy.optimize.least_squares(
            residual, q, jac=jacobian,  # pyright: ignore[reportArgumentType]
            bounds=(lower, np.inf), method="trf", x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15,
            max_nfev=200,
        )  # fmt: skip
        q = sol.x
        r, Ks, scale = _static(q, tau, params)
    worst = float(np.max(np.abs(r)))
    if not worst <= RESIDUAL_RTOL * scale:
        raise NoEquilibriumError(
            f"no equilibrium found for tau = {tau.tolist()}: the static forces miss it by {worst:.3g} "
            f"(N or N m^2) at q = {np.round(q, 6).tolist()} after {evaluations} evaluations "
            "(springs and gravity may be unable to hold it, or the pose is beyond params.min_length)"
        )
    eigenvalues = np.linalg.eigvalsh(0.5 * (Ks + Ks.T))
    return Equilibrium(
        q=q, tau=tau, residual=worst, stiffness=Ks, stiffness_eigenvalues=eigenvalues,
        stability=stability_of(eigenvalues), evaluations=evaluations,
    )  # fmt: skip
