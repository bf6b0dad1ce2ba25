"""What a live recording hands out: the sidecar's facts, a `Trajectory`, and row chunks for downloads.

Only the bounds, the metadata and copies of the parameter and pull logs are
read under the engine's lock at once; `export_rows` copies `EXPORT_CHUNK_ROWS`
rows at a time, each under the lock for about a millisecond, so physics never
waits for a download. The world's columns (`live.world_export`) are computed
from each chunk after the lock is released.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..core.params import ArmParams
from ..core.trajectory import Trajectory
from ..io.trajectory_csv import COLUMNS, CONTROLLED_COLUMNS
from ..kernels.layout import SAMPLE_T
from .inputs import describe
from .param_log import ParamLog
from .state import PHYSICS_DT, RECORD_EVERY, LiveState
from .stepper import LIVE_ATOL, LIVE_RTOL
from .world import PullSlots
from .world_export import WorldHistory, world_history

EXPORT_CHUNK_ROWS = 2_000  # rows per chunk of `export_rows`: ~20 ms of formatting holding the GIL


@dataclass(frozen=True)
class Export:
    """What `SimEngine.export` hands a download: the sidecar's facts and the rows to stream."""

    params: ArmParams  # in effect at the first row kept
    info: dict
    rows: int  # rows the export will yield unless the recording is reset meanwhile
    columns: tuple[str, ...] = COLUMNS  # CONTROLLED_COLUMNS once a controller ran; then the world's


def session_info(state: LiveState) -> dict:
    """The run's facts for the sidecar (a `Trajectory.info`); call with the engine's lock held."""
    control = state.control
    return {
        "method": "adaptive",
        "integrator": "Dormand-Prince 5(4), or Rodas4 where the arm is stiff; dense output every dt",
        "implicit_steps": state.integrator.steps["implicit"],  # of the accepted steps, Rodas4's
        "rtol": LIVE_RTOL,
        "atol": LIVE_ATOL,
        "dt": PHYSICS_DT,
        "recorded_every": RECORD_EVERY,
        "source": "octarm_app browser session",
        "preset": state.preset.name,
        "input_source": state.input_source,
        "schedule": state.preset.schedule.to_dict() if state.input_source == "schedule" else None,
        "events": list(state.events),
        "dropped_samples": state.recorder.dropped,
        "steps": state.steps_accepted,
        "rejected_steps": state.steps_rejected,
        "status": state.failure or "ok",
        "live_inputs": describe(state.tau_inputs),
        "controller": _controller_now(state),
        "python_controller": None if control.user is None else control.user.describe(),
        "controlled": control.ever,
    }


def _controller_now(state: LiveState) -> dict | None:
    """The controller driving at export time (its code is never recorded, only what names it)."""
    control = state.control
    if control.python_on and control.user is not None:
        return control.user.describe()
    return None if control.controller is None else control.controller.to_dict()


def _history(
    state: LiveState, t_first: float, t_last: float
) -> tuple[ParamLog[ArmParams], ParamLog[PullSlots], float, float]:
    """What `world_history` needs of the rows from t_first to t_last [s]; call with the lock held."""
    return state.param_log.copy(), state.pull_log.copy(), t_first, t_last


def _with_world(info: dict, history: WorldHistory) -> dict:
    return {**info, "world_columns": history.describe()}


def recorded_trajectory(state: LiveState, lock: threading.RLock) -> Trajectory:
    """Everything recorded since the last reset, with its world's columns (computed outside the lock)."""
    with lock:
        rows = state.recorder.latest()
        params = state.param_log.at(rows[0, SAMPLE_T]) if rows.shape[0] else state.params
        info, controlled = session_info(state), state.control.ever
        logs = _history(state, rows[0, SAMPLE_T], rows[-1, SAMPLE_T]) if rows.shape[0] else None
    traj = state.recorder.to_trajectory(params, info, rows, controlled=controlled)
    if logs is None:
        return traj
    history = world_history(*logs)
    if not history.width:
        return traj
    world = (history.names, history.block(rows))
    return dataclasses.replace(traj, info=_with_world(traj.info, history), world=world)


def export_rows(state: LiveState, lock: threading.RLock) -> tuple[Export, Iterator[np.ndarray]]:
    """The recording as an `Export` and an iterator of row chunks (see the module's docstring).

    The iterator yields the rows recorded up to this call; rows that a full
    ring overwrites before they are read are skipped, and if the recording is
    reset while it runs it stops early (either way the caller sees fewer rows
    than ``Export.rows``).
    """
    recorder = state.recorder
    with lock:
        first, end = recorder.bounds()
        generation = recorder.generation
        t_first = recorder.row_at(first)[SAMPLE_T] if end > first else 0.0
        t_last = recorder.row_at(end - 1)[SAMPLE_T] if end > first else 0.0
        base = CONTROLLED_COLUMNS if state.control.ever else COLUMNS
        params, info = state.param_log.at(t_first), session_info(state)
        logs = _history(state, t_first, t_last)
    history = world_history(*logs)
    export = Export(params, _with_world(info, history), end - first, base + history.names)
    width = len(base)

    def chunks():
        a = first
        while a < end:
            with lock:
                if recorder.generation != generation:
                    return
                oldest, _ = recorder.bounds()
                a = max(a, oldest)  # a full ring overwrote the oldest rows meanwhile: skip them
                if a >= end:
                    return
                block = recorder.rows_between(a, min(a + EXPORT_CHUNK_ROWS, end))
            a += block.shape[0]
            if history.width:  # the kernels run here, after the lock is released
                yield np.hstack([block[:, :width], history.block(block)])
            else:
                yield block[:, :width]

    return export, chunks()
