"""The admissible domain of every number the package takes, each limit written once.

Whatever reads a number (the model functions, a preset file, a sweep value, a
live command) checks it against these, so a limit cannot differ between two
doors. `MIN_SECTION_LENGTH` is the default of `ArmParams.min_length`; the rule
"every section is longer than min_length" is `short_section` (MODEL.md: the
model divides by d_i, and the mass matrix loses rank as d_i -> 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class FieldError(ValueError):
    """A ValueError about one field of a dataclass; ``field`` names it."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


MAX_MAGNITUDE = 1e6
"""Largest |number| in a preset, a sweep value or a live command (state, rates, torques) [SI units]: far
beyond any arm, and small enough that every product the kernels form stays finite."""

RECORDING_SAMPLES = 360_000
"""Samples the live app's recording keeps (30 min at 200 Hz): whatever it records, `io.run_csv` must read
back, so its limits are derived from this."""

MIN_SECTION_LENGTH = 0.01
"""Default smallest admissible section length [m] (`ArmParams.min_length`)."""


def first_short_sections(lengths: Sequence[float] | np.ndarray, min_length: float | np.ndarray) -> np.ndarray:
    """Per row of ``lengths`` (shape (..., k), k >= 3: its first 3 entries are d1, d2, d3 [m]), the index
    of the first section not above the row's ``min_length`` [m] (a number, or shape (...)), else -1.

    "Not above" so that NaN counts as too short. The batch form of `short_section`
    (a sweep checks a chunk of runs at once).
    """
    d = np.asarray(lengths, dtype=float)[..., :3]
    short = ~(d > np.asarray(min_length, dtype=float)[..., None])
    return np.where(short.any(axis=-1), short.argmax(axis=-1), -1)


def short_section(lengths: Sequence[float] | np.ndarray, min_length: float) -> int | None:
    """The index of the first section length [m] (of the first 3 of ``lengths``) that is not above
    ``min_length`` [m], or None."""
    i = int(first_short_sections(lengths, min_length))
    return None if i < 0 else i


def short_section_message(
    lengths: Sequence[float] | np.ndarray, i: int, bound: str, min_length: float
) -> str:
    """What to say of section ``i`` found by `short_section`; ``bound`` names the limit as the reader knows
    it (``"min_length"``, ``"params.min_length"``)."""
    return f"section length d{i + 1} = {float(lengths[i])} m must be > {bound} = {min_length} m"


def finite_tuple(name: str, value, length: int) -> tuple[float, ...]:
    """``value`` as ``length`` finite floats; a `FieldError` naming ``name`` otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise FieldError(name, f"{name} must be a sequence of {length} numbers, got {value!r}") from None
    if arr.shape != (length,):
        raise FieldError(name, f"{name} must have {length} entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise FieldError(name, f"{name} must be finite, got {arr.tolist()}")
    return tuple(float(x) for x in arr)


def finite_float(name: str, value) -> float:
    """``value`` as a finite float; a `FieldError` naming ``name`` otherwise."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise FieldError(name, f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise FieldError(name, f"{name} must be finite, got {x}")
    return x
