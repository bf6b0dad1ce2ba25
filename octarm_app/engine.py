"""The live simulation: `SimEngine` runs the Numba integrator in a background thread.

Like MuJoCo's passive viewer, one physics thread owns the state and a viewer
reads copies of it taken under one lock. GUI callbacks (which viser runs
concurrently on a thread pool) never touch the state: they `post` commands,
which the engine thread applies in posting order between integration chunks.
The integration itself runs outside the lock in a ``nogil`` kernel, so
neither the web server nor a snapshot ever waits for physics.

Pacing: simulated time follows wall-clock time times ``speed``. Each tick the
engine runs the physics steps that are due (at most `MAX_STEPS_PER_TICK`);
if it falls more than `MAX_LAG_SECONDS` (wall) behind, for instance after a
stall, it re-synchronises and drops the backlog instead of racing to catch up.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .checks import skew_residual
from .io.presets import Preset
from .kernels import arm, layout
from .kernels import integrators as ki
from .model import mass_matrix
from .params import ArmParams
from .recorder import COL_OUTPUTS, COL_Q, COL_QD, COL_T, COL_TAU, N_COLUMNS, Recorder
from .schedule import Schedule
from .simulate import Trajectory, describe_status

log = logging.getLogger(__name__)

PHYSICS_DT = 1e-3  # [s] fixed RK4 step of the live simulation (1 kHz physics)
TICK_SECONDS = 1.0 / 120.0  # [s] wall-clock period of the engine loop while running
MAX_LAG_SECONDS = 0.25  # [s] wall-clock lag after which the engine re-synchronises
MAX_STEPS_PER_TICK = 1000  # physics steps between two looks at the command queue
RECORD_EVERY = 5  # physics steps per recorded sample (200 Hz recording)
RECORDER_CAPACITY = 360_000  # samples: 30 min at 200 Hz, 69 MB
DIAGNOSTICS_SECONDS = 0.2  # [s] wall-clock period of det M, skew residual, energies
RTF_WINDOW_SECONDS = 1.0  # [s] wall-clock window of the achieved real-time factor
STEP_SECONDS = 0.01  # [s] simulated time advanced by one `Step` command
MAX_EVENTS = 1000  # parameter / input-source changes kept for the CSV sidecar (newest)
SPEED_RANGE = (0.1, 10.0)  # allowed paced speed factors; math.inf runs unpaced

InputSource = Literal["sliders", "schedule"]


class InvalidCommandError(ValueError):
    """A command with invalid values: reported as a notice, the state is unchanged."""


# Commands: GUI callbacks post these; only the engine thread applies them.
@dataclass(frozen=True)
class SetTau:
    index: int  # 0..5
    value: float  # [N] for 0-2, [N m^2] for 3-5


@dataclass(frozen=True)
class SetTauVector:
    values: tuple[float, ...]


@dataclass(frozen=True)
class UpdateParams:
    """Change some `ArmParams` fields of the engine's current parameters."""

    changes: dict


@dataclass(frozen=True)
class SetSpeed:
    factor: float  # SPEED_RANGE, or math.inf for unpaced


@dataclass(frozen=True)
class SetInputSource:
    source: InputSource


@dataclass(frozen=True)
class Play:
    pass


@dataclass(frozen=True)
class Pause:
    pass


@dataclass(frozen=True)
class Step:
    seconds: float = STEP_SECONDS


@dataclass(frozen=True)
class Reset:
    pass


@dataclass(frozen=True)
class LoadPreset:
    preset: Preset


Command = (
    SetTau
    | SetTauVector
    | UpdateParams
    | SetSpeed
    | SetInputSource
    | Play
    | Pause
    | Step
    | Reset
    | LoadPreset
)


@dataclass(frozen=True)
class Diagnostics:
    """Model checks at the current state (MODEL.md, Invariants)."""

    det_mass_matrix: float
    skew_residual: float  # of M' - 2V, relative (paper's Remark 1)
    kinetic_energy: float  # [J]
    potential_energy: float  # [J]
    tip: tuple[float, float, float]  # x [m], z [m], heading [rad]


@dataclass(frozen=True)
class Snapshot:
    """A consistent copy of the engine's state, safe to read from any thread."""

    t: float  # [s] simulated time since the last reset
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray  # inputs acting now [N, N m^2]
    tau_sliders: np.ndarray  # slider values (used when input_source == "sliders")
    params: ArmParams
    preset_name: str
    input_source: InputSource
    running: bool
    speed: float
    realtime_factor: float  # achieved over the last RTF_WINDOW_SECONDS
    failure: str | None  # why the simulation paused itself, if it did
    failure_seq: int  # increments on every failure
    notice: str | None  # a rejected command, shown to the users without pausing
    notice_seq: int
    applied_seq: int  # sequence number of the last applied command
    recorded: int
    recorder_capacity: int
    recorder_dropped: int
    resyncs: int
    diagnostics: Diagnostics | None = field(default=None)


