#!/usr/bin/env python
"""Performance benchmark of the browser app (its performance targets).

One run (about 90 s) starts the real app, connects one headless Chromium page
and prints one markdown table. Every ratio is between two numbers measured in
the same run.

    python benchmarks/bench_app.py              # the whole benchmark
    python benchmarks/bench_app.py --no-browser # engine and server only

Where things run:

- The **server** is a subprocess of this script (so that its CPU use can be
  read from /proc/PID/stat alone). It is this same file run with ``--child``:
  it calls the real `octarm_app.app.serve` (what ``octarm-app serve`` calls)
  after installing measuring hooks from outside the package: a `SimEngine`
  subclass that keeps a reference to the engine and timestamps `SetTau` posts
  and applications; wrappers of `ArmApp.publish_scene` / `publish_plots` that
  count and time the publishes; and wrappers in viser and websockets that
  count the backbone updates serialized for a client, the websocket sends and
  the GUI messages received. It answers requests over a local
  `multiprocessing.connection` socket (snapshots, commands, latency loops).
  Engine-level numbers (simulated time, re-synchronisations, command latency)
  are measured there, in the server's process.
- The **browser** is Debian's Chromium driven by the playwright package from
  this (parent) process. An init script counts, inside the page, the scene
  messages the websocket worker hands to the page, the distinct backbone
  point arrays that appear in the client's scene-tree store, the rendered
  frames (requestAnimationFrame), the main thread's long tasks, and the
  times of key events and of GUI messages passed to the worker.

Progress goes to stderr and the table to stdout. See benchmarks/README.md,
"bench_app.py", for what each row measures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import random
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
for _path in (str(REPO), str(HERE)):  # run from a checkout even when not installed
    if _path not in sys.path:
        sys.path.insert(0, _path)

from common import cpu_model, load_average  # noqa: E402

PRESET = "straight_start"  # sine inputs on the curvatures: the arm never stops moving
VIEWPORT = (1280, 800)
SMALL_VIEWPORT = (320, 240)

# Targets of the browser app.
TARGET_RTF = 1.0
RTF_TOLERANCE = 0.01  # PASS if |RTF - 1| <= 1 %
TARGET_UPDATES = 30.0  # scene updates per second reaching the client
UPDATES_TOLERANCE = 1.0  # PASS if >= 29 /s (the server publishes every 1/30 s)
TARGET_LATENCY_S = 0.050  # judged on the 95th percentile

# The same Chromium switches as tests/test_browser.py (Debian's chromium, software WebGL).
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

# Counters inside the page. viser's client receives the websocket in a Web
# Worker, which posts decoded "message_batch"es to the page; the page queues
# scene messages and applies them in its render loop (one drain per frame).
PAGE_JS = r"""
(() => {
  const B = (window.__bench = {});
  B.reset = () => {
    B.t0 = performance.now();
    B.frames = 0; B.batches = 0; B.messages = 0; B.sceneMessages = 0;
    B.backboneMessages = 0; B.distinct = 0; B.polls = 0;
    B.arrivals = []; B.changes = []; B.keys = []; B.guiSends = [];
    B.longTasks = 0; B.longTaskMs = 0; B.longestTask = 0;
  };
  B.reset();
  B.lastPoints = null; B.lastSig = null;
  B.read = () => ({
    elapsed_ms: performance.now() - B.t0, frames: B.frames, batches: B.batches,
    messages: B.messages, scene_messages: B.sceneMessages,
    backbone_messages: B.backboneMessages, distinct: B.distinct, polls: B.polls,
    arrivals: B.arrivals.slice(0, 4000), changes: B.changes.slice(0, 4000),
    keys: B.keys.slice(0, 1000), gui_sends: B.guiSends.slice(0, 1000), hidden: document.hidden,
    long_tasks: B.longTasks, long_task_ms: B.longTaskMs, longest_task_ms: B.longestTask,
  });
  // Key presses: when the browser created the event and when the page's JS got to handle it
  // (epoch milliseconds, comparable with the server's time.time()).
  document.addEventListener("keydown", (e) => {
    const origin = performance.timeOrigin;
    B.keys.push({ created: origin + e.timeStamp, handled: origin + performance.now() });
  }, true);
  // Long tasks (> 50 ms) on the page's main thread: rendering, React, message handling.
  try {
    new PerformanceObserver((list) => {
      for (const e of list.getEntries()) {
        if (e.startTime < B.t0) continue;
        B.longTasks++; B.longTaskMs += e.duration; B.longestTask = Math.max(B.longestTask, e.duration);
      }
    }).observe({ type: "longtask" });
  } catch (e) { /* no Long Tasks API */ }
  const Orig = window.Worker;
  if (Orig) {
    window.Worker = class extends Orig {
      postMessage(data, ...rest) {
        if (data && data.type === "send" && data.message && data.message.type === "GuiUpdateMessage") {
          B.guiSends.push(performance.timeOrigin + performance.now());
        }
        return super.postMessage(data, ...rest);
      }
      constructor(...args) {
        super(...args);
        this.addEventListener("message", (ev) => {
          const d = ev.data;
          if (!d || d.type !== "message_batch") return;
          B.batches++;
          for (const m of d.messages) {
            B.messages++;
            if (m.type === "SceneNodeUpdateMessage") {
              B.sceneMessages++;
              if (m.name === "/arm/backbone" && m.updates && "points" in m.updates) {
                B.backboneMessages++;
                B.arrivals.push(performance.now());
              }
            }
          }
        });
      }
    };
  }
  const poll = () => {
    B.polls++;
    const tree = window.__viserSceneTree;
    if (!tree) return;
    const node = tree.getState()["/arm/backbone"];
    const pts = node && node.message && node.message.props && node.message.props.points;
    if (!pts || pts === B.lastPoints) return;
    B.lastPoints = pts;
    const n = pts.length;
    const sig = n ? String(pts[n - 1]) + "|" + String(pts[n - 2]) + "|" + String(pts[Math.floor(n / 2)]) : "";
    if (sig !== B.lastSig) {
      B.lastSig = sig;
      B.distinct++;
      B.changes.push(performance.now());
    }
  };
  const frame = () => { B.frames++; poll(); requestAnimationFrame(frame); };
  requestAnimationFrame(frame);
  setInterval(poll, 4);
})();
"""


# =====================================================================================
# The server subprocess (``--child``): the real serve() with measuring hooks.
# =====================================================================================


def child_main(ctl_file: str, preset: str) -> int:
    import math
    from collections import deque
    from multiprocessing.connection import Listener

    import numpy as np

    import octarm_app
    import octarm_app.app.server as srv
    import octarm_app.engine as eng

    engine_ref: dict = {}
    ready = threading.Event()
    stop = threading.Event()
    lock = threading.Lock()
    posts: deque = deque(maxlen=10_000)  # (monotonic, index, value, wall) of every SetTau posted
    applies: deque = deque(maxlen=10_000)  # (monotonic, index, value) of every SetTau applied
    publishes: list = []  # (monotonic start, seconds, q changed) of every publish_scene
    plots: list = []  # (monotonic start, seconds) of every publish_plots
    sent: list = []  # monotonic time each backbone update is serialized for a client's websocket
    ws_sends: list = []  # (monotonic start, seconds awaited, bytes) of every websocket send
    ws_recvs: deque = deque(maxlen=10_000)  # (monotonic, wall) when a client's message is received

    class BenchEngine(eng.SimEngine):
        """The package's engine, plus timestamps of SetTau posts and applications."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            engine_ref["engine"] = self

        def post(self, command):
            t = time.monotonic()
            seq = super().post(command)
            if isinstance(command, eng.SetTau):
                posts.append((t, command.index, command.value, time.time()))
            return seq

        def _apply(self, command):
            super()._apply(command)
            if isinstance(command, eng.SetTau):
                applies.append((time.monotonic(), command.index, command.value))

    eng.SimEngine = BenchEngine  # serve() builds `eng.SimEngine(preset)`

    original_publish = srv.ArmApp.publish_scene
    original_plots = srv.ArmApp.publish_plots
    last_q: list = [None]

    def publish_scene(self):
        t0 = time.monotonic()
        snap = original_publish(self)
        dt = time.monotonic() - t0
        changed = last_q[0] is None or not np.array_equal(snap.q, last_q[0])
        last_q[0] = snap.q
        with lock:
            publishes.append((t0, dt, changed))
        return snap

    def publish_plots(self):
        t0 = time.monotonic()
        original_plots(self)
        with lock:
            plots.append((t0, time.monotonic() - t0))

    srv.ArmApp.publish_scene = publish_scene
    srv.ArmApp.publish_plots = publish_plots

    # What leaves for the clients: viser's message producer serializes each message of a
    # window with as_serializable_dict (after its buffer dropped superseded updates of the
    # same property) and awaits one websocket send per window.
    import viser._messages as vmsg
    from websockets.asyncio.connection import Connection

    original_serialize = vmsg.SceneNodeUpdateMessage.as_serializable_dict

    def as_serializable_dict(self, *args, **kwargs):
        if self.name == "/arm/backbone" and "points" in self.updates:
            sent.append(time.monotonic())
        return original_serialize(self, *args, **kwargs)

    vmsg.SceneNodeUpdateMessage.as_serializable_dict = as_serializable_dict
    original_send = Connection.send

    async def ws_send(self, message, *args, **kwargs):
        t0 = time.monotonic()
        try:
            return await original_send(self, message, *args, **kwargs)
        finally:
            ws_sends.append((t0, time.monotonic() - t0, len(message)))

    Connection.send = ws_send
    original_recv = Connection.recv

    async def ws_recv(self, *args, **kwargs):
        data = await original_recv(self, *args, **kwargs)
        # Client messages are plain msgpack: the type name is in the bytes.
        if isinstance(data, bytes) and b"GuiUpdateMessage" in data:
            ws_recvs.append((time.monotonic(), time.time()))
        return data

    Connection.recv = ws_recv

    info: dict = {}

    def on_ready(url: str) -> None:
        info["url"] = url
        ready.set()

    # ---- request handlers -------------------------------------------------------

    def engine() -> eng.SimEngine:
        if not ready.wait(180):
            raise RuntimeError("the app did not come up")
        return engine_ref["engine"]

    def h_ready(timeout: float = 180.0) -> dict:
        if not ready.wait(timeout):
            raise RuntimeError("the app did not come up")
        import numba
        import viser

        e = engine_ref["engine"]
        s = e.snapshot()
        return {
            "url": info["url"],
            "pid": os.getpid(),
            "preset": s.preset_name,
            "input_source": s.input_source,
            "PHYSICS_DT": eng.PHYSICS_DT,
            "TICK_SECONDS": eng.TICK_SECONDS,
            "MAX_LAG_SECONDS": eng.MAX_LAG_SECONDS,
            "MAX_STEPS_PER_TICK": eng.MAX_STEPS_PER_TICK,
            "SCENE_PERIOD": srv.SCENE_PERIOD,
            "versions": {
                "Python": platform.python_version(),
                "numpy": np.__version__,
                "numba": numba.__version__,
                "viser": viser.__version__,
                "octarm_app": octarm_app.__version__,
            },
        }

    def h_command(name: str, value: float | None = None) -> bool:
        command = {
            "Play": lambda: eng.Play(),
            "Pause": lambda: eng.Pause(),
            "Reset": lambda: eng.Reset(),
            "SetSpeed": lambda: eng.SetSpeed(float(value)),
            "SetTau0": lambda: eng.SetTau(0, float(value)),
        }[name]()
        e = engine()
        return e.wait_applied(e.post(command), 5.0)

    def h_snap() -> dict:
        s = engine().snapshot()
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

    def h_threads() -> list:
        return [(t.native_id, t.name) for t in threading.enumerate()]

    def h_publish_stats(t0: float, t1: float) -> dict:
        with lock:
            rows = [p for p in publishes if t0 <= p[0] < t1]
            prow = [p for p in plots if t0 <= p[0] < t1]
        starts = [p[0] for p in rows]
        sends = [w for w in list(ws_sends) if t0 <= w[0] < t1]
        return {
            "sent": sum(1 for t in list(sent) if t0 <= t < t1),
            "ws_sends": len(sends),
            "ws_bytes": sum(w[2] for w in sends),
            "ws_durations": [w[1] for w in sends],
            "count": len(rows),
            "changed": sum(1 for p in rows if p[2]),
            "durations": [p[1] for p in rows],
            "intervals": [b - a for a, b in zip(starts, starts[1:])],
            "plot_count": len(prow),
            "plot_durations": [p[1] for p in prow],
        }

    def h_latency(n: int, index: int, max_gap: float) -> list:
        """post(SetTau) -> wait_applied, n times at random phases of the engine's tick."""
        e = engine()
        rng = random.Random(1)
        out = []
        for k in range(n):
            time.sleep(rng.uniform(0.0, max_gap))
            t0 = time.monotonic()
            seq = e.post(eng.SetTau(index, 0.01 * (1 + k % 2)))
            ok = e.wait_applied(seq, 5.0)
            t1 = time.monotonic()
            out.append((t1 - t0, e.last_command_latency, ok))
        e.wait_applied(e.post(eng.SetTau(index, 0.0)), 5.0)
        return out

    watch: dict = {"on": False, "armed": False, "index": 0, "old": 0.0, "seen": None}
    watch_event = threading.Event()

    def poller() -> None:
        e = engine()
        while watch["on"]:
            if watch["armed"]:
                v = float(e.snapshot().tau_sliders[watch["index"]])
                if v != watch["old"]:
                    watch["seen"] = (time.monotonic(), v)
                    watch["armed"] = False
                    watch_event.set()
            time.sleep(0.001)

    def h_watch_start() -> bool:
        watch["on"] = True
        threading.Thread(target=poller, name="bench-poller", daemon=True).start()
        return True

    def h_watch_arm(index: int) -> dict:
        e = engine()
        watch_event.clear()
        watch["index"] = index
        watch["old"] = float(e.snapshot().tau_sliders[index])
        watch["seen"] = None
        t = time.monotonic()
        watch["armed"] = True
        return {"old": watch["old"], "armed_at": t}

    def h_watch_wait(wait: float, after: float) -> dict:
        ok = watch_event.wait(wait)
        watch["armed"] = False
        idx = watch["index"]
        post = next((p for p in list(posts) if p[0] >= after and p[1] == idx), None)
        apply = next((a for a in list(applies) if a[0] >= after and a[1] == idx), None)
        recv = next((r for r in list(ws_recvs) if r[0] >= after), None)
        return {
            "received_wall": recv[1] if recv else None,
            "ok": ok,
            "seen": watch["seen"],
            "posted": post[0] if post else None,
            "posted_wall": post[3] if post else None,
            "applied": apply[0] if apply else None,
        }

    def h_watch_stop() -> bool:
        watch["on"] = False
        return True

    drive = {"on": False}

    def driver(index: int, amplitude: float, frequency: float) -> None:
        e = engine()
        t0 = time.monotonic()
        while drive["on"]:
            t = time.monotonic() - t0
            e.post(eng.SetTau(index, amplitude * math.sin(2 * math.pi * frequency * t)))
            time.sleep(1 / 30)
        e.post(eng.SetTau(index, 0.0))

    def h_drive_start(index: int, amplitude: float, frequency: float) -> bool:
        """Keep the arm moving in sliders mode, like a second user dragging a slider."""
        drive["on"] = True
        args = (index, amplitude, frequency)
        threading.Thread(target=driver, args=args, name="bench-driver", daemon=True).start()
        return True

    def h_drive_stop() -> bool:
        drive["on"] = False
        return True

    def h_stop() -> bool:
        stop.set()
        return True

    handlers = {
        "ready": h_ready,
        "command": h_command,
        "snap": h_snap,
        "threads": h_threads,
        "publish_stats": h_publish_stats,
        "latency": h_latency,
        "watch_start": h_watch_start,
        "watch_arm": h_watch_arm,
        "watch_wait": h_watch_wait,
        "watch_stop": h_watch_stop,
        "drive_start": h_drive_start,
        "drive_stop": h_drive_stop,
        "stop": h_stop,
    }

    listener = Listener(("127.0.0.1", 0), authkey=bytes.fromhex(os.environ["OCTARM_BENCH_KEY"]))
    tmp = ctl_file + ".tmp"
    Path(tmp).write_text(str(listener.address[1]))
    os.replace(tmp, ctl_file)

    def rpc_loop() -> None:
        conn = listener.accept()
        while True:
            try:
                cmd, kwargs = conn.recv()
            except (EOFError, OSError):
                stop.set()
                return
            try:
                reply = ("ok", handlers[cmd](**kwargs))
            except Exception as exc:  # report to the parent, keep serving
                reply = ("error", f"{type(exc).__name__}: {exc}")
            conn.send(reply)
            if cmd == "stop":
                return

    threading.Thread(target=rpc_loop, name="bench-rpc", daemon=True).start()
    srv.serve(host="127.0.0.1", port=0, preset=preset, stop=stop, on_ready=on_ready)
    return 0


