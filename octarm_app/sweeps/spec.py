"""Sweep files: what to vary in a base preset, and how to draw the runs.

A sweep file is TOML::

    base = "paper_step_extension"     # a shipped preset's name, or a preset file (relative to this file)
    description = "one line"          # optional
    [sweep]
    method = "grid"                   # "grid" | "random" | "latin_hypercube"
    samples = 1000                    # random / latin_hypercube only
    seed = 1                          # random / latin_hypercube (default 0)
    [[sweep.axis]]
    key = "params.mass"               # a numeric key of the base preset
    values = [0.5, 1.0, 2.0]          # grid: the values
    [[sweep.axis]]
    key = "inputs.tau3[0].value"
    range = [0.5e-4, 2.0e-4]          # random / latin_hypercube: drawn in [low, high]
    [outputs]
    trajectory_every = 0.05           # optional [s]: keep every so many seconds of each trajectory
    [run]                             # optional: change the base preset's [run] for every run
    t_end = 5.0                       # [s]; also dt [s] and method ("rk4" | "adaptive" | "implicit" |
                                      # "scipy")

It is decoded like a preset (`octarm_app.io.schema`): msgspec Structs whose
annotations are the schema, and a `SweepError` that names the file, the key
path and what is allowed, e.g. ``s.toml: sweep.axis[1].key: params.mas: unknown
key (allowed: keys mass, radius, ...)``.

Runs (`SweepSpec.values`, one row per run, one column per axis):

- grid: the Cartesian product of the axes' values, the first axis slowest;
- random: ``numpy.random.default_rng(seed).uniform(low, high, (samples, axes))``;
- latin_hypercube: ``scipy.stats.qmc.LatinHypercube(d=axes, rng=seed)``'s
  ``samples`` points, scaled to the ranges (each axis's range is cut into
  ``samples`` equal strata, one point in each).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import sys
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

import msgspec
import msgspec.inspect as mi
import numpy as np
from msgspec import Meta

from ..core.preset import Preset
from ..io.presets import (
    BUILTIN_PREFIX,
    PresetError,
    load_preset,
    looks_like_path,
    preset_dir,
    preset_from_raw,
)
from ..io.schema import ErrorContext, Table, decode
from ..kernels.layout import Method
from .keys import Key, plain, resolve

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

MAX_SWEEP_RUNS = 10_000_000  # runs in one sweep
SWEEP_FOLDER = "sweeps"  # shipped sweep files: static_presets/sweeps/NAME.toml

SweepMethod = Literal["grid", "random", "latin_hypercube"]


class SweepError(PresetError):
    """A sweep file that cannot be found or read; the message names the file, the key and what is allowed."""


class _Axis(Table, frozen=True):
    key: Annotated[str, Meta(description="a numeric key of the base preset, e.g. params.mass, initial.q0[2]")]
    values: (
        Annotated[tuple[float, ...], Meta(min_length=1, description="grid: an array of numbers")] | None
    ) = None
    range: (
        Annotated[tuple[float, float], Meta(description="random / latin_hypercube: [low, high]")] | None
    ) = None


class _Sweep(Table, frozen=True):
    axis: Annotated[tuple[_Axis, ...], Meta(min_length=1, description="one [[sweep.axis]] table per key")]
    method: Annotated[SweepMethod, Meta(description="how runs are drawn")] = "grid"
    samples: (
        Annotated[
            int,
            Meta(
                gt=0, le=MAX_SWEEP_RUNS, description=f"random / latin_hypercube: runs, 1..{MAX_SWEEP_RUNS:,}"
            ),
        ]
        | None
    ) = None
    seed: Annotated[int, Meta(ge=0, description="random / latin_hypercube: an integer >= 0")] = 0


class _Outputs(Table, frozen=True):
    trajectory_every: (
        Annotated[float, Meta(gt=0, description="a number > 0 [s], a whole multiple of the base's run.dt")]
        | None
    ) = None


class _RunOverride(Table, frozen=True):
    t_end: Annotated[float, Meta(gt=0, description="the runs' duration, a number > 0 [s]")] | None = None
    dt: Annotated[float, Meta(gt=0, description="the runs' time step, a number > 0 [s]")] | None = None
    method: Annotated[Method, Meta(description="the runs' integrator")] | None = None


class _SweepDocument(Table, frozen=True):
    base: Annotated[
        str, Meta(description="a shipped preset's name, or a preset file's path (relative to this file)")
    ]
    sweep: Annotated[_Sweep, Meta(description="the keys and how runs are drawn")]
    description: Annotated[str, Meta(description="a one-line string")] = ""
    outputs: Annotated[_Outputs, Meta(description="what is stored besides the summary")] = msgspec.field(
        default_factory=_Outputs
    )
    run: Annotated[_RunOverride, Meta(description="the base preset's [run] settings to change")] = (
        msgspec.field(default_factory=_RunOverride)
    )


SWEEP_SCHEMA = mi.type_info(_SweepDocument)


@dataclass(frozen=True, eq=False)
class SweepSpec:
    """A sweep file, read and checked.

    Attributes
    ----------
    source : str
        The file's path, or "builtin:sweeps/NAME" for a shipped one.
    document : dict
        The file as parsed (its TOML tables; JSON-ready).
    base : Preset
        The base preset.
    base_raw : dict
        The base preset file's TOML document, which runs edit.
    base_sha256 : str
        SHA-256 of the base preset file's bytes.
    keys : tuple of Key
        The swept keys, in the file's order.
    method : {"grid", "random", "latin_hypercube"}
    samples : int or None
    seed : int
    trajectory_every : float or None
        Output spacing of the stored trajectories [s]; None: none stored.
    """

    source: str
    name: str
    description: str
    document: dict
    base: Preset
    base_raw: dict
    base_sha256: str
    keys: tuple[Key, ...]
    method: SweepMethod
    samples: int | None
    seed: int
    trajectory_every: float | None
    _axes: tuple[tuple[float, ...], ...] = field(repr=False)

    @property
    def n_runs(self) -> int:
        if self.method == "grid":
            return math.prod(len(v) for v in self._axes)
        assert self.samples is not None
        return self.samples

    @cached_property
    def values(self) -> np.ndarray:
        """The runs' values, shape (n_runs, n_keys), run i in row i."""
        d = len(self.keys)
        if self.method == "grid":
            out = np.array(list(itertools.product(*self._axes)), dtype=float).reshape(-1, d)
        else:
            low = np.array([a[0] for a in self._axes])
            high = np.array([a[1] for a in self._axes])
            if self.method == "random":
                out = np.random.default_rng(self.seed).uniform(low, high, size=(self.n_runs, d))
            else:
                from scipy.stats import qmc  # deferred: scipy.stats loads in 0.3 s, only LHS needs it

                unit = qmc.LatinHypercube(d=d, rng=self.seed).random(self.n_runs)
                out = qmc.scale(unit, low, high)
        out = np.ascontiguousarray(out, dtype=float)
        out.setflags(write=False)
        return out


