"""The server process of bench_app.py: the real `octarm_app.app.serve` with measuring hooks.

`main` (``bench_app.py --child CTL_FILE``) installs the hooks from outside the
package, then calls `serve` as ``octarm-app serve`` does:

- a `SimEngine` subclass (put in place of `octarm_app.live.engine.SimEngine` before
  `serve` builds the engine) keeps the engine and timestamps every `SetTau`
  when it is posted and when it is applied;
- wrappers of `ArmApp.publish_scene` and `ArmApp.publish_plots` count and time
  every publish;
- wrappers in viser and websockets count the backbone updates serialized for a
  client, time the websocket sends and timestamp the GUI messages received.

It answers the benchmark's requests (`Requests`) over a local
`multiprocessing.connection` socket whose port it writes to CTL_FILE.
Engine-level numbers (simulated time, re-synchronisations, command latency)
are measured here, in the server's process.
"""

from __future__ import annotations

import itertools
import math
import os
import random
import threading
import time
from collections import deque
from multiprocessing.connection import Listener
from pathlib import Path

import numpy as np
import viser._messages as vmsg
from common import versions
from websockets.asyncio.connection import Connection

import octarm_app.app.server as srv
import octarm_app.live.engine as eng

BACKBONE = "/arm/backbone"


class Record:
    """What the hooks saw, with time.monotonic() stamps (shared by the processes of the machine)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.ready = threading.Event()  # serve() is up, `url` and `engine` are set
        self.url = ""
        self.engine: eng.SimEngine | None = None
        self.posts: deque = deque(maxlen=10_000)  # (monotonic, index, value, wall) of every SetTau posted
        self.applies: deque = deque(maxlen=10_000)  # (monotonic, index, value) of every SetTau applied
        self.publishes: list = []  # (monotonic start, seconds, q changed) of every publish_scene
        self.plots: list = []  # (monotonic start, seconds) of every publish_plots
        self.sent: list = []  # monotonic time each backbone update is serialized for a websocket
        self.ws_sends: list = []  # (monotonic start, seconds awaited, bytes) of every websocket send
        self.ws_recvs: deque = deque(maxlen=10_000)  # (monotonic, wall) of every GUI message received

    def wait_engine(self, timeout: float = 180.0) -> eng.SimEngine:
        if not self.ready.wait(timeout):
            raise RuntimeError("the app did not come up")
        return self.engine

    def publish_stats(self, t0: float, t1: float) -> dict:
        """Publishes, backbone updates sent and websocket sends between two monotonic times."""
        with self.lock:
            rows = [p for p in self.publishes if t0 <= p[0] < t1]
            plot_rows = [p for p in self.plots if t0 <= p[0] < t1]
        starts = [p[0] for p in rows]
        sends = [w for w in list(self.ws_sends) if t0 <= w[0] < t1]
        return {
            "sent": sum(1 for t in list(self.sent) if t0 <= t < t1),
            "ws_sends": len(sends),
            "ws_bytes": sum(w[2] for w in sends),
            "ws_durations": [w[1] for w in sends],
            "count": len(rows),
            "changed": sum(1 for p in rows if p[2]),
            "durations": [p[1] for p in rows],
            "intervals": [b - a for a, b in itertools.pairwise(starts)],
            "plot_count": len(plot_rows),
            "plot_durations": [p[1] for p in plot_rows],
        }

    def first_after(self, after: float, index: int) -> dict:
        """The first SetTau of ``index`` posted and applied, and the first GUI message, after ``after``."""
        post = next((p for p in list(self.posts) if p[0] >= after and p[1] == index), None)
        apply = next((a for a in list(self.applies) if a[0] >= after and a[1] == index), None)
        recv = next((r for r in list(self.ws_recvs) if r[0] >= after), None)
        return {
            "received_wall": recv[1] if recv else None,
            "posted": post[0] if post else None,
            "posted_wall": post[3] if post else None,
            "applied": apply[0] if apply else None,
        }


# ---- the hooks -----------------------------------------------------------------------


def hook_engine(record: Record) -> None:
    """serve() builds `eng.SimEngine(preset)`: make it one that keeps itself and stamps SetTau."""

    class BenchEngine(eng.SimEngine):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            record.engine = self

        def post(self, command):
            t = time.monotonic()
            seq = super().post(command)
            if isinstance(command, eng.SetTau):
                record.posts.append((t, command.index, command.value, time.time()))
            return seq

        def _apply(self, command):
            super()._apply(command)
            if isinstance(command, eng.SetTau):
                record.applies.append((time.monotonic(), command.index, command.value))

    eng.SimEngine = BenchEngine


def hook_publishers(record: Record) -> None:
    """Count and time every ArmApp.publish_scene (noting whether the pose changed) and publish_plots."""
    original_scene = srv.ArmApp.publish_scene
    original_plots = srv.ArmApp.publish_plots
    last_q: list = [None]

    def publish_scene(self):
        t0 = time.monotonic()
        snap = original_scene(self)
        dt = time.monotonic() - t0
        changed = last_q[0] is None or not np.array_equal(snap.q, last_q[0])
        last_q[0] = snap.q
        with record.lock:
            record.publishes.append((t0, dt, changed))
        return snap

    def publish_plots(self):
        t0 = time.monotonic()
        original_plots(self)
        with record.lock:
            record.plots.append((t0, time.monotonic() - t0))

    srv.ArmApp.publish_scene = publish_scene
    srv.ArmApp.publish_plots = publish_plots


def hook_transport(record: Record) -> None:
    """What leaves for the clients and what comes back.

    viser's message producer serializes each message of a window with
    as_serializable_dict (after its buffer dropped superseded updates of the
    same property) and awaits one websocket send per window.
    """
    original_serialize = vmsg.SceneNodeUpdateMessage.as_serializable_dict
    original_send = Connection.send
    original_recv = Connection.recv

    def as_serializable_dict(self, *args, **kwargs):
        if self.name == BACKBONE and "points" in self.updates:
            record.sent.append(time.monotonic())
        return original_serialize(self, *args, **kwargs)

    async def ws_send(self, message, *args, **kwargs):
        t0 = time.monotonic()
        try:
            return await original_send(self, message, *args, **kwargs)
        finally:
            record.ws_sends.append((t0, time.monotonic() - t0, len(message)))

    async def ws_recv(self, *args, **kwargs):
        data = await original_recv(self, *args, **kwargs)
        # Client messages are plain msgpack: the type name is in the bytes.
        if isinstance(data, bytes) and b"GuiUpdateMessage" in data:
            record.ws_recvs.append((time.monotonic(), time.time()))
        return data

    vmsg.SceneNodeUpdateMessage.as_serializable_dict = as_serializable_dict
    Connection.send = ws_send
    Connection.recv = ws_recv


# ---- helper threads ------------------------------------------------------------------


class SliderWatch:
    """Polls the engine's tau sliders at 1 kHz and notes when an armed one changes value."""

    def __init__(self, record: Record):
        self.record = record
        self.on = self.armed = False
        self.index, self.old, self.seen = 0, 0.0, None
        self.changed = threading.Event()

    def start(self) -> None:
        self.on = True
        threading.Thread(target=self._poll, name="bench-poller", daemon=True).start()

    def _poll(self) -> None:
        engine = self.record.wait_engine()
        while self.on:
            if self.armed:
                value = float(engine.snapshot().tau_sliders[self.index])
                if value != self.old:
                    self.seen = (time.monotonic(), value)
                    self.armed = False
                    self.changed.set()
            time.sleep(0.001)

    def arm(self, index: int) -> dict:
        self.changed.clear()
        self.index = index
        self.old = float(self.record.wait_engine().snapshot().tau_sliders[index])
        self.seen = None
        armed_at = time.monotonic()
        self.armed = True
        return {"old": self.old, "armed_at": armed_at}

    def wait(self, seconds: float) -> bool:
        ok = self.changed.wait(seconds)
        self.armed = False
        return ok


