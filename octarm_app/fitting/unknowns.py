"""The unknowns of a fit: sweep keys (`sweeps.keys`) with their start values and bounds.

A key names a number of the base preset's TOML document, as a sweep's axis
does (``params.mass``, ``params.stiffness[3]``, ``initial.q0[2]``); a key that
names an array (``params.damping``) stands for each of its entries, fitted
separately. Each unknown stays within its schema bounds (the preset reader's,
e.g. stiffness >= 0, mass > 0, every number at most 1e6 in magnitude), the
rules between fields (a length above ``params.min_length``) and optional
user bounds inside those.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.limits import MAX_MAGNITUDE
from ..core.params import ArmParams
from ..core.preset import Preset
from ..io.presets import (
    BUILTIN_PREFIX,
    PRESET_SCHEMA,
    PresetError,
    load_preset,
    looks_like_path,
    preset_dir,
    preset_from_raw,
)
from ..io.schema import DocumentError, ErrorContext, format_path
from ..io.world_tables import WORLD_TABLES, world_document
from ..kernels import layout
from ..sweeps.keys import Key, materialize, parse_path, resolve
from .record import FitInputError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

_CONTEXT = ErrorContext("fit", PRESET_SCHEMA)  # its DocumentErrors become FitInputErrors


@dataclass(frozen=True)
class Unknown:
    """One fitted number: its key, start value, bounds [lower, upper] and scale (all in its unit).

    ``scale`` (|start|, or 1 for a start of 0) makes the optimizer's variables
    dimensionless (x = value / scale) and sets the finite-difference step.
    """

    key: Key
    start: float
    lower: float
    upper: float
    scale: float

    @property
    def name(self) -> str:
        return self.key.text


def base_document(base: str | os.PathLike | Preset) -> tuple[Preset, dict]:
    """The base preset (a shipped name, a .toml path, or a Preset loaded from one) and its TOML document."""
    source = base.source if isinstance(base, Preset) else base
    try:
        preset = base if isinstance(base, Preset) else load_preset(base)
        text = str(source)
        if isinstance(source, os.PathLike) or looks_like_path(text):
            path = Path(source)
        else:
            path = preset_dir() / f"{text.removeprefix(BUILTIN_PREFIX)}.toml"
        raw = tomllib.loads(path.read_bytes().decode("utf-8"))
    except PresetError as exc:
        raise FitInputError(f"the base preset cannot be used: {exc}") from None
    except (OSError, ValueError) as exc:
        raise FitInputError(f"{source}: cannot read the base preset's file ({exc})") from None
    return preset, raw


def with_params(preset: Preset, raw: dict, params: ArmParams) -> tuple[Preset, dict]:
    """The base preset and document with all of ``params`` in its [params] table and its world's tables
    (those replace the base's: `io.world_tables.world_document`)."""
    doc = {k: v for k, v in copy.deepcopy(raw).items() if k not in WORLD_TABLES}
    doc.update(world_document(params))
    try:
        return preset_from_raw(doc, preset.source, preset.name), doc
    except PresetError as exc:
        raise FitInputError(f"the base preset with these parameters cannot be used: {exc}") from None


def _bounds(key: Key, preset: Preset) -> tuple[float, float]:
    """The schema's bounds of a key's value, and the rules between fields that bound it."""
    leaf = key.leaf
    lower, upper = -MAX_MAGNITUDE, MAX_MAGNITUDE
    if getattr(leaf, "ge", None) is not None:
        lower = max(lower, float(leaf.ge))
    if getattr(leaf, "gt", None) is not None:  # a bound the value may not reach: just inside it
        lower = max(lower, math.nextafter(float(leaf.gt), math.inf) + 1e-12 * max(1.0, abs(leaf.gt)))
    if getattr(leaf, "le", None) is not None:
        upper = min(upper, float(leaf.le))
    if getattr(leaf, "lt", None) is not None:
        upper = min(upper, math.nextafter(float(leaf.lt), -math.inf))
    path = key.path
    is_length = isinstance(path[-1], int) and path[-1] < 3
    if is_length and path[:2] in (("initial", "q0"), ("params", "rest_pose")):
        lower = max(lower, preset.params.min_length * (1 + 1e-12))  # a section longer than min_length
    return lower, upper


def _expand(text: str, raw: dict) -> list[str]:
    """A key, or each entry's key if it names an array of numbers."""
    path = parse_path(text)
    if path is None:
        return [text]  # `resolve` says what is wrong with it
    try:
        value = materialize(raw, path)
    except LookupError:
        return [text]
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value):
        return [f"{text}[{i}]" for i in range(len(value))]
    return [text]


