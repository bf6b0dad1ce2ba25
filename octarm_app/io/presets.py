"""Scenario presets: TOML files that hold a whole run (parameters, initial state, inputs).

A preset file has a top-level ``description`` (one line) and the tables

    [params]    ArmParams fields (all optional; ArmParams' defaults otherwise)
    [initial]   q0 (required), qd0 (default zeros)
    [run]       t_end, dt (required), method ("rk4" | "adaptive" | "scipy")
    [inputs]    tau1 .. tau6: arrays of segment tables (optional; absent = zero)
    [sliders]   tau_range: 6 slider half-ranges (optional)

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

The file is parsed with `tomllib` and validated against a `msgspec` schema:
unknown keys, wrong types, wrong lengths, NaN or infinite numbers and values
out of range are refused with a `PresetError` that names the file, the key
path (``params.stiffness[2]``, ``inputs.tau3[0].kind``) and the allowed
values. Nothing in a file is ever evaluated as code.

Two limits keep a preset's numbers from overflowing downstream (in the
model's products of masses, stiffnesses and lengths, and in the slider
maths): every number must have magnitude at most `MAX_MAGNITUDE` (1e6; a
segment's ``end = inf`` stays allowed), and a run may have at most
`octarm_app.simulate.MAX_SAMPLES` samples, round(t_end / dt) + 1.

The shipped presets live in ``static_presets/`` of the source tree, which the
wheel installs as ``octarm_app/static_presets/``.
"""

from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
import numpy as np
from msgspec import UNSET, Meta, UnsetType

from ..kernels.layout import CHANNEL_NAMES, METHODS
from ..model import mass_matrix
from ..params import ArmParams
from ..preset import Preset
from ..schedule import KIND_CODES, Schedule, Segment
from ..simulate import MAX_SAMPLES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "DEFAULT_PRESET",
    "MAX_MAGNITUDE",
    "METHODS",
    "Preset",
    "PresetError",
    "list_presets",
    "load_preset",
    "preset_dir",
    "preset_names",
]

DEFAULT_PRESET = "octarm_interactive"
BUILTIN_PREFIX = "builtin:"
MAX_MAGNITUDE = 1e6  # largest |number| in a preset (except a segment's end = inf)

# Default slider spans when a channel has springs: the pose change a full slider gives.
SLIDER_SPAN_LENGTH = 0.08  # [m]
SLIDER_SPAN_CURVATURE = 3.0  # [1/m]


class PresetError(ValueError):
    """A preset that cannot be found or read; the message names the file, the key and what is allowed."""


# --------------------------------------------------------------------------- schema

Number = float
Positive = Annotated[float, Meta(gt=0)]
NonNegative = Annotated[float, Meta(ge=0)]
Vec6 = tuple[Number, Number, Number, Number, Number, Number]
Vec6NonNeg = tuple[NonNegative, NonNegative, NonNegative, NonNegative, NonNegative, NonNegative]
Vec6Pos = tuple[Positive, Positive, Positive, Positive, Positive, Positive]


