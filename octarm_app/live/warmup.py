"""Compiling what the live app calls before it is live: `warm_up` and `warm_up_controllers`.

A first start compiles the Numba kernels (or loads them from Numba's cache);
running them through a real engine, rather than a list of kernels, keeps
what is compiled from drifting away from what the app calls.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.model import backbone, section_samples
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.schedule import Schedule
from .commands import SetInputSource, SetTarget, Step
from .dispatch import CONTROLLERS_COMPILING
from .state import PHYSICS_DT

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
    return SimEngine(preset, recorder_capacity=16)


def warm_up(progress=None, controllers: bool = True) -> None:
    """Compile (or load from Numba's cache) what the engine and the app call.

    Runs one short tick of a real engine (schedule and slider inputs, a
    parameter change, the diagnostics) and draws one backbone, so the list of
    kernels cannot drift from what the live app uses. ``progress(fraction,
    what)`` is called between the stages. With ``controllers=False`` the
    closed loop is left to `warm_up_controllers` (the app runs it once the arm
    is live).
    """

    def say(fraction: float, what: str) -> None:
        if progress is not None:
            progress(fraction, what)

    say(0.0, "integrator")
    engine = _warm_up_engine()
    say(0.5, "engine tick")
    engine._apply(Step(2 * PHYSICS_DT))
    engine._apply(SetInputSource("schedule"))
    engine._apply(Step(2 * PHYSICS_DT))
    if controllers:
        say(0.6, "controllers")
        _run_a_controller(engine)
    engine._update_diagnostics(force=True)  # with q' != 0: the skew check's complex-step kernels too
    say(0.8, "drawing")
    q = engine.snapshot().q
    backbone(q, 8)
    section_samples(q, 4)
    say(1.0, "ready")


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
