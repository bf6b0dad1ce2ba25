"""The Runs folder: load a run from a CSV, show it as a ghost arm beside the live one, scrub and play it.

A browser uploads a CSV ("Load CSV"); `io.run_csv.read_run` reads it with the
live arm's parameters (never as a path, never written anywhere) or refuses it
with a notice naming the line and column, and nothing else changes. Each
loaded run gets a translucent arm (`ArmScene` as a ghost) and a folder: its
time [s] (a slider to scrub), play/pause at a speed factor, "lock to live"
(the run's time follows the simulation's, so both play from the same start),
shown or hidden, remove, and "start live from here", which posts `SetState`
with the run's q and q' at that time. The callbacks only change this panel's
state or post that command; `update`, in the publisher loop, draws.
The numbers shown (the tip difference, the plots' overlay) come from the
run's own samples, never from a downsampled copy.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser

from ..core.trajectory import Trajectory
from ..io.run_csv import MAX_RUN_BYTES, RunFileError, read_run
from ..live import engine as eng
from .controls import publish_value
from .fit_panel import FitPanel
from .recording import record_run
from .scene import ArmScene

log = logging.getLogger(__name__)

MAX_LOADED_RUNS = 4  # runs loaded in the Runs folder at once (a sweep's run limit is sweeps.spec.MAX_RUNS)
PLAY_BUTTONS = ("Play", "Pause")
SPEEDS = ("0.25x", "0.5x", "1x", "2x", "4x")


def display_name(name: object) -> str:
    """A file name as shown, never used as a path: printable, at most 60 characters."""
    text = "".join(c for c in str(name) if c.isprintable())[:60]
    return text or "run"


@dataclass
class LoadedRun:
    """One loaded run, its ghost arm and its widgets."""

    traj: Trajectory
    name: str
    ghost: ArmScene
    folder: Any  # viser GUI handles
    slider: Any
    lock: Any
    shown: Any
    run_t: float = 0.0  # [s] the run's time shown
    playing: bool = False
    speed: float = 1.0
    last_wall: float = field(default_factory=time.monotonic)

    def index_at(self, t: float) -> int:
        """The sample at or just before time t [s] (clamped to the run)."""
        i = int(np.searchsorted(self.traj.t, t, side="right")) - 1
        return min(max(i, 0), len(self.traj) - 1)


class RunsPanel:
    """The Runs folder and the loaded runs; ``post(event, command)`` and ``notify`` as `ControlPanel`'s."""

    def __init__(self, server: viser.ViserServer, engine: eng.SimEngine, post, notify) -> None:
        self._server = server
        self._engine = engine
        self._post = post
        self._notify = notify
        self._lock = threading.Lock()
        self._saving = threading.Lock()  # held while a recording is drawn and sent
        self._loading = threading.Lock()  # held while an uploaded file is read
        self.runs: list[LoadedRun] = []
        self._count = 0  # runs ever loaded: node names never repeat
        gui = server.gui
        with gui.add_folder("Runs", expand_by_default=False) as self.folder:
            self.upload = gui.add_upload_button("Load CSV", mime_type=".csv,.gz,text/csv")
            self.upload.on_upload(self._on_upload)
            gui.add_markdown(
                f"A trajectory CSV (this app's, or any with t, d1..d3, k1..k3), at most "
                f"{MAX_RUN_BYTES // 2**20} MB; {MAX_LOADED_RUNS} runs at once."
            )
            self.save = gui.add_button("Save recording (.viser)")
            self.save.on_click(self._on_save)
            self.fitting = FitPanel(server, engine, self, post, notify)

    # ---- callbacks: panel state, or a command ---------------------------------------

    def _on_upload(self, event) -> None:
        if event.client is None:
            return
        uploaded = event.target.value
        name = display_name(getattr(uploaded, "name", "run"))
        content = getattr(uploaded, "content", b"")
        if not isinstance(content, bytes):
            self._notify(event.client, "Not loaded", f"{name}: not a file")
            return
        if not self._loading.acquire(blocking=False):  # one file parsed at a time (see _on_save)
            self._notify(event.client, "Not loaded", f"{name}: another file is being read; try again")
            return
        try:
            if self._full(event.client):
                return
            try:
                traj = read_run(content, name, self._engine.snapshot().params)
            except RunFileError as exc:
                self._notify(event.client, "Not loaded", str(exc))
                return
            with self._lock:
                self._add(traj, name)
        finally:
            self._loading.release()

    def _full(self, client) -> bool:
        with self._lock:
            if len(self.runs) < MAX_LOADED_RUNS:
                return False
        self._notify(client, "Not loaded", f"{MAX_LOADED_RUNS} runs are loaded: remove one first")
        return True

    def _add(self, traj: Trajectory, name: str) -> None:
        self._count += 1
        gui = self._server.gui
        ghost = ArmScene(
            self._server, traj.q[0], traj.params.radius, prefix=f"/runs/run{self._count}", ghost=True
        )
        with self.folder, gui.add_folder(name) as folder:
            slider = gui.add_slider(
                "time [s]",
                min=float(traj.t[0]),
                max=float(traj.t[-1]),
                step=float(np.min(np.diff(traj.t))),
                initial_value=float(traj.t[0]),
            )
            buttons = gui.add_button_group("run", PLAY_BUTTONS)
            speed = gui.add_button_group("speed", SPEEDS)
            lock = gui.add_checkbox("lock to live time", False)
            shown = gui.add_checkbox("show", True)
            start = gui.add_button("Start live from here")
            remove = gui.add_button("Remove")
        run = LoadedRun(traj, name, ghost, folder, slider, lock, shown, run_t=float(traj.t[0]))
        slider.on_update(lambda e, r=run: self._on_scrub(e, r))
        buttons.on_click(
            lambda e, r=run: self._set(r, playing=e.target.value == "Play") if e.client else None
        )
        speed.on_click(lambda e, r=run: self._set(r, speed=float(str(e.target.value).rstrip("x"))))
        shown.on_update(lambda e, r=run: setattr(r.ghost, "visible", bool(r.shown.value)))
        start.on_click(lambda e, r=run: self._on_start_live(e, r))
        remove.on_click(lambda e, r=run: self._on_remove(e, r))
        self.runs.append(run)

    def _set(self, run: LoadedRun, **changes) -> None:
        with self._lock:
            run.last_wall = time.monotonic()
            for key, value in changes.items():
                setattr(run, key, value)

    def _on_scrub(self, event, run: LoadedRun) -> None:
        if event.client is None:
            return
        self._set(run, run_t=float(run.slider.value), playing=False)

    def _on_start_live(self, event, run: LoadedRun) -> None:
        if event.client is None:
            return
        i = run.index_at(run.run_t)
        try:
            command = eng.SetState(tuple(run.traj.q[i]), tuple(run.traj.qd[i]))
        except eng.InvalidCommandError as exc:
            self._notify(event.client, "Not applied", str(exc))
            return
        self._post(event, command)

    def _on_save(self, event) -> None:
        """The live recording as a viser scene recording, downloaded by the browser that asked.

        Drawn in its own thread, one at a time: viser runs every client's callbacks in one small
        pool, and a burst of clicks must not keep the other browsers' edits waiting behind it.
        """
        if event.client is None:
            return
        if not self._saving.acquire(blocking=False):
            self._notify(event.client, "Not saved", "a recording is being saved: its download comes next")
            return
        started = False
        try:
            traj = self._engine.trajectory()
            if len(traj) < 2:
                self._notify(event.client, "Not saved", "nothing recorded yet: press Play first")
                return
            threading.Thread(
                target=self._save, args=(traj, event.client), name="save-recording", daemon=True
            ).start()
            started = True
        finally:
            if not started:  # the thread releases it when it ends
                self._saving.release()

    def _save(self, traj, client) -> None:
        try:
            data = record_run(traj).serialize()
            client.send_file_download("octarm_run.viser", data, save_immediately=True)
        except Exception as exc:  # the app keeps running; the browser that asked is told
            log.exception("saving the recording failed")
            self._notify(client, "Not saved", f"{type(exc).__name__}: {exc}")
        finally:
            self._saving.release()

    def _on_remove(self, event, run: LoadedRun) -> None:
        if event.client is None:
            return
        with self._lock:
            if run in self.runs:
                self.runs.remove(run)
                run.ghost.remove()
                run.folder.remove()

    # ---- the publisher loop ------------------------------------------------------------

    def update(self, snap: eng.Snapshot) -> None:
        """Advance the playing runs, follow live time where locked, draw the ghosts (in server.atomic())."""
        now = time.monotonic()
        self.fitting.update()
        with self._lock:
            for run in self.runs:
                t0, t1 = float(run.traj.t[0]), float(run.traj.t[-1])
                before = run.run_t
                if run.lock.value:
                    run.run_t = min(max(snap.t, t0), t1)
                elif run.playing:
                    run.run_t = min(run.run_t + (now - run.last_wall) * run.speed, t1)
                    run.playing = run.run_t < t1
                run.last_wall = now
                i = run.index_at(run.run_t)
                if run.ghost.visible:
                    run.ghost.draw(run.traj.q[i], run.traj.params.radius)
                if run.run_t != before:
                    publish_value(run.slider, run.run_t)

    def shown_run(self) -> tuple[LoadedRun, int] | None:
        """The first shown run and its sample at its time, for the readouts and the plots."""
        with self._lock:
            for run in self.runs:
                if run.shown.value:
                    return run, run.index_at(run.run_t)
        return None

    def overlay(self, t_live: np.ndarray, now: float) -> np.ndarray | None:
        """The shown run's q (n, 6) on the plots' window: its time running beside the live window's end."""
        shown = self.shown_run()
        if shown is None:
            return None
        run, _ = shown
        t = t_live - now + run.run_t
        return np.column_stack([np.interp(t, run.traj.t, run.traj.q[:, j]) for j in range(6)])

    def readout(self, snap: eng.Snapshot) -> str | None:
        """One line: the shown run, its time, and the distance between its tip and the live tip."""
        shown = self.shown_run()
        if shown is None or snap.diagnostics is None:
            return None
        run, i = shown
        x, z, _ = run.traj.tip[i]
        dx, dz = snap.diagnostics.tip[0] - x, snap.diagnostics.tip[1] - z
        delta = f"({1e3 * dx:+.1f}, {1e3 * dz:+.1f}) mm"
        return f"{run.name} at t = {run.traj.t[i]:.3f} s: live tip - run tip = {delta}"