class _Struct(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    pass


class _Params(_Struct):
    mass: Positive | UnsetType = UNSET
    radius: NonNegative | UnsetType = UNSET
    mass_distribution: Literal["uniform", "per_section"] | UnsetType = UNSET
    section_masses: tuple[Positive, Positive, Positive] | UnsetType = UNSET
    stiffness: Vec6NonNeg | UnsetType = UNSET
    rest_pose: Vec6 | UnsetType = UNSET
    damping: Vec6NonNeg | UnsetType = UNSET
    gravity: tuple[Number, Number] | UnsetType = UNSET
    min_length: Positive | UnsetType = UNSET


class _Initial(_Struct):
    q0: Vec6
    qd0: Vec6 = (0.0,) * 6


class _Run(_Struct):
    t_end: Positive
    dt: Positive
    method: Literal["rk4", "adaptive", "scipy"] = "rk4"


class _Segment(_Struct):
    kind: Literal["constant", "step", "ramp", "sine", "smooth_pulse"]
    value: Number = 0.0
    start: NonNegative = 0.0
    end: Number = math.inf
    end_value: Number = 0.0
    amplitude: Number = 0.0
    frequency: NonNegative = 0.0
    phase: Number = 0.0
    rise: NonNegative = 0.0


class _Inputs(_Struct):
    tau1: tuple[_Segment, ...] = ()
    tau2: tuple[_Segment, ...] = ()
    tau3: tuple[_Segment, ...] = ()
    tau4: tuple[_Segment, ...] = ()
    tau5: tuple[_Segment, ...] = ()
    tau6: tuple[_Segment, ...] = ()


class _Sliders(_Struct):
    tau_range: Vec6Pos


class _Document(_Struct):
    description: str
    initial: _Initial
    run: _Run
    params: _Params = _Params()
    inputs: _Inputs = _Inputs()
    sliders: _Sliders | UnsetType = UNSET


# Tables by key path (indices written as []), for "unknown key" messages.
_TABLES: dict[str, type[_Struct]] = {
    "": _Document,
    "params": _Params,
    "initial": _Initial,
    "run": _Run,
    "inputs": _Inputs,
    "inputs.tau[]": _Segment,
    "sliders": _Sliders,
}

_KINDS = ", ".join(repr(k) for k in KIND_CODES)
# What each key allows, by normalised key path (see `_normalise`).
_ALLOWED: dict[str, str] = {
    "description": "a one-line string",
    "params": "a table of ArmParams fields",
    "params.mass": "total mass, a number > 0 [kg]",
    "params.radius": "cross-section radius, a number >= 0 [m]",
    "params.mass_distribution": "'uniform' or 'per_section'",
    "params.section_masses": (
        "3 numbers > 0 [kg] that sum to params.mass, only with mass_distribution = 'per_section'"
    ),
    "params.stiffness": "6 numbers >= 0 [N/m, N/m, N/m, N m^3, N m^3, N m^3]",
    "params.rest_pose": "6 numbers [m, m, m (each > params.min_length), 1/m, 1/m, 1/m]",
    "params.damping": "6 numbers >= 0 [N s/m, N s/m, N s/m, N m^3 s, N m^3 s, N m^3 s]",
    "params.gravity": "2 numbers (g_x, g_z) [m/s^2]",
    "params.min_length": "a number > 0 [m]",
    "initial": "a table with q0 (required) and qd0",
    "initial.q0": "6 numbers [d1, d2, d3 in m, each > params.min_length; k1, k2, k3 in 1/m]",
    "initial.qd0": "6 numbers [m/s, m/s, m/s, 1/(m s), 1/(m s), 1/(m s)]",
    "run": "a table with t_end, dt (required) and method",
    "run.t_end": (
        f"a number > 0 [s], a whole multiple of run.dt, with at most {MAX_SAMPLES:,} samples (t_end / dt + 1)"
    ),
    "run.dt": "a number > 0 [s], at most run.t_end",
    "run.method": "'rk4', 'adaptive' or 'scipy'",
    "inputs": "a table with keys tau1 .. tau6",
    "inputs.tau": 'an array of segment tables, e.g. [{kind = "step", value = 1e-4, end = 5.0}]',
    "inputs.tau[]": "a segment table with a kind and its numbers",
    "inputs.tau[].kind": _KINDS,
    "inputs.tau[].value": "a finite number [N for tau1-3, N m^2 for tau4-6]",
    "inputs.tau[].start": "a number >= 0 [s]",
    "inputs.tau[].end": "a number > start [s], or inf (the default; not for ramp and smooth_pulse)",
    "inputs.tau[].end_value": "a finite number (ramp's value at end) [N or N m^2]",
    "inputs.tau[].amplitude": "a finite number (sine) [N or N m^2]",
    "inputs.tau[].frequency": "a number >= 0 (sine) [Hz]",
    "inputs.tau[].phase": "a finite number (sine) [rad]",
    "inputs.tau[].rise": "a number in [0, (end - start) / 2] (smooth_pulse edge duration) [s]",
    "sliders": "a table with tau_range",
    "sliders.tau_range": "6 numbers > 0 [N, N, N, N m^2, N m^2, N m^2]",
}


def _normalise(path: str) -> str:
    """'inputs.tau3[0].kind' -> 'inputs.tau[].kind'; 'params.stiffness[2]' -> 'params.stiffness[]'."""
    return re.sub(r"\[\d+\]", "[]", re.sub(r"^inputs\.tau[1-6]", "inputs.tau", path))


def _allowed(path: str) -> str:
    key = _normalise(path)
    if key in _ALLOWED:
        return _ALLOWED[key]
    # a list element of a fixed-length array: params.stiffness[2] -> params.stiffness
    return _ALLOWED.get(re.sub(r"\[\]$", "", key), "")


def _fields(struct: type[_Struct]) -> tuple[str, ...]:
    return struct.__struct_fields__


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


class _Context:
    """Builds PresetErrors that name the file."""

    def __init__(self, source: str):
        self.source = source

    def error(self, path: str, reason: str, allowed: str | None = None) -> PresetError:
        allowed = _allowed(path) if allowed is None else allowed
        where = f"{self.source}: {path}" if path else self.source
        text = f"{where}: {reason}"
        if allowed:
            text += f" (allowed: {allowed})"
        return PresetError(" ".join(text.split()))  # one line


# --------------------------------------------------------------------------- checks


def _check_numbers(ctx: _Context, value: Any, path: str = "") -> None:
    """Refuse NaN anywhere, infinities except a segment's ``end = inf``, and |x| > MAX_MAGNITUDE."""
    if isinstance(value, dict):
        for k, v in value.items():
            _check_numbers(ctx, v, _join(path, str(k)))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_numbers(ctx, v, f"{path}[{i}]")
    elif isinstance(value, float) and not math.isfinite(value):
        if value == math.inf and re.fullmatch(r"inputs\.tau[1-6]\[\d+\]\.end", path):
            return
        raise ctx.error(path, f"{value} is not allowed, numbers must be finite")
    elif isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) > MAX_MAGNITUDE:
        raise ctx.error(
            path, f"{_shown(value)} is too large, numbers must have magnitude <= {MAX_MAGNITUDE:g}"
        )