def resolve_unknowns(
    texts: list[str],
    preset: Preset,
    raw: dict,
    start: dict[str, float] | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    inputs_from_schedule: bool = True,
) -> tuple[Unknown, ...]:
    """The unknowns named by ``texts`` (sweep keys, arrays expanded), checked. Raises `FitInputError`.

    ``start``: start values by key (default: the base preset's); ``bounds``:
    (lower, upper) by key, inside the schema's bounds (an array's key bounds
    each entry).
    """
    start, bounds = dict(start or {}), dict(bounds or {})
    names = [name for text in texts for name in _expand(text.strip(), raw)]
    if not names:
        raise FitInputError("no keys to fit (e.g. params.stiffness,params.damping)")
    unknowns: list[Unknown] = []
    for name in names:
        try:
            key = resolve(_CONTEXT, (), name, raw)
        except DocumentError as exc:
            raise FitInputError(str(exc)) from None
        if key.target.kind == "generic" or (key.target.kind == "table" and not inputs_from_schedule):
            what = "the data's inputs" if key.target.kind == "table" else "the simulator's parameters"
            raise FitInputError(
                f"fit: {name}: not one of {what} (allowed: params.*, initial.q0[i], initial.qd0[i]"
                + (
                    ", inputs.tauN[i].value/end_value/amplitude/frequency/phase)"
                    if inputs_from_schedule
                    else ")"
                )
            )
        if any(u.name == name for u in unknowns):
            raise FitInputError(f"fit: {name}: named twice")
        lower, upper = _bounds(key, preset)
        schema = (lower, upper)
        user = bounds.get(name) or bounds.get(_array_key(name)) or schema
        if not (schema[0] <= user[0] < user[1] <= schema[1]):
            raise FitInputError(
                f"fit: {name}: bounds [{user[0]!r}, {user[1]!r}] are not inside the allowed "
                f"[{schema[0]:.6g}, {schema[1]:.6g}] (lower < upper)"
            )
        value = float(start[name] if name in start else materialize(raw, key.path))
        if not (user[0] <= value <= user[1]):
            raise FitInputError(
                f"fit: {name}: start value {value!r} is outside its bounds [{user[0]:.6g}, {user[1]:.6g}]"
            )
        scale = abs(value) if value != 0.0 else 1.0
        unknowns.append(Unknown(key, value, float(user[0]), float(user[1]), scale))
    unused = set(start) - {u.name for u in unknowns}
    unused |= set(bounds) - {u.name for u in unknowns} - {_array_key(u.name) for u in unknowns}
    if unused:
        raise FitInputError(f"fit: start values or bounds for keys that are not fitted: {sorted(unused)}")
    fitted = {format_path(u.key.path[:2]) for u in unknowns}
    if {"params.mass", "params.section_masses"} <= fitted:
        raise FitInputError("fit: fit params.mass or params.section_masses, not both (they must agree)")
    if "params.section_masses" in fitted and preset.params.mass_distribution == "uniform":
        raise FitInputError(
            "fit: params.section_masses: the base preset's mass_distribution is 'uniform', which does not "
            "use them (allowed with mass_distribution = 'per_section')"
        )
    return tuple(unknowns)


def _array_key(name: str) -> str:
    return name.rsplit("[", 1)[0] if name.endswith("]") else name


def fill_vectors(
    unknowns: tuple[Unknown, ...],
    values: np.ndarray,
    y0: np.ndarray,
    pvec: np.ndarray,
    table: np.ndarray,
    derived_section_masses: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(y0s, pvecs, tables) for runs with these values (n, n_unknowns), from the base's arrays.

    As `sweeps.fast_inputs` writes them: a mass whose section masses follow it
    (``derived_section_masses``: the base gives none) sets them to a third each;
    fitted section masses set the total mass.
    """
    n = values.shape[0]
    y0s, pvecs, tables = np.tile(y0, (n, 1)), np.tile(pvec, (n, 1)), np.tile(table, (n, 1, 1))
    section = slice(layout.P_SECTION_MASS, layout.P_SECTION_MASS + 3)
    for j, u in enumerate(unknowns):
        target = u.key.target
        if target.kind == "param":
            pvecs[:, target.slot] = values[:, j]
            if target.slot == layout.P_MASS and derived_section_masses:
                pvecs[:, section] = (values[:, j] / 3.0)[:, None]
        elif target.kind == "state":
            y0s[:, target.slot] = values[:, j]
        else:
            tables[:, target.row, target.slot] = values[:, j]
    if any(u.key.path[:2] == ("params", "section_masses") for u in unknowns):
        pvecs[:, layout.P_MASS] = pvecs[:, section].sum(axis=1)
    return y0s, pvecs, np.ascontiguousarray(tables)