class Driver:
    """Keeps the arm moving in sliders mode, like a second user dragging a slider: a sine on one tau."""

    def __init__(self, record: Record):
        self.record = record
        self.on = False

    def start(self, index: int, amplitude: float, frequency: float) -> None:
        self.on = True
        args = (index, amplitude, frequency)
        threading.Thread(target=self._drive, args=args, name="bench-driver", daemon=True).start()

    def _drive(self, index: int, amplitude: float, frequency: float) -> None:
        engine = self.record.wait_engine()
        t0 = time.monotonic()
        while self.on:
            t = time.monotonic() - t0
            engine.post(eng.SetTau(index, amplitude * math.sin(2 * math.pi * frequency * t)))
            time.sleep(1 / 30)
        engine.post(eng.SetTau(index, 0.0))


# ---- the requests --------------------------------------------------------------------


class Requests:
    """What the benchmark may ask: each public method is one request, by name."""

    def __init__(self, record: Record, stop: threading.Event):
        self.record = record
        self._stop = stop
        self._watch = SliderWatch(record)
        self._driver = Driver(record)

    def ready(self, timeout: float = 180.0) -> dict:
        """The URL, the preset, the engine's timing constants and the versions, once serve() is up."""
        engine = self.record.wait_engine(timeout)
        snap = engine.snapshot()
        return {
            "url": self.record.url,
            "pid": os.getpid(),
            "preset": snap.preset_name,
            "input_source": snap.input_source,
            "PHYSICS_DT": eng.PHYSICS_DT,
            "TICK_SECONDS": eng.TICK_SECONDS,
            "MAX_LAG_SECONDS": eng.MAX_LAG_SECONDS,
            "MAX_STEPS_PER_TICK": eng.MAX_STEPS_PER_TICK,
            "SCENE_PERIOD": srv.SCENE_PERIOD,
            "versions": versions("numpy", "numba", "viser", "octarm_app"),
        }

    def command(self, name: str, value: float | None = None) -> bool:
        command = {
            "Play": lambda: eng.Play(),
            "Pause": lambda: eng.Pause(),
            "Reset": lambda: eng.Reset(),
            "SetSpeed": lambda: eng.SetSpeed(float(value)),
            "SetTau0": lambda: eng.SetTau(0, float(value)),
        }[name]()
        engine = self.record.wait_engine()
        return engine.wait_applied(engine.post(command), 5.0)

    def snap(self) -> dict:
        s = self.record.wait_engine().snapshot()
        return {
            "mono": time.monotonic(),
            "t": s.t,
            "resyncs": s.resyncs,
            "running": s.running,
            "speed": s.speed,
            "rtf": s.realtime_factor,
            "tau_sliders": [float(x) for x in s.tau_sliders],
            "failure": s.failure,
            "recorded": s.recorded,
            "input_source": s.input_source,
        }

    def threads(self) -> list:
        """(native id, name) of the server's Python threads."""
        return [(t.native_id, t.name) for t in threading.enumerate()]

    def publish_stats(self, t0: float, t1: float) -> dict:
        return self.record.publish_stats(t0, t1)

    def latency(self, n: int, index: int, max_gap: float) -> list:
        """post(SetTau) -> wait_applied, n times at random phases of the engine's tick."""
        engine = self.record.wait_engine()
        rng = random.Random(1)
        out = []
        for k in range(n):
            time.sleep(rng.uniform(0.0, max_gap))
            t0 = time.monotonic()
            ok = engine.wait_applied(engine.post(eng.SetTau(index, 0.01 * (1 + k % 2))), 5.0)
            out.append((time.monotonic() - t0, engine.last_command_latency, ok))
        engine.wait_applied(engine.post(eng.SetTau(index, 0.0)), 5.0)
        return out

    def watch_start(self) -> bool:
        self._watch.start()
        return True

    def watch_arm(self, index: int) -> dict:
        return self._watch.arm(index)

    def watch_wait(self, wait: float, after: float) -> dict:
        """Wait for the armed slider to change; what the hooks saw of it since ``after``."""
        ok = self._watch.wait(wait)
        return {"ok": ok, "seen": self._watch.seen, **self.record.first_after(after, self._watch.index)}

    def watch_stop(self) -> bool:
        self._watch.on = False
        return True

    def drive_start(self, index: int, amplitude: float, frequency: float) -> bool:
        self._driver.start(index, amplitude, frequency)
        return True

    def drive_stop(self) -> bool:
        self._driver.on = False
        return True

    def stop(self) -> bool:
        self._stop.set()
        return True


