"""The live simulation: `SimEngine` runs the Numba integrator in a background thread.

Like MuJoCo's passive viewer, one physics thread owns the state and a viewer
reads copies of it taken under one lock. GUI callbacks (which viser runs
concurrently on a thread pool) never touch the state: they build a command
(`octarm_app.live.commands`, which checks itself) and `post` it; the engine
thread applies commands in posting order between integration chunks. The
integration itself runs outside the lock in a ``nogil`` kernel, so neither
the web server nor a snapshot ever waits for physics.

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
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ..core.checks import Diagnostics, diagnostics_at
from ..core.control import Controller, control_vector, held_torque_table
from ..core.model import backbone, section_samples
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.schedule import Schedule
from ..core.trajectory import Trajectory, describe_status
from ..io.trajectory_csv import COLUMNS, CONTROLLED_COLUMNS
from ..kernels import arm, layout
from ..kernels import control as kc
from ..kernels import integrators as ki
from ..kernels.layout import SAMPLE_OUTPUTS, SAMPLE_Q, SAMPLE_QD, SAMPLE_T, SAMPLE_TAU
from . import commands
from .commands import (
    COMMAND_TYPES,
    STEP_SECONDS,
    Command,
    InvalidCommandError,
    LoadPreset,
    Pause,
    Play,
    Reset,
    SetControlGains,
    SetControlMode,
    SetInputSource,
    SetSpeed,
    SetState,
    SetTarget,
    SetTau,
    SetTauVector,
    Step,
    UpdateParams,
)
from .control import LiveControl
from .inputs import CONTROL_OMEGA, CONTROL_ZETA, NumberInput, describe, tau_inputs
from .pacing import Pacer
from .param_log import ParamLog
from .recorder import CONTROL, ROW_WIDTH, Recorder

__all__ = [
    "STEP_SECONDS",
    "Diagnostics",
    "SimEngine",
    "Snapshot",
    "input_source_for",
    "warm_up",
    "warm_up_controllers",
]
__all__ += commands.__all__  # the command classes, re-exported: `engine.SetTau(...)` reads well

log = logging.getLogger(__name__)

PHYSICS_DT = 1e-3  # [s] physics grid: the integrator's dense output is sampled every PHYSICS_DT
LIVE_RTOL = 1e-7  # relative tolerance of the live integrator
LIVE_ATOL = 1e-9  # absolute tolerance [m, 1/m, m/s, 1/(m s)]
TICK_SECONDS = 1.0 / 120.0  # [s] wall-clock period of the engine loop while running
TICK_BUDGET_SECONDS = 0.02  # [s] wall time one tick's integration may take before commands are read
MAX_LAG_SECONDS = 0.25  # [s] wall-clock lag after which the engine re-synchronises
MAX_STEPS_PER_TICK = 1000  # physics samples per tick at most (1 s of simulated time)
RECORD_EVERY = 5  # physics samples per recorded sample (200 Hz recording)
RECORDER_CAPACITY = 360_000  # samples: 30 min at 200 Hz, 101 MB (35 columns: the sample and the controller)
DIAGNOSTICS_SECONDS = 0.2  # [s] wall-clock period of det M, skew residual, energies
RTF_WINDOW_SECONDS = 1.0  # [s] wall-clock window of the achieved real-time factor
MAX_EVENTS = 1000  # events (parameter, input-source, mode changes) kept for the CSV sidecar (newest)
MAX_PENDING_COMMANDS = 10_000  # posted but not yet applied; more is refused (a flood from a client)
EXPORT_CHUNK_ROWS = 2_000  # rows per chunk of `export`: ~20 ms of formatting holding the GIL


def input_source_for(preset: Preset) -> str:
    """Sliders for a preset whose inputs never change in time, its schedule otherwise."""
    constant = all(
        seg.kind in ("constant", "step") and seg.start == 0.0 and math.isinf(seg.end)
        for segments in preset.schedule.channels
        for seg in segments
    )
    return "sliders" if constant else "schedule"


@dataclass(frozen=True)
class Snapshot:
    """A consistent copy of the engine's state, safe to read from any thread."""

    t: float  # [s] simulated time since the last reset
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray  # inputs acting now [N, N m^2]
    tau_sliders: np.ndarray  # slider values (used when input_source == "sliders")
    tau_inputs: tuple[NumberInput, ...]  # the torque sliders' declared ranges for this preset
    params: ArmParams
    preset_name: str
    input_source: str
    running: bool
    speed: float
    realtime_factor: float  # achieved over the last RTF_WINDOW_SECONDS
    failure: str | None  # why the simulation paused itself, if it did
    failure_seq: int  # increments on every failure
    notice: str | None  # a refused command, shown to the users without pausing
    notice_seq: int
    notice_command: int  # sequence number of the command the notice is about
    applied_seq: int  # sequence number of the last applied command
    preset_seq: int  # increments on every LoadPreset
    recorded: int
    recorder_capacity: int
    recorder_dropped: int
    resyncs: int
    integrator_steps: int  # accepted steps since the last reset
    rejected_steps: int
    diagnostics: Diagnostics | None = field(default=None)
    control_mode: str = "manual"  # "manual" (the sliders) or a controller's kind
    control_gains: tuple[float, float] = (CONTROL_OMEGA.default, CONTROL_ZETA.default)  # omega, zeta
    target: tuple[float, float] | None = None  # [m] the tip target now (None: no controller)
    control: np.ndarray | None = None  # the controller's last row (`layout.CONTROL_COLUMNS`)
    controllers_compiling: bool = False  # `warm_up_controllers` is running (a first start)


