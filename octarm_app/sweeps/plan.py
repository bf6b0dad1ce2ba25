"""What a worker needs to run a chunk of a sweep, and running it: `Plan`, `run_chunk`.

Everything here is plain data and functions, picklable, so that the same
`run_chunk` runs in this process, in a local pool and on Dask workers.

Two paths, chosen per sweep:

- fast (every key has a "param", "state" or "table" target, `keys.Target`,
  and the base preset has no table beyond `FAST_TABLES`):
  the runs' parameter vectors, initial states and schedule tables are built
  with NumPy from the base preset's (one column written per key), checked at
  once (`fast_inputs`: each value against its key's schema bounds, then the
  rules between fields that `ArmParams` and the preset reader apply), and the
  valid runs go to the batch kernel (`kernels.batch`) in one call per chunk;
- generic (any other key): per run, the base document is edited
  (`keys.set_value`), read by `io.presets.preset_from_raw` and run by
  `simulate_preset`.

A run that cannot start (its preset is invalid) or stops early is a row with
its status, as `describe_status` says it; it never ends the chunk.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, replace

import numpy as np

from ..core.loads import scheduled_inputs
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.trajectory import Trajectory, describe_status
from ..io.presets import PresetError, preset_from_raw
from ..io.world_tables import WORLD_TABLES
from ..kernels import batch as kb
from ..kernels import layout
from ..kernels.arm import trajectory_outputs_kernel
from ..kernels.layout import Method
from ..sim.simulate import (
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_RTOL,
    SimulationError,
    grid_intervals,
    simulate_preset,
)
from .fast_inputs import INVALID, fast_inputs, params_of
from .keys import Key, set_value

_SAMPLE = layout.SAMPLE_COLUMNS  # t, q, q', tau, tip x, z, angle, kinetic, potential energy
SUMMARY_NUMBERS = (  # float columns of a summary row, after run, the keys and status
    ("t_final",)
    + _SAMPLE[layout.SAMPLE_Q.start : layout.SAMPLE_QD.stop]
    + _SAMPLE[layout.SAMPLE_OUTPUTS]
    + ("min_section_length", "t_min_section_length")
)
SUMMARY_COUNTS = ("steps", "rejected_steps", "rhs_evaluations")
TRAJECTORY_NUMBERS = _SAMPLE[: layout.SAMPLE_TAU.stop] + _SAMPLE[layout.SAMPLE_OUTPUTS][:3]  # up to the tip
# The tables of a preset document that the fast path reproduces (the batch kernel runs params and
# the world's tables, all in the parameter vector, initial, run and inputs; description and sliders
# do not change a run). A base preset with any
# other table (a [controller], say) takes the generic path, which runs what simulate_preset runs.
FAST_TABLES = frozenset({"description", "params", "initial", "run", "inputs", "sliders", *WORLD_TABLES})


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything a worker needs besides a chunk's values (small: a few kB).

    Attributes
    ----------
    keys : tuple of Key
    fast : bool
        Whether every key has a fast-path target.
    method : {"rk4", "adaptive", "implicit", "scipy"}
        The integrator (the base preset's, or the override); "scipy" and "implicit" take the generic
        path (the batch kernel runs RK4 and DP5(4)).
    base_raw : dict
        The base preset's TOML document.
    source, name : str
        The base preset's source and name (for messages).
    stride_s : float or None
        Trajectory spacing [s]; None: no trajectories.
    y0, pvec, table, breaks : numpy.ndarray
        The base preset's y0 = [q0, qd0], parameter vector, schedule table and breakpoints.
    t_end, dt : float
        The base preset's run [s].
    params : ArmParams
        The base preset's parameters.
    derived_section_masses : bool
        Whether the base's section masses follow its mass (no explicit section_masses).
    """

    keys: tuple[Key, ...]
    fast: bool
    method: Method
    base_raw: dict
    source: str
    name: str
    stride_s: float | None
    y0: np.ndarray
    pvec: np.ndarray
    table: np.ndarray
    breaks: np.ndarray
    t_end: float
    dt: float
    params: ArmParams
    derived_section_masses: bool

    @classmethod
    def build(
        cls, keys: tuple[Key, ...], base: Preset, base_raw: dict, method: Method, stride_s: float | None
    ):
        fast = (
            method not in ("scipy", "implicit")  # the batch kernel runs RK4 and DP5(4) only
            and set(base_raw) <= FAST_TABLES
            and all(k.target.kind != "generic" for k in keys)
        )
        table, breaks = scheduled_inputs(
            base.schedule.table, base.schedule.breakpoints(base.t_end), base.params.loads, base.t_end
        )
        return cls(
            keys=keys,
            fast=fast,
            method=method,
            base_raw=base_raw,
            source=base.source,
            name=base.name,
            stride_s=stride_s,
            y0=np.concatenate([base.q0, base.qd0]),
            pvec=base.params.to_vector(),
            table=np.array(table),
            breaks=breaks,
            t_end=base.t_end,
            dt=base.dt,
            params=base.params,
            derived_section_masses=base.params.section_masses is None,
        )


