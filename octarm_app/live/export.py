"""What a live recording hands out: the sidecar's facts, a `Trajectory`, and row chunks for downloads.

Only the bounds and the metadata are read under the engine's lock at once;
`export_rows` copies `EXPORT_CHUNK_ROWS` rows at a time, each under the lock
for about a millisecond, so physics never waits for a download.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..core.params import ArmParams
from ..core.trajectory import Trajectory
from ..io.trajectory_csv import COLUMNS, CONTROLLED_COLUMNS
from ..kernels.layout import SAMPLE_T
from .inputs import describe
from .state import PHYSICS_DT, RECORD_EVERY, LiveState
from .stepper import LIVE_ATOL, LIVE_RTOL

EXPORT_CHUNK_ROWS = 2_000  # rows per chunk of `export_rows`: ~20 ms of formatting holding the GIL


@dataclass(frozen=True)
class Export:
    """What `SimEngine.export` hands a download: the sidecar's facts and the rows to stream."""

    params: ArmParams  # in effect at the first row kept
    info: dict
    rows: int  # rows the export will yield unless the recording is reset meanwhile
    columns: tuple[str, ...] = COLUMNS  # of each row: CONTROLLED_COLUMNS once a controller ran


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


def recorded_trajectory(state: LiveState) -> Trajectory:
    """Everything recorded since the last reset; call with the engine's lock held."""
    rows = state.recorder.latest()
    params = state.param_log.at(rows[0, SAMPLE_T]) if rows.shape[0] else state.params
    return state.recorder.to_trajectory(params, session_info(state), rows, controlled=state.control.ever)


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
        columns = CONTROLLED_COLUMNS if state.control.ever else COLUMNS
        export = Export(state.param_log.at(t_first), session_info(state), end - first, columns)
    width = len(columns)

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
            yield block[:, :width]

    return export, chunks()