# =====================================================================================
# The parent: drives the server and the browser, reads /proc, prints the table.
# =====================================================================================


class Server:
    """The app in a subprocess, with a request channel to its measuring hooks."""

    def __init__(self, preset: str, workdir: Path):
        from multiprocessing.connection import Client

        key = os.urandom(16).hex()
        ctl = workdir / "ctl.port"
        self.log_path = workdir / "server.log"
        self._log = open(self.log_path, "wb")  # noqa: SIM115 (closed in close())
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--child", str(ctl), "--preset", preset],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=dict(os.environ, OCTARM_BENCH_KEY=key, PYTHONUNBUFFERED="1"),
        )
        self.pid = self.proc.pid
        deadline = time.monotonic() + 120
        while not ctl.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the server subprocess did not start:\n{self.log()}")
            time.sleep(0.02)
        self.conn = Client(("127.0.0.1", int(ctl.read_text())), authkey=bytes.fromhex(key))
        self._rpc_lock = threading.Lock()

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-4000:]
        except OSError:
            return ""

    def rpc(self, cmd: str, timeout: float = 30.0, **kwargs):
        with self._rpc_lock:
            self.conn.send((cmd, kwargs))
            if not self.conn.poll(timeout):
                raise RuntimeError(f"server request {cmd!r} timed out\n{self.log()}")
            status, value = self.conn.recv()
        if status != "ok":
            raise RuntimeError(f"server request {cmd!r} failed: {value}")
        return value

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.rpc("stop", timeout=5.0)
        except Exception:
            pass
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self._log.close()