@dataclass(frozen=True)
class Export:
    """What `SimEngine.export` hands a download: the sidecar's facts and the rows to stream."""

    params: ArmParams  # in effect at the first row kept
    info: dict
    rows: int  # rows the export will yield unless the recording is reset meanwhile
    columns: tuple[str, ...] = COLUMNS  # of each row: CONTROLLED_COLUMNS once a controller ran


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
        self._notice_command = 0
        self._preset_seq = 0
        self._diagnostics: Diagnostics | None = None
        self._last_diagnostics = -math.inf
        self._pacer = Pacer(PHYSICS_DT, MAX_LAG_SECONDS, MAX_STEPS_PER_TICK, RTF_WINDOW_SECONDS)
        self._seconds_per_sample = 1e-5  # [s] wall time per physics sample, running average
        # Scratch for one tick of physics (engine thread only).
        self._grid = np.empty(MAX_STEPS_PER_TICK + 1)
        self._out_y = np.empty((MAX_STEPS_PER_TICK + 1, layout.N_STATE))
        self._out_tau = np.empty((MAX_STEPS_PER_TICK + 1, 6))
        self._out_ctrl = np.empty((MAX_STEPS_PER_TICK + 1, layout.N_CONTROL_COLUMNS))
        self._held, self._held_view = held_torque_table()
        self._stats = np.zeros(3, dtype=np.int64)
        self._last = np.empty(layout.N_STATE + 1)  # [t, y] of the integrator's last accepted step
        self._inputs_cache: tuple = (None, None, None)  # (key, schedule table, breakpoints)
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
            return Snapshot(
                t=self._step * PHYSICS_DT if self._partial_t is None else self._partial_t,
                q=self._y[:6].copy(),
                qd=self._y[6:].copy(),
                tau=self._current_tau(),
                tau_sliders=self._tau_sliders.copy(),
                tau_inputs=self._tau_inputs,
                params=self._params,
                preset_name=self._preset.name,
                input_source=self._input_source,
                running=self._running,
                speed=self._speed,
                realtime_factor=self._pacer.realtime_factor() if self._running else 0.0,
                failure=self._failure,
                failure_seq=self._failure_seq,
                notice=self._notice,
                notice_seq=self._notice_seq,
                notice_command=self._notice_command,
                applied_seq=self._applied_seq,
                preset_seq=self._preset_seq,
                recorded=len(self._recorder),
                recorder_capacity=self._recorder.capacity,
                recorder_dropped=self._recorder.dropped,
                resyncs=self._pacer.resyncs,
                integrator_steps=self._steps_accepted,
                rejected_steps=self._steps_rejected,
                diagnostics=self._diagnostics,
                control_mode=self._control.mode,
                control_gains=self._control.gains,
                target=self._control.target_at(self._step * PHYSICS_DT),
                control=None if self._control.controller is None else self._control.row.copy(),
                controllers_compiling=CONTROLLERS_COMPILING.is_set(),
            )

    @property
    def preset(self) -> Preset:
        with self._lock:
            return self._preset

    def recent(self, seconds: float) -> np.ndarray:
        """Recorded rows (layout in `recorder`) of the last ``seconds`` of simulated time."""
        with self._lock:
            n = math.ceil(seconds / (RECORD_EVERY * PHYSICS_DT)) + 1
            return self._recorder.latest(n)

    def _info(self) -> dict:
        return {
            "method": "adaptive",
            "integrator": "Dormand-Prince 5(4), dense output on the physics grid",
            "rtol": LIVE_RTOL,
            "atol": LIVE_ATOL,
            "dt": PHYSICS_DT,
            "recorded_every": RECORD_EVERY,
            "source": "octarm_app browser session",
            "preset": self._preset.name,
            "input_source": self._input_source,
            "schedule": self._preset.schedule.to_dict() if self._input_source == "schedule" else None,
            "events": list(self._events),
            "dropped_samples": self._recorder.dropped,
            "steps": self._steps_accepted,
            "rejected_steps": self._steps_rejected,
            "status": self._failure or "ok",
            "live_inputs": describe(self._tau_inputs),
            "controller": None if self._control.controller is None else self._control.controller.to_dict(),
            "controlled": self._control.ever,
        }

    def trajectory(self) -> Trajectory:
        """Everything recorded since the last reset (bounded by the recorder's capacity)."""
        with self._lock:
            rows = self._recorder.latest()
            params = self._params_at(rows[0, SAMPLE_T]) if rows.shape[0] else self._params
            return self._recorder.to_trajectory(params, self._info(), rows, controlled=self._control.ever)

    def export(self) -> tuple[Export, Iterator[np.ndarray]]:
        """The recording as an `Export` and an iterator of row chunks, for downloads.

        Only the bounds and the metadata are taken under the lock here; the
        iterator copies `EXPORT_CHUNK_ROWS` rows at a time, each under the
        lock for about a millisecond, so physics never waits for a download.
        It yields the rows recorded up to this call; rows that a full ring
        overwrites before they are read are skipped, and if the recording is
        reset while it runs it stops early (either way the caller sees fewer
        rows than ``Export.rows``).
        """
        with self._lock:
            first, end = self._recorder.bounds()
            generation = self._recorder.generation
            t_first = self._recorder.row_at(first)[SAMPLE_T] if end > first else 0.0
            columns = CONTROLLED_COLUMNS if self._control.ever else COLUMNS
            export = Export(self._params_at(t_first), self._info(), end - first, columns)
        width = len(columns)

        def chunks():
            a = first
            while a < end:
                with self._lock:
                    if self._recorder.generation != generation:
                        return
                    oldest, _ = self._recorder.bounds()
                    a = max(a, oldest)  # a full ring overwrote the oldest rows meanwhile: skip them
                    if a >= end:
                        return
                    block = self._recorder.rows_between(a, min(a + EXPORT_CHUNK_ROWS, end))
                a += block.shape[0]
                yield block[:, :width]

        return export, chunks()

    # ---- engine thread ---------------------------------------------------------

    def _load(self, preset: Preset) -> None:
        self._preset = preset
        self._params = preset.params
        self._pvec = preset.params.to_vector()
        self._input_source = input_source_for(preset)
        self._tau_sliders = preset.schedule(0.0)
        self._tau_inputs = tau_inputs(preset.torque_limits, self._tau_sliders)
        self._preset_seq += 1
        self._control = LiveControl(self._control_vector)
        self._reset_state()

    def _reset_state(self) -> None:
        self._y = np.concatenate([self._preset.q0, self._preset.qd0]).astype(float)
        self._control.reset(self._preset.controller, self._tau_sliders)
        self._step = 0
        self._partial_t: float | None = None  # [s] time of a state between two samples, if any
        self._failure = None
        self._events: deque[dict] = deque(maxlen=MAX_EVENTS)
        self._param_log = ParamLog(self._params)
        self._recorder.clear()
        self._pacer.clear()
        self._step_size = np.array([PHYSICS_DT])
        self._steps_accepted = 0
        self._steps_rejected = 0
        self._record(np.array([0.0]), self._y[None, :], self._current_tau()[None, :], None)
        self._update_diagnostics(force=True)

    def _control_vector(self, controller: Controller) -> np.ndarray:
        """The kernel's vector: posture the preset's initial pose, torque limits the preset's."""
        return control_vector(controller, self._params, self._preset.q0, self._preset.torque_limits)

    def _params_at(self, t: float) -> ArmParams:
        """The parameters in effect at simulated time t (from the change log)."""
        return self._param_log.at(t)

    def _current_tau(self) -> np.ndarray:
        if self._control.controller is not None:
            return self._control.last_tau.copy()
        if self._input_source == "schedule":
            return self._preset.schedule(self._step * PHYSICS_DT)
        return self._tau_sliders.copy()

    def _input_table(self) -> tuple[np.ndarray, np.ndarray]:
        """The schedule table the kernel evaluates, and its breakpoints (kept until the inputs change)."""
        key = (self._input_source, self._preset_seq, self._tau_sliders.tobytes())
        if self._inputs_cache[0] != key:
            if self._input_source == "schedule":
                schedule = self._preset.schedule
            else:
                schedule = Schedule.constant(self._tau_sliders)
            self._inputs_cache = (key, schedule.table, schedule.breakpoints())
        return self._inputs_cache[1], self._inputs_cache[2]

    def _event(self, what: str, **details) -> None:
        self._events.append({"t": self._step * PHYSICS_DT, "event": what, **details})

    def _check_tau(self, index: int, value: float) -> None:
        spec = self._tau_inputs[index]
        if not spec.min <= value <= spec.max:
            raise InvalidCommandError(
                f"{spec.key} = {value:g} {spec.unit} is outside this preset's slider range "
                f"[{spec.min:g}, {spec.max:g}] {spec.unit}"
            )

    def _apply(self, command: Command) -> None:
        """Apply one command; an `InvalidCommandError` leaves the state as it was."""
        match command:
            case SetTau(index=index, value=value):
                self._check_tau(index, value)
                self._tau_sliders[index] = value
            case SetTauVector(values=values):
                for i, v in enumerate(values):
                    self._check_tau(i, v)
                self._tau_sliders[:] = values
            case UpdateParams(changes=changes):
                try:
                    params = self._params.replace(**changes)
                except (TypeError, ValueError) as exc:  # e.g. section masses that no longer sum up
                    raise InvalidCommandError(f"parameters not changed: {exc}") from None
                self._params = params
                self._pvec = params.to_vector()
                self._control.arm_changed()
                self._param_log.change(self._step * PHYSICS_DT, params)
                self._event("params", changes=_plain(changes))
                self._update_diagnostics(force=True)
            case SetSpeed(factor=factor):
                self._speed = factor
                self._pacer.restart()
            case SetInputSource(source=source):
                self._input_source = source
                self._event("input source", source=source)
            case SetControlMode(mode=mode):
                if mode != "manual" and CONTROLLERS_COMPILING.is_set():
                    raise InvalidCommandError(
                        "the controllers are still being compiled (a first start only, 10-20 s); "
                        "choose the mode again in a moment"
                    )
                if mode == "manual" and self._control.controller is not None:
                    # The sliders take over the controller's last torques: the arm holds its pose.
                    low, high = self._tau_bounds()
                    self._tau_sliders[:] = np.clip(self._control.last_tau, low, high)
                self._control.choose(mode, self._y[:6])
                self._event("control mode", mode=mode)
            case SetTarget(x=x, z=z):
                if self._control.controller is None:
                    raise InvalidCommandError("no controller is running: choose a control mode first")
                self._control.move_target(x, z)
            case SetState(q=q, qd=qd):
                low = self._params.min_length
                if min(q[:3]) <= low:
                    raise InvalidCommandError(
                        f"state not set: section length {min(q[:3]):g} m is not above min_length = {low} m"
                    )
                self._y = np.array(q + qd, dtype=float)
                self._partial_t = None
                self._failure = None
                self._control.start(self._control.controller)  # the reference restarts at the new state
                # Recorded from the next sample on (a sample now could repeat the last one's time).
                self._event("state set", q=list(q), qd=list(qd))
                self._update_diagnostics(force=True)
            case SetControlGains(omega=omega, zeta=zeta):
                self._control.set_gains(omega, zeta)
                self._event("control gains", omega=omega, zeta=zeta)
            case Play():
                if self._failure is not None:
                    raise InvalidCommandError(
                        f"the simulation stopped ({self._failure}); press Reset to start again"
                    )
                self._running = True
                self._pacer.restart()
            case Pause():
                self._running = False
            case Step(seconds=seconds):
                if self._failure is not None:
                    raise InvalidCommandError(
                        f"the simulation stopped ({self._failure}); press Reset to start again"
                    )
                self._running = False
                remaining = max(1, round(seconds / PHYSICS_DT))
                while remaining > 0 and self._failure is None:
                    remaining -= self._integrate(min(remaining, MAX_STEPS_PER_TICK))
            case Reset():
                self._running = False
                self._reset_state()
            case LoadPreset(preset=preset):
                self._running = False
                self._load(preset)
            case _:
                raise InvalidCommandError(f"unknown command {command!r}")

    def _tau_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.array([spec.min for spec in self._tau_inputs]),
            np.array([spec.max for spec in self._tau_inputs]),
        )

    def _notify(self, message: str, seq: int) -> None:
        with self._lock:
            self._notice = message
            self._notice_seq += 1
            self._notice_command = seq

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

    def _run(self) -> None:
        while not self._stop.is_set():
            tick_start = time.monotonic()
            behind = False
            try:
                if self._running:
                    with self._lock:  # resyncs is read by snapshots
                        due = self._pacer.due(tick_start, self._step, self._speed)
                    budget = max(1, int(TICK_BUDGET_SECONDS / self._seconds_per_sample))
                    behind = due > budget
                    self._integrate(min(due, budget))
                self._update_diagnostics()
            except Exception as exc:  # keep the thread (and the server) alive
                log.exception("engine step failed")
                self._fail(f"internal error in the simulation: {exc}")
            unpaced = self._running and math.isinf(self._speed)
            wait = 0.0 if unpaced or behind else TICK_SECONDS - (time.monotonic() - tick_start)
            if not self._running:
                wait = DIAGNOSTICS_SECONDS
            self._drain(max(wait, 0.0))

    def _integrate(self, n: int) -> int:
        """Advance up to n physics samples, record, and pause with a message on failure.

        Returns the samples advanced: fewer than n when the tick's step budget
        ran out in a stiff stretch (the next call carries on) or on a failure.
        """
        if n <= 0:
            return 0
        n = min(n, MAX_STEPS_PER_TICK)
        grid = self._grid[: n + 1]
        grid[:] = (self._step + np.arange(n + 1)) * PHYSICS_DT
        if self._partial_t is not None:  # the last tick stopped between two samples
            grid[0] = self._partial_t
        out_y = self._out_y[: n + 1]
        out_tau = self._out_tau[: n + 1]
        control = self._control
        out_ctrl = self._out_ctrl[: n + 1] if control.controller is not None else None
        h_min = ki.min_step(grid[-1])
        started = time.perf_counter()
        if out_ctrl is None:
            table, breaks = self._input_table()
            written, status = ki.dp54_advance(
                self._y, grid, breaks, self._pvec, table, LIVE_RTOL, LIVE_ATOL,
                self._step_size, h_min, _tick_step_budget(n), out_y, out_tau, self._stats, self._last,
            )  # fmt: skip
        else:  # the controller at every sample, its torque held to the next (as `simulate` runs it)
            written, status = kc.controlled_advance(
                kc.METHOD_DP54, self._y, grid, self._pvec, control.cvec, control.cstate, LIVE_RTOL, LIVE_ATOL,
                self._step_size, h_min, _tick_step_budget(n), out_y, out_tau, out_ctrl, self._stats,
                self._last, self._held, self._held_view,
            )  # fmt: skip
        elapsed = time.perf_counter() - started
        self._seconds_per_sample = 0.8 * self._seconds_per_sample + 0.2 * elapsed / max(written - 1, 1)
        first = self._step
        keep = [j for j in range(1, written) if (first + j) % RECORD_EVERY == 0]
        with self._lock:
            self._steps_accepted += int(self._stats[0])
            self._steps_rejected += int(self._stats[1])
            self._step = first + written - 1
            self._y = out_y[written - 1].copy()
            self._partial_t = None
            if status == layout.STATUS_STEP_BUDGET and self._last[0] > grid[written - 1]:
                # A stiff stretch used the tick's step budget between two samples: keep the
                # state reached, so the next tick carries on from it instead of starting over.
                self._partial_t = float(self._last[0])
                self._y = self._last[1:].copy()
            if out_ctrl is not None:
                control.last_tau = out_tau[written - 1].copy()
                control.row = out_ctrl[written - 1].copy()
            if keep:
                self._record(
                    grid[keep], out_y[keep], out_tau[keep], None if out_ctrl is None else out_ctrl[keep]
                )
            now = time.monotonic()
            self._pacer.record(now, self._step * PHYSICS_DT)
        if status == layout.STATUS_STEP_BUDGET and (written > 1 or self._partial_t is not None):
            return written - 1  # progress was made; the next call carries on
        if status != layout.STATUS_OK:
            # The state after the last valid sample is not kept; the samples are.
            t_fail = (first + written) * PHYSICS_DT
            self._fail(describe_status(status, t_fail, self._y, self._params))
        return written - 1

    def _record(self, t: np.ndarray, y: np.ndarray, tau: np.ndarray, control: np.ndarray | None) -> None:
        rows = np.empty((t.shape[0], ROW_WIDTH))
        rows[:, CONTROL] = np.nan if control is None else control
        rows[:, SAMPLE_T] = t
        rows[:, SAMPLE_Q] = y[:, :6]
        rows[:, SAMPLE_QD] = y[:, 6:]
        rows[:, SAMPLE_TAU] = tau
        outputs = np.empty((t.shape[0], 5))
        arm.trajectory_outputs_kernel(
            np.ascontiguousarray(y[:, :6]), np.ascontiguousarray(y[:, 6:]), self._pvec, outputs
        )
        rows[:, SAMPLE_OUTPUTS] = outputs
        self._recorder.append(rows)
        if self._recorder.dropped:  # the oldest rows are gone: so are the parameters only they needed
            self._param_log.trim(self._recorder.row_at(self._recorder.bounds()[0])[SAMPLE_T])

    def _fail(self, message: str) -> None:
        log.warning("simulation paused: %s", message)
        with self._lock:
            self._running = False
            self._failure = message
            self._failure_seq += 1

    def _update_diagnostics(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_diagnostics < DIAGNOSTICS_SECONDS:
            return
        self._last_diagnostics = now
        diag = diagnostics_at(self._y[:6], self._y[6:], self._params)
        if diag is not None:  # at the edge of the domain the last values stay
            with self._lock:
                self._diagnostics = diag


def _tick_step_budget(samples: int) -> int:
    """Step budget of one tick; a tick that spends it ends early and the next one carries on."""
    return 100 + 200 * samples


def _plain(changes) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dict(changes).items()}


