"""Piecewise input schedules tau(t) for the six channels.

A `Schedule` holds, per channel, a list of non-overlapping `Segment`s; outside
every segment the input is zero. Channels 1-3 act on the lengths and are
forces [N]; channels 4-6 act on the curvatures [N m^2] (MODEL.md, Units).
The Numba integrators evaluate the schedule from `Schedule.table` with
`kernels.integrators.tau_at`, so no Python runs inside a trajectory.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
from msgspec import Meta

from ..kernels import integrators as ki
from ..kernels import layout
from ..kernels.layout import CHANNEL_NAMES
from .limits import FieldError

SegmentKind = Literal["constant", "step", "ramp", "sine", "smooth_pulse"]
SEGMENT_KIND_CODES = {
    "constant": layout.KIND_CONSTANT,
    "step": layout.KIND_CONSTANT,  # a constant that switches on at `start` (and off at `end`)
    "ramp": layout.KIND_RAMP,
    "sine": layout.KIND_SINE,
    "smooth_pulse": layout.KIND_SMOOTH_PULSE,
}
# In a field's Meta: the field may be +inf (every other number must be finite).
INFINITY_ALLOWED = {"infinity": "allowed"}


class OverlapError(ValueError):
    """Two segments of one channel overlap: ``channel`` (0-5), ``index`` and ``other`` (in that channel)."""

    def __init__(self, channel: int, index: int, other: int, message: str):
        super().__init__(message)
        self.channel, self.index, self.other = channel, index, other


@dataclass(frozen=True)
class Segment:
    """One piece of an input channel, acting on the time window [start, end) [s].

    kind:
        "constant" / "step": ``value`` (a step switches on at ``start``).
        "ramp": linear from ``value`` at ``start`` to ``end_value`` at ``end``.
        "sine": ``value + amplitude * sin(2 pi frequency (t - start) + phase)``.
        "smooth_pulse": ``value`` reached and left with C1 smoothstep edges of
            duration ``rise`` [s] at both ends of the window.
    Units are those of the channel (N or N m^2); frequency [Hz], phase [rad].
    Each field's annotation states its allowed values (a preset file's segment
    tables are decoded against them); `__post_init__` checks them all.
    """

    kind: Annotated[SegmentKind, Meta(description="the segment's shape")] = "constant"
    value: Annotated[float, Meta(description="a finite number [N for tau1-3, N m^2 for tau4-6]")] = 0.0
    start: Annotated[float, Meta(ge=0, description="a number >= 0 [s]")] = 0.0
    end: Annotated[
        float,
        Meta(
            description="a number > start [s], or inf (the default; not for ramp and smooth_pulse)",
            extra=INFINITY_ALLOWED,
        ),
    ] = math.inf
    end_value: Annotated[float, Meta(description="a finite number (ramp's value at end) [N or N m^2]")] = 0.0
    amplitude: Annotated[float, Meta(description="a finite number (sine) [N or N m^2]")] = 0.0
    frequency: Annotated[float, Meta(ge=0, description="a number >= 0 (sine) [Hz]")] = 0.0
    phase: Annotated[float, Meta(description="a finite number (sine) [rad]")] = 0.0
    rise: Annotated[
        float, Meta(ge=0, description="a number in [0, (end - start) / 2] (smooth_pulse edge duration) [s]")
    ] = 0.0

    def __post_init__(self) -> None:
        if self.kind not in SEGMENT_KIND_CODES:
            raise FieldError("kind", f"kind must be one of {tuple(SEGMENT_KIND_CODES)}, got {self.kind!r}")
        for name in ("value", "end_value", "amplitude", "frequency", "phase", "rise", "start"):
            x = getattr(self, name)
            if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x):
                raise FieldError(name, f"{name} must be a finite number, got {x!r}")
        if not isinstance(self.end, (int, float)) or math.isnan(self.end):
            raise FieldError("end", f"end must be a number (or inf), got {self.end!r}")
        if self.start < 0:
            raise FieldError("start", f"start must be >= 0 s, got {self.start}")
        if not self.end > self.start:
            raise FieldError("end", f"end must be > start = {self.start} s, got {self.end}")
        if self.kind in ("ramp", "smooth_pulse") and math.isinf(self.end):
            raise FieldError("end", f"a {self.kind} needs a finite end [s]")
        if self.frequency < 0:
            raise FieldError("frequency", f"frequency must be >= 0 Hz, got {self.frequency}")
        if self.rise < 0 or 2 * self.rise > self.end - self.start:
            raise FieldError(
                "rise",
                f"rise must be in [0, (end - start) / 2] = [0, {(self.end - self.start) / 2}] s, "
                f"got {self.rise}",
            )

    def row(self, channel: int) -> list[float]:
        r = [0.0] * layout.N_COLS
        r[layout.COL_CHANNEL] = channel
        r[layout.COL_KIND] = SEGMENT_KIND_CODES[self.kind]
        r[layout.COL_START] = self.start
        r[layout.COL_END] = self.end
        r[layout.COL_VALUE] = self.value
        r[layout.COL_END_VALUE] = self.end_value
        r[layout.COL_AMPLITUDE] = self.amplitude
        r[layout.COL_FREQUENCY] = self.frequency
        r[layout.COL_PHASE] = self.phase
        r[layout.COL_RISE] = self.rise
        return r

    def to_dict(self) -> dict:
        """Only the fields that differ from the defaults (the preset file form)."""
        defaults = Segment()
        out: dict = {"kind": self.kind}
        for name in ("value", "start", "end", "end_value", "amplitude", "frequency", "phase", "rise"):
            x = getattr(self, name)
            if x != getattr(defaults, name):
                out[name] = x
        return out


@dataclass(frozen=True)
class Schedule:
    """Inputs tau_1..tau_6 over time: per channel, non-overlapping segments."""

    channels: tuple[tuple[Segment, ...], ...] = ((),) * 6
    _table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        channels = tuple(tuple(ch) for ch in self.channels)
        if len(channels) != 6:
            raise ValueError(f"channels must hold 6 channels (tau1..tau6), got {len(channels)}")
        for i, segments in enumerate(channels):
            for seg in segments:
                if not isinstance(seg, Segment):
                    raise ValueError(f"{CHANNEL_NAMES[i]}: segments must be Segment, got {seg!r}")
            ordered = sorted(enumerate(segments), key=lambda item: item[1].start)
            for (ia, a), (ib, b) in itertools.pairwise(ordered):
                if b.start < a.end:
                    raise OverlapError(
                        i,
                        ib,
                        ia,
                        f"{CHANNEL_NAMES[i]}: segments {ia} and {ib} overlap: "
                        f"[{a.start}, {a.end}) and [{b.start}, {b.end}) s",
                    )
        object.__setattr__(self, "channels", channels)
        rows = [seg.row(i) for i, segments in enumerate(channels) for seg in segments]
        table = np.array(rows, dtype=float).reshape(len(rows), layout.N_COLS)
        table.setflags(write=False)
        object.__setattr__(self, "_table", table)

    @classmethod
    def constant(cls, tau: Sequence[float] | np.ndarray) -> Schedule:
        """The same input on every channel for all time."""
        values = np.asarray(tau, dtype=float)
        if values.shape != (6,) or not np.all(np.isfinite(values)):
            raise ValueError(
                f"tau must be 6 finite numbers [N, N, N, N m^2, N m^2, N m^2], got {values.tolist()}"
            )
        return cls(tuple((Segment("constant", float(v)),) if v != 0.0 else () for v in values))

    @property
    def table(self) -> np.ndarray:
        """The (n_segments, N_COLS) float table `kernels.integrators.tau_at` reads."""
        return self._table

    def breakpoints(self, t_end: float = math.inf) -> np.ndarray:
        """Sorted times in (0, t_end) where an input or its slope jumps [s]."""
        times = set()
        for segments in self.channels:
            for seg in segments:
                times.update((seg.start, seg.end))
                if seg.kind == "smooth_pulse" and seg.rise > 0:
                    times.update((seg.start + seg.rise, seg.end - seg.rise))
        return np.array(sorted(t for t in times if 0.0 < t < t_end), dtype=float)

    def __call__(self, t: float) -> np.ndarray:
        """tau(t), shape (6,)."""
        tau = np.empty(6)
        ki.tau_at(float(t), self._table, tau, False)
        return tau

    def to_dict(self) -> dict:
        return {
            name: [seg.to_dict() for seg in segments]
            for name, segments in zip(CHANNEL_NAMES, self.channels)
            if segments
        }

    @classmethod
    def from_dict(cls, data: dict) -> Schedule:
        """Inverse of `to_dict`: {"tau3": [{"kind": "step", "value": 1e-4, "end": 5.0}], ...}."""
        unknown = set(data) - set(CHANNEL_NAMES)
        if unknown:
            raise ValueError(f"unknown channel(s) {sorted(unknown)}; allowed: {CHANNEL_NAMES}")
        return cls(tuple(tuple(Segment(**seg) for seg in data.get(name, ())) for name in CHANNEL_NAMES))


_CONSTANT_ROW = np.array(Segment("constant", 0.0).row(0), dtype=float)


def constant_table(tau: np.ndarray) -> np.ndarray:
    """``Schedule.constant(tau).table`` for 6 finite torques already checked, without building the
    Schedule (a few microseconds instead of ~30): the table of a torque held over one control step."""
    channels = np.flatnonzero(tau)
    table = np.repeat(_CONSTANT_ROW[None, :], channels.size, axis=0)
    table[:, layout.COL_CHANNEL] = channels
    table[:, layout.COL_VALUE] = tau[channels]
    table.setflags(write=False)
    return table