# ---- /proc -------------------------------------------------------------------------

CLK_TCK = os.sysconf("SC_CLK_TCK")


def _stat_fields(path: str) -> tuple[str, list[str]] | None:
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    comm = text[text.index("(") + 1 : text.rindex(")")]
    return comm, text[text.rindex(")") + 2 :].split()


def proc_cpu(pid: int | str, task: int | str | None = None) -> float:
    """user + system CPU seconds of a process (or one of its threads)."""
    path = f"/proc/{pid}/stat" if task is None else f"/proc/{pid}/task/{task}/stat"
    st = _stat_fields(path)
    if st is None:
        return math.nan
    fields = st[1]
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime (fields 14, 15)


def run_queue_wait(pid: int | str, task: int | str) -> float:
    """Seconds a thread has spent runnable but waiting for a CPU (/proc/.../schedstat)."""
    try:
        return int(Path(f"/proc/{pid}/task/{task}/schedstat").read_text().split()[1]) / 1e9
    except (OSError, IndexError, ValueError):
        return math.nan


def thread_wait(pid: int) -> dict[int, float]:
    try:
        return {int(tid): run_queue_wait(pid, tid) for tid in os.listdir(f"/proc/{pid}/task")}
    except OSError:
        return {}


def thread_cpu(pid: int) -> dict[int, float]:
    out = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        out[int(tid)] = proc_cpu(pid, tid)
    return out


