"""The admissible domain of every number the package takes, each limit written once.

Whatever reads a number (the model functions, a preset file, a sweep value, a
live command) checks it against these, so a limit cannot differ between two
doors. `MIN_SECTION_LENGTH` is the default of `ArmParams.min_length`; the rule
"every section is longer than min_length" is `short_section` (MODEL.md: the
model divides by d_i, and the mass matrix loses rank as d_i -> 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

MAX_MAGNITUDE = 1e6
"""Largest |number| in a preset, a sweep value or a live command (state, rates, torques) [SI units]: far
beyond any arm, and small enough that every product the kernels form stays finite."""

MIN_SECTION_LENGTH = 0.01
"""Default smallest admissible section length [m] (`ArmParams.min_length`)."""


def short_section(lengths: Sequence[float] | np.ndarray, min_length: float) -> int | None:
    """The index of the first section length [m] that is not above ``min_length`` [m], or None."""
    for i, d in enumerate(np.asarray(lengths, dtype=float)[:3]):
        if not d > min_length:  # also catches NaN
            return i
    return None


def short_section_message(
    lengths: Sequence[float] | np.ndarray, i: int, bound: str, min_length: float
) -> str:
    """What to say of section ``i`` found by `short_section`; ``bound`` names the limit as the reader knows
    it (``"min_length"``, ``"params.min_length"``)."""
    return f"section length d{i + 1} = {float(lengths[i])} m must be > {bound} = {min_length} m"