def _read_text(path: Path, source: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise SweepError(f"{source}: no such sweep file") from None
    except IsADirectoryError:
        raise SweepError(f"{source}: is a folder, not a sweep file") from None
    except OSError as exc:
        raise SweepError(f"{source}: cannot read ({exc.strerror})") from None


def _base(ctx: ErrorContext, base: str, folder: Path | None, run: _RunOverride) -> tuple[Preset, dict, str]:
    """The base preset (with the [run] overrides), its TOML document and the SHA-256 of its file."""
    if looks_like_path(base):
        path = Path(base)
        if not path.is_absolute() and folder is not None:
            path = folder / path
    else:
        path = preset_dir() / f"{base.removeprefix(BUILTIN_PREFIX)}.toml"
    try:
        preset = load_preset(path if looks_like_path(base) else base)
    except PresetError as exc:
        raise ctx.error(("base",), f"the base preset cannot be used: {exc}", "") from None
    data = path.read_bytes()
    raw = tomllib.loads(data.decode("utf-8"))
    changes = {k: v for k, v in msgspec.structs.asdict(run).items() if v is not None}
    if changes:
        raw["run"] = {**raw.get("run", {}), **changes}
        try:
            preset = preset_from_raw(raw, preset.source, preset.name)
        except PresetError as exc:
            key = next(iter(changes))
            raise ctx.error(("run", key), f"the base preset with this [run] is invalid: {exc}", "") from None
    return preset, raw, hashlib.sha256(data).hexdigest()


def parse_sweep(text: str, source: str, name: str, folder: Path | None = None) -> SweepSpec:
    """A `SweepSpec` from a sweep file's text; ``folder`` resolves a relative ``base`` path."""
    ctx = ErrorContext(source, SWEEP_SCHEMA, SweepError)
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:
        raise SweepError(f"{source}: not valid TOML: {exc}") from None
    doc = decode(ctx, raw, _SweepDocument)
    preset, base_raw, sha = _base(ctx, doc.base, folder, doc.run)
    sweep = doc.sweep
    keys: list[Key] = []
    axes: list[tuple[float, ...]] = []
    for i, axis in enumerate(sweep.axis):
        where = ("sweep", "axis", i)
        key = resolve(ctx, where + ("key",), axis.key, base_raw)
        if any(k.text == key.text for k in keys):
            raise ctx.error(where + ("key",), f"{axis.key} is swept twice", "each key once")
        keys.append(key)
        if sweep.method == "grid":
            if axis.values is None:
                raise ctx.error(where + ("values",), "a grid axis needs values", "an array of numbers")
            if axis.range is not None:
                raise ctx.error(where + ("range",), "a grid axis takes values, not a range", "")
            axes.append(axis.values)
        else:
            if axis.range is None:
                raise ctx.error(where + ("range",), f"a {sweep.method} axis needs a range", "[low, high]")
            if axis.values is not None:
                raise ctx.error(where + ("values",), f"a {sweep.method} axis takes a range, not values", "")
            low, high = axis.range
            if not low < high:
                raise ctx.error(where + ("range",), f"low = {low} must be < high = {high}", "[low, high]")
            axes.append(axis.range)
    if sweep.method == "grid":
        if sweep.samples is not None:
            raise ctx.error(("sweep", "samples"), "only for random and latin_hypercube", "")
        n = math.prod(len(v) for v in axes)
        if n > MAX_SWEEP_RUNS:
            raise ctx.error(("sweep", "axis"), f"the grid has {n:,} runs, more than {MAX_SWEEP_RUNS:,}", "")
    elif sweep.samples is None:
        raise ctx.error(("sweep", "samples"), f"required with method = {sweep.method!r}")
    every = doc.outputs.trajectory_every
    if every is not None:
        stride = every / preset.dt
        if abs(stride - round(stride)) > 1e-9 * stride or round(stride) < 1:
            raise ctx.error(
                ("outputs", "trajectory_every"),
                f"{every} s is not a whole multiple of the base preset's run.dt = {preset.dt} s",
            )
    description = " ".join(doc.description.split())
    return SweepSpec(
        source=source,
        name=name,
        description=description,
        document=plain(doc),
        base=preset,
        base_raw=base_raw,
        base_sha256=sha,
        keys=tuple(keys),
        method=sweep.method,
        samples=sweep.samples,
        seed=sweep.seed,
        trajectory_every=every,
        _axes=tuple(axes),
    )


def sweep_dir() -> Path:
    """The folder of the shipped sweep files."""
    return preset_dir() / SWEEP_FOLDER


def sweep_names() -> list[str]:
    """Names of the shipped sweep files, sorted."""
    folder = sweep_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def load_sweep(name_or_path: str | os.PathLike) -> SweepSpec:
    """A shipped sweep by bare name (e.g. "workspace_map"), or the sweep file at a path."""
    if isinstance(name_or_path, os.PathLike) or looks_like_path(str(name_or_path)):
        path = Path(name_or_path)
        source, name = str(path), path.stem
    else:
        name = str(name_or_path).removeprefix(BUILTIN_PREFIX)
        if name not in sweep_names():
            shipped = ", ".join(sweep_names()) or "none"
            raise SweepError(
                f"unknown sweep {name!r} (shipped sweeps: {shipped}; or give the path of a .toml file)"
            )
        path = sweep_dir() / f"{name}.toml"
        source = f"{BUILTIN_PREFIX}{SWEEP_FOLDER}/{name}"
    data = _read_text(path, source)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SweepError(f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_sweep(text, source, name, path.parent)
