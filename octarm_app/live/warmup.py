"""Compiling what the live app calls before it is live: `warm_up` and `warm_up_controllers`.

A first start compiles the Numba kernels (or loads them from Numba's cache);
running them through a real engine, rather than a list of kernels, keeps
what is compiled from drifting away from what the app calls.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.checks import diagnostics_at
from ..core.loads import PointForce
from ..core.model import backbone, section_samples
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.schedule import Schedule
from ..kernels import arm, inputs, integrators
from .commands import SetInputSource, SetTarget, Step
from .compile_progress import CompileProgress, compiled_with
from .diagnostics import DIAGNOSTICS_COMPILING
from .dispatch import CONTROLLERS_COMPILING
from .integrator_choice import IMPLICIT, IMPLICIT_COMPILING
from .state import PHYSICS_DT

# Functions a cold `warm_up(controllers=False, diagnostics=False, implicit=False)` compiles (measured):
# `compiled_with(LIVE_ARM_ROOTS)` and Numba's own helpers (np.empty's and the like).
EXPECTED_COMPILES = 52
# The kernels that warm-up calls from Python (the engine's tick, its outputs, the drawing); the bar's
# total is what compiling them compiles (`compile_progress`); a test checks it against a cold warm-up.
LIVE_ARM_ROOTS = (
    arm.backbone_kernel,
    arm.section_samples_kernel,
    arm.trajectory_outputs_kernel,
    inputs.tau_at,
    integrators.min_step,
    integrators.dp54_advance,
)

if TYPE_CHECKING:
    from .engine import SimEngine


def _warm_up_engine() -> SimEngine:
    # deferred: engine.py re-exports warm_up, so importing it at module level would be a cycle
    from .engine import SimEngine

    preset = Preset(
        name="warm-up", description="", params=ArmParams(), q0=np.array([0.3, 0.3, 0.3, 0.5, -0.5, 1.0]),
        qd0=np.zeros(6), t_end=0.01, dt=0.001, method="adaptive",
        schedule=Schedule.constant([0.0, 0.0, 1e-3, 0.0, 0.0, 0.0]), tau_range=(1.0,) * 6, source="warm-up",
    )  # fmt: skip
    engine = SimEngine(preset, recorder_capacity=16, deferred=True)  # no diagnostics before the arm is live
    with engine._lock:
        engine._state.record_initial()  # the first sample's outputs, as `start` records them
    return engine


def warm_up(progress=None, controllers: bool = True, diagnostics: bool = True, implicit: bool = True) -> None:
    """Compile (or load from Numba's cache) what the engine and the app call.

    Runs one short tick of a real engine (schedule and slider inputs, a
    parameter change, the diagnostics) and draws one backbone, so the list of
    kernels cannot drift from what the live app uses. ``progress(fraction,
    what)`` is called as the kernels compile (`CompileProgress`). With
    ``controllers=False`` the closed loop is left to `warm_up_controllers`, and
    with ``diagnostics=False`` the readouts' checks to `warm_up_diagnostics`
    (the app runs both once the arm is live; until then `DIAGNOSTICS_COMPILING`
    is set, and engines show no diagnostics rather than compile them); with
    ``implicit=False`` the Rodas4 integrator to `warm_up_implicit` (until then
    `IMPLICIT_COMPILING` is set and the engine runs DP5(4) only).
    """
    if not diagnostics:
        DIAGNOSTICS_COMPILING.set()
    if not implicit:
        IMPLICIT_COMPILING.set()
    first_start = not (controllers or diagnostics or implicit)
    with CompileProgress(progress, compiled_with(LIVE_ARM_ROOTS) if first_start else None) as say:
        say("drawing")
        backbone(np.array([0.3, 0.3, 0.3, 0.5, -0.5, 1.0]), 8)
        section_samples(np.array([0.3, 0.3, 0.3, 0.5, -0.5, 1.0]), 4)
        say("engine")
        engine = _warm_up_engine()
        say("integrator")
        engine._apply(Step(2 * PHYSICS_DT))
        if implicit:
            _run_implicit(engine)
        engine._apply(SetInputSource("schedule"))
        engine._apply(Step(2 * PHYSICS_DT))
        if controllers:
            say("controllers")
            _run_a_controller(engine)
        if diagnostics:
            say("diagnostics")
            _diagnostics_of(engine)


def _run_implicit(engine: SimEngine) -> None:
    # Rodas4, fixed for this engine alone: a live engine runs DP5(4) while IMPLICIT_COMPILING is set,
    # and so would this one if it chose (its ticks would compile nothing).
    choice = engine._state.integrator
    choice.fixed = choice.current = IMPLICIT
    engine._apply(Step(2 * PHYSICS_DT))


def warm_up_implicit() -> None:
    """Compile (or load) the Rodas4 integrator; `IMPLICIT_COMPILING` is set meanwhile (engines run
    DP5(4) until it is clear)."""
    IMPLICIT_COMPILING.set()
    try:
        _run_implicit(_warm_up_engine())
    finally:
        IMPLICIT_COMPILING.clear()


# The readouts' checks of an arm with a point force run the forces' complex-step stiffness too.
_WITH_A_FORCE = (PointForce(at=(2, 0.5), force=(0.0, -0.1)),)


def _diagnostics_of(engine: SimEngine) -> None:
    state = engine._state
    qd = np.where(state.y[6:] == 0.0, 0.1, state.y[6:])  # q' != 0: the skew check's complex-step kernels too
    diagnostics_at(state.y[:6], qd, state.params.replace(loads=_WITH_A_FORCE))


def warm_up_diagnostics() -> None:
    """Compile (or load) the readouts' checks (det M, the skew residual); the engine skips them while
    `DIAGNOSTICS_COMPILING` is set and computes them again when this ends."""
    try:
        q = np.array([0.3, 0.3, 0.3, 0.5, -0.5, 1.0])
        diagnostics_at(q, np.full(6, 0.1), ArmParams(loads=_WITH_A_FORCE))
    finally:
        DIAGNOSTICS_COMPILING.clear()


def _run_a_controller(engine: SimEngine) -> None:
    # Not SetControlMode: it is refused while CONTROLLERS_COMPILING is set, i.e. while this runs.
    state = engine._state
    state.control.choose("tip_impedance", state.y[:6])  # one kernel runs every law
    engine._apply(SetTarget(0.7, 0.2))
    engine._apply(Step(2 * PHYSICS_DT))


def warm_up_controllers() -> None:
    """Compile (or load) the closed loop's kernels; `CONTROLLERS_COMPILING` is set meanwhile."""
    CONTROLLERS_COMPILING.set()
    try:
        _run_a_controller(_warm_up_engine())
    finally:
        CONTROLLERS_COMPILING.clear()