@dataclass(frozen=True)
class ChunkResult:
    """A chunk's results: one summary row per run, and the trajectories' samples if asked.

    numbers: (n, len(SUMMARY_NUMBERS)) float64; counts: (n, 3) int64;
    status: n strings; wall_time: (n,) [s]; trajectory: None, or a dict of
    arrays by column (``run`` and `TRAJECTORY_NUMBERS`).
    """

    chunk: int
    runs: np.ndarray
    values: np.ndarray
    numbers: np.ndarray
    counts: np.ndarray
    status: tuple[str, ...]
    wall_time: np.ndarray
    trajectory: dict | None


# --------------------------------------------------------------------------- running


def _stride(plan: Plan, dt: float) -> int:
    return 0 if plan.stride_s is None else round(plan.stride_s / dt)


def _row_numbers(t_final, y, tip, energies, min_len, t_min) -> list[float]:
    return [t_final, *y, *tip, *energies, min_len, t_min]


def _fast_chunk(plan: Plan, chunk: int, start: int, values: np.ndarray, parallel: bool) -> ChunkResult:
    n = values.shape[0]
    t_grid = np.arange(grid_intervals(plan.t_end, plan.dt) + 1) * plan.dt
    stride = _stride(plan, plan.dt)
    m = (t_grid.shape[0] - 1) // stride + 1 if stride else 0
    y0s, pvecs, tables, problems = fast_inputs(plan, values)
    ok = np.array([p is None for p in problems], dtype=bool)
    idx = np.flatnonzero(ok)
    rows = np.full((n, kb.N_ROW), np.nan)
    traj_y = np.zeros((idx.shape[0], m, layout.N_STATE))
    traj_tau = np.zeros((idx.shape[0], m, layout.N_DOF))
    method = kb.METHOD_RK4 if plan.method == "rk4" else kb.METHOD_ADAPTIVE
    sub = np.empty((idx.shape[0], kb.N_ROW))
    t0 = time.perf_counter()
    run_batch = kb.run_batch_parallel if parallel else kb.run_batch
    run_batch(
        method, y0s[idx], t_grid, plan.breaks, pvecs[idx], np.ascontiguousarray(tables[idx]),
        DEFAULT_RTOL, DEFAULT_ATOL, DEFAULT_MAX_STEPS, stride, traj_y, traj_tau, sub,
    )  # fmt: skip
    elapsed = time.perf_counter() - t0
    rows[idx] = sub
    numbers = np.full((n, len(SUMMARY_NUMBERS)), np.nan)
    counts = np.zeros((n, len(SUMMARY_COUNTS)), dtype=np.int64)
    status: list[str] = []
    written = np.zeros(n, dtype=np.int64)
    for r in range(n):
        if problems[r] is not None:
            status.append(str(problems[r]))
            continue
        row = rows[r]
        w = int(row[kb.ROW_WRITTEN])
        written[r] = w
        code = int(row[kb.ROW_STATUS])
        y = row[kb.ROW_Y : kb.ROW_Y + layout.N_STATE]
        if code == layout.STATUS_OK:
            status.append("ok")
        else:
            t_stop = float(t_grid[min(w, t_grid.shape[0] - 1)])
            status.append(describe_status(code, t_stop, y, params_of(plan, values[r])))
        numbers[r] = _row_numbers(
            t_grid[w - 1],
            y,
            row[kb.ROW_TIP : kb.ROW_TIP + 3],
            row[kb.ROW_KINETIC : kb.ROW_POTENTIAL + 1],
            row[kb.ROW_MIN_LENGTH],
            t_grid[int(row[kb.ROW_MIN_INDEX])],
        )
        counts[r] = row[kb.ROW_STEPS : kb.ROW_RHS + 1]
    # The kernel has no clock: the batch's wall time is shared in proportion to each run's
    # right-hand-side evaluations, its cost (exact per run: the rhs_evaluations column).
    rhs = counts[:, 2].astype(float)
    wall = elapsed * rhs / rhs.sum() if rhs.sum() > 0 else np.zeros(n)
    trajectory = None
    if stride:
        parts = []
        for k, r in enumerate(idx):
            keep = (written[r] - 1) // stride + 1
            parts.append((start + r, t_grid[::stride][:keep], traj_y[k, :keep], traj_tau[k, :keep], pvecs[r]))
        trajectory = _trajectory_columns(parts)
    return ChunkResult(chunk, start + np.arange(n), values, numbers, counts, tuple(status), wall, trajectory)


