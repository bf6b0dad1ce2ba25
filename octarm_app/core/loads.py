"""Point forces on the arm: a force fixed in the world's axes at a material point, constant or scheduled.

`PointForce` is one entry of `ArmParams.loads` (docs/world.md, "Point forces"):
its field annotations (msgspec ``Meta``) state the allowed values, as a preset's
``[[loads]]`` entry is decoded against them, and ``__post_init__`` checks the
same rules for a direct construction. A scheduled force's segments join the
run's schedule table (`scheduled_inputs`; `kernels.inputs` evaluates them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from msgspec import Meta

from ..kernels import layout
from .limits import FieldError, finite_tuple
from .schedule import OverlapError, Schedule, Segment

MAX_FORCE = 1e3
"""Largest |F_x| and |F_z| of a point force [N] (each component; |F| <= sqrt(2) * 1e3 N): some 100 times
the weight of the default arm and its largest payloads, beyond which a run only measures how the
integrator fails."""

TIP: tuple[int, float] = (layout.N_SECTIONS, 1.0)
"""Where ``at = "tip"`` is: the end of the last section (section 3, u = 1)."""

Section = Annotated[int, Meta(ge=1, le=layout.N_SECTIONS)]
Fraction = Annotated[float, Meta(ge=0, le=1)]
ForceComponent = Annotated[float, Meta(ge=-MAX_FORCE, le=MAX_FORCE)]


def check_at(name: str, value: Any) -> tuple[int, float]:
    """A point of the arm, (section 1..3, u in [0, 1]), from a pair or ``"tip"``; a `FieldError` otherwise."""
    if isinstance(value, str):
        if value != "tip":
            raise FieldError(name, f"{name} must be 'tip' or (section 1..3, u in [0, 1]), got {value!r}")
        return TIP
    section, u = finite_tuple(name, value, 2)
    if section not in range(1, layout.N_SECTIONS + 1) or not 0.0 <= u <= 1.0:
        raise FieldError(name, f"{name} must be (section 1..3, u in [0, 1]) or 'tip', got {list(value)}")
    return int(section), u


ForceSchedule = tuple[tuple[Segment, ...], tuple[Segment, ...]]
"""A point force's schedule: the segments of F_x, then of F_z (`Segment`, in N)."""
_COMPONENTS = ("x", "z")


def _segment_peak(seg: Segment) -> float:
    """The largest |value| a segment takes [its unit]."""
    if seg.kind == "ramp":
        return max(abs(seg.value), abs(seg.end_value))
    if seg.kind == "sine":
        return abs(seg.value) + abs(seg.amplitude)
    return abs(seg.value)


def check_force_schedule(value: Any) -> ForceSchedule:
    """A `ForceSchedule` from (x segments, z segments) or {"x": [...], "z": [...]} (segments or their
    dicts); each component's segments disjoint and within +-MAX_FORCE. A `FieldError` names the segment."""
    if isinstance(value, dict):
        unknown = set(value) - set(_COMPONENTS)
        if unknown:
            raise FieldError("force", f"a scheduled force has keys 'x' and 'z', got {sorted(unknown)}")
        value = tuple(value.get(c, ()) for c in _COMPONENTS)
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise FieldError("force", f"a force schedule is (x segments, z segments), got {value!r}")
    components = []
    for c, segments in zip(_COMPONENTS, value, strict=True):
        if isinstance(segments, (str, bytes, dict)) or not hasattr(segments, "__len__"):
            raise FieldError(f"force.{c}", f"force.{c} must be an array of segments, got {segments!r}")
        out = []
        for i, seg in enumerate(segments):
            name = f"force.{c}[{i}]"
            try:
                seg = seg if isinstance(seg, Segment) else Segment(**seg)
            except (TypeError, FieldError) as exc:
                raise FieldError(name, f"{name}: {exc}") from None
            if _segment_peak(seg) > MAX_FORCE:
                raise FieldError(name, f"{name} reaches {_segment_peak(seg):g} N; a force component must "
                                 f"stay in [-{MAX_FORCE:g}, {MAX_FORCE:g}] N")  # fmt: skip
            out.append(seg)
        components.append(tuple(out))
    try:
        Schedule((components[0], components[1], (), (), (), ()))  # refuses overlapping segments
    except OverlapError as exc:
        name = f"force.{_COMPONENTS[exc.channel]}[{exc.index}]"
        raise FieldError(name, f"{name} overlaps segment {exc.other} of the same component") from None
    return components[0], components[1]


