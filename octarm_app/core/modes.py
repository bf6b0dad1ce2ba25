"""Vibration modes of the arm about a static pose: `modes` (docs/analysis.md, Modes).

About a pose q held still by the inputs tau_hold = K (q - q0) + G(q), small
motions obey M dq'' + D dq' + K_s dq = du with K_s = K + dG/dq (the bias h is
quadratic in q', so it drops out at q' = 0). The undamped modes solve
K_s phi = omega^2 M phi (`scipy.linalg.eigh`, M-orthonormal shapes); the
damped poles are the eigenvalues of A = [[0, I], [-M^-1 K_s, -M^-1 D]]
(`scipy.linalg.eig`), two per mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .arguments import check_configuration
from .equilibrium import MARGINAL_RTOL
from .linearization import check_params, linearize, static_stiffness_of, term_jacobians
from .params import ArmParams

__all__ = ["COORDINATE_NAMES", "Modes", "holding_torque", "modes"]

COORDINATE_NAMES = ("d1", "d2", "d3", "k1", "k2", "k3")


@dataclass(frozen=True, eq=False)
class Modes:
    """The six vibration modes about a static pose, ordered by undamped frequency.

    q: the pose [m, 1/m]; tau_hold: the inputs that hold it still
        [N x3, N m^2 x3].
    omega_squared: the eigenvalues omega_i^2 of K_s phi = omega^2 M phi
        [rad^2/s^2], ascending; negative for a direction in which the pose is
        unstable.
    frequencies_hz: undamped natural frequencies sqrt(omega_i^2) / 2 pi [Hz]
        (NaN where omega_i^2 < 0).
    shapes: (6, 6), column i the shape phi_i of mode i [m, 1/m per unit
        modal coordinate], M-orthonormal (Phi^T M Phi = I), signed so that
        its largest kinetic-energy share is positive.
    poles: (6, 2) complex [1/s], the two eigenvalues of A that belong to
        each mode (a conjugate pair, or two real ones when it is overdamped).
    pole_frequencies_hz: sqrt(lambda_1 lambda_2) / 2 pi per mode [Hz], the
        damped system's natural frequency (equal to ``frequencies_hz`` for
        proportional damping, D = alpha M + beta K_s).
    damping_ratios: -(lambda_1 + lambda_2) / (2 sqrt(lambda_1 lambda_2))
        per mode (dimensionless; 0 without damping, > 1 overdamped, NaN for
        an unstable or zero-frequency mode).
    mass_matrix: M(q) (6x6), in the units of `octarm_app.mass_matrix`.
    """

    q: np.ndarray
    tau_hold: np.ndarray
    omega_squared: np.ndarray
    frequencies_hz: np.ndarray
    shapes: np.ndarray
    poles: np.ndarray
    pole_frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    mass_matrix: np.ndarray

    def energy_shares(self, i: int) -> np.ndarray:
        """Share of each coordinate in mode i's kinetic energy, phi_j (M phi)_j (they sum to 1)."""
        phi = self.shapes[:, i]
        return phi * (self.mass_matrix @ phi)

    def dominant(self, i: int, count: int = 2) -> list[tuple[str, float]]:
        """The ``count`` coordinates with the largest kinetic-energy shares in mode i: (name, share)."""
        shares = self.energy_shares(i)
        order = np.argsort(-np.abs(shares))[:count]
        return [(COORDINATE_NAMES[j], float(shares[j])) for j in order]


def holding_torque(params: ArmParams, q) -> np.ndarray:
    """tau_hold = K (q - q0) + G(q) [N x3, N m^2 x3]: the inputs that hold the arm still at q."""
    params = check_params(params)
    q = check_configuration(q, params.min_length)
    jac = term_jacobians(q, np.zeros(6), params)
    return np.asarray(params.stiffness) * (q - np.asarray(params.rest_pose)) + jac.gravity