def descendants(root: int, exclude: set[int]) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        st = _stat_fields(f"/proc/{entry}/stat")
        if st is not None:
            children.setdefault(int(st[1][1]), []).append(int(entry))
    out, todo = [], [root]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in exclude:
                out.append(child)
                todo.append(child)
    return out


def process_kind(pid: int) -> str:
    st = _stat_fields(f"/proc/{pid}/stat")
    comm = st[0] if st else "?"
    if comm.startswith("node"):
        return "playwright driver (node)"
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").split()
    except OSError:
        argv = []
    for arg in argv:
        if arg.startswith(b"--type="):
            kind = arg[7:].decode()
            if kind == "utility":
                for a in argv:
                    if a.startswith(b"--utility-sub-type="):
                        return "chromium utility " + a.split(b"=", 1)[1].decode().split(".")[-1]
            return "chromium " + kind
    return "chromium browser" if "chrom" in comm else comm


class CpuMeter:
    """CPU seconds of the server (per thread) and of the browser processes between two reads."""

    def __init__(self, server: Server):
        self.server = server

    def read(self) -> dict:
        spid = self.server.pid
        browser = {pid: (process_kind(pid), proc_cpu(pid)) for pid in descendants(os.getpid(), {spid})}
        return {
            "mono": time.monotonic(),
            "server": proc_cpu(spid),
            "threads": thread_cpu(spid),
            "waits": thread_wait(spid),
            "names": dict(self.server.rpc("threads")),
            "browser": browser,
        }

    @staticmethod
    def diff(a: dict, b: dict) -> dict:
        wall = b["mono"] - a["mono"]
        names = {**a["names"], **b["names"]}
        by_thread: dict[str, float] = {}
        waits: dict[str, float] = {}
        for tid, cpu in b["threads"].items():
            group = thread_group(names.get(tid, ""))
            by_thread[group] = by_thread.get(group, 0.0) + cpu - a["threads"].get(tid, 0.0)
            wait = b["waits"].get(tid, math.nan) - a["waits"].get(tid, 0.0)
            if not math.isnan(wait):
                waits[group] = waits.get(group, 0.0) + wait
        by_kind: dict[str, float] = {}
        for pid, (kind, cpu) in b["browser"].items():
            before = a["browser"].get(pid, (kind, 0.0))[1]
            by_kind[kind] = by_kind.get(kind, 0.0) + cpu - before
        return {
            "wall": wall,
            "server": b["server"] - a["server"],
            "threads": by_thread,
            "waits": waits,
            "browser": by_kind,
        }


def thread_group(name: str) -> str:
    if name == "octarm-engine":
        return "engine thread"
    if name == "MainThread":
        return "publisher (main thread)"
    if name.startswith("bench-"):
        return "benchmark hooks (rpc, poller)"
    if name.startswith("ThreadPoolExecutor"):
        return "viser GUI callback pool"
    if not name:
        return "native threads (no Python name)"
    return "viser server threads (asyncio, websockets)"


# ---- statistics and formatting -----------------------------------------------------


