"""A run's time grid: `grid_intervals`, the one rule for t_end and dt, and its `MAX_SAMPLES` limit."""

from __future__ import annotations

import math

import numpy as np

MAX_SAMPLES = 5_000_000  # samples per run, round(t_end / dt) + 1


class TimeGridError(ValueError):
    """A t_end / dt pair that gives no grid; ``key`` names the one at fault ("t_end" or "dt")."""

    def __init__(self, message: str, key: str):
        super().__init__(message)
        self.key = key


def grid_intervals(t_end: float, dt: float) -> int:
    """The number of dt intervals in [0, t_end], checked: the one rule for a run's time grid.

    Raises `TimeGridError` unless both are finite numbers > 0 [s], dt <= t_end,
    t_end is a whole multiple of dt (to 1e-9 relative) and the grid has at most
    `MAX_SAMPLES` samples. Preset files are checked with it too.
    """
    for name, x in (("t_end", t_end), ("dt", dt)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
            raise TimeGridError(f"{name} must be a finite number > 0 s, got {x!r}", name)
    if dt > t_end:
        raise TimeGridError(f"dt = {dt} s is longer than t_end = {t_end} s", "dt")
    ratio = t_end / dt  # may be inf for a tiny dt
    if not ratio < MAX_SAMPLES - 0.5:  # i.e. round(ratio) + 1 > MAX_SAMPLES
        samples = f"{round(ratio) + 1:,}" if ratio < 1e15 else f"about {ratio:.3g}"
        samples = samples if math.isfinite(ratio) else "too many"
        raise TimeGridError(
            f"t_end = {t_end} s with dt = {dt} s gives {samples} samples, more than "
            f"MAX_SAMPLES = {MAX_SAMPLES:,}: raise dt or shorten t_end",
            "t_end",
        )
    n = round(ratio)
    if abs(n * dt - t_end) > 1e-9 * t_end:
        raise TimeGridError(f"t_end = {t_end} s is not a whole multiple of dt = {dt} s", "t_end")
    return n


def time_grid(t_end: float, dt: float) -> np.ndarray:
    """The sample times 0, dt, ..., t_end [s], checked by `grid_intervals`."""
    return np.arange(grid_intervals(t_end, dt) + 1) * dt
