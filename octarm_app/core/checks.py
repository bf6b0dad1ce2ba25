"""Model checks at a state and along a trajectory (MODEL.md, Invariants).

`diagnostics_at` gathers them at one state for the live app's readouts;
`check_trajectory` along a run for ``octarm-app check``.

These are the numbers the paper reports for its simulations (det M > 0,
M' - 2V skew-symmetric) plus the energy balance and the smallest section
length. They are computed independently of the quantity they check where
possible: M' here is a central finite difference of `mass_matrix` along q',
not the complex-step derivative from which `coriolis_matrix` is built.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..kernels.world import contact_dissipation, scheduled_load_power
from .loads import load_schedule_table
from .model import coriolis_matrix, energy, mass_matrix, tip_pose
from .modes import modes
from .params import ArmParams
from .trajectory import Trajectory


def mass_matrix_rate_fd(q, qd, params: ArmParams) -> np.ndarray:
    """M' = dM/dt along q' by a central difference of `mass_matrix` (error ~1e-10 relative)."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    # Time step that changes no length by more than 1e-5 of itself and no bending
    # angle k_i d_i by more than 1e-5 rad: truncation ~1e-10, rounding ~1e-11 relative.
    d = q[:3]
    rate = float(np.max(np.concatenate([np.abs(qd[:3]) / d, np.abs(qd[3:]) * d, np.abs(q[3:] * qd[:3])])))
    if rate == 0.0:
        return np.zeros((6, 6))
    eps = 1e-5 / rate
    return (mass_matrix(q + eps * qd, params) - mass_matrix(q - eps * qd, params)) / (2.0 * eps)


def skew_residual(q, qd, params: ArmParams) -> float:
    """max |S + S^T| / max |M'| with S = M' - 2V (0 for exact skew-symmetry; paper's Remark 1)."""
    mdot = mass_matrix_rate_fd(q, qd, params)
    scale = float(np.max(np.abs(mdot)))
    if scale == 0.0:
        return 0.0
    s = mdot - 2.0 * coriolis_matrix(q, qd, params)
    return float(np.max(np.abs(s + s.T)) / scale)


@dataclass(frozen=True)
class Diagnostics:
    """Model checks at the current state (MODEL.md, Invariants)."""

    det_mass_matrix: float
    skew_residual: float  # of M' - 2V, relative (paper's Remark 1)
    kinetic_energy: float  # [J]
    potential_energy: float  # [J]
    tip: tuple[float, float, float]  # x [m], z [m], heading [rad]
    # The three lowest undamped natural frequencies of the arm held at this pose [Hz] (`modes`);
    # NaN for a direction in which the pose is unstable.
    natural_frequencies: tuple[float, ...] = ()


def diagnostics_at(q, qd, params: ArmParams) -> Diagnostics | None:
    """det M, the skew residual, the energies, the tip and the first three natural frequencies at (q, q').

    None if one of the first five is not finite (a frequency may be NaN: an unstable direction).

    A state at the edge of the model's domain (a ValueError from the model)
    also gives None, so that a caller can keep its last values.
    """
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            kinetic, potential = energy(q, qd, params)
            x, z, heading = tip_pose(q)
            diag = Diagnostics(
                det_mass_matrix=float(np.linalg.det(mass_matrix(q, params))),
                skew_residual=skew_residual(q, qd, params),
                kinetic_energy=float(kinetic),
                potential_energy=float(potential),
                tip=(float(x), float(z), float(heading)),
                natural_frequencies=tuple(float(f) for f in modes(params, q).frequencies_hz[:3]),
            )
    except ValueError:
        return None
    values = (diag.det_mass_matrix, diag.skew_residual, diag.kinetic_energy, diag.potential_energy)
    return diag if all(math.isfinite(v) for v in values + diag.tip) else None


def mass_matrix_determinant(q, params: ArmParams) -> float:
    return float(np.linalg.det(mass_matrix(q, params)))