def _trajectory_columns(parts) -> dict:
    """Columns of the trajectories table from (run, t, y (m, 12), tau (m, 6), pvec) per run."""
    runs, ts, ys, taus, tips = [], [], [], [], []
    for run, t, y, tau, pvec in parts:
        out = np.empty((t.shape[0], 5))
        trajectory_outputs_kernel(np.ascontiguousarray(y[:, :6]), np.ascontiguousarray(y[:, 6:]), pvec, out)
        runs.append(np.full(t.shape[0], run, dtype=np.int64))
        ts.append(t)
        ys.append(y)
        taus.append(tau)
        tips.append(out[:, :3])
    if not parts:
        return {"run": np.zeros(0, dtype=np.int64)} | {c: np.zeros(0) for c in TRAJECTORY_NUMBERS}
    table = np.hstack([np.concatenate(ts)[:, None], np.vstack(ys), np.vstack(taus), np.vstack(tips)])
    return {"run": np.concatenate(runs)} | {c: table[:, i].copy() for i, c in enumerate(TRAJECTORY_NUMBERS)}


def generic_preset(plan: Plan, values: np.ndarray) -> Preset:
    """The preset of one run by the generic path: the base document with the run's values, read
    and checked by `io.presets.preset_from_raw` (raises PresetError)."""
    raw = copy.deepcopy(plan.base_raw)
    for key, value in zip(plan.keys, values):
        set_value(raw, key.path, float(value))
    return preset_from_raw(raw, plan.name, plan.name)


def summarize(traj: Trajectory) -> tuple[list[float], list[int]]:
    """A summary row's numbers and counts from a trajectory (the generic path, and the tests)."""
    lengths = traj.q[:, :3].min(axis=1)
    i = int(np.argmin(lengths))
    y = np.concatenate([traj.q[-1], traj.qd[-1]])
    energies = (traj.kinetic_energy[-1], traj.potential_energy[-1])
    numbers = _row_numbers(traj.t[-1], y, traj.tip[-1], energies, lengths[i], traj.t[i])
    info = traj.info
    return numbers, [info.get("steps", 0), info.get("rejected_steps", 0), info.get("rhs_evaluations", 0)]


def _generic_chunk(plan: Plan, chunk: int, start: int, values: np.ndarray) -> ChunkResult:
    n = values.shape[0]
    numbers = np.full((n, len(SUMMARY_NUMBERS)), np.nan)
    counts = np.zeros((n, len(SUMMARY_COUNTS)), dtype=np.int64)
    wall = np.zeros(n)
    status: list[str] = []
    parts = []
    for r in range(n):
        t0 = time.perf_counter()
        try:
            preset = generic_preset(plan, values[r])
        except PresetError as exc:
            status.append(INVALID + str(exc))
            wall[r] = time.perf_counter() - t0
            continue
        try:
            traj = simulate_preset(preset, method=plan.method)
            status.append("ok")
        except SimulationError as exc:
            traj = exc.trajectory
            status.append(str(exc))
        except ValueError as exc:  # e.g. the run's grid
            status.append(INVALID + f"{plan.name}: {exc}")
            wall[r] = time.perf_counter() - t0
            continue
        wall[r] = time.perf_counter() - t0
        if len(traj):
            numbers[r], counts[r] = summarize(traj)
            stride = _stride(plan, preset.dt)
            if stride:
                s = slice(None, None, stride)
                y = np.hstack([traj.q[s], traj.qd[s]])
                parts.append((start + r, traj.t[s], y, traj.tau[s], preset.params.to_vector()))
    trajectory = _trajectory_columns(parts) if plan.stride_s is not None else None
    return ChunkResult(chunk, start + np.arange(n), values, numbers, counts, tuple(status), wall, trajectory)


def run_chunk(
    plan: Plan, chunk: int, start: int, values: np.ndarray, parallel: bool = False, base_only: bool = False
) -> ChunkResult:
    """Run the runs start .. start + len(values) - 1 of a sweep (values: (n, n_keys)).

    ``parallel``: spread the fast path's runs over Numba's threads (the results are the same).
    ``base_only``: run the base preset itself, once (``values`` is ignored).
    """
    values = np.ascontiguousarray(values, dtype=float)
    if base_only:  # by the sweep's own path: a base the batch kernel cannot run goes the generic one
        plan = replace(plan, keys=())
        values = np.zeros((1, 0))
    if plan.fast:
        return _fast_chunk(plan, chunk, start, values, parallel)
    return _generic_chunk(plan, chunk, start, values)