def _pair_poles(
    eigenvalues: np.ndarray, vectors: np.ndarray, shapes: np.ndarray, M: np.ndarray
) -> np.ndarray:
    """Assign the 12 eigenvalues of A to the 6 modes, two each, by the M-projection of their q-parts.

    The q-part of an eigenvector of A for mode i is close to phi_i (equal to it
    for proportional damping); `scipy.optimize.linear_sum_assignment` picks the
    pairing that maximises the total projection.
    """
    import scipy.optimize  # here, not at the top: the app's start never needs it (0.3 s)

    vq = vectors[:6]
    norms = np.sqrt(np.abs(np.einsum("aj,ab,bj->j", vq.conj(), M, vq)))
    projection = np.abs(shapes.T @ M @ vq) / np.where(norms > 0, norms, 1.0)  # (6 modes, 12 eigenvalues)
    rows, cols = scipy.optimize.linear_sum_assignment(-np.repeat(projection, 2, axis=0))
    poles = np.empty((6, 2), dtype=complex)
    filled = np.zeros(6, dtype=int)
    for r, c in zip(rows, cols):
        mode = r // 2
        poles[mode, filled[mode]] = eigenvalues[c]
        filled[mode] += 1
    return poles


def modes(params: ArmParams, q) -> Modes:
    """The vibration modes of the arm held still at pose ``q`` (by the inputs `holding_torque`).

    Parameters
    ----------
    params : ArmParams
        Physical parameters of the arm.
    q : array_like, shape (6,)
        The pose [m, 1/m], each length above ``params.min_length``; with the
        holding inputs every pose is an equilibrium, so this is also the
        pose an `equilibrium` solve returns.

    Returns
    -------
    Modes
        Undamped frequencies [Hz] and M-orthonormal shapes, the damped poles
        of each mode [1/s], their natural frequencies [Hz] and damping ratios.

    Raises
    ------
    TypeError
        If ``params`` is not an `ArmParams`.
    ValueError
        If ``q`` is not 6 finite numbers with lengths above ``params.min_length``.
    """
    import scipy.linalg  # here, not at the top: the app's start never needs it

    params = check_params(params)
    q = check_configuration(q, params.min_length)
    jac = term_jacobians(q, np.zeros(6), params)
    M = jac.mass
    Ks = static_stiffness_of(jac, params)
    tau_hold = np.asarray(params.stiffness) * (q - np.asarray(params.rest_pose)) + jac.gravity
    omega2, shapes = scipy.linalg.eigh(0.5 * (Ks + Ks.T), M)
    # A direction with neither spring nor gravity has omega^2 = 0, which rounding may make slightly negative.
    omega2[np.abs(omega2) <= MARGINAL_RTOL * np.max(np.abs(omega2))] = 0.0
    for i in range(6):  # sign: the largest kinetic-energy share positive
        shares = shapes[:, i] * (M @ shapes[:, i])
        j = int(np.argmax(np.abs(shares)))
        if shapes[j, i] < 0:
            shapes[:, i] = -shapes[:, i]
    A = linearize(params, q, np.zeros(6), tau_hold).A
    found = scipy.linalg.eig(A)  # (eigenvalues, right eigenvectors as columns)
    eigenvalues, vectors = np.asarray(found[0]), np.asarray(found[1])
    poles = _pair_poles(eigenvalues, vectors, shapes, M)
    product = np.real(poles[:, 0] * poles[:, 1])  # |lambda|^2 for a pair, lambda_1 lambda_2 for two real ones
    total = -np.real(poles[:, 0] + poles[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        pole_omega = np.where(product > 0, np.sqrt(np.abs(product)), math.nan)
        zeta = np.where(product > 0, total / (2.0 * pole_omega), math.nan)
        frequencies = np.where(omega2 >= 0, np.sqrt(np.abs(omega2)), math.nan) / (2.0 * math.pi)
    return Modes(
        q=q, tau_hold=tau_hold, omega_squared=omega2, frequencies_hz=frequencies, shapes=shapes,
        poles=poles, pole_frequencies_hz=pole_omega / (2.0 * math.pi), damping_ratios=zeta, mass_matrix=M,
    )  # fmt: skip