# Set while `warm_up_controllers` runs: a first start compiles the controllers for ~10-20 s after the
# arm is live, and choosing a law meanwhile is refused with a notice instead of stalling the engine.
CONTROLLERS_COMPILING = threading.Event()


def _warm_up_engine() -> SimEngine:
    preset = Preset(
        name="warm-up", description="", params=ArmParams(), q0=np.array([0.3, 0.3, 0.3, 0.5, -0.5, 1.0]),
        qd0=np.zeros(6), t_end=0.01, dt=0.001, method="adaptive",
        schedule=Schedule.constant([0.0, 0.0, 1e-3, 0.0, 0.0, 0.0]), tau_range=(1.0,) * 6, source="warm-up",
    )  # fmt: skip
    return SimEngine(preset, recorder_capacity=16)


def warm_up(progress=None, controllers: bool = True) -> None:
    """Compile (or load from Numba's cache) what the engine and the app call.

    Runs one short tick of a real engine (schedule and slider inputs, a
    parameter change, the diagnostics) and draws one backbone, so the list of
    kernels cannot drift from what the live app uses. ``progress(fraction,
    what)`` is called between the stages. With ``controllers=False`` the
    closed loop is left to `warm_up_controllers` (the app runs it once the arm
    is live).
    """

    def say(fraction: float, what: str) -> None:
        if progress is not None:
            progress(fraction, what)

    say(0.0, "integrator")
    engine = _warm_up_engine()
    say(0.5, "engine tick")
    engine._apply(Step(2 * PHYSICS_DT))
    engine._apply(SetInputSource("schedule"))
    engine._apply(Step(2 * PHYSICS_DT))
    if controllers:
        say(0.6, "controllers")
        _run_a_controller(engine)
    engine._update_diagnostics(force=True)  # with q' != 0: the skew check's complex-step kernels too
    say(0.8, "drawing")
    q = engine.snapshot().q
    backbone(q, 8)
    section_samples(q, 4)
    say(1.0, "ready")


def _run_a_controller(engine: SimEngine) -> None:
    engine._control.choose("tip_impedance", engine._y[:6])  # one kernel runs every law
    engine._apply(SetTarget(0.7, 0.2))
    engine._apply(Step(2 * PHYSICS_DT))


def warm_up_controllers() -> None:
    """Compile (or load) the closed loop's kernels; `CONTROLLERS_COMPILING` is set meanwhile."""
    CONTROLLERS_COMPILING.set()
    try:
        _run_a_controller(_warm_up_engine())
    finally:
        CONTROLLERS_COMPILING.clear()
