"""`serve`: the browser app. A viser server, one `SimEngine`, and a publisher loop.

The main thread publishes engine snapshots to the scene (~30 Hz), the plots
(~10 Hz) and the readouts (~4 Hz). The engine runs in its own thread;
viser's own threads serve the page and run the GUI callbacks.
"""

from __future__ import annotations

import ipaddress
import logging
import signal
import sys
import threading
import time

import numpy as np
import viser

from .. import engine as eng
from ..io.presets import DEFAULT_PRESET, Preset, load_preset
from ..recorder import COL_Q, COL_T, COL_TAU
from .controls import ControlPanel
from .readouts import format_readouts
from .scene import SECTION_COLORS, ArmScene

log = logging.getLogger(__name__)

SCENE_PERIOD = 1.0 / 30.0  # [s] scene updates
PLOT_PERIOD = 1.0 / 10.0  # [s] plot refreshes
READOUT_PERIOD = 0.25  # [s] readout refreshes
PLOT_WINDOW_SECONDS = 10.0  # [s] of simulated time shown in the plots
PLOT_POINTS = 500  # points per series sent to the plots
COMPILE_NOTICE_AFTER = 2.0  # [s] of warm-up before "compiling..." is printed (a cache load takes < 1 s)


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

    def __init__(self, server: viser.ViserServer, engine: eng.SimEngine, preset: Preset):
        self.server = server
        self.engine = engine
        server.gui.configure_theme(show_share_button=False, control_width="medium")
        snap = engine.snapshot()
        self.scene = ArmScene(server, snap)
        self.controls = ControlPanel(server, engine, preset)
        gui = server.gui
        with gui.add_folder("Readouts"):
            self.readouts = gui.add_markdown(format_readouts(snap))
        empty = np.zeros(2)
        colors = [_hex(c) for c in SECTION_COLORS]
        with gui.add_folder("Plots"):
            self.plots = {
                name: gui.add_uplot(
                    data=(empty,) * 4,
                    series=({"label": "t [s]"},)
                    + tuple({"label": lab, "stroke": col, "width": 2} for lab, col in zip(labels, colors)),
                    scales={"x": {"time": False}},
                    title=title,
                    aspect=1.8,
                )
                for name, title, labels in (
                    ("lengths", "section lengths [m]", ("d1", "d2", "d3")),
                    ("curvatures", "curvatures [1/m]", ("k1", "k2", "k3")),
                    ("forces", "length inputs [N]", ("tau1", "tau2", "tau3")),
                    ("moments", "curvature inputs [N m^2]", ("tau4", "tau5", "tau6")),
                )
            }
        self._failure_seq = snap.failure_seq
        self._notice_seq = snap.notice_seq
        server.on_client_connect(self._on_connect)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        snap = self.engine.snapshot()
        if snap.failure:
            client.add_notification("Simulation paused", snap.failure, color="red")

    def _broadcast(self, title: str, body: str, color: str) -> None:
        for client in self.server.get_clients().values():
            client.add_notification(
                title, body, color=color, auto_close_seconds=None if color == "red" else 8.0
            )

    def publish_scene(self) -> eng.Snapshot:
        snap = self.engine.snapshot()
        with self.server.atomic():
            self.scene.update(snap)
        if snap.failure_seq != self._failure_seq:
            self._failure_seq = snap.failure_seq
            if snap.failure:
                self._broadcast("Simulation paused", snap.failure, "red")
        if snap.notice_seq != self._notice_seq:
            self._notice_seq = snap.notice_seq
            self._broadcast("Command not applied", snap.notice or "", "yellow")
        return snap

    def publish_plots(self) -> None:
        rows = self.engine.recent(PLOT_WINDOW_SECONDS)
        if rows.shape[0] < 2:
            return
        rows = rows[:: max(1, rows.shape[0] // PLOT_POINTS)]
        t = rows[:, COL_T]
        q = rows[:, COL_Q]
        tau = rows[:, COL_TAU]
        with self.server.atomic():
            self.plots["lengths"].data = (t, q[:, 0], q[:, 1], q[:, 2])
            self.plots["curvatures"].data = (t, q[:, 3], q[:, 4], q[:, 5])
            self.plots["forces"].data = (t, tau[:, 0], tau[:, 1], tau[:, 2])
            self.plots["moments"].data = (t, tau[:, 3], tau[:, 4], tau[:, 5])

    def publish_forever(self, stop: threading.Event) -> None:
        """Publish until ``stop`` is set (or KeyboardInterrupt)."""
        next_scene = next_plot = next_readout = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            if now >= next_scene:
                snap = self.publish_scene()
                next_scene += SCENE_PERIOD
                if next_scene < now - SCENE_PERIOD:  # after a stall: one catch-up frame, not a burst
                    next_scene = now
                if now >= next_readout:
                    self.readouts.content = format_readouts(snap)
                    self.controls.recording.content = f"{snap.recorded:,} samples recorded"
                    next_readout = now + READOUT_PERIOD
            if now >= next_plot:
                self.publish_plots()
                next_plot = now + PLOT_PERIOD
            stop.wait(max(0.0, min(next_scene, next_plot) - time.monotonic()))


def _warm_up_with_notice() -> float:
    """Compile or load the kernels, saying so if it takes long; returns the seconds it took."""
    start = time.monotonic()
    timer = threading.Timer(
        COMPILE_NOTICE_AFTER,
        lambda: print(
            "compiling Numba kernels (first start only; later starts load the cache)...", flush=True
        ),
    )
    timer.start()
    try:
        eng.warm_up()
    finally:
        timer.cancel()
    return time.monotonic() - start


def serve(
    host: str = "127.0.0.1",
    port: int = 8080,
    preset: str = DEFAULT_PRESET,
    *,
    stop: threading.Event | None = None,
    on_ready=None,
) -> None:
    """Run the browser app until Ctrl-C (or until ``stop`` is set).

    host: interface to bind; the default is loopback only. Anything else
        exposes an unauthenticated server and prints a warning.
    port: preferred port; if it is busy viser takes the next free one, and the
        URL printed is the port really bound.
    preset: shipped preset name or path of a preset file.
    on_ready: called with the bound URL once the app is up (tests use it).
    """
    loaded = load_preset(preset)
    seconds = _warm_up_with_notice()
    log.info("kernels ready in %.1f s", seconds)
    if not is_loopback(host):
        print(
            f"WARNING: binding {host}: the app has no authentication; anyone who can reach "
            "this address can control the simulation.",
            file=sys.stderr,
            flush=True,
        )
    server = viser.ViserServer(host=host, port=port, verbose=False)
    engine = eng.SimEngine(loaded)
    stop = stop or threading.Event()
    previous_sigterm = None
    if threading.current_thread() is threading.main_thread():
        # `docker stop` and service managers send SIGTERM: shut down as cleanly as on Ctrl-C.
        previous_sigterm = signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    try:
        app = ArmApp(server, engine, loaded)
        engine.start()
        shown_host = "127.0.0.1" if host in ("0.0.0.0", "localhost") else host
        url = f"http://{shown_host}:{server.get_port()}"
        print(
            f"octarm_app: serving {host}:{server.get_port()}, preset {loaded.name!r}: "
            f"open {url}  (Ctrl-C to stop)",
            flush=True,
        )
        if on_ready is not None:
            on_ready(url)
        app.publish_forever(stop)
    except KeyboardInterrupt:
        pass
    finally:
        engine.stop()
        server.stop()
        if previous_sigterm is not None:
            signal.signal(signal.SIGTERM, previous_sigterm)
        print("octarm_app: stopped", flush=True)
