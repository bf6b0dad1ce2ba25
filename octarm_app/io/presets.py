"""Scenario presets: TOML files that hold a whole run (parameters, initial state, inputs).

A preset file has a top-level ``description`` (one line) and the tables

    [params]    ArmParams fields (all optional; ArmParams' defaults otherwise)
    [initial]   q0 (required), qd0 (default zeros)
    [run]       t_end, dt (required), method ("rk4" | "adaptive" | "implicit" | "scipy";
                a [controller] runs with the first three)
    [inputs]    tau1 .. tau6: arrays of segment tables, Segment's fields
                (optional; absent = zero; kind "constant" unless given)
    [sliders]   tau_range: 6 slider half-ranges (optional)
    [controller] a closed loop instead of the inputs (optional): the fields of
                `octarm_app.core.control.Controller`, e.g. kind = "tip_impedance",
                target = [0.75, 0.25] or path = {kind = "circle", ...}
    [[loads]], [[obstacles]], [contact]  the arm's world (optional; `octarm_app.io.world_tables`,
                docs/world.md): tip payloads and point forces, planes and discs, the contact model

for example::

    description = "Step on tau3 for 5 s"
    [params]
    mass = 1.5                     # [kg]
    [initial]
    q0 = [0.3, 0.3, 0.3, 0.1, 0.1, 0.1]   # [m, m, m, 1/m, 1/m, 1/m]
    [run]
    t_end = 10.0                   # [s]
    dt = 1e-3                      # [s]
    [inputs]
    tau3 = [{kind = "step", value = 1e-4, end = 5.0}]   # [N]

The file is parsed with `tomllib` and decoded with `msgspec` straight into
the dataclasses it fills, `ArmParams` ([params]) and `Segment` (each segment
table), and into this module's tables for the rest; their field annotations
are the schema: the constraints, and the allowed values a message shows.
Unknown keys, missing keys, wrong types, wrong lengths, NaN or infinite
numbers and values out of range are refused with a `PresetError` that names
the file, the key path (``params.stiffness[2]``, ``inputs.tau3[0].kind``) and
the allowed values (`octarm_app.io.schema` reads the annotations back and
words the messages). Nothing in a file is ever evaluated as code.

Two limits keep a preset's numbers from overflowing downstream (in the
model's products of masses, stiffnesses and lengths, and in the slider
maths): every number must have magnitude at most `MAX_MAGNITUDE` (1e6; a
segment's ``end = inf`` stays allowed), and a run may have at most
`octarm_app.sim.simulate.MAX_SAMPLES` samples, round(t_end / dt) + 1.

The shipped presets live in ``static_presets/`` of the source tree, which the
wheel installs as ``octarm_app/static_presets/``.
"""

from __future__ import annotations

import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import msgspec
import msgspec.inspect as mi
import numpy as np
from msgspec import Meta

from ..core.control import Controller, control_vector, length_range_problem
from ..core.limits import MAX_MAGNITUDE, short_section, short_section_message
from ..core.model import mass_matrix
from ..core.params import ArmParams, Vec6, Vec6Positive
from ..core.preset import Preset
from ..core.schedule import OverlapError, Schedule, Segment
from ..core.world import ContactModel, Obstacle
from ..kernels.layout import CHANNEL_NAMES, METHODS, Method
from ..sim.simulate import MAX_SAMPLES, TimeGridError, grid_intervals
from .schema import DocumentError, ErrorContext, Table, decode, format_path
from .world_tables import LoadEntry, refuse_world_in_params, world_params

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "BUILTIN_PREFIX",
    "DEFAULT_PRESET",
    "MAX_MAGNITUDE",
    "METHODS",
    "PRESET_SCHEMA",
    "Preset",
    "PresetError",
    "list_presets",
    "load_preset",
    "looks_like_path",
    "parse_preset",
    "preset_context",
    "preset_dir",
    "preset_from_raw",
    "preset_names",
]

DEFAULT_PRESET = "octarm_interactive"
BUILTIN_PREFIX = "builtin:"

# Default slider spans when a channel has springs: the pose change a full slider gives.
SLIDER_SPAN_LENGTH = 0.08  # [m]
SLIDER_SPAN_CURVATURE = 3.0  # [1/m]


class PresetError(DocumentError):
    """A preset that cannot be found or read; the message names the file, the key and what is allowed."""


# --------------------------------------------------------------------------- schema
# [params] is an ArmParams and each segment table a Segment; the rest are the file's own tables.


_AT_REST = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class _Initial(Table, frozen=True):
    q0: Annotated[
        Vec6, Meta(description="6 numbers [d1, d2, d3 in m, each > params.min_length; k1, k2, k3 in 1/m]")
    ]
    qd0: Annotated[Vec6, Meta(description="6 numbers [m/s, m/s, m/s, 1/(m s), 1/(m s), 1/(m s)]")] = _AT_REST


_T_END = (
    f"a number > 0 [s], a whole multiple of run.dt, with at most {MAX_SAMPLES:,} samples (t_end / dt + 1)"
)


