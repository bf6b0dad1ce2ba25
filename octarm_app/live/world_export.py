"""The world's columns of a live download: point forces, contact and the pull, row by row.

The live arm's world changes during a session: obstacles are added, moved and
removed, the payload and the contact model change, a pull starts, moves and
ends. `LiveState.param_log` knows the parameters of every recorded row and
`LiveState.pull_log` its pull (the pull's slots of the parameter vector). A
download copies both logs under the engine's lock (a deque copy, microseconds)
and `WorldHistory.block` computes the columns of each chunk of rows with the
kernels (`kernels.world.world_outputs`, `pull_outputs`) outside the lock.

The columns are fixed for the whole file (`world_columns_of`): the most point
forces and obstacles in force at any row, numbered by their place in
``params.loads`` / ``params.obstacles`` at that row (as `octarm-app simulate`
numbers them), then ``pull_fx, pull_fz`` if a pull acted at some row. Where a
load or an obstacle did not exist at a row, its cells are empty: NaN, written
``nan`` (as the controller's columns while the sliders drove); the pull's
force is 0 while no pull acts. A recording whose rows never had a load, an
obstacle or a pull has no world columns, and its download does no more work
than before the world existed.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..core.params import ArmParams
from ..io.trajectory_csv import world_columns_of, world_values
from ..kernels import layout
from ..kernels.world import pull_outputs
from .param_log import ParamLog
from .world import PullSlots

ABSENT = (
    "nan where that load or obstacle did not exist at the row; loads and obstacles are numbered by "
    "their place in params.loads / params.obstacles at each row (the events record every change); "
    "pull_fx, pull_fz are 0 while no pull acts"
)


def _times(entries: tuple[tuple[float, object], ...]) -> np.ndarray:
    return np.array([t for t, _ in entries], dtype=float)


class WorldHistory:
    """The world in force over a span of recorded rows, and its CSV columns (see the module)."""

    def __init__(
        self, params: tuple[tuple[float, ArmParams], ...], pulls: tuple[tuple[float, PullSlots], ...]
    ) -> None:
        """``params``, ``pulls``: (time [s] from which it is in force, value), oldest first
        (`ParamLog.spanning` of the span's first and last row)."""
        self._param_times, self._params = _times(params), tuple(p for _, p in params)
        self._pull_times, self._pulls = _times(pulls), tuple(p for _, p in pulls)
        self.loads = max(len(p.loads) for p in self._params)
        self.obstacles = max(len(p.obstacles) for p in self._params)
        self.pull = any(slots[0] != 0.0 for slots in self._pulls)  # slots[0]: P_PULL, 1.0 while one acts
        self.columns = world_columns_of(self.loads, self.obstacles, self.pull)
        self._vectors: dict[int, np.ndarray] = {}  # params index -> its parameter vector

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.columns)

    @property
    def width(self) -> int:
        return len(self.columns)

    def describe(self) -> dict | None:
        """What the sidecar says of the world's columns (None without any)."""
        if not self.width:
            return None
        return {"loads": self.loads, "obstacles": self.obstacles, "pull": self.pull, "absent": ABSENT}

    def block(self, rows: np.ndarray) -> np.ndarray:
        """The world's columns (k, `width`) of recorded rows (k, >= `layout.N_SAMPLE_COLUMNS`), each row
        computed with the parameters and the pull in force at its time."""
        t = rows[:, layout.SAMPLE_T]
        # As `ParamLog.at`: the last change at or before each row's time.
        which = np.searchsorted(self._param_times, t, side="right") - 1
        pulled = np.searchsorted(self._pull_times, t, side="right") - 1
        which, pulled = np.maximum(which, 0), np.maximum(pulled, 0)
        cuts = np.flatnonzero((np.diff(which) != 0) | (np.diff(pulled) != 0)) + 1
        out = np.full((rows.shape[0], self.width), np.nan)
        for a, b in itertools.pairwise([0, *cuts.tolist(), rows.shape[0]]):
            self._fill(rows[a:b], int(which[a]), int(pulled[a]), out[a:b])
        return out

    def _vector(self, which: int, pulled: int) -> np.ndarray:
        """The parameter vector the engine integrated with: the parameters', with the pull's slots."""
        base = self._vectors.get(which)
        if base is None:
            base = self._vectors[which] = self._params[which].to_vector()
        pvec = base.copy()
        pvec[layout.P_PULL : layout.P_SIZE] = self._pulls[pulled]
        return pvec

    def _fill(self, rows: np.ndarray, which: int, pulled: int, out: np.ndarray) -> None:
        """Fill ``out`` (rows of one segment: one parameter set, one pull) with the kernels' outputs."""
        params = self._params[which]
        pvec = self._vector(which, pulled)
        q = np.ascontiguousarray(rows[:, layout.SAMPLE_Q])
        n_loads, n_obstacles = len(params.loads), len(params.obstacles)
        if n_loads or n_obstacles:
            part = world_values(rows[:, layout.SAMPLE_T], q, rows[:, layout.SAMPLE_QD], params, pvec)
            out[:, : 2 * n_loads] = part[:, : 2 * n_loads]
            start = 2 * self.loads  # the contact columns follow the most loads any row had
            out[:, start : start + 3 * n_obstacles] = part[:, 2 * n_loads :]
        if self.pull:
            force = np.empty((rows.shape[0], 2))
            pull_outputs(q, pvec, force)
            out[:, -2:] = force


def world_history(
    param_log: ParamLog[ArmParams], pull_log: ParamLog[PullSlots], t_first: float, t_last: float
) -> WorldHistory:
    """The `WorldHistory` of the rows from t_first to t_last [s]; call it with copies of the logs
    (`ParamLog.copy`, under the engine's lock), outside the lock."""
    return WorldHistory(param_log.spanning(t_first, t_last), pull_log.spanning(t_first, t_last))