def _shown(x: float | int) -> str:
    """A number for a message; a huge TOML integer by its order of magnitude."""
    if isinstance(x, float) or abs(x) < 10**20:
        return repr(x)
    return f"{'-' if x < 0 else ''}~1e{math.floor((x.bit_length() - 1) * math.log10(2))} (an integer)"


def _validation_error(ctx: _Context, exc: msgspec.ValidationError) -> PresetError:
    text = str(exc)
    m = re.fullmatch(r"(.*?)(?: - at `\$(.*)`)?", text, flags=re.S)
    reason, raw_path = m.group(1), (m.group(2) or "")
    path = raw_path.lstrip(".")
    unknown = re.fullmatch(r"Object contains unknown field `(.*)`", reason)
    if unknown:
        table = _TABLES.get(_normalise(path))
        keys = ", ".join(_fields(table)) if table else ""
        return ctx.error(_join(path, unknown.group(1)), "unknown key", f"keys {keys}" if keys else "")
    missing = re.fullmatch(r"Object missing required field `(.*)`", reason)
    if missing:
        return ctx.error(_join(path, missing.group(1)), "required key is missing")
    reason = reason.replace("Expected `array`", "expected an array").replace("Expected `", "expected `")
    reason = reason.replace("Invalid enum value", "invalid value")
    return ctx.error(path, reason)


_LEADING_NAME = re.compile(r"^([a-z_]+)\b")


def _wrap_value_error(ctx: _Context, path: str, fields: tuple[str, ...], exc: ValueError) -> PresetError:
    """An ArmParams/Segment ValueError with the file and key path prepended."""
    message = str(exc)
    m = _LEADING_NAME.match(message)
    if m and m.group(1) in fields:
        path = _join(path, m.group(1))
    return ctx.error(path, message)