class _Run(Table, frozen=True):
    t_end: Annotated[float, Meta(gt=0, description=_T_END)]
    dt: Annotated[float, Meta(gt=0, description="a number > 0 [s], at most run.t_end")]
    method: Annotated[Method, Meta(description="the integrator")] = "rk4"


_InChannel = Annotated[
    Segment, Meta(description="a segment table at times [start, end) disjoint from the channel's others")
]
_Channel = Annotated[
    tuple[_InChannel, ...],
    Meta(description='an array of segment tables, e.g. [{kind = "step", value = 1e-4, end = 5.0}]'),
]


class _Inputs(Table, frozen=True):
    tau1: _Channel = ()
    tau2: _Channel = ()
    tau3: _Channel = ()
    tau4: _Channel = ()
    tau5: _Channel = ()
    tau6: _Channel = ()


assert _Inputs.__struct_fields__ == CHANNEL_NAMES, "one [inputs] key per input channel"


class _Sliders(Table, frozen=True):
    tau_range: Annotated[Vec6Positive, Meta(description="6 numbers > 0 [N, N, N, N m^2, N m^2, N m^2]")]


class _Document(Table, frozen=True):
    description: Annotated[str, Meta(description="a one-line string")]
    initial: Annotated[_Initial, Meta(description="the initial state")]
    run: Annotated[_Run, Meta(description="the run's duration, time step and integrator")]
    params: Annotated[ArmParams, Meta(description="the arm's parameters")] = msgspec.field(
        default_factory=ArmParams
    )
    inputs: Annotated[_Inputs, Meta(description="the input schedules (an absent channel is zero)")] = (
        msgspec.field(default_factory=_Inputs)
    )
    sliders: Annotated[_Sliders, Meta(description="the browser app's slider half-ranges")] | None = None
    controller: Annotated[Controller, Meta(description="a closed loop driving the arm")] | None = None
    loads: Annotated[tuple[LoadEntry, ...], Meta(description="tip payloads and point forces")] = ()
    obstacles: Annotated[tuple[Obstacle, ...], Meta(description="planes and discs the arm cannot enter")] = ()
    contact: Annotated[ContactModel, Meta(description="how the arm meets the obstacles")] = msgspec.field(
        default_factory=ContactModel
    )


PRESET_SCHEMA = mi.type_info(_Document)
"""The preset document's schema, read back (`io.schema`): what sweeps resolve their keys against."""


def preset_context(source: str) -> ErrorContext:
    """The `ErrorContext` of a preset document: messages name ``source`` and raise `PresetError`."""
    return ErrorContext(source, PRESET_SCHEMA, PresetError)


# --------------------------------------------------------------------------- checks


def _schedule(ctx: ErrorContext, inputs: _Inputs) -> Schedule:
    channels = tuple(getattr(inputs, name) for name in CHANNEL_NAMES)
    try:
        return Schedule(channels)
    except OverlapError as exc:
        name, segments = CHANNEL_NAMES[exc.channel], channels[exc.channel]
        a, b = segments[exc.other], segments[exc.index]
        raise ctx.error(
            ("inputs", name, exc.index),
            f"overlaps {format_path(('inputs', name, exc.other))}: "
            f"[{b.start}, {b.end}) s and [{a.start}, {a.end}) s",
        ) from None


def _check_run(ctx: ErrorContext, run: _Run) -> None:
    try:
        grid_intervals(run.t_end, run.dt)
    except TimeGridError as exc:
        raise ctx.error(("run", exc.key), str(exc)) from None


def _check_initial(ctx: ErrorContext, initial: _Initial, params: ArmParams) -> None:
    i = short_section(initial.q0, params.min_length)
    if i is not None:
        message = short_section_message(initial.q0, i, "params.min_length", params.min_length)
        raise ctx.error(("initial", "q0", i), message)


def _check_controller(ctx: ErrorContext, controller: Controller | None, params: ArmParams, q0) -> None:
    """What only the arm can tell: a set point or posture with a section not above min_length."""
    if controller is None:
        return
    for key in ("q_target", "posture"):
        value = getattr(controller, key)
        if value is None:
            continue
        i = short_section(value, params.min_length)
        if i is not None:
            message = short_section_message(value, i, "params.min_length", params.min_length)
            raise ctx.error(("controller", key, i), message)
    problem = length_range_problem(controller.length_range, params.min_length)
    if problem is not None:
        raise ctx.error(("controller", "length_range", 0), problem)
    try:
        control_vector(controller, params, q0)
    except (ValueError, np.linalg.LinAlgError) as exc:  # pragma: no cover - the checks above come first
        raise ctx.error(("controller",), str(exc)) from None


def _check_description(ctx: ErrorContext, text: str) -> str:
    text = text.strip()
    if not text or "\n" in text:
        raise ctx.error(("description",), "must be one non-empty line")
    return text


# --------------------------------------------------------------------------- presets


