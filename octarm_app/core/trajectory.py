"""The result of a run: `Trajectory` (samples and how they were made), and why a run stopped.

Plain data, below the integrators and the file formats: `simulate` and the
live engine make trajectories, `io.trajectory_csv.write_trajectory` writes
them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..kernels import arm, layout
from .params import ArmParams


class SimulationError(RuntimeError):
    """A simulation stopped early; ``trajectory`` holds every valid sample up to the stop."""

    def __init__(self, message: str, trajectory: Trajectory, status: int):
        super().__init__(message)
        self.trajectory = trajectory
        self.status = status


def describe_status(status: int, t: float, y: np.ndarray, params: ArmParams) -> str:
    """A sentence that says why integration stopped near time t, and what to do ("ok" for `STATUS_OK`).

    A code the kernels do not define is named as unknown: a run that stopped must never read "ok".
    """
    if status == layout.STATUS_OK:
        return "ok"
    at = f"at t = {t:.6g} s"
    if status == layout.STATUS_MIN_LENGTH:
        i = int(np.argmin(y[:3]))
        return (
            f"section length d{i + 1} reached the minimum length {params.min_length} m {at}; "
            "reset, or lower the inputs that shorten it"
        )
    if status == layout.STATUS_NONFINITE:
        return f"the state stopped being finite {at}; reset, and lower the inputs or the time step"
    if status == layout.STATUS_STEP_COLLAPSE:
        return (
            f"the adaptive step size collapsed {at}; "
            "the dynamics are too stiff here: lower the inputs or loosen rtol/atol"
        )
    if status == layout.STATUS_STEP_BUDGET:
        return (
            f"the adaptive integrator used its step budget (max_steps) {at}; "
            "the dynamics are stiff here: raise max_steps, loosen rtol/atol, or lower the inputs"
        )
    if status == layout.STATUS_NOT_SPD:
        return f"the mass matrix stopped being positive definite {at}; reset, and lower the inputs"
    return f"integration stopped with an unknown status code {status} {at}"


@dataclass(frozen=True)
class Trajectory:
    """Samples of a run, and how they were made (frozen; the fields are its attributes).

    ``len(trajectory)`` is the number of samples n.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Sample times [s].
    q : numpy.ndarray, shape (n, 6)
        Configurations: section lengths d1, d2, d3 [m] and curvatures
        k1, k2, k3 [1/m].
    qd : numpy.ndarray, shape (n, 6)
        Rates of the lengths [m/s] and of the curvatures [1/(m s)].
    tau : numpy.ndarray, shape (n, 6)
        Inputs at the sample times: forces on the lengths [N] and generalized
        forces on the curvatures [N m^2].
    params : ArmParams
        The arm's parameters, from which `tip` and the energies are computed.
    info : dict, optional
        How the samples were made, for the CSV sidecar: method, dt,
        tolerances, step counts, the input schedule, status (default empty).
    outputs : numpy.ndarray, shape (n, 5), optional
        Per sample: tip x [m], tip z [m], tip heading [rad], kinetic and
        potential energy [J], computed when the samples were taken (the
        browser app does this, since its parameters can change during a run).
        None (default): computed from ``params`` on first use.
    control : numpy.ndarray, shape (n, 11), optional
        Per sample of a closed-loop run (`octarm_app.core.control`): the columns
        `kernels.layout.CONTROL_COLUMNS`: tip target x, z [m], the reference
        q_r [m, 1/m], the tip's distance to the target [m], and 1.0 where the
        torque saturated / the target was out of reach. None for open-loop runs.
    world : (names, numpy.ndarray of shape (n, len(names))), optional
        The world's CSV columns (`io.trajectory_csv.world_columns_of`: point forces, contact, the
        pull) computed row by row when the samples were taken (the browser app, whose world
        changes during a run). None (default): computed from ``params`` when written.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    params: ArmParams
    info: dict = field(default_factory=dict)
    outputs: np.ndarray | None = field(default=None, repr=False)
    control: np.ndarray | None = field(default=None, repr=False)
    world: tuple[tuple[str, ...], np.ndarray] | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return self.t.shape[0]

    @cached_property
    def _outputs(self) -> np.ndarray:
        if self.outputs is not None:
            return self.outputs
        out = np.empty((len(self), 5))
        arm.trajectory_outputs_kernel(
            np.ascontiguousarray(self.q), np.ascontiguousarray(self.qd), self.params.to_vector(), out
        )
        return out

    @property
    def tip(self) -> np.ndarray:
        """Tip pose at each sample.

        Returns
        -------
        numpy.ndarray, shape (n, 3)
            Tip x [m], tip z [m] and tip heading [rad] (from +x toward +z).
        """
        return self._outputs[:, :3]

    @property
    def kinetic_energy(self) -> np.ndarray:
        """Kinetic energy at each sample.

        Returns
        -------
        numpy.ndarray, shape (n,)
            K = 1/2 q'^T M(q) q' [J].
        """
        return self._outputs[:, 3]

    @property
    def potential_energy(self) -> np.ndarray:
        """Potential energy at each sample.

        Returns
        -------
        numpy.ndarray, shape (n,)
            Springs plus gravity [J]; the gravity part is zero at the base height.
        """
        return self._outputs[:, 4]