def input_source_for(preset: Preset) -> InputSource:
    """Sliders for a preset whose inputs never change in time, its schedule otherwise."""
    constant = all(
        seg.kind in ("constant", "step") and seg.start == 0.0 and math.isinf(seg.end)
        for segments in preset.schedule.channels
        for seg in segments
    )
    return "sliders" if constant else "schedule"


class SimEngine:
    """One live simulation, shared by every viewer. Start with `start`, stop with `stop`."""

    def __init__(self, preset: Preset, recorder_capacity: int = RECORDER_CAPACITY):
        # Re-entrant: commands are applied under the lock, and some (Step, Reset) record samples.
        self._lock = threading.RLock()
        self._applied = threading.Condition(self._lock)
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seq_lock = threading.Lock()
        self._posted_seq = 0
        self._applied_seq = 0
        self.last_command_latency = math.nan  # [s] post -> apply, for benchmarks
        self._recorder = Recorder(recorder_capacity)
        self._speed = 1.0
        self._running = False
        self._failure: str | None = None
        self._failure_seq = 0
        self._notice: str | None = None
        self._notice_seq = 0
        self._resyncs = 0
        self._diagnostics: Diagnostics | None = None
        self._last_diagnostics = -math.inf
        self._rtf_window: deque[tuple[float, float]] = deque()
        self._wall_ref: float | None = None
        self._step_ref = 0
        # Scratch for one tick of physics (engine thread only).
        self._grid = np.empty(MAX_STEPS_PER_TICK + 1)
        self._out_y = np.empty((MAX_STEPS_PER_TICK + 1, ki.N_STATE))
        self._out_tau = np.empty((MAX_STEPS_PER_TICK + 1, 6))
        self._load(preset)

    # ---- public API (any thread) -------------------------------------------------

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("engine already started")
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
        """Queue a command for the engine thread; returns its sequence number."""
        with self._seq_lock:
            self._posted_seq += 1
            seq = self._posted_seq
            self._commands.put((seq, time.monotonic(), command))
        return seq

    def wait_applied(self, seq: int, timeout: float = 5.0) -> bool:
        """Block until the command with sequence number seq has been applied."""
        with self._applied:
            return self._applied.wait_for(lambda: self._applied_seq >= seq, timeout)

    def snapshot(self) -> Snapshot:
        with self._lock:
            return Snapshot(
                t=self._step * PHYSICS_DT,
                q=self._y[:6].copy(),
                qd=self._y[6:].copy(),
                tau=self._current_tau(),
                tau_sliders=self._tau_sliders.copy(),
                params=self._params,
                preset_name=self._preset.name,
                input_source=self._input_source,
                running=self._running,
                speed=self._speed,
                realtime_factor=self._realtime_factor(),
                failure=self._failure,
                failure_seq=self._failure_seq,
                notice=self._notice,
                notice_seq=self._notice_seq,
                applied_seq=self._applied_seq,
                recorded=len(self._recorder),
                recorder_capacity=self._recorder.capacity,
                recorder_dropped=self._recorder.dropped,
                resyncs=self._resyncs,
                diagnostics=self._diagnostics,
            )

    def recent(self, seconds: float) -> np.ndarray:
        """Recorded rows (layout in `recorder`) of the last ``seconds`` of simulated time."""
        with self._lock:
            n = int(math.ceil(seconds / (RECORD_EVERY * PHYSICS_DT))) + 1
            return self._recorder.latest(n)

    def trajectory(self) -> Trajectory:
        """Everything recorded since the last reset (bounded by the recorder's capacity)."""
        with self._lock:
            info = {
                "method": "rk4",
                "dt": PHYSICS_DT,
                "recorded_every": RECORD_EVERY,
                "source": "octarm_app browser session",
                "preset": self._preset.name,
                "input_source": self._input_source,
                "schedule": self._preset.schedule.to_dict() if self._input_source == "schedule" else None,
                "events": list(self._events),
                "dropped_samples": self._recorder.dropped,
                "status": self._failure or "ok",
            }
            return self._recorder.to_trajectory(self._params, info)

    # ---- engine thread ---------------------------------------------------------

    def _load(self, preset: Preset) -> None:
        self._preset = preset
        self._params = preset.params
        self._pvec = preset.params.to_vector()
        self._input_source: InputSource = input_source_for(preset)
        self._tau_sliders = preset.schedule(0.0)
        self._reset_state()

    def _reset_state(self) -> None:
        self._y = np.concatenate([self._preset.q0, self._preset.qd0]).astype(float)
        self._step = 0
        self._failure = None
        self._events: deque[dict] = deque(maxlen=MAX_EVENTS)
        self._recorder.clear()
        self._wall_ref = None
        self._rtf_window.clear()
        self._record(np.array([0.0]), self._y[None, :], self._current_tau()[None, :])
        self._update_diagnostics(force=True)

    def _current_tau(self) -> np.ndarray:
        if self._input_source == "schedule":
            return self._preset.schedule(self._step * PHYSICS_DT)
        return self._tau_sliders.copy()

    def _input_table(self) -> np.ndarray:
        if self._input_source == "schedule":
            return self._preset.schedule.table
        return Schedule.constant(self._tau_sliders).table

    def _event(self, what: str) -> None:
        self._events.append({"t": self._step * PHYSICS_DT, "event": what})

    def _apply(self, command: Command) -> None:
        """Apply one command; a `InvalidCommandError` leaves the state as it was."""
        if isinstance(command, SetTau):
            if command.index not in range(6) or not math.isfinite(command.value):
                raise InvalidCommandError(f"tau index must be 0..5 and its value finite, got {command}")
            self._tau_sliders[command.index] = command.value
        elif isinstance(command, SetTauVector):
            values = np.asarray(command.values, dtype=float)
            if values.shape != (6,) or not np.all(np.isfinite(values)):
                raise InvalidCommandError(f"tau must be 6 finite numbers, got {command.values}")
            self._tau_sliders[:] = values
        elif isinstance(command, UpdateParams):
            try:
                params = self._params.replace(**command.changes)
            except (TypeError, ValueError) as exc:  # e.g. two racing edits; the old parameters stay
                raise InvalidCommandError(f"parameters not changed: {exc}") from None
            self._params = params
            self._pvec = params.to_vector()
            self._event(f"params: {command.changes}")
            self._update_diagnostics(force=True)
        elif isinstance(command, SetSpeed):
            lo, hi = SPEED_RANGE
            if not (lo <= command.factor <= hi or command.factor == math.inf):
                raise InvalidCommandError(
                    f"speed factor must be in [{lo}, {hi}] (or inf), got {command.factor}"
                )
            self._speed = command.factor
            self._wall_ref = None
        elif isinstance(command, SetInputSource):
            if command.source not in ("sliders", "schedule"):
                raise InvalidCommandError(
                    f"input source must be 'sliders' or 'schedule', got {command.source!r}"
                )
            self._input_source = command.source
            self._event(f"input source: {command.source}")
        elif isinstance(command, Play):
            if self._failure is None:
                self._running = True
                self._wall_ref = None
        elif isinstance(command, Pause):
            self._running = False
        elif isinstance(command, Step):
            if self._failure is None:
                self._running = False
                self._integrate(max(1, round(command.seconds / PHYSICS_DT)))
        elif isinstance(command, Reset):
            self._running = False
            self._reset_state()
        elif isinstance(command, LoadPreset):
            self._running = False
            self._load(command.preset)
        else:
            raise TypeError(f"unknown command {command!r}")

    def _drain(self, timeout: float) -> None:
        """Apply queued commands, waiting up to ``timeout`` for the first one."""
        try:
            item = self._commands.get(timeout=timeout) if timeout > 0 else self._commands.get_nowait()
        except queue.Empty:
            return
        while item is not None:
            seq, posted, command = item
            try:
                with self._lock:
                    self._apply(command)
            except InvalidCommandError as exc:
                with self._lock:
                    self._notice = str(exc)
                    self._notice_seq += 1
            except Exception as exc:
                log.exception("engine command %r failed", command)
                self._fail(f"internal error while applying {type(command).__name__}: {exc}")
            finally:
                with self._applied:
                    self._applied_seq = seq
                    self.last_command_latency = time.monotonic() - posted
                    self._applied.notify_all()
            try:
                item = self._commands.get_nowait()
            except queue.Empty:
                return

    def _run(self) -> None:
        while not self._stop.is_set():
            tick_start = time.monotonic()
            try:
                if self._running:
                    self._integrate(self._due_steps(tick_start))
                self._update_diagnostics()
            except Exception as exc:  # keep the thread (and the server) alive
                log.exception("engine step failed")
                self._fail(f"internal error in the simulation: {exc}")
            unpaced = self._running and math.isinf(self._speed)
            wait = 0.0 if unpaced else TICK_SECONDS - (time.monotonic() - tick_start)
            if not self._running:
                wait = DIAGNOSTICS_SECONDS
            self._drain(max(wait, 0.0))

    def _due_steps(self, now: float) -> int:
        if math.isinf(self._speed):
            return MAX_STEPS_PER_TICK
        if self._wall_ref is None:
            self._wall_ref = now
            self._step_ref = self._step
        target = self._step_ref + self._speed * (now - self._wall_ref) / PHYSICS_DT
        if target - self._step > self._speed * MAX_LAG_SECONDS / PHYSICS_DT:
            # A stall (GC, a slow client, a busy machine): drop the backlog.
            with self._lock:
                self._resyncs += 1
            self._wall_ref = now
            self._step_ref = self._step
            return 0
        return min(int(target - self._step), MAX_STEPS_PER_TICK)

    def _integrate(self, n: int) -> None:
        """Advance n physics steps, record, and pause with a message on failure."""
        if n <= 0:
            return
        n = min(n, MAX_STEPS_PER_TICK)
        grid = self._grid[: n + 1]
        grid[:] = (self._step + np.arange(n + 1)) * PHYSICS_DT
        out_y = self._out_y[: n + 1]
        out_tau = self._out_tau[: n + 1]
        written, status = ki.rk4_integrate(self._y, grid, self._pvec, self._input_table(), out_y, out_tau)
        first = self._step
        keep = [j for j in range(1, written) if (first + j) % RECORD_EVERY == 0]
        with self._lock:
            self._step = first + written - 1
            self._y = out_y[written - 1].copy()
            if keep:
                self._record(grid[keep], out_y[keep], out_tau[keep])
            now = time.monotonic()
            self._rtf_window.append((now, self._step * PHYSICS_DT))
            while self._rtf_window and now - self._rtf_window[0][0] > RTF_WINDOW_SECONDS:
                self._rtf_window.popleft()
        if status != layout.STATUS_OK:
            # The state after the last valid sample is not kept; the samples are.
            t_fail = (first + written) * PHYSICS_DT
            self._fail(describe_status(status, t_fail, self._y, self._params))

    def _record(self, t: np.ndarray, y: np.ndarray, tau: np.ndarray) -> None:
        rows = np.empty((t.shape[0], N_COLUMNS))
        rows[:, COL_T] = t
        rows[:, COL_Q] = y[:, :6]
        rows[:, COL_QD] = y[:, 6:]
        rows[:, COL_TAU] = tau
        outputs = np.empty((t.shape[0], 5))
        arm.trajectory_outputs_kernel(
            np.ascontiguousarray(y[:, :6]), np.ascontiguousarray(y[:, 6:]), self._pvec, outputs
        )
        rows[:, COL_OUTPUTS] = outputs
        self._recorder.append(rows)

    def _fail(self, message: str) -> None:
        log.warning("simulation paused: %s", message)
        with self._lock:
            self._running = False
            self._failure = message
            self._failure_seq += 1

    def _realtime_factor(self) -> float:
        if len(self._rtf_window) < 2 or not self._running:
            return 0.0
        (w0, s0), (w1, s1) = self._rtf_window[0], self._rtf_window[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0

    def _update_diagnostics(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_diagnostics < DIAGNOSTICS_SECONDS:
            return
        self._last_diagnostics = now
        q, qd = self._y[:6], self._y[6:]
        try:
            kinetic, potential = arm.energy_kernel(q, qd, self._pvec)
            diag = Diagnostics(
                det_mass_matrix=float(np.linalg.det(mass_matrix(q, self._params))),
                skew_residual=skew_residual(q, qd, self._params),
                kinetic_energy=float(kinetic),
                potential_energy=float(potential),
                tip=tuple(float(x) for x in arm.tip_pose_kernel(q)),
            )
        except ValueError:  # a state at the edge of the domain: keep the last values
            return
        with self._lock:
            self._diagnostics = diag


def warm_up() -> None:
    """Compile (or load from Numba's cache) every kernel the live app calls."""
    from .model import backbone, section_samples

    params = ArmParams()
    q = np.array([0.3, 0.3, 0.3, 0.5, -0.5, 1.0])
    grid = np.arange(3) * PHYSICS_DT
    out_y = np.empty((3, ki.N_STATE))
    out_tau = np.empty((3, 6))
    ki.rk4_integrate(np.r_[q, np.zeros(6)], grid, params.to_vector(), Schedule().table, out_y, out_tau)
    ki.rk4_integrate(
        np.r_[q, np.zeros(6)], grid, params.to_vector(), Schedule.constant([1.0] * 6).table, out_y, out_tau
    )
    outputs = np.empty((3, 5))
    arm.trajectory_outputs_kernel(
        np.ascontiguousarray(out_y[:, :6]), np.ascontiguousarray(out_y[:, 6:]), params.to_vector(), outputs
    )
    arm.energy_kernel(q, np.ones(6), params.to_vector())
    arm.tip_pose_kernel(q)
    skew_residual(q, np.ones(6), params)
    backbone(q, 8)
    section_samples(q, 4)