@dataclass(frozen=True)
class PointForce:
    """A force fixed in the world's axes, applied at one point of the backbone.

    at: (section 1..3, u in [0, 1]), u the fraction of the section's current
    length from its base: (2, 0.5) is the middle of section 2, (3, 1.0) the tip.
    force: (F_x, F_z) [N], each component in [-MAX_FORCE, MAX_FORCE], constant.
    schedule: instead of a constant, the force over time: segments of F_x and
    of F_z (`Segment`s, as the torque inputs have, in N; zero outside every
    segment). A preset writes it ``force = {x = [...], z = [...]}``.
    """

    at: Annotated[
        tuple[Section, Fraction],
        Meta(description="[section 1..3, u in [0, 1]], e.g. [2, 0.5]: mid-section 2"),
    ] = TIP
    force: Annotated[
        tuple[ForceComponent, ForceComponent],
        Meta(description=f"2 numbers (F_x, F_z), each in [-{MAX_FORCE:g}, {MAX_FORCE:g}] [N]"),
    ] = (0.0, 0.0)
    schedule: ForceSchedule | None = None

    def __post_init__(self) -> None:
        force = finite_tuple("force", self.force, 2)
        if max(abs(f) for f in force) > MAX_FORCE:
            raise FieldError("force", f"force components must each be in [-{MAX_FORCE:g}, {MAX_FORCE:g}] N, "
                             f"got {list(force)}")  # fmt: skip
        object.__setattr__(self, "at", check_at("at", self.at))
        object.__setattr__(self, "force", force)
        if self.schedule is not None:
            if force != (0.0, 0.0):
                raise FieldError("force", "a point force is constant (force) or scheduled (schedule), "
                                 f"not both: got force = {list(force)} and a schedule; a constant part "
                                 "is a 'constant' segment of the schedule")  # fmt: skip
            object.__setattr__(self, "schedule", check_force_schedule(self.schedule))

    @classmethod
    def of(cls, item: PointForce | dict) -> PointForce:
        """A point force from itself or its dict (`to_dict`: ``force`` a pair or {"x": [...], "z": [...]})."""
        if isinstance(item, PointForce):
            return item
        if not isinstance(item, dict):
            raise FieldError("loads", f"must be a PointForce (or its dict), got {item!r}")
        fields = dict(item)
        if isinstance(fields.get("force"), dict):
            fields["schedule"] = fields.pop("force")
        return cls(**fields)

    def row(self) -> tuple[float, ...]:
        """Its row of the parameter vector: section (0-based), u, the force in effect, its constant part."""
        return (float(self.at[0] - 1), self.at[1], *self.force, *self.force)

    def schedule_rows(self, r: int) -> list[list[float]]:
        """Its schedule's rows of a schedule table, as point force r (`kernels.inputs`)."""
        if self.schedule is None:
            return []
        channel = layout.LOAD_CHANNEL + 2 * r
        return [seg.row(channel + c) for c, segments in enumerate(self.schedule) for seg in segments]

    def to_dict(self) -> dict:
        if self.schedule is None:
            return {"at": list(self.at), "force": list(self.force)}
        pairs = zip(_COMPONENTS, self.schedule, strict=True)
        force = {c: [seg.to_dict() for seg in segs] for c, segs in pairs if segs}
        return {"at": list(self.at), "force": force}


def load_schedule_table(loads: tuple[PointForce, ...]) -> np.ndarray:
    """The schedule table of the scheduled point forces alone (no torque rows; 0 rows if none is)."""
    rows = [row for r, load in enumerate(loads) for row in load.schedule_rows(r)]
    return np.array(rows, dtype=float).reshape(len(rows), layout.N_COLS)


def with_load_rows(table: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``table`` with the point forces' ``rows`` (`load_schedule_table`) after it, read-only as a
    `Schedule`'s table is (the integrators are compiled for read-only tables); ``table`` itself if
    there are none."""
    if rows.shape[0] == 0:
        return table
    out = np.vstack([table.reshape(-1, layout.N_COLS), rows])
    out.setflags(write=False)
    return out


def load_breakpoints(loads: tuple[PointForce, ...], t_end: float = math.inf) -> np.ndarray:
    """Sorted times in (0, t_end) where a scheduled point force or its slope jumps [s]."""
    times = [np.empty(0)] + [
        Schedule((*load.schedule, (), (), (), ())).breakpoints(t_end)
        for load in loads
        if load.schedule is not None
    ]
    return np.unique(np.concatenate(times))


def scheduled_inputs(
    table: np.ndarray, breaks: np.ndarray, loads: tuple[PointForce, ...], t_end: float = math.inf
) -> tuple[np.ndarray, np.ndarray]:
    """A run's schedule table and breakpoints [s] with the scheduled point forces' rows and breaks added.

    Without a scheduled force ``table`` and ``breaks`` come back as they are.
    """
    rows = load_schedule_table(loads)
    if rows.shape[0] == 0:
        return table, breaks
    return with_load_rows(table, rows), np.unique(np.concatenate([breaks, load_breakpoints(loads, t_end)]))
