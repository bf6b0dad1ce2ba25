"""The live simulation: `SimEngine` runs the Numba integrator in a background thread.

Like MuJoCo's passive viewer, one physics thread owns the state (a
`LiveState`) and the viewers read copies of it taken under one lock. GUI
callbacks (which viser runs concurrently on a thread pool) never touch the
state: they build a command (`octarm_app.live.commands`, which checks
itself) and `post` it. The engine thread's loop is

1. drain the commands, in posting order, applying each under the lock
   (`live.dispatch`); a `Step` is integrated after the lock is released;
2. integrate the samples that are due, outside the lock, in a ``nogil``
   kernel (`live.stepper`);
3. record them and publish the new state under the lock (`live.stepper`,
   `live.recorder`, `live.param_log`), and refresh the diagnostics a few
   times a second (`live.diagnostics`);

so neither the web server nor a snapshot (`live.snapshot`) ever waits for
physics. Exports are built from the recorder under the same lock, a chunk
at a time (`live.export`); `live.warmup` compiles the kernels first.

Integration: the error-controlled Dormand-Prince 5(4) of
`kernels.integrators.dp54_advance`, sampled by its dense output on the
1 kHz physics grid (`PHYSICS_DT`), its step size carried from one tick to
the next. Error control keeps every setting the GUI offers stable (a light,
heavily damped arm only costs smaller steps), and at the default preset it
is more accurate than the fixed 1 ms RK4 it replaces (docs/model.md,
"Integrators").

Pacing: simulated time follows wall-clock time times ``speed``. Each tick the
engine integrates the samples that are due, at most what fits in
`TICK_BUDGET_SECONDS` of wall time (so commands never wait long behind a
stiff stretch); if it falls more than `MAX_LAG_SECONDS` (wall) behind, for
instance after a stall, it re-synchronises and drops the backlog instead of
racing to catch up.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Iterator

import numpy as np

from ..core.checks import Diagnostics
from ..core.limits import RECORDING_SAMPLES
from ..core.preset import Preset
from ..core.trajectory import Trajectory
from ..core.user_controller import UserController
from .commands import (  # the command classes, re-exported: `engine.SetTau(...)` reads well
    COMMAND_TYPES,
    STEP_SECONDS,
    Command,
    EndPull,
    InvalidCommandError,
    LoadPreset,
    MovePull,
    Pause,
    Play,
    Reset,
    SetControlGains,
    SetControlMode,
    SetInputSource,
    SetPullStiffness,
    SetSpeed,
    SetState,
    SetTarget,
    SetTau,
    SetTauVector,
    StartPull,
    Step,
    UpdateParams,
)
from .diagnostics import DIAGNOSTICS_SECONDS, DiagnosticsClock
from .dispatch import CONTROLLERS_COMPILING, Dispatcher
from .export import EXPORT_CHUNK_ROWS, Export, export_rows, recorded_trajectory
from .pacing import Pacer
from .recorder import Recorder
from .snapshot import Snapshot, snapshot_of
from .state import MAX_EVENTS, PHYSICS_DT, RECORD_EVERY, LiveState, input_source_for
from .stepper import LIVE_ATOL, LIVE_RTOL, MAX_STEPS_PER_TICK, Stepper
from .warmup import warm_up, warm_up_controllers, warm_up_diagnostics, warm_up_implicit

__all__ = [
    "CONTROLLERS_COMPILING",
    "DIAGNOSTICS_SECONDS",
    "EXPORT_CHUNK_ROWS",
    "LIVE_ATOL",
    "LIVE_RTOL",
    "MAX_EVENTS",
    "MAX_STEPS_PER_TICK",
    "PHYSICS_DT",
    "RECORD_EVERY",
    "STEP_SECONDS",
    "Diagnostics",
    "Export",
    "SimEngine",
    "Snapshot",
    "input_source_for",
    "warm_up",
    "warm_up_controllers",
    "warm_up_diagnostics",
    "warm_up_implicit",
]
__all__ += [  # the command classes (`commands.__all__`), re-exported
    "Command",
    "EndPull",
    "InvalidCommandError",
    "LoadPreset",
    "MovePull",
    "Pause",
    "Play",
    "Reset",
    "SetControlGains",
    "SetControlMode",
    "SetInputSource",
    "SetPullStiffness",
    "SetSpeed",
    "SetState",
    "SetTarget",
    "SetTau",
    "SetTauVector",
    "StartPull",
    "Step",
    "UpdateParams",
]

log = logging.getLogger(__name__)

TICK_SECONDS = 1.0 / 120.0  # [s] wall-clock period of the engine loop while running
TICK_BUDGET_SECONDS = 0.02  # [s] wall time one tick's integration may take before commands are read
MAX_LAG_SECONDS = 0.25  # [s] wall-clock lag after which the engine re-synchronises
RECORDER_CAPACITY = RECORDING_SAMPLES  # 30 min at 200 Hz, 101 MB (35 columns: the sample and the controller)
RTF_WINDOW_SECONDS = 1.0  # [s] wall-clock window of the achieved real-time factor
MAX_PENDING_COMMANDS = 10_000  # posted but not yet applied; more is refused (a flood from a client)


class SimEngine:
    """One live simulation, shared by every viewer. Start with `start`, stop with `stop`."""

    def __init__(
        self,
        preset: Preset,
        recorder_capacity: int = RECORDER_CAPACITY,
        controller: UserController | None = None,
        *,
        deferred: bool = False,
    ):
        """``controller``: a Python controller (the command line's), offered as the "python" mode;
        InvalidCommandError if its period is not a whole number of `PHYSICS_DT` samples.
        ``deferred``: build without running any kernel (the app draws its page from it while a first
        start compiles them); `start` then records the first sample and computes the diagnostics."""
        # Re-entrant: a command applied under the lock refreshes the diagnostics, which take it too.
        self._lock = threading.RLock()
        self._applied = threading.Condition(self._lock)
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seq_lock = threading.Lock()
        self._posted_seq = 0
        self._applied_seq = 0
        self.last_command_latency = math.nan  # [s] post -> apply, for benchmarks
        self._pacer = Pacer(PHYSICS_DT, MAX_LAG_SECONDS, MAX_STEPS_PER_TICK, RTF_WINDOW_SECONDS)
        self._state = LiveState(preset, Recorder(recorder_capacity), controller, record_now=not deferred)
        self._deferred = deferred
        self._stepper = Stepper()
        self._diagnostics = DiagnosticsClock()
        self._dispatcher = Dispatcher(self._state, self._pacer, self._diagnostics, self._lock)
        if not deferred:
            self._diagnostics.update(self._state, self._lock, force=True, wait=True)

    # ---- public API (any thread) -------------------------------------------------

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("engine already started")
        if self._deferred:
            with self._lock:
                if len(self._state.recorder) == 0:
                    self._state.record_initial()
            self._update_diagnostics(force=True)  # none while the app still compiles them
        self._thread = threading.Thread(target=self._run, name="octarm-engine", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the engine thread and wait for it (idempotent)."""
        self._stop.set()
        self._commands.put(None)  # wake the thread if it is waiting for commands
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def post(self, command: Command) -> int:
        """Queue a command for the engine thread; returns its sequence number.

        Raises InvalidCommandError for anything that is not a command, and
        when `MAX_PENDING_COMMANDS` are already waiting.
        """
        if not isinstance(command, COMMAND_TYPES):
            raise InvalidCommandError(f"not an engine command: {type(command).__name__}")
        with self._seq_lock:
            if self._posted_seq - self._applied_seq >= MAX_PENDING_COMMANDS:
                raise InvalidCommandError(
                    f"the simulation is busy ({MAX_PENDING_COMMANDS} commands waiting); try again"
                )
            self._posted_seq += 1
            seq = self._posted_seq
            self._commands.put((seq, time.monotonic(), command))
        return seq

    @property
    def posted_seq(self) -> int:
        """Sequence number of the last posted command."""
        return self._posted_seq

    def wait_applied(self, seq: int, timeout: float = 5.0) -> bool:
        """Block until the command with sequence number seq has been applied."""
        with self._applied:
            return self._applied.wait_for(lambda: self._applied_seq >= seq, timeout)

    def snapshot(self) -> Snapshot:
        with self._lock:
            return snapshot_of(self._state, self._pacer, self._applied_seq, CONTROLLERS_COMPILING.is_set())

    @property
    def preset(self) -> Preset:
        with self._lock:
            return self._state.preset

    def recent(self, seconds: float) -> np.ndarray:
        """Recorded rows (layout in `recorder`) of the last ``seconds`` of simulated time."""
        with self._lock:
            n = math.ceil(seconds / (RECORD_EVERY * PHYSICS_DT)) + 1
            return self._state.recorder.latest(n)

    def trajectory(self) -> Trajectory:
        """Everything recorded since the last reset (bounded by the recorder's capacity), with the
        world's columns of every row (`live.world_export`), computed outside the lock."""
        return recorded_trajectory(self._state, self._lock)

    def export(self) -> tuple[Export, Iterator[np.ndarray]]:
        """The recording as an `Export` and an iterator of row chunks, for downloads (`live.export`).

        Physics never waits for a download: the rows are copied a chunk at a time.
        """
        return export_rows(self._state, self._lock)

    # ---- engine thread ---------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            tick_start = time.monotonic()
            state = self._state
            behind = False
            try:
                if state.running:
                    with self._lock:  # resyncs is read by snapshots
                        due = self._pacer.due(tick_start, state.step, state.speed)
                    budget = max(1, int(TICK_BUDGET_SECONDS / self._stepper.seconds_per_sample))
                    behind = due > budget
                    self._integrate(min(due, budget))
                self._update_diagnostics()
            except Exception as exc:  # keep the thread (and the server) alive
                log.exception("engine step failed")
                self._fail(f"internal error in the simulation: {exc}")
            unpaced = state.running and math.isinf(state.speed)
            wait = 0.0 if unpaced or behind else TICK_SECONDS - (time.monotonic() - tick_start)
            if not state.running:
                wait = DIAGNOSTICS_SECONDS
            self._drain(max(wait, 0.0))

    def _drain(self, timeout: float) -> None:
        """Apply queued commands, waiting up to ``timeout`` for the first one."""
        try:
            item = self._commands.get(timeout=timeout) if timeout > 0 else self._commands.get_nowait()
        except queue.Empty:
            return
        while item is not None:
            seq, posted, command = item
            try:
                self._apply(command)
            except InvalidCommandError as exc:
                self._notify(str(exc), seq)
            except Exception as exc:  # a bug: say so, keep the simulation and the thread
                log.exception("engine command %r failed", command)
                self._notify(f"internal error while applying {type(command).__name__}: {exc}", seq)
            finally:
                with self._applied:
                    self._applied_seq = seq
                    self.last_command_latency = time.monotonic() - posted
                    self._applied.notify_all()
            try:
                item = self._commands.get_nowait()
            except queue.Empty:
                return

    def _apply(self, command: Command) -> None:
        """Apply one command under the lock, then integrate what a `Step` asks for outside it.

        An `InvalidCommandError` leaves the state as it was.
        """
        with self._lock:
            remaining = self._dispatcher.apply(command)
        while remaining > 0 and self._state.failure is None:
            remaining -= self._integrate(min(remaining, MAX_STEPS_PER_TICK))

    def _integrate(self, n: int) -> int:
        """Advance up to n physics samples (`Stepper.advance`); pause with a message on failure."""
        tick = self._stepper.advance(self._state, n, self._lock, self._pacer)
        if tick.notice is not None:
            log.warning("%s", tick.notice)
            self._notify(tick.notice, 0)  # no command caused it: every browser is told
        if tick.failure is not None:
            self._fail(tick.failure)
        return tick.advanced

    def _update_diagnostics(self, force: bool = False) -> None:
        self._diagnostics.update(self._state, self._lock, force)

    def _notify(self, message: str, seq: int) -> None:
        with self._lock:
            self._state.notice = message
            self._state.notice_seq += 1
            self._state.notice_command = seq

    def _fail(self, message: str) -> None:
        log.warning("simulation paused: %s", message)
        with self._lock:
            self._state.fail(message)