@dataclass(frozen=True)
class TrajectoryChecks:
    """Model checks along a trajectory.

    min_det_mass_matrix: smallest det M(q) over the samples checked.
    max_skew_residual: largest `skew_residual` over the samples checked.
    energy_balance_error: max over time of |E(t) - E(0) - W(t)| / max(E scale),
        where E = K + U and W is the work of tau minus the damping loss (and the
        contact damping's and friction's, `kernels.world.contact_dissipation`),
        integrated from the samples by the trapezoidal rule (so it includes a
        discretisation error ~dt^2); for a run whose inputs were sampled and
        held (``info["input_hold"] == "zero-order"``: a controller), each
        interval's work uses the tau held over it.
    min_section_length: smallest d_i over all samples [m].
    samples_checked: how many samples the matrix checks used.
    """

    min_det_mass_matrix: float
    max_skew_residual: float
    energy_balance_error: float
    min_section_length: float
    samples_checked: int

    def as_rows(self) -> list[tuple[str, str]]:
        return [
            ("min det M", f"{self.min_det_mass_matrix:.6g}"),
            ("max skew-symmetry residual of M' - 2V", f"{self.max_skew_residual:.3g}"),
            ("energy balance error (relative)", f"{self.energy_balance_error:.3g}"),
            ("min section length [m]", f"{self.min_section_length:.6g}"),
            ("samples checked", str(self.samples_checked)),
        ]


def energy_balance_error(traj: Trajectory) -> float:
    """Relative energy-balance error along a trajectory (see `TrajectoryChecks`)."""
    total = traj.kinetic_energy + traj.potential_energy
    damping = np.asarray(traj.params.damping)
    if traj.info.get("input_hold") == "zero-order":
        # Each sample's tau acts over the interval that starts there (a sampled controller).
        held = np.einsum("ij,ij->i", traj.tau[:-1], traj.qd[1:] + traj.qd[:-1])
        lost = np.einsum("ij,ij->i", damping * traj.qd, traj.qd)
        steps = 0.5 * (held - lost[1:] - lost[:-1]) * np.diff(traj.t)
    else:
        power = np.einsum("ij,ij->i", traj.tau - damping * traj.qd, traj.qd)
        steps = 0.5 * (power[1:] + power[:-1]) * np.diff(traj.t)
    if traj.params.obstacles:
        lost = np.empty(len(traj))
        contact_dissipation(
            np.ascontiguousarray(traj.q), np.ascontiguousarray(traj.qd), traj.params.to_vector(), lost
        )
        steps += 0.5 * (lost[1:] + lost[:-1]) * np.diff(traj.t)
    if any(load.schedule is not None for load in traj.params.loads):
        table = load_schedule_table(traj.params.loads)
        load_power = np.empty(len(traj))
        scheduled_load_power(
            np.ascontiguousarray(traj.t), np.ascontiguousarray(traj.q), np.ascontiguousarray(traj.qd),
            traj.params.to_vector(), table, load_power,
        )  # fmt: skip
        steps += 0.5 * (load_power[1:] + load_power[:-1]) * np.diff(traj.t)
    work = np.concatenate([[0.0], np.cumsum(steps)])
    scale = max(
        float(np.max(np.abs(traj.kinetic_energy))),
        float(np.max(np.abs(total - total[0]))),
        float(np.max(np.abs(work))),
        1e-300,
    )
    return float(np.max(np.abs(total - total[0] - work)) / scale)


def check_trajectory(traj: Trajectory, max_samples: int = 200) -> TrajectoryChecks:
    """Run the model checks along ``traj`` (matrix checks on <= max_samples evenly spaced samples)."""
    n = len(traj)
    idx = np.unique(np.linspace(0, n - 1, min(n, max_samples)).astype(int))
    dets = [mass_matrix_determinant(traj.q[i], traj.params) for i in idx]
    skews = [skew_residual(traj.q[i], traj.qd[i], traj.params) for i in idx]
    return TrajectoryChecks(
        min_det_mass_matrix=float(min(dets)),
        max_skew_residual=float(max(skews)),
        energy_balance_error=energy_balance_error(traj) if n > 1 else 0.0,
        min_section_length=float(np.min(traj.q[:, :3])),
        samples_checked=len(idx),
    )
