"""The live arm's parameter history: which `ArmParams` (and which pull) were in force at each recorded row.

A slider drag posts one parameter change per event, thousands in a long
drag, so the log is not bounded by a count (that would drop the entries the
oldest rows still need and attribute later parameters to them). It is
trimmed against the recording instead: `trim` keeps the entry in force at
the oldest row the recorder still holds, and every later one. A change that
no recorded row saw alone (the next one came before the next row, as in a
drag while paused) is replaced by the next, so the log holds at most one
entry per recorded row (about 1 kB each) plus one. The same log, of the
pull's slots of the parameter vector, says which pull acted at each row.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class ParamLog(Generic[T]):
    """(simulated time [s], physics sample, parameters from then on), oldest first; never empty.

    Rows are recorded at the physics samples that are multiples of
    ``record_every``, sample s at simulated time s * dt [s].
    """

    def __init__(self, params: T, dt: float, record_every: int) -> None:
        self._dt = dt
        self._record_every = record_every
        self._entries: deque[tuple[float, int, T]] = deque([(0.0, 0, params)])

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def last(self) -> T:
        """The parameters in force from the last change on."""
        return self._entries[-1][2]

    def copy(self) -> ParamLog[T]:
        """An independent copy (a deque copy: quick under the engine's lock; the values are immutable)."""
        out = ParamLog(self._entries[0][2], self._dt, self._record_every)
        out._entries = self._entries.copy()
        return out

    def change(self, sample: int, params: T) -> None:
        """``params`` are in force from physics sample ``sample`` on (never earlier than the last change)."""
        last = self._entries[-1][1]
        next_row = -(-last // self._record_every) * self._record_every  # first row at or after it
        if next_row >= sample:  # no row was recorded under the last change alone
            self._entries.pop()
        self._entries.append((sample * self._dt, sample, params))

    def at(self, t: float) -> T:
        """The parameters in force at simulated time t [s]: the last change at or before it."""
        chosen = self._entries[0][2]
        for t_change, _, params in self._entries:
            if t_change > t:
                break
            chosen = params
        return chosen

    def spanning(self, t_first: float, t_last: float) -> tuple[tuple[float, T], ...]:
        """(time of the change [s], parameters) of every entry in force at some time in [t_first, t_last]:
        the one in force at t_first, then each later change up to t_last; oldest first."""
        out = [(t, params) for t, _, params in self._entries if t_first < t <= t_last]
        return ((t_first, self.at(t_first)), *out)

    def trim(self, t_oldest: float) -> None:
        """Forget what no row at or after t_oldest [s] (the oldest row held) can need."""
        entries = self._entries
        while len(entries) > 1 and entries[1][0] <= t_oldest:
            entries.popleft()
