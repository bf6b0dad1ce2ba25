"""octarm_app: dynamics of a planar, 3-section, extensible continuum arm.

The model is that of Tatlicioglu, Walker and Dawson (ICRA 2007),
M(q) q'' + V(q, q') q' = tau with q = [d1, d2, d3, k1, k2, k3], as specified
in MODEL.md (see docs/model.md). Kernels are Numba-compiled; the browser app
(``octarm-app``) runs them live.
"""

from typing import TYPE_CHECKING

from ._version import __version__
from .core.control import Circle, ComputedTorque, Controller, JointPD, TipImpedance
from .core.equilibrium import Equilibrium, NoEquilibriumError, equilibrium
from .core.linearization import StateSpace, linearize, static_stiffness
from .core.model import (
    backbone,
    bias_forces,
    coriolis_matrix,
    energy,
    forward_dynamics,
    generalized_forces,
    mass_matrix,
    mass_matrix_derivatives,
    tip_pose,
)
from .core.modes import Modes, modes
from .core.params import MIN_SECTION_LENGTH, ArmParams
from .core.preset import Preset
from .core.schedule import Schedule, Segment
from .core.trajectory import SimulationError, Trajectory
from .io.presets import load_preset
from .io.trajectory_csv import write_trajectory
from .sim.simulate import simulate, simulate_preset

if TYPE_CHECKING:
    from .app.recording import show
    from .fitting import fit
    from .sweeps import sweep


def __getattr__(name: str):
    """``octarm_app.sweep`` (`octarm_app.sweeps.sweep`, it needs pyarrow), ``octarm_app.show``
    (`octarm_app.app.recording.show`, it needs viser) and ``octarm_app.fit`` (`octarm_app.fitting.fit`,
    it needs scipy.optimize), loaded on first use."""
    if name == "sweep":
        from .sweeps import sweep  # deferred: pyarrow takes 0.2 s to load, the app does not need it

        return sweep
    if name == "show":
        from .app.recording import show  # deferred: viser loads only for the views

        return show
    if name == "fit":
        from .fitting import fit  # deferred: scipy.optimize and tomli_w load only for a fit

        return fit
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "MIN_SECTION_LENGTH",
    "ArmParams",
    "Circle",
    "ComputedTorque",
    "Controller",
    "Equilibrium",
    "JointPD",
    "Modes",
    "NoEquilibriumError",
    "Preset",
    "Schedule",
    "Segment",
    "SimulationError",
    "StateSpace",
    "TipImpedance",
    "Trajectory",
    "__version__",
    "backbone",
    "bias_forces",
    "coriolis_matrix",
    "energy",
    "equilibrium",
    "fit",
    "forward_dynamics",
    "generalized_forces",
    "linearize",
    "load_preset",
    "mass_matrix",
    "mass_matrix_derivatives",
    "modes",
    "show",
    "simulate",
    "simulate_preset",
    "static_stiffness",
    "sweep",
    "tip_pose",
    "write_trajectory",
]