def _default_tau_range(params: ArmParams, q0: np.ndarray, schedule: Schedule) -> tuple[float, ...]:
    """Slider half-ranges when a file has no [sliders] table.

    Per channel, the largest of: twice the peak of the channel's schedule, and
    (with a spring on it) the force that holds a pose change of
    SLIDER_SPAN_LENGTH / SLIDER_SPAN_CURVATURE. A channel with neither takes the
    largest value of its group (lengths or curvatures), else an input that
    accelerates the coordinate by 0.05 m/s^2 or 1 1/(m s^2) at q0.
    """
    peaks = []
    for segments in schedule.channels:
        peak = 0.0
        for s in segments:
            peak = max(peak, abs(s.value), abs(s.end_value) if s.kind == "ramp" else 0.0)
            if s.kind == "sine":
                peak = max(peak, abs(s.value) + abs(s.amplitude))
        peaks.append(peak)
    spans = (SLIDER_SPAN_LENGTH,) * 3 + (SLIDER_SPAN_CURVATURE,) * 3
    out = [max(2.0 * p, k * s) for p, k, s in zip(peaks, params.stiffness, spans)]
    for group in (range(0, 3), range(3, 6)):
        fill = max(out[i] for i in group)
        if fill == 0.0:
            accel = 0.05 if group.start == 0 else 1.0
            diag = np.diag(mass_matrix(q0, params))
            fill = float(max(diag[i] for i in group)) * accel
        for i in group:
            if out[i] == 0.0:
                out[i] = fill
    return tuple(float(f"{x:.3g}") for x in out)


def parse_preset(text: str, source: str, name: str) -> Preset:
    """A `Preset` from the text of a preset file; ``source`` names it in error messages."""
    ctx = preset_context(source)
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to convert
        raise ctx.error((), f"not valid TOML: {exc}", "") from None
    return preset_from_raw(raw, source, name)


def preset_from_raw(raw: dict, source: str, name: str) -> Preset:
    """A `Preset` from a preset file's parsed TOML document (a dict; it is not modified).

    Checked as `parse_preset` checks a file's text (sweeps edit a base preset's
    document and check each run's through here); ``source`` names it in
    error messages.
    """
    ctx = preset_context(source)
    refuse_world_in_params(ctx, raw)
    doc = decode(ctx, raw, _Document)
    description = _check_description(ctx, doc.description)
    params = world_params(ctx, doc.params, doc.loads, doc.obstacles, doc.contact)
    _check_run(ctx, doc.run)
    _check_initial(ctx, doc.initial, params)
    schedule = _schedule(ctx, doc.inputs)
    _check_controller(ctx, doc.controller, params, np.array(doc.initial.q0, dtype=float))
    q0 = np.array(doc.initial.q0, dtype=float)
    qd0 = np.array(doc.initial.qd0, dtype=float)
    q0.setflags(write=False)
    qd0.setflags(write=False)
    if doc.sliders is None:
        tau_range = _default_tau_range(params, q0, schedule)
    else:
        tau_range = tuple(float(x) for x in doc.sliders.tau_range)
    return Preset(
        name=name,
        description=description,
        params=params,
        q0=q0,
        qd0=qd0,
        t_end=float(doc.run.t_end),
        dt=float(doc.run.dt),
        method=doc.run.method,
        schedule=schedule,
        tau_range=tau_range,
        source=source,
        controller=doc.controller if doc.controller is None else doc.controller.replace(),
    )


def preset_dir() -> Path:
    """The folder of the shipped preset files (installed package data, else the source tree's)."""
    package = Path(__file__).resolve().parent.parent
    installed = package / "static_presets"
    if installed.is_dir():
        return installed
    return package.parent / "static_presets"


def preset_names() -> list[str]:
    """Names of the shipped presets, sorted."""
    folder = preset_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def _read(path: Path, source: str, name: str) -> Preset:
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise PresetError(f"{source}: no such preset file") from None
    except IsADirectoryError:
        raise PresetError(f"{source}: is a folder, not a preset file") from None
    except UnicodeDecodeError as exc:
        raise PresetError(f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise PresetError(f"{source}: cannot read ({exc.strerror})") from None
    return parse_preset(text, source, name)


def looks_like_path(arg: str) -> bool:
    """Whether a preset argument names a file (it ends in .toml or has a folder), not a shipped preset."""
    return arg.endswith(".toml") or os.sep in arg or "/" in arg or (os.altsep or "/") in arg


def load_preset(name_or_path: str | os.PathLike) -> Preset:
    """A shipped preset by bare name (e.g. "octarm_interactive"), or the preset file at a path."""
    if isinstance(name_or_path, os.PathLike) or looks_like_path(str(name_or_path)):
        path = Path(name_or_path)
        return _read(path, str(path), path.stem)
    name = str(name_or_path)
    if name.startswith(BUILTIN_PREFIX):
        name = name[len(BUILTIN_PREFIX) :]
    names = preset_names()
    if name not in names:
        shipped = ", ".join(names) or "none found in " + str(preset_dir())
        raise PresetError(
            f"unknown preset {name!r} (shipped presets: {shipped}; or give the path of a .toml file)"
        )
    path = preset_dir() / f"{name}.toml"
    return replace(_read(path, str(path), name), source=BUILTIN_PREFIX + name)


def list_presets() -> list[Preset]:
    """The shipped presets, sorted by name."""
    return [load_preset(name) for name in preset_names()]
