"""`serve`: the browser app. A viser server, one `SimEngine`, and a publisher loop.

The page is served at once; while the Numba kernels compile (a first start)
or load from the cache, it shows the progress, and the arm goes live when
they are ready, playing unless ``paused``. The main thread then publishes
engine snapshots to the scene (~30 Hz), the plots (~10 Hz), the readouts
and the Run folder's status (~4 Hz), and sets every widget back to the
engine's values (`ControlPanel.reconcile`). The engine runs in its own
thread; viser's own threads serve the page and run the GUI callbacks.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import signal
import sys
import threading
import time
from typing import Literal

import numpy as np
import viser

from ..core.preset import Preset
from ..core.user_controller import UserController
from ..io.presets import DEFAULT_PRESET, PresetError, list_presets, load_preset
from ..kernels.layout import (
    CHANNEL_NAMES,
    K_TIP_ERROR,
    N_DOF,
    N_SAMPLE_COLUMNS,
    N_SECTIONS,
    SAMPLE_Q,
    SAMPLE_T,
    SAMPLE_TAU,
    STATE_NAMES,
)
from ..live import engine as eng
from ..live.inputs import InvalidCommandError, check_preset_fits
from .controls import ControlPanel
from .file_server import FileServer
from .readouts import format_control, format_readouts, format_status
from .runs import RunsPanel
from .scene import SECTION_COLORS, ArmScene
from .startup import (
    InputHold,
    StartupPanel,
    compile_the_rest,
    in_background,
    input_handles,
    warm_up_in_background,
)
from .target import PATH_SECONDS, TargetControl
from .world_panel import WorldPanel
from .world_view import WorldView

log = logging.getLogger(__name__)

SCENE_PERIOD = 1.0 / 30.0  # [s] scene updates
PLOT_PERIOD = 1.0 / 10.0  # [s] plot refreshes
READOUT_PERIOD = 0.25  # [s] readout refreshes
PLOT_WINDOW_SECONDS = 10.0  # [s] of simulated time shown in the plots
PLOT_POINTS = 500  # points per series sent to the plots
ERROR_NOTICE_SECONDS = 10.0  # [s] between two notices to the browsers about publisher errors
OVERLAID = ("lengths", "curvatures")  # plots that also show a loaded run's values
# Columns of q (and of tau, which acts on them): the sections' lengths, then their curvatures.
LENGTHS = slice(0, N_SECTIONS)
CURVATURES = slice(N_SECTIONS, N_DOF)


def _hex(rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class ArmApp:
    """The scene and the GUI of one server, fed from one engine."""

    def __init__(
        self,
        server: viser.ViserServer,
        engine: eng.SimEngine,
        presets: dict[str, Preset],
        files: FileServer | None = None,
    ):
        """``presets``: what the preset dropdown offers, by name (`app_presets`); ``files``: where
        downloads are served (without it they go through viser's websocket)."""
        self.server = server
        self.engine = engine
        server.gui.configure_theme(show_share_button=False, control_width="medium")
        snap = engine.snapshot()
        self.controls = ControlPanel(server, engine, presets, files)
        self.target = TargetControl(server, self.controls.post_from, self.controls.notify)
        self.runs = RunsPanel(server, engine, self.controls.post_from, self.controls.notify)
        self.world_panel = WorldPanel(server, engine, self.controls)
        self.world = WorldView(
            server, engine, self.controls.post_from, self.controls.notify, lambda: self.world_panel.hold.value
        )
        gui = server.gui
        with gui.add_folder("Readouts"):
            self.readouts = gui.add_markdown(format_readouts(snap))
        empty = np.zeros(2)
        colors = [_hex(c) for c in SECTION_COLORS]
        with gui.add_folder("Plots"):
            self.plots = {
                name: gui.add_uplot(
                    data=(empty,) * (1 + N_SECTIONS * (2 if name in OVERLAID else 1)),
                    series=({"label": "t [s]"},)  # pyright: ignore[reportArgumentType]  (viser's TypedDict)
                    + tuple({"label": lab, "stroke": col, "width": 2} for lab, col in zip(labels, colors))
                    + tuple(
                        {"label": f"{lab} (run)", "stroke": col, "width": 1, "dash": [6, 4]}
                        for lab, col in zip(labels, colors)
                    )
                    * (name in OVERLAID),
                    scales={"x": {"time": False}},
                    title=title,
                    aspect=1.8,
                )
                for name, title, labels in (
                    ("lengths", "section lengths [m]", STATE_NAMES[LENGTHS]),
                    ("curvatures", "curvatures [1/m]", STATE_NAMES[CURVATURES]),
                    ("forces", "length inputs [N]", CHANNEL_NAMES[LENGTHS]),
                    ("moments", "curvature inputs [N m^2]", CHANNEL_NAMES[CURVATURES]),
                )
            }
            self.plots["tip_error"] = gui.add_uplot(
                data=(empty, empty),
                series=({"label": "t [s]"}, {"label": "tip error [mm]", "stroke": "#dc2828", "width": 2}),
                scales={"x": {"time": False}},
                title="controller: tip to target [mm]",
                aspect=1.8,
            )
        self._failure_seq = snap.failure_seq
        self._notice_seq = snap.notice_seq
        self._last_error_notice = -math.inf
        # The arm at its initial pose with the drawing kernels run as plain Python (milliseconds): a
        # first start shows it at once, rather than after compiling them.
        self.scene = ArmScene(server, snap.q, snap.params.radius, interpreted=True)
        self.scene.on_click(self.controls.guarded(self.world.on_arm_click))
        server.on_client_connect(self._on_connect)

    def hold(self) -> InputHold:
        """Disable every input until the returned hold is released (the engine is not live yet)."""
        return InputHold(input_handles(self.controls, self.controls.downloads, self.runs, self.world_panel))

    def _on_connect(self, client: viser.ClientHandle) -> None:
        snap = self.engine.snapshot()
        if snap.failure:
            client.add_notification("Simulation stopped", snap.failure, color="red")

    def _broadcast(self, title: str, body: str, color: Literal["red", "yellow"]) -> None:
        for client in self.server.get_clients().values():
            client.add_notification(
                title, body, color=color, auto_close_seconds=None if color == "red" else 8.0
            )

    def publish_scene(self) -> eng.Snapshot:
        snap = self.engine.snapshot()
        with self.server.atomic():
            self.scene.update(snap)
            self.target.update(snap)
            self.world.update(snap)
            self.runs.update(snap)
        if snap.failure_seq != self._failure_seq:
            self._failure_seq = snap.failure_seq
            if snap.failure:
                self._broadcast("Simulation stopped", snap.failure + " (press Reset to start again)", "red")
        if snap.notice_seq != self._notice_seq:
            self._notice_seq = snap.notice_seq
            client = self.controls.client_of(snap.notice_command)
            if client is not None:
                client.add_notification(
                    "Not applied", snap.notice or "", color="yellow", auto_close_seconds=8.0
                )
            else:  # no browser's command caused it (e.g. the Python controller was switched off)
                self._broadcast(
                    "Not applied" if snap.notice_command else "Notice", snap.notice or "", "yellow"
                )
        self.controls.reconcile(snap)
        return snap

    def publish_plots(self) -> None:
        recent = self.engine.recent(PLOT_WINDOW_SECONDS)
        if recent.shape[0] < 2:
            return
        path = recent[recent[:, SAMPLE_T] >= recent[-1, SAMPLE_T] - PATH_SECONDS]  # the tip's, undecimated
        rows = recent[:: max(1, recent.shape[0] // PLOT_POINTS)]
        t = rows[:, SAMPLE_T]
        q = rows[:, SAMPLE_Q]
        tau = rows[:, SAMPLE_TAU]
        error = rows[:, N_SAMPLE_COLUMNS + K_TIP_ERROR]
        controlled = np.isfinite(error)  # NaN while the sliders drove the arm
        ghost = self.runs.overlay(t, float(t[-1]))
        if ghost is None:  # NaN: no line (uPlot skips points that are not numbers)
            ghost = np.full_like(q, np.nan)
        with self.server.atomic():
            self.plots["lengths"].data = (t, *q[:, LENGTHS].T, *ghost[:, LENGTHS].T)
            self.plots["curvatures"].data = (t, *q[:, CURVATURES].T, *ghost[:, CURVATURES].T)
            self.plots["forces"].data = (t, *tau[:, LENGTHS].T)
            self.plots["moments"].data = (t, *tau[:, CURVATURES].T)
            self.plots["tip_error"].data = (t[controlled], 1e3 * error[controlled])
            self.target.update_path(path)

    def publish_readouts(self, snap: eng.Snapshot) -> None:
        run = self.runs.readout(snap)
        self.readouts.content = format_readouts(snap) + (f"\n| loaded run | {run} |" if run else "")
        self.controls.status.content = format_status(snap)
        self.controls.control_status.content = format_control(snap)
        self.controls.recording.content = f"{snap.recorded:,} samples recorded"

    def publish_forever(self, stop: threading.Event) -> None:
        """Publish until ``stop`` is set (or KeyboardInterrupt); an error in a round is logged, not fatal."""
        next_scene = next_plot = next_readout = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            try:
                if now >= next_scene:
                    snap = self.publish_scene()
                    next_scene += SCENE_PERIOD
                    if next_scene < now - SCENE_PERIOD:  # after a stall: one catch-up frame, not a burst
                        next_scene = now
                    if now >= next_readout:
                        self.publish_readouts(snap)
                        next_readout = now + READOUT_PERIOD
                if now >= next_plot:
                    self.publish_plots()
                    next_plot = now + PLOT_PERIOD
            except Exception as exc:  # keep publishing: one bad round must not freeze every browser
                log.exception("publishing to the browsers failed")
                next_scene, next_plot = now + SCENE_PERIOD, now + PLOT_PERIOD
                if now - self._last_error_notice > ERROR_NOTICE_SECONDS:
                    self._last_error_notice = now
                    self._broadcast("Internal error", f"updating the view failed: {exc}", "yellow")
            stop.wait(max(0.0, min(next_scene, next_plot) - time.monotonic()))


def app_presets(start: Preset) -> dict[str, Preset]:
    """The presets the dropdown offers: the shipped ones that fit the app, and the one it started with."""
    presets = {}
    for preset in list_presets():
        try:
            check_preset_fits(preset)
        except InvalidCommandError as exc:
            log.warning("preset %s not offered: %s", preset.name, exc)
            continue
        presets[preset.name] = preset
    presets[start.name] = start
    return presets


def start_file_server(host: str, app_port: int, port: int | None) -> FileServer:
    """The downloads' HTTP server on ``port``, or (None) on the app's port + 1 if free, else any free one."""
    if port is not None:
        return FileServer(host, port).start()
    try:
        return FileServer(host, app_port + 1 if 0 < app_port < 65535 else 0).start()
    except OSError:  # taken: any free port (the page is told which)
        return FileServer(host, 0).start()


def serve(
    host: str = "127.0.0.1",
    port: int = 8080,
    preset: str = DEFAULT_PRESET,
    *,
    paused: bool = False,
    stop: threading.Event | None = None,
    on_ready=None,
    download_port: int | None = None,
    controller: UserController | None = None,
) -> None:
    """Run the browser app until Ctrl-C, SIGTERM, or until ``stop`` is set.

    host: interface to bind; the default is loopback only. Anything else
        exposes an unauthenticated server and prints a warning.
    port: preferred port; if it is busy viser takes the next free one, and the
        URL printed is the port really bound.
    preset: shipped preset name or path of a preset file; its parameters must
        lie within the app's declared inputs (`octarm_app.live.inputs`).
    paused: start with the simulation paused (default: it plays at once).
    on_ready: called with the bound URL once the arm is live (tests use it).
    download_port: port of the downloads' plain HTTP server, on the same host
        (`file_server`); None: the app's port + 1 if it is free, else any free one.
    controller: a Python controller (loaded from the command line's ``--controller``), offered as
        one more mode of the Control folder.
    """
    loaded = load_preset(preset)
    try:
        check_preset_fits(loaded)
    except InvalidCommandError as exc:
        raise PresetError(str(exc)) from None
    if not is_loopback(host):
        print(
            f"WARNING: binding {host}: the app has no authentication; anyone who can reach "
            "this address can control the simulation.",
            file=sys.stderr,
            flush=True,
        )
    server = viser.ViserServer(host=host, port=port, verbose=False)
    stop = stop or threading.Event()
    previous_handlers = {}
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C, and SIGTERM from `docker stop` or a service manager, end the serving loop below: a
        # KeyboardInterrupt raised wherever the main thread happens to be (an import a first start's
        # compile triggers, say) could not be relied on to unwind cleanly.
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous_handlers[sig] = signal.signal(sig, lambda signum, frame: stop.set())
    engine = None
    files = None
    try:
        files = start_file_server(host, server.get_port(), download_port)
        server.gui.configure_theme(show_share_button=False, control_width="medium")
        shown_host = "127.0.0.1" if host in ("0.0.0.0", "localhost") else host
        url = f"http://{shown_host}:{server.get_port()}"
        print(
            f"octarm_app: serving {host}:{server.get_port()}, preset {loaded.name!r}: "
            f"open {url}  (Ctrl-C to stop; downloads on port {files.port})",
            flush=True,
        )
        # The whole page at once, before any kernel of the simulation runs (a first start compiles them).
        engine = eng.SimEngine(loaded, controller=controller, deferred=True)
        built = in_background(lambda: ArmApp(server, engine, {loaded.name: loaded}, files), stop)
        if built is None:
            return
        app = built[0]
        held = app.hold()
        panel = StartupPanel(server, app.controls.run_folder, app.controls.status)
        # The closed loop compiles after the arm is live, unless the preset starts with it.
        with_controllers = loaded.controller is not None
        # Reading and checking every shipped preset runs the model (a first start compiles it): after
        # the page is drawn, before the warm-up that needs the same kernels.
        offered = in_background(lambda: app_presets(loaded), stop)
        if offered is None:
            return
        app.controls.offer_presets(offered[0])
        seconds = warm_up_in_background(panel, stop, with_controllers)
        if seconds is None:
            return
        panel.remove()
        engine.start()
        held.release()
        compile_the_rest(
            controllers=not with_controllers,
            on_ready=lambda what, s: print(f"octarm_app: {what} ready ({s:.1f} s after live)", flush=True),
        )
        if not paused:
            engine.post(eng.Play())
        print(
            f"octarm_app: arm live ({'paused' if paused else 'playing'}; kernels ready in {seconds:.1f} s)",
            flush=True,
        )
        if on_ready is not None:
            on_ready(url)
        app.publish_forever(stop)
    except KeyboardInterrupt:
        pass
    finally:
        if engine is not None:
            engine.stop()
        if files is not None:
            files.stop()
        server.stop()
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
        print("octarm_app: stopped", flush=True)