def answer(listener: Listener, requests: Requests, stop: threading.Event) -> None:
    """Serve the benchmark's requests, (name, kwargs) -> ("ok", value) or ("error", text), until "stop"."""
    conn = listener.accept()
    while True:
        try:
            name, kwargs = conn.recv()
        except (EOFError, OSError):
            stop.set()
            return
        try:
            if name.startswith("_"):
                raise AttributeError(f"no request {name!r}")
            reply = ("ok", getattr(requests, name)(**kwargs))
        except Exception as exc:  # report to the benchmark, keep serving
            reply = ("error", f"{type(exc).__name__}: {exc}")
        conn.send(reply)
        if name == "stop":
            return


def main(ctl_file: str, preset: str) -> int:
    """Install the hooks, open the request socket (its port goes to ``ctl_file``), run serve()."""
    record = Record()
    stop = threading.Event()
    hook_engine(record)
    hook_publishers(record)
    hook_transport(record)

    def on_ready(url: str) -> None:
        record.url = url
        record.ready.set()

    listener = Listener(("127.0.0.1", 0), authkey=bytes.fromhex(os.environ["OCTARM_BENCH_KEY"]))
    tmp = ctl_file + ".tmp"
    Path(tmp).write_text(str(listener.address[1]))
    os.replace(tmp, ctl_file)
    requests = Requests(record, stop)
    threading.Thread(target=answer, args=(listener, requests, stop), name="bench-rpc", daemon=True).start()
    srv.serve(host="127.0.0.1", port=0, preset=preset, stop=stop, on_ready=on_ready)
    return 0