def quantile(values, q: float) -> float:
    xs = sorted(v for v in values if v is not None and not math.isnan(v))
    if not xs:
        return math.nan
    pos = q * (len(xs) - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def ms(x: float) -> str:
    return "n/a" if x is None or math.isnan(x) else f"{x * 1e3:.1f} ms"


def mstats(values) -> str:
    """median / p95 / max in ms."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "n/a"
    return f"{ms(quantile(vals, 0.5))} / {ms(quantile(vals, 0.95))} / {ms(max(vals))} (n = {len(vals)})"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---- the browser -------------------------------------------------------------------


class Browser:
    def __init__(self, url: str, viewport: tuple[int, int]):
        from playwright.sync_api import sync_playwright

        self._pw = sync_playwright().start()
        t0 = time.monotonic()
        self.browser = self._pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        self.version = self.browser.version
        import importlib.metadata

        self.playwright_version = importlib.metadata.version("playwright")
        self.page = self.browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
        self.page.add_init_script(PAGE_JS)
        self.page.goto(url)
        self.page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
        self.page.wait_for_function(
            "window.__viserSceneTree?.getState()['/arm/backbone'] !== undefined", timeout=60_000
        )
        self.connect_seconds = time.monotonic() - t0

    def reset_counters(self) -> None:
        self.page.evaluate("window.__bench.reset()")

    def read_counters(self) -> dict:
        return self.page.evaluate("window.__bench.read()")

    def simulated_time(self) -> tuple[float, float] | None:
        """(parent monotonic time, the page's 'simulated time' readout [s])."""
        text = self.page.evaluate(
            """() => { for (const td of document.querySelectorAll('td')) {
                 if (td.textContent.trim() === 'simulated time' && td.nextElementSibling)
                   return td.nextElementSibling.textContent; } return null; }"""
        )
        t = time.monotonic()
        m = re.match(r"\s*([0-9.]+)\s*s", text or "")
        return (t, float(m.group(1))) if m else None

    def choose(self, label: str, option: str) -> None:
        """Pick ``option`` in the dropdown labelled ``label`` (a Mantine Select)."""
        row = self.page.locator("label", has_text=label).first.locator("xpath=ancestor::div[.//input][1]")
        row.locator("input").first.click(timeout=30_000)
        self.page.get_by_role("option", name=option, exact=True).click(timeout=30_000)

    def slider(self, label: str):
        row = self.page.locator("label", has_text=label).first.locator(
            "xpath=ancestor::div[.//*[@role='slider']][1]"
        )
        return row.locator("[role='slider']").first

    def close(self) -> None:
        try:
            self.browser.close()
        finally:
            self._pw.stop()


def page_rates(c: dict) -> dict:
    s = c["elapsed_ms"] / 1e3
    return {
        "seconds": s,
        "fps": c["frames"] / s,
        "arrived": c["backbone_messages"] / s,
        "applied": c["distinct"] / s,
        "batches": c["batches"] / s,
        "messages": c["messages"] / s,
        "scene_messages": c["scene_messages"] / s,
        "arrivals": c["arrivals"],
        "changes": c["changes"],
        "hidden": c["hidden"],
        "long_task_share": c["long_task_ms"] / c["elapsed_ms"],
        "long_tasks": c["long_tasks"] / s,
        "longest_task": c["longest_task_ms"] / 1e3,
    }


def gaps(times_ms) -> list[float]:
    return [(b - a) / 1e3 for a, b in zip(times_ms, times_ms[1:])]


# ---- the benchmark -----------------------------------------------------------------


def browser_skip_reason(args) -> str:
    if args.no_browser:
        return "browser parts skipped (--no-browser)"
    if CHROMIUM is None:
        return "browser parts skipped: Debian's chromium is not installed (apt-get install chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "browser parts skipped: the playwright Python package is not installed"
    return ""


def wait_running(server: Server, running: bool, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.rpc("snap")["running"] == running:
            return True
        time.sleep(0.05)
    return False


def measure_unpaced(server: Server, meter: CpuMeter, seconds: float, browser: Browser | None) -> dict:
    server.rpc("command", name="SetSpeed", value=math.inf)
    server.rpc("command", name="Play")
    time.sleep(0.5)  # past the first ticks
    c0 = meter.read()
    s0 = server.rpc("snap")
    if browser:
        browser.reset_counters()
    time.sleep(seconds)
    page = page_rates(browser.read_counters()) if browser else None
    s1 = server.rpc("snap")
    c1 = meter.read()
    server.rpc("command", name="Pause")
    server.rpc("command", name="SetSpeed", value=1.0)
    pub = server.rpc("publish_stats", t0=s0["mono"], t1=s1["mono"])
    wall = s1["mono"] - s0["mono"]
    return {
        "factor": (s1["t"] - s0["t"]) / wall,
        "sim": s1["t"] - s0["t"],
        "wall": wall,
        "failure": s1["failure"],
        "cpu": CpuMeter.diff(c0, c1),
        "publish_rate": pub["count"] / wall,
        "sent_rate": pub["sent"] / wall,
        "page": page,
    }


def measure_e2e(
    server: Server, browser: Browser, presses: int, seed: int, gap: tuple[float, float]
) -> list[dict]:
    """Key presses on the focused tau_1 slider; times in the parent, the page and the server."""
    slider = browser.slider("tau_1 [N]")
    slider.focus()
    browser.reset_counters()
    server.rpc("watch_start")
    rng = random.Random(seed)
    out = []
    for k in range(presses):
        key = "ArrowRight" if k < (presses + 1) // 2 else "ArrowLeft"  # ends where it started
        server.rpc("watch_arm", index=0)
        wall0 = time.time()
        t0 = time.monotonic()
        browser.page.keyboard.press(key)
        t1 = time.monotonic()
        r = server.rpc("watch_wait", timeout=10, wait=3.0, after=t0)
        r.update(pressed=t0, pressed_wall=wall0, press_returned=t1)
        out.append(r)
        time.sleep(rng.uniform(*gap))  # after the engine saw the press
    server.rpc("watch_stop")
    counters = browser.read_counters()
    for r, key in zip(out, counters["keys"]):  # one keydown per press, in order
        r["created_wall"] = key["created"] / 1e3
        r["handled_wall"] = key["handled"] / 1e3
        r["to_worker_wall"] = next(
            (t / 1e3 for t in counters["gui_sends"] if t / 1e3 >= r["handled_wall"]), None
        )
    return out


def e2e_rows(add, e2e: list[dict], label: str) -> None:
    seen = [r["seen"][0] - r["pressed"] for r in e2e if r["ok"] and r["seen"]]
    missing = len(e2e) - len(seen)
    add(
        f"{label}: key press -> engine snapshot shows the new value (1 kHz poll), median / p95 / max",
        mstats(seen) + (f"; {missing} presses never arrived" if missing else ""),
        "p95 < 50 ms",
        missing == 0 and quantile(seen, 0.95) < TARGET_LATENCY_S,
    )

    def span(a, b):
        return [r[b] - r[a] for r in e2e if r.get(a) is not None and r.get(b) is not None]

    add("  cross-check: key press -> engine applies SetTau (engine hook)", mstats(span("pressed", "applied")))
    add(
        "  of which press -> keydown event created in the browser (epoch clocks)",
        mstats(span("pressed_wall", "created_wall")),
    )
    add(
        "  of which keydown created -> handled by the page's JS", mstats(span("created_wall", "handled_wall"))
    )
    add(
        "  of which page handled -> GuiUpdateMessage passed to the websocket worker",
        mstats(span("handled_wall", "to_worker_wall")),
    )
    add(
        "  of which passed to the worker -> received by the server's websocket",
        mstats(span("to_worker_wall", "received_wall")),
    )
    add(
        "  of which received -> SetTau posted by the slider callback (viser thread pool)",
        mstats(span("received_wall", "posted_wall")),
    )
    add("  of which posted -> applied (engine queue)", mstats(span("posted", "applied")))
    add("  (playwright keyboard.press() call itself)", mstats(span("pressed", "press_returned")))


def run(args) -> int:
    t_start = time.monotonic()
    load_at_start = load_average()
    skip = browser_skip_reason(args)
    rows: list[tuple[str, str, str, str]] = []

    def section(title: str) -> None:
        rows.append((f"**{title}**", "", "", ""))
        log(f"- {title}")

    def add(name: str, value: str, target: str = "", ok: bool | None = None) -> None:
        result = "" if ok is None else ("PASS" if ok else "MISS")
        rows.append((name, value, target, result))
        log(f"  {name}: {value}" + (f"  [{target}: {result}]" if target else ""))

    workdir = Path(tempfile.mkdtemp(prefix="bench_app_"))
    log(f"starting the server subprocess (preset {args.preset!r}) ...")
    server = Server(args.preset, workdir)
    browser: Browser | None = None
    page = small = unpaced_browser = None
    e2e: list[dict] = []
    e2e_rapid: list[dict] = []
    e2e_setup = "not run"
    readout0 = readout1 = None
    try:
        ready = server.rpc("ready", timeout=180)
        startup = time.monotonic() - server.started
        meter = CpuMeter(server)
        log(f"  up at {ready['url']} after {startup:.1f} s (pid {ready['pid']})")

        # ---- 5a. unpaced, no browser ----------------------------------------------------------
        log(f"unpaced engine without a browser, {args.unpaced_seconds:g} s ...")
        unpaced_alone = measure_unpaced(server, meter, args.unpaced_seconds, None)
        server.rpc("command", name="Reset")

        # ---- the browser ------------------------------------------------------------------------
        if not skip:
            log("starting headless chromium ...")
            try:
                browser = Browser(ready["url"], VIEWPORT)
            except Exception as exc:  # a broken chromium install: report, go on without it
                skip = f"browser parts skipped: chromium did not come up ({type(exc).__name__}: {exc})"
                browser = None

        # ---- 1. real time at 1x, 2. scene updates, 4. CPU ----------------------------------------
        if browser:
            played_from = "the page's Play button"
            browser.page.get_by_role("button", name="Play").click()
            if not wait_running(server, True):
                played_from = "a Play command (the page's Play button did not start the engine)"
                server.rpc("command", name="Play")
        else:
            played_from = "a Play command (no browser)"
            server.rpc("command", name="Play")
        wait_running(server, True)
        time.sleep(args.settle)
        log(f"real-time window: {args.window:g} s at 1x ...")
        c0 = meter.read()
        s0 = server.rpc("snap")
        if browser:
            browser.reset_counters()
            readout0 = browser.simulated_time()
        samples = [s0]
        end = s0["mono"] + args.window
        while time.monotonic() < end - 0.5:
            time.sleep(max(0.0, min(samples[-1]["mono"] + 1.0, end) - time.monotonic()))
            samples.append(server.rpc("snap"))
        time.sleep(max(0.0, end - time.monotonic()))
        s1 = server.rpc("snap")
        samples.append(s1)
        if browser:
            page = page_rates(browser.read_counters())
            readout1 = browser.simulated_time()
        c1 = meter.read()
        pub = server.rpc("publish_stats", t0=s0["mono"], t1=s1["mono"])
        cpu = CpuMeter.diff(c0, c1)
        wall = s1["mono"] - s0["mono"]
        sim = s1["t"] - s0["t"]
        rtf = sim / wall
        per_second = [
            (b["t"] - a["t"]) / (b["mono"] - a["mono"])
            for a, b in zip(samples, samples[1:])
            if b["mono"] - a["mono"] >= 0.5
        ]
        resyncs = s1["resyncs"] - s0["resyncs"]

        # ---- 3. latency (in-process), 5b. unpaced with the browser, diagnostic viewport -----------------
        log(f"in-process latency, {args.latency_samples} samples ...")
        lat = server.rpc("latency", timeout=120, n=args.latency_samples, index=1, max_gap=0.015)
        if browser:
            log(f"unpaced engine with the browser connected, {args.unpaced_seconds:g} s ...")
            unpaced_browser = measure_unpaced(server, meter, args.unpaced_seconds, browser)
            server.rpc("command", name="Play")
            if not args.no_small_viewport:
                w, h = SMALL_VIEWPORT
                log(f"diagnostic: {w}x{h} viewport, 3 s of scene updates ...")
                browser.page.set_viewport_size({"width": w, "height": h})
                time.sleep(1.0)
                a = server.rpc("snap")
                browser.reset_counters()
                time.sleep(3.0)
                small = page_rates(browser.read_counters())
                b = server.rpc("snap")
                st = server.rpc("publish_stats", t0=a["mono"], t1=b["mono"])
                small["publish_rate"] = st["count"] / (b["mono"] - a["mono"])
                small["sent_rate"] = st["sent"] / (b["mono"] - a["mono"])
                browser.page.set_viewport_size({"width": VIEWPORT[0], "height": VIEWPORT[1]})
                time.sleep(1.0)

        # ---- 3. latency, end to end -------------------------------------------------------------------
        if browser:
            # The torque sliders are disabled while the preset schedule drives the inputs:
            # switch to "sliders" in the page, as a user would, and keep the arm moving.
            try:
                browser.choose("input source", "sliders")
                deadline = time.monotonic() + 10
                while server.rpc("snap")["input_source"] != "sliders" and time.monotonic() < deadline:
                    time.sleep(0.05)
                tau1 = browser.slider("tau_1 [N]")
                while tau1.get_attribute("aria-disabled") == "true":
                    if time.monotonic() > deadline:
                        raise TimeoutError("the tau_1 slider stayed disabled")
                    time.sleep(0.1)
                e2e_setup = ""
            except Exception as exc:
                e2e_setup = f"could not enable the tau sliders in the page ({type(exc).__name__}: {exc})"
            if not e2e_setup:
                server.rpc("drive_start", index=3, amplitude=2.0, frequency=0.5)
                time.sleep(1.0)
                log(f"end-to-end latency, {args.presses} isolated key presses ...")
                e2e = measure_e2e(server, browser, args.presses, seed=2, gap=(0.4, 0.7))
                log(f"end-to-end latency, {args.rapid_presses} rapid key presses ...")
                e2e_rapid = measure_e2e(server, browser, args.rapid_presses, seed=3, gap=(0.1, 0.2))
                server.rpc("drive_stop")
        server.rpc("command", name="Pause")
        final = server.rpc("snap")
    finally:
        if browser:
            browser.close()
        server.close()
    total = time.monotonic() - t_start

    # ---- the table -----------------------------------------------------------------------------------
    where = f"headless Chromium at {VIEWPORT[0]}x{VIEWPORT[1]}" if browser else "no browser"
    section(
        f"1. Real time at 1x over {wall:.0f} s, {where}, preset {ready['preset']!r} "
        f"(input source {ready['input_source']}), started by {played_from}"
    )
    add(
        "real-time factor (engine's simulated time / wall time)",
        f"{rtf:.3f}x ({sim:.2f} s simulated in {wall:.2f} s)",
        "1.00x (+-1 %)",
        abs(rtf - TARGET_RTF) <= RTF_TOLERANCE,
    )
    add(
        "  1 s windows: median / min / max",
        f"{quantile(per_second, 0.5):.3f}x / {min(per_second):.3f}x / {max(per_second):.3f}x",
    )
    add(
        f"engine re-synchronisations (lag > {ready['MAX_LAG_SECONDS']:g} s)",
        f"{resyncs}",
        "0",
        resyncs == 0,
    )
    if readout0 and readout1:
        page_rtf = (readout1[1] - readout0[1]) / (readout1[0] - readout0[0])
        # The readout is refreshed every 0.25 s and applied by the page with a frame's delay.
        slack = (0.25 + max(gaps(page["changes"]) or [0.0])) / (readout1[0] - readout0[0])
        add(
            "  cross-check: the page's 'simulated time' readout / wall time",
            f"{page_rtf:.3f}x (+-{slack:.3f}: 4 Hz readout, applied once per rendered frame)",
        )
    if s1["failure"]:
        add("  the simulation paused itself", s1["failure"])

    section("2. Scene updates (backbone spline) during the same window")
    pub_rate = pub["count"] / wall
    sent_rate = pub["sent"] / wall
    floor = TARGET_UPDATES - UPDATES_TOLERANCE
    add(
        f"server: publish_scene calls / s (SCENE_PERIOD = 1/{1 / ready['SCENE_PERIOD']:.0f} s)",
        f"{pub_rate:.2f} /s ({pub['count']} in {wall:.1f} s; {pub['changed']} with a new pose)",
        f">= {floor:g} /s",
        pub_rate >= floor,
    )
    add("  publish_scene duration median / p95 / max", mstats(pub["durations"]))
    add("  interval between publishes median / p95 / max", mstats(pub["intervals"]))
    bursts = sum(1 for x in pub["intervals"] if x < 0.010)
    add(
        "  catch-up publishes (< 10 ms after the previous one, after a stall)",
        f"{bursts} ({bursts / max(pub['count'], 1):.0%})",
    )
    if pub["plot_durations"]:
        add(
            "  publish_plots (4 uPlots): calls / s; duration median / p95 / max",
            f"{pub['plot_count'] / wall:.1f} /s; {mstats(pub['plot_durations'])}",
        )
    if page:
        add(
            "server: backbone updates written to the page's websocket / s",
            f"{sent_rate:.2f} /s ({sent_rate / pub_rate:.0%} of the publishes, "
            f"{sent_rate * wall / max(pub['changed'], 1):.0%} of those with a new pose); "
            f"{pub['ws_sends'] / wall:.1f} websocket sends /s, {pub['ws_bytes'] / wall / 1e3:.0f} kB/s",
            f">= {floor:g} /s",
            sent_rate >= floor,
        )
        add("  time awaiting websocket.send() median / p95 / max", mstats(pub["ws_durations"]))
        add(
            "client: backbone updates handed to the page (websocket worker -> page) / s",
            f"{page['arrived']:.2f} /s ({page['arrived'] / max(sent_rate, 1e-9):.0%} of those sent)",
            f">= {floor:g} /s",
            page["arrived"] >= floor,
        )
        add("  gap between hand-overs median / p95 / max", mstats(gaps(page["arrivals"])))
        add(
            "client: distinct backbone point arrays in the scene-tree store / s",
            f"{page['applied']:.2f} /s "
            f"({page['applied'] / max(page['arrived'], 1e-9):.0%} of those handed over)",
            f">= {floor:g} /s",
            page["applied"] >= floor,
        )
        add("  gap between store updates median / p95 / max", mstats(gaps(page["changes"])))
        add(
            "client: rendered frames / s (requestAnimationFrame)",
            f"{page['fps']:.2f} fps (document.hidden = {page['hidden']})",
        )
        add(
            "client: main thread busy in long tasks (> 50 ms; Long Tasks API)",
            f"{page['long_task_share']:.0%} of the time; {page['long_tasks']:.1f} long tasks /s, "
            f"longest {ms(page['longest_task'])}",
        )
        add(
            "client: all messages / s; message batches / s",
            f"{page['messages']:.1f} /s ({page['scene_messages']:.1f} scene-node updates); "
            f"{page['batches']:.1f} batches /s",
        )
        if small:
            add(
                f"  diagnostic, {SMALL_VIEWPORT[0]}x{SMALL_VIEWPORT[1]} viewport (3 s): "
                "fps; sent; handed over; in the store",
                f"{small['fps']:.1f} fps; {small['sent_rate']:.1f} /s; {small['arrived']:.1f} /s; "
                f"{small['applied']:.1f} /s (server publishes {small['publish_rate']:.1f} /s)",
            )
    else:
        add("client side", skip)

    section("3. Latency of a torque change while playing at 1x (in-process: preset schedule drives the arm)")
    lat_wall = [x[0] for x in lat if x[2]]
    lat_engine = [x[1] for x in lat if x[2]]
    add(
        "in-process: post(SetTau) -> wait_applied returns, median / p95 / max",
        mstats(lat_wall),
        "p95 < 50 ms",
        quantile(lat_wall, 0.95) < TARGET_LATENCY_S,
    )
    add("  engine's last_command_latency (post -> applied), median / p95 / max", mstats(lat_engine))
    if len(lat_wall) < len(lat):
        add("  commands not applied within 5 s", f"{len(lat) - len(lat_wall)}")
    if browser and e2e:
        e2e_rows(add, e2e, "end to end, tau_1 slider, isolated presses (0.4-0.7 s apart)")
        if e2e_rapid:
            e2e_rows(add, e2e_rapid, "end to end, rapid presses (0.1-0.2 s apart, like a held key)")
    elif browser:
        add("end to end", e2e_setup)
    else:
        add("end to end", skip)

    section(f"4. CPU use during the {wall:.0f} s window (user + sys from /proc, per wall second)")
    add(
        "server process (the subprocess running serve())",
        f"{cpu['server'] / cpu['wall']:.1%} of one core ({cpu['server']:.2f} s CPU in {cpu['wall']:.1f} s)",
    )
    for group, secs in sorted(cpu["threads"].items(), key=lambda kv: -kv[1]):
        wait = cpu["waits"].get(group, math.nan)
        if secs / cpu["wall"] < 0.001:
            continue
        add(
            f"  {group}",
            f"{secs / cpu['wall']:.1%}; runnable but waiting for a CPU {wait / cpu['wall']:.1%} of the time",
        )
    if cpu["browser"]:
        total_browser = sum(v for k, v in cpu["browser"].items() if k.startswith("chromium"))
        add("chromium, all processes", f"{total_browser / cpu['wall']:.1%} of one core")
        for kind, secs in sorted(cpu["browser"].items(), key=lambda kv: -kv[1]):
            if secs / cpu["wall"] >= 0.005:
                add(f"  {kind}", f"{secs / cpu['wall']:.1%}")

    section(f"5. Unpaced engine (SetSpeed(inf)), {args.unpaced_seconds:g} s each")

    def unpaced_value(res: dict) -> str:
        eng_cpu = res["cpu"]["threads"].get("engine thread", math.nan) / res["wall"]
        eng_wait = res["cpu"]["waits"].get("engine thread", math.nan) / res["wall"]
        return (
            f"{res['factor']:.1f}x ({res['sim']:.1f} s in {res['wall']:.1f} s; engine thread on a CPU "
            f"{eng_cpu:.0%}, waiting for one {eng_wait:.0%}; "
            f"server process {res['cpu']['server'] / res['wall']:.0%})"
        )

    add("speed factor without a browser (simulated time / wall time)", unpaced_value(unpaced_alone))
    if unpaced_browser:
        ub = unpaced_browser
        add(
            "speed factor with the browser connected",
            unpaced_value(ub) + f"; {ub['factor'] / unpaced_alone['factor']:.0%} of the run without",
        )
        add(
            "  meanwhile: scene publishes / s; rendered fps",
            f"{ub['publish_rate']:.1f} /s; {ub['page']['fps']:.1f} fps",
        )
    else:
        add("speed factor with the browser connected", skip)
    for res in (unpaced_alone, unpaced_browser):
        if res and res["failure"]:
            add("  the unpaced run paused itself", res["failure"])

    # ---- header --------------------------------------------------------------------------------------
    versions = dict(ready["versions"])
    if browser:
        versions["playwright"] = browser.playwright_version
        versions["Chromium"] = browser.version
    cores = os.cpu_count()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else cores
    print()
    print("## octarm_app browser app benchmark")
    print()
    print(
        f"- Machine: {cpu_model()}, {cores} logical cores ({usable} usable), "
        f"{platform.system()} {platform.release()}"
    )
    print("- Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()))
    print(f"- Load average (1/5/15 min) at start: {load_at_start}; at end: {load_average()}")
    print(f"- Date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}; total benchmark time {total:.0f} s")
    print(
        f"- Server: `serve()` in a subprocess with measuring hooks, up in {startup:.1f} s; "
        f"PHYSICS_DT = {ready['PHYSICS_DT'] * 1e3:g} ms, "
        f"TICK_SECONDS = {ready['TICK_SECONDS'] * 1e3:.2f} ms, "
        f"MAX_LAG_SECONDS = {ready['MAX_LAG_SECONDS']:g} s"
    )
    print(
        "- Browser: "
        + (f"one page, launched and connected in {browser.connect_seconds:.1f} s" if browser else skip)
    )
    print(f"- Simulated time at the end: {final['t']:.1f} s, {final['recorded']:,} samples recorded")
    print()
    head = ("Measurement", "Value", "Target", "Result")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]

    def line(cells) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"

    print(line(head))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print(line(r))
    if args.json:
        raw = {"rows": rows, "page": page, "publish": pub, "latency": lat, "e2e": e2e, "e2e_rapid": e2e_rapid}
        Path(args.json).write_text(json.dumps(raw, default=str, indent=1))
    shutil.rmtree(workdir, ignore_errors=True)
    return 0


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--child"]:
        p = argparse.ArgumentParser(prog="bench_app.py --child")
        p.add_argument("ctl_file")
        p.add_argument("--preset", default=PRESET)
        a = p.parse_args(argv[1:])
        return child_main(a.ctl_file, a.preset)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default=PRESET, help=f"preset to serve (default {PRESET}: always moving)")
    parser.add_argument("--window", type=float, default=30.0, help="seconds of the 1x real-time window (30)")
    parser.add_argument("--settle", type=float, default=2.0, help="seconds between Play and the window (2)")
    parser.add_argument("--unpaced-seconds", type=float, default=5.0, help="seconds of each unpaced run (5)")
    parser.add_argument("--latency-samples", type=int, default=200, help="in-process latency samples (200)")
    parser.add_argument("--presses", type=int, default=12, help="isolated key presses, end to end (12)")
    parser.add_argument("--rapid-presses", type=int, default=8, help="rapid key presses, end to end (8)")
    parser.add_argument("--no-browser", action="store_true", help="skip everything that needs Chromium")
    parser.add_argument("--no-small-viewport", action="store_true", help="skip the small-viewport diagnostic")
    parser.add_argument("--json", help="also write the raw measurements to this file")
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
