"""The live inputs, declared once: what a user may set in the browser app and its allowed values.

Each `NumberInput` / `ChoiceInput` names one setting (its key, label with
unit, range or options, slider step and default). That one declaration
drives the GUI widgets (`octarm_app.app.controls`), the checks of the
engine's commands (`octarm_app.live.engine`), the check that a preset can be
loaded into the app (`check_preset_fits`) and the table of inputs written
into the CSV sidecar of a browser session (`describe`).

The ranges are the box the live app guarantees to simulate: the engine's
error-controlled integrator runs every corner of it without a numerical
failure (tests/test_engine_box.py); the only stops left are physical ones
(a section reaching its minimum length). The box is wide on purpose (down to
a 50 g arm with no cross-section), so its stiffest corners cost more CPU per
simulated second than the defaults (benchmarks/README.md, "browser app").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..core.control import (
    CONTROLLER_KINDS,
    DEFAULT_OMEGA,
    DEFAULT_ZETA,
    SAMPLED_OMEGA_RANGE,
    SAMPLED_ZETA_RANGE,
)
from ..core.limits import MAX_MAGNITUDE
from ..kernels.layout import CHANNEL_UNITS
from .input_types import ChoiceInput, InvalidCommandError, NumberInput, VectorInput
from .world_inputs import PAYLOAD, WORLD_INPUTS, check_world_change, check_world_fits

__all__ = [
    "DAMPING",
    "EXCITE_MODE",
    "FIT_CHOICE",
    "FIT_KEYS",
    "GRAVITY",
    "INPUT_SOURCE",
    "MASS",
    "MASS_DISTRIBUTION",
    "PARAM_INPUTS",
    "RADIUS",
    "SPEED",
    "STIFFNESS",
    "TAU_LIMIT",
    "VECTOR_INPUTS",
    "ChoiceInput",
    "InvalidCommandError",
    "NumberInput",
    "VectorInput",
    "check_params",
    "check_preset_fits",
    "describe",
    "tau_inputs",
]

SLIDER_STEPS = 200  # steps across a torque slider's range
TAU_LIMIT = MAX_MAGNITUDE  # [N or N m^2] largest torque magnitude any command may carry


def _vector(
    key: str, label: str, start: int, names: Sequence[str], unit: str, lo: float, highs: Sequence[float]
) -> VectorInput:
    entries = tuple(
        NumberInput(f"{key}[{start + i}]", f"{key} {n} [{unit}]", unit, lo, hi, 1e-4, 0.0)
        for i, (n, hi) in enumerate(zip(names, highs))
    )
    return VectorInput(key, label, start, entries)


SPEED = NumberInput("speed", "speed factor [x real time]", "x", 0.1, 10.0, 0.1, 1.0)
INPUT_SOURCE = ChoiceInput("input_source", "input source", ("sliders", "schedule"), "sliders")
PYTHON_MODE = "python"  # the Python controller the command line named (``serve --controller``), if any
CONTROL_MODE = ChoiceInput(
    "control_mode", "mode", ("manual", *CONTROLLER_KINDS, PYTHON_MODE), "manual"
)  # manual: the sliders
CONTROL_OMEGA = NumberInput("omega", "bandwidth [rad/s]", "rad/s", *SAMPLED_OMEGA_RANGE, 0.5, DEFAULT_OMEGA)
CONTROL_ZETA = NumberInput("zeta", "damping ratio", "1", *SAMPLED_ZETA_RANGE, 0.05, DEFAULT_ZETA)
# The target may go anywhere the arm could ever be drawn; out-of-reach targets are the controller's to handle.
TARGET_X = NumberInput("target_x", "target x [m]", "m", -5.0, 5.0, 0.001, 0.75)
TARGET_Z = NumberInput("target_z", "target z [m]", "m", -5.0, 5.0, 0.001, 0.25)
# Which vibration mode the "Excite" button starts (`live.excitation`): 1 is the lowest frequency.
EXCITE_MODE = ChoiceInput("excite_mode", "mode to excite", ("1", "2", "3"), "1")
MASS = NumberInput("mass", "mass [kg]", "kg", 0.05, 10.0, 0.05, 1.0)
RADIUS = NumberInput("radius", "radius [m]", "m", 0.0, 0.1, 0.001, 0.03)
MASS_DISTRIBUTION = ChoiceInput(
    "mass_distribution", "mass distribution", ("uniform", "per_section"), "uniform"
)
VECTOR_INPUTS = (
    _vector("stiffness", "stiffness d1-d3 [N/m]", 0, ("d1", "d2", "d3"), "N/m", 0.0, (1000.0,) * 3),
    _vector("stiffness", "stiffness k1-k3 [N m^3]", 3, ("k1", "k2", "k3"), "N m^3", 0.0, (10.0,) * 3),
    _vector("damping", "damping d1-d3 [N s/m]", 0, ("d1", "d2", "d3"), "N s/m", 0.0, (50.0,) * 3),
    _vector("damping", "damping k1-k3 [N m^3 s]", 3, ("k1", "k2", "k3"), "N m^3 s", 0.0, (1.0, 0.3, 0.05)),
    _vector("gravity", "gravity g_x, g_z [m/s^2]", 0, ("g_x", "g_z"), "m/s^2", -20.0, (20.0, 20.0)),
)
STIFFNESS = VECTOR_INPUTS[0].entries + VECTOR_INPUTS[1].entries
DAMPING = VECTOR_INPUTS[2].entries + VECTOR_INPUTS[3].entries
GRAVITY = VECTOR_INPUTS[4].entries

# The ArmParams fields the live app lets a user change, with the inputs that bound them.
PARAM_INPUTS: dict[str, NumberInput | ChoiceInput | tuple[NumberInput, ...]] = {
    "mass": MASS,
    "radius": RADIUS,
    "mass_distribution": MASS_DISTRIBUTION,
    "stiffness": STIFFNESS,
    "damping": DAMPING,
    "gravity": GRAVITY,
    "payload": PAYLOAD,
}
WORLD_KEYS = ("contact", "obstacles")  # ArmParams fields changed whole, checked by `world_inputs`

# "Fit parameters" in the Runs folder: which fields of the arm a loaded run is fitted for (sweep keys,
# an array's key meaning each of its entries; `octarm_app.fitting`).
FIT_KEYS: dict[str, tuple[str, ...]] = {
    "stiffness": ("params.stiffness",),
    "damping": ("params.damping",),
    "mass": ("params.mass",),
    "all three": ("params.stiffness", "params.damping", "params.mass"),
}
FIT_CHOICE = ChoiceInput("fit_parameters", "fit", tuple(FIT_KEYS), "stiffness")


def _nice_step(span: float) -> float:
    """A round step close to span / SLIDER_STEPS (1, 2 or 5 times a power of ten)."""
    raw = span / SLIDER_STEPS
    exp = math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0):
        if m * 10.0**exp >= raw * (1 - 1e-12):
            return m * 10.0**exp
    return 10.0 ** (exp + 1)


def tau_inputs(
    tau_range: Sequence[float] | np.ndarray, tau0: Sequence[float] | np.ndarray
) -> tuple[NumberInput, ...]:
    """The six torque sliders of a preset: symmetric ranges covering ``tau_range`` and ``tau0``.

    Each half-range is rounded up to a whole number of round steps, so the
    slider's ends are exact multiples of its step.
    """
    specs = []
    for i, (half, value) in enumerate(zip(tau_range, tau0)):
        half = max(float(half), abs(float(value)), 1e-12)
        step = _nice_step(2.0 * half)
        half = min(step * math.ceil(half / step - 1e-9), TAU_LIMIT)
        unit = CHANNEL_UNITS[i]
        specs.append(
            NumberInput(f"tau{i + 1}", f"tau_{i + 1} [{unit}]", unit, -half, half, step, float(value))
        )
    return tuple(specs)


def check_params(changes: dict) -> dict:
    """The ArmParams changes a live command may carry, each checked against its declared input."""
    checked: dict = {}
    for key, value in changes.items():
        spec = PARAM_INPUTS.get(key)
        if key in WORLD_KEYS:
            checked[key] = check_world_change(key, value)
            continue
        if key == "section_masses":  # follows a mass change in "per_section"; ArmParams checks the sum
            if value is None:
                checked[key] = None
                continue
            if not isinstance(value, (tuple, list)) or len(value) != 3:
                raise InvalidCommandError(f"section_masses must be 3 numbers [kg], got {value!r}")
            checked[key] = tuple(_positive(v) for v in value)
            continue
        if spec is None:
            allowed = ", ".join([*PARAM_INPUTS, *WORLD_KEYS, "section_masses"])
            raise InvalidCommandError(f"{key!r} is not a live parameter (allowed: {allowed})")
        if isinstance(spec, tuple):
            if not isinstance(value, (tuple, list)) or len(value) != len(spec):
                raise InvalidCommandError(f"{key} must be {len(spec)} numbers, got {value!r}")
            checked[key] = tuple(s.check(v) for s, v in zip(spec, value))
        else:
            checked[key] = spec.check(value)
    return checked


def _positive(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < math.inf):
        raise InvalidCommandError(f"section_masses must each be a finite number > 0 kg, got {value!r}")
    return float(value)


def check_preset_fits(preset) -> None:
    """Refuse a preset whose parameters or controller gains the app's widgets cannot show (names file, key).

    A controller may carry gains beyond the sliders' box (`CONTROL_OMEGA`, `CONTROL_ZETA`): that box is
    what every law holds at the app's 1 kHz sampling, so the app refuses such a preset rather than widen
    the box or clamp the gains (an edit of one slider posts both gains, so a value off its slider would
    make every edit of the other refused). `simulate` and the CLI still run the preset.
    """
    controller = preset.controller
    if controller is not None:
        for spec in (CONTROL_OMEGA, CONTROL_ZETA):
            try:
                spec.check(getattr(controller, spec.key))
            except InvalidCommandError as exc:
                raise InvalidCommandError(
                    f"{preset.source}: controller.{spec.key}: outside what the browser app offers: {exc}"
                ) from None
    p = preset.params
    for key, spec in PARAM_INPUTS.items():
        value = getattr(p, key)
        try:
            if isinstance(spec, tuple):
                for s, v in zip(spec, value):
                    s.check(v)
            else:
                spec.check(value)
        except InvalidCommandError as exc:
            raise InvalidCommandError(
                f"{preset.source}: params.{key}: outside what the browser app offers: {exc}"
            ) from None
    try:
        check_world_fits(p)
    except InvalidCommandError as exc:
        raise InvalidCommandError(f"{preset.source}: {exc} (outside what the browser app offers)") from None


def describe(tau: Sequence[NumberInput]) -> list[dict]:
    """The table of live inputs (for the CSV sidecar of a browser session)."""
    specs: list = [SPEED, INPUT_SOURCE, *tau, MASS, RADIUS, MASS_DISTRIBUTION, *STIFFNESS, *DAMPING, *GRAVITY]
    specs += WORLD_INPUTS
    return [s.describe() for s in specs]
