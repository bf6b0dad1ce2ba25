"""Pacing of the live engine: simulated time follows wall-clock time times a speed factor.

`Pacer` says how many physics samples are due at a wall-clock instant, and
measures the real-time factor actually achieved. If the simulation falls more
than ``max_lag`` seconds (wall) behind, after a stall (GC, a busy machine) or
in a stretch too stiff to keep up, it re-synchronises: the backlog is dropped
instead of raced through, and ``resyncs`` counts it. Not thread-safe: the
engine calls it from its own thread and reads ``resyncs`` under its lock.
"""

from __future__ import annotations

import math
from collections import deque


class Pacer:
    def __init__(self, dt: float, max_lag: float, max_due: int, window: float):
        self.dt = dt  # [s] simulated time per sample
        self.max_lag = max_lag  # [s] of wall time behind before re-synchronising
        self.max_due = max_due  # samples per call at most (and when unpaced)
        self.window = window  # [s] of wall time over which the real-time factor is measured
        self.resyncs = 0
        self._wall_ref: float | None = None
        self._sample_ref = 0
        self._history: deque[tuple[float, float]] = deque()  # (wall time, simulated time)

    def restart(self) -> None:
        """Start pacing afresh from the next call (after a pause, a speed change, a reset)."""
        self._wall_ref = None

    def clear(self) -> None:
        """Forget the measured real-time factor too (a reset)."""
        self._wall_ref = None
        self._history.clear()

    def due(self, now: float, sample: int, speed: float) -> int:
        """Samples to integrate at wall time ``now`` [s] when ``sample`` samples are done."""
        if math.isinf(speed):
            return self.max_due
        if self._wall_ref is None:
            self._wall_ref, self._sample_ref = now, sample
        target = self._sample_ref + speed * (now - self._wall_ref) / self.dt
        if target - sample > speed * self.max_lag / self.dt:
            self.resyncs += 1
            self._wall_ref, self._sample_ref = now, sample
            return 0
        return min(int(target - sample), self.max_due)

    def record(self, now: float, t_sim: float) -> None:
        """Note that simulated time ``t_sim`` [s] was reached at wall time ``now`` [s]."""
        self._history.append((now, t_sim))
        while self._history and now - self._history[0][0] > self.window:
            self._history.popleft()

    def realtime_factor(self) -> float:
        """Simulated seconds per wall second over the last ``window`` (0 without two points)."""
        if len(self._history) < 2:
            return 0.0
        (w0, s0), (w1, s1) = self._history[0], self._history[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0
