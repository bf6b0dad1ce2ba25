"""A bounded record of a live simulation: a preallocated ring buffer.

Memory is fixed at construction (``capacity`` rows of float64, one recorded
sample each, columns as `kernels.layout.SAMPLE_COLUMNS` then
`kernels.layout.CONTROL_COLUMNS`, NaN while no controller runs), so a session left
running for hours never grows; once full, the oldest samples are overwritten
and counted in ``dropped``.
"""

from __future__ import annotations

import numpy as np

from ..core.params import ArmParams
from ..core.trajectory import Trajectory
from ..kernels import arm
from ..kernels.layout import (
    N_CONTROL_COLUMNS,
    N_SAMPLE_COLUMNS,
    SAMPLE_OUTPUTS,
    SAMPLE_Q,
    SAMPLE_QD,
    SAMPLE_T,
    SAMPLE_TAU,
)

ROW_WIDTH = N_SAMPLE_COLUMNS + N_CONTROL_COLUMNS
CONTROL = slice(N_SAMPLE_COLUMNS, ROW_WIDTH)


def sample_rows(
    t: np.ndarray, y: np.ndarray, tau: np.ndarray, control: np.ndarray | None, pvec: np.ndarray
) -> np.ndarray:
    """Rows (k, `ROW_WIDTH`) of k samples: times t [s], states y (k, 12), inputs tau (k, 6), the
    controller's rows (None: NaN, the sliders or the schedule drove), and the outputs of the arm
    ``pvec`` (`kernels.arm.trajectory_outputs_kernel`)."""
    rows = np.empty((t.shape[0], ROW_WIDTH))
    rows[:, CONTROL] = np.nan if control is None else control
    rows[:, SAMPLE_T] = t
    rows[:, SAMPLE_Q] = y[:, :6]
    rows[:, SAMPLE_QD] = y[:, 6:]
    rows[:, SAMPLE_TAU] = tau
    outputs = np.empty((t.shape[0], 5))
    arm.trajectory_outputs_kernel(
        np.ascontiguousarray(y[:, :6]), np.ascontiguousarray(y[:, 6:]), pvec, outputs
    )
    rows[:, SAMPLE_OUTPUTS] = outputs
    return rows


class Recorder:
    """Ring buffer of samples; not thread-safe (the engine guards it with its lock)."""

    def __init__(self, capacity: int):
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2 samples, got {capacity}")
        self._rows = np.empty((capacity, ROW_WIDTH))
        self._next = 0  # index the next row is written to
        self._count = 0
        self._total = 0  # rows appended since the last clear (absolute index of the next row)
        self.dropped = 0
        self.generation = 0  # increments on every clear

    @property
    def capacity(self) -> int:
        return self._rows.shape[0]

    @property
    def nbytes(self) -> int:
        return self._rows.nbytes

    @property
    def full(self) -> bool:
        return self._count == self.capacity

    def __len__(self) -> int:
        return self._count

    def clear(self) -> None:
        self._next = 0
        self._count = 0
        self._total = 0
        self.dropped = 0
        self.generation += 1

    def append(self, rows: np.ndarray) -> None:
        """Append rows (k, `ROW_WIDTH`) in time order."""
        self._total += rows.shape[0]
        overflow = max(0, self._count + rows.shape[0] - self.capacity)
        rows = rows[-self.capacity :]
        k = rows.shape[0]
        first = min(k, self.capacity - self._next)
        self._rows[self._next : self._next + first] = rows[:first]
        self._rows[: k - first] = rows[first:]
        self.dropped += overflow
        self._count = min(self.capacity, self._count + k)
        self._next = (self._next + k) % self.capacity

    def bounds(self) -> tuple[int, int]:
        """Absolute indices [first, end) of the rows held (counted since the last clear)."""
        return self._total - self._count, self._total

    def rows_between(self, a: int, b: int) -> np.ndarray:
        """A copy of the rows with absolute indices [a, b), which must be held (see `bounds`)."""
        first, end = self.bounds()
        if not first <= a <= b <= end:
            raise IndexError(f"rows [{a}, {b}) are not held (held: [{first}, {end}))")
        idx = (self._next - (end - a) + np.arange(b - a)) % self.capacity
        return self._rows[idx]

    def row_at(self, i: int) -> np.ndarray:
        """A copy of the row with absolute index i."""
        return self.rows_between(i, i + 1)[0]

    def latest(self, n: int | None = None) -> np.ndarray:
        """A chronological copy of the last n rows (all rows if n is None)."""
        n = self._count if n is None else min(n, self._count)
        idx = (self._next - n + np.arange(n)) % self.capacity
        return self._rows[idx]

    def to_trajectory(
        self,
        params: ArmParams,
        info: dict | None = None,
        rows: np.ndarray | None = None,
        controlled: bool = False,
    ) -> Trajectory:
        """The held rows (or ``rows``, in this layout) as a `Trajectory`; with the controller's
        columns as its ``control`` if ``controlled``."""
        rows = self.latest() if rows is None else rows
        return Trajectory(
            t=rows[:, SAMPLE_T].copy(),
            q=np.ascontiguousarray(rows[:, SAMPLE_Q]),
            qd=np.ascontiguousarray(rows[:, SAMPLE_QD]),
            tau=np.ascontiguousarray(rows[:, SAMPLE_TAU]),
            params=params,
            info=dict(info or {}),
            outputs=np.ascontiguousarray(rows[:, SAMPLE_OUTPUTS]),
            control=np.ascontiguousarray(rows[:, CONTROL]) if controlled else None,
        )