def _build_params(ctx: _Context, spec: _Params) -> ArmParams:
    kwargs = {name: getattr(spec, name) for name in _fields(_Params) if getattr(spec, name) is not UNSET}
    try:
        return ArmParams(**kwargs)
    except ValueError as exc:
        raise _wrap_value_error(ctx, "params", _fields(_Params), exc) from None


def _build_schedule(ctx: _Context, spec: _Inputs) -> Schedule:
    channels = []
    for name in CHANNEL_NAMES:
        segments = []
        for i, s in enumerate(getattr(spec, name)):
            path = f"inputs.{name}[{i}]"
            try:
                seg = Segment(**{f: getattr(s, f) for f in _fields(_Segment)})
            except ValueError as exc:
                raise _wrap_value_error(ctx, path, _fields(_Segment), exc) from None
            segments.append((i, seg))
        ordered = sorted(segments, key=lambda item: item[1].start)
        for (ia, a), (ib, b) in zip(ordered, ordered[1:]):
            if b.start < a.end:
                raise ctx.error(
                    f"inputs.{name}[{ib}]",
                    f"overlaps inputs.{name}[{ia}]: [{b.start}, {b.end}) s and [{a.start}, {a.end}) s",
                    "segments of one channel at disjoint times [start, end)",
                )
        channels.append(tuple(seg for _, seg in segments))
    try:
        return Schedule(tuple(channels))
    except ValueError as exc:
        raise ctx.error("inputs", str(exc)) from None


def _check_run(ctx: _Context, run: _Run) -> None:
    if run.dt > run.t_end:
        raise ctx.error("run.dt", f"dt = {run.dt} s is longer than t_end = {run.t_end} s")
    ratio = run.t_end / run.dt  # may be inf for a tiny dt
    if not ratio < MAX_SAMPLES - 0.5:  # i.e. round(ratio) + 1 > MAX_SAMPLES
        samples = f"{round(ratio) + 1:,}" if ratio < 1e15 else f"about {ratio:.3g}"
        samples = samples if math.isfinite(ratio) else "too many"
        raise ctx.error(
            "run.t_end",
            f"t_end = {run.t_end} s with dt = {run.dt} s gives {samples} samples, "
            f"more than MAX_SAMPLES = {MAX_SAMPLES:,}",
        )
    n = round(ratio)
    if abs(n * run.dt - run.t_end) > 1e-9 * run.t_end:
        raise ctx.error("run.t_end", f"t_end = {run.t_end} s is not a whole multiple of dt = {run.dt} s")


def _check_initial(ctx: _Context, initial: _Initial, params: ArmParams) -> None:
    for i, d in enumerate(initial.q0[:3]):
        if d <= params.min_length:
            raise ctx.error(
                f"initial.q0[{i}]",
                f"section length d{i + 1} = {d} m must be > params.min_length = {params.min_length} m",
            )


def _check_description(ctx: _Context, text: str) -> str:
    text = text.strip()
    if not text or "\n" in text:
        raise ctx.error("description", "must be one non-empty line")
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
    ctx = _Context(source)
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to convert
        raise ctx.error("", f"not valid TOML: {exc}", "") from None
    _check_numbers(ctx, raw)
    try:
        doc = msgspec.convert(raw, _Document)
    except msgspec.ValidationError as exc:
        raise _validation_error(ctx, exc) from None
    description = _check_description(ctx, doc.description)
    params = _build_params(ctx, doc.params)
    _check_run(ctx, doc.run)
    _check_initial(ctx, doc.initial, params)
    schedule = _build_schedule(ctx, doc.inputs)
    q0 = np.array(doc.initial.q0, dtype=float)
    qd0 = np.array(doc.initial.qd0, dtype=float)
    q0.setflags(write=False)
    qd0.setflags(write=False)
    if doc.sliders is UNSET:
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


def _looks_like_path(arg: str) -> bool:
    return arg.endswith(".toml") or os.sep in arg or "/" in arg or (os.altsep or "/") in arg


def load_preset(name_or_path: str | os.PathLike) -> Preset:
    """A shipped preset by bare name (e.g. "octarm_interactive"), or the preset file at a path."""
    if isinstance(name_or_path, os.PathLike) or _looks_like_path(str(name_or_path)):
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
