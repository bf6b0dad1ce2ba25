"""The live arm's parameter history: which `ArmParams` were in force at each recorded row.

A slider drag posts one parameter change per event, thousands in a long
drag, so the log is not bounded by a count (that would drop the entries the
oldest rows still need and attribute later parameters to them). It is
trimmed against the recording instead: `trim` keeps the entry in force at
the oldest row the recorder still holds, and every later one. Changes at
the same simulated time (a drag while paused) replace each other, since
only the last of them was ever in force at a row.
"""

from __future__ import annotations

from collections import deque

from ..core.params import ArmParams


class ParamLog:
    """(simulated time [s], parameters from then on) pairs, oldest first; never empty."""

    def __init__(self, params: ArmParams) -> None:
        self._entries: deque[tuple[float, ArmParams]] = deque([(0.0, params)])

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self, params: ArmParams) -> None:
        """Start afresh with ``params`` in force from t = 0 (a reset)."""
        self._entries.clear()
        self._entries.append((0.0, params))

    def change(self, t: float, params: ArmParams) -> None:
        """``params`` are in force from simulated time t [s] on (t never decreases between resets)."""
        if self._entries[-1][0] == t:
            self._entries.pop()
        self._entries.append((t, params))

    def at(self, t: float) -> ArmParams:
        """The parameters in force at simulated time t [s]: the last change at or before it."""
        chosen = self._entries[0][1]
        for t_change, params in self._entries:
            if t_change > t:
                break
            chosen = params
        return chosen

    def trim(self, t_oldest: float) -> None:
        """Forget what no row at or after t_oldest [s] (the oldest row held) can need."""
        entries = self._entries
        while len(entries) > 1 and entries[1][0] <= t_oldest:
            entries.popleft()
