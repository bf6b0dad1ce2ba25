"""The measurements of bench_app.py, in the order one run makes them (`measure_all`).

Server start; unpaced without a browser; Chromium connects; Play; settle; the
1x window (real time, scene updates, CPU); in-process latency; unpaced with the
browser; the small-viewport diagnostic; end-to-end key presses on a slider.
"""

from __future__ import annotations

import itertools
import math
import random
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from common import load_average, log

from . import SMALL_VIEWPORT, VIEWPORT
from .browser import Browser, skip_reason
from .cpu import CpuMeter
from .server import Server


@dataclass
class AppRun:
    """Everything one run measured, for the report."""

    load_at_start: str
    skip: str  # why the browser parts did not run ("" if they did)
    ready: dict = field(default_factory=dict)  # the server's answer to "ready"
    startup: float = math.nan  # [s] from starting the subprocess to serve() up
    browser: dict | None = None  # versions and connect time of the page, if it came up
    played_from: str = ""
    window: dict = field(default_factory=dict)  # the 1x window (`measure_window`)
    latency: list = field(default_factory=list)  # (wall s, engine's latency s, applied) per SetTau
    unpaced_alone: dict = field(default_factory=dict)
    unpaced_browser: dict | None = None
    small: dict | None = None  # the small-viewport diagnostic
    e2e_setup: str = "not run"  # why there are no end-to-end presses ("" if there are)
    e2e: list = field(default_factory=list)
    e2e_rapid: list = field(default_factory=list)
    final: dict = field(default_factory=dict)  # the engine's snapshot at the end
    total: float = math.nan  # [s] of the whole run


def wait_running(server: Server, running: bool, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.snap()["running"] == running:
            return True
        time.sleep(0.05)
    return False


def measure_unpaced(server: Server, meter: CpuMeter, seconds: float, page: Browser | None) -> dict:
    """SetSpeed(inf) and Play for ``seconds``: simulated / wall time, CPU, publishes, the page's rates."""
    server.command("SetSpeed", math.inf)
    server.command("Play")
    time.sleep(0.5)  # past the first ticks
    c0 = meter.read()
    s0 = server.snap()
    if page:
        page.reset_counters()
    time.sleep(seconds)
    rates = page.rates() if page else None
    s1 = server.snap()
    c1 = meter.read()
    server.command("Pause")
    server.command("SetSpeed", 1.0)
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
        "page": rates,
    }


def open_browser(run: AppRun) -> Browser | None:
    """The page, unless the browser parts are skipped or Chromium does not come up (then says why)."""
    if run.skip:
        return None
    log("starting headless chromium ...")
    try:
        page = Browser(run.ready["url"], VIEWPORT)
    except Exception as exc:  # a broken chromium install: report, go on without it
        run.skip = f"browser parts skipped: chromium did not come up ({type(exc).__name__}: {exc})"
        return None
    run.browser = {
        "playwright": page.playwright_version,
        "Chromium": page.version,
        "connect_seconds": page.connect_seconds,
    }
    return page


def start_playing(server: Server, page: Browser | None) -> str:
    """Play with the page's button (or a command without a page); how it was started."""
    if page:
        played_from = "the page's Play button"
        page.page.get_by_role("button", name="Play").click()
        if not wait_running(server, True):
            played_from = "a Play command (the page's Play button did not start the engine)"
            server.command("Play")
    else:
        played_from = "a Play command (no browser)"
        server.command("Play")
    wait_running(server, True)
    return played_from


def measure_window(server: Server, meter: CpuMeter, page: Browser | None, seconds: float) -> dict:
    """The 1x window: simulated time (and 1 s windows), publishes, the page's counters, CPU."""
    c0 = meter.read()
    s0 = server.snap()
    readout0 = readout1 = rates = None
    if page:
        page.reset_counters()
        readout0 = page.simulated_time()
    samples = [s0]
    end = s0["mono"] + seconds
    while time.monotonic() < end - 0.5:
        time.sleep(max(0.0, min(samples[-1]["mono"] + 1.0, end) - time.monotonic()))
        samples.append(server.snap())
    time.sleep(max(0.0, end - time.monotonic()))
    s1 = server.snap()
    samples.append(s1)
    if page:
        rates = page.rates()
        readout1 = page.simulated_time()
    c1 = meter.read()
    wall = s1["mono"] - s0["mono"]
    sim = s1["t"] - s0["t"]
    return {
        "wall": wall,
        "sim": sim,
        "rtf": sim / wall,
        "per_second": [
            (b["t"] - a["t"]) / (b["mono"] - a["mono"])
            for a, b in itertools.pairwise(samples)
            if b["mono"] - a["mono"] >= 0.5
        ],
        "resyncs": s1["resyncs"] - s0["resyncs"],
        "failure": s1["failure"],
        "page": rates,
        "readouts": (readout0, readout1),
        "publish": server.rpc("publish_stats", t0=s0["mono"], t1=s1["mono"]),
        "cpu": CpuMeter.diff(c0, c1),
    }


def measure_small_viewport(server: Server, page: Browser, seconds: float = 3.0) -> dict:
    """The page's rates for ``seconds`` at SMALL_VIEWPORT, and the server's publish and send rates."""
    page.set_viewport(SMALL_VIEWPORT)
    time.sleep(1.0)
    a = server.snap()
    page.reset_counters()
    time.sleep(seconds)
    small = page.rates()
    b = server.snap()
    stats = server.rpc("publish_stats", t0=a["mono"], t1=b["mono"])
    small["publish_rate"] = stats["count"] / (b["mono"] - a["mono"])
    small["sent_rate"] = stats["sent"] / (b["mono"] - a["mono"])
    page.set_viewport(VIEWPORT)
    time.sleep(1.0)
    return small


def switch_to_sliders(server: Server, page: Browser) -> str:
    """Enable the torque sliders as a user would: "input source" = "sliders". "" or what went wrong.

    The torque sliders are disabled while the preset schedule drives the inputs.
    """
    try:
        page.choose("input source", "sliders")
        deadline = time.monotonic() + 10
        while server.snap()["input_source"] != "sliders" and time.monotonic() < deadline:
            time.sleep(0.05)
        tau1 = page.slider("tau_1 [N]")
        while tau1.get_attribute("aria-disabled") == "true":
            if time.monotonic() > deadline:
                raise TimeoutError("the tau_1 slider stayed disabled")
            time.sleep(0.1)
    except Exception as exc:
        return f"could not enable the tau sliders in the page ({type(exc).__name__}: {exc})"
    return ""


def measure_presses(
    server: Server, page: Browser, presses: int, seed: int, gap: tuple[float, float]
) -> list[dict]:
    """Key presses on the focused tau_1 slider; times in this process, the page and the server."""
    page.slider("tau_1 [N]").focus()
    page.reset_counters()
    server.rpc("watch_start")
    rng = random.Random(seed)
    out = []
    for k in range(presses):
        key = "ArrowRight" if k < (presses + 1) // 2 else "ArrowLeft"  # ends where it started
        server.rpc("watch_arm", index=0)
        wall0 = time.time()
        t0 = time.monotonic()
        page.page.keyboard.press(key)
        t1 = time.monotonic()
        r = server.rpc("watch_wait", timeout=10, wait=3.0, after=t0)
        r.update(pressed=t0, pressed_wall=wall0, press_returned=t1)
        out.append(r)
        time.sleep(rng.uniform(*gap))  # after the engine saw the press
    server.rpc("watch_stop")
    counters = page.read_counters()
    for r, key in zip(out, counters["keys"]):  # one keydown per press, in order
        r["created_wall"] = key["created"] / 1e3
        r["handled_wall"] = key["handled"] / 1e3
        r["to_worker_wall"] = next(
            (t / 1e3 for t in counters["gui_sends"] if t / 1e3 >= r["handled_wall"]), None
        )
    return out


def measure_end_to_end(server: Server, page: Browser, run: AppRun, args) -> None:
    """Isolated and rapid key presses while a second 'user' keeps the arm moving (a sine on tau_4)."""
    run.e2e_setup = switch_to_sliders(server, page)
    if run.e2e_setup:
        return
    server.rpc("drive_start", index=3, amplitude=2.0, frequency=0.5)
    time.sleep(1.0)
    log(f"end-to-end latency, {args.presses} isolated key presses ...")
    run.e2e = measure_presses(server, page, args.presses, seed=2, gap=(0.4, 0.7))
    log(f"end-to-end latency, {args.rapid_presses} rapid key presses ...")
    run.e2e_rapid = measure_presses(server, page, args.rapid_presses, seed=3, gap=(0.1, 0.2))
    server.rpc("drive_stop")


def measure_with_browser(server: Server, meter: CpuMeter, page: Browser, run: AppRun, args) -> None:
    """After the 1x window: unpaced with the page, the small viewport, end to end."""
    log(f"unpaced engine with the browser connected, {args.unpaced_seconds:g} s ...")
    run.unpaced_browser = measure_unpaced(server, meter, args.unpaced_seconds, page)
    server.command("Play")
    if not args.no_small_viewport:
        w, h = SMALL_VIEWPORT
        log(f"diagnostic: {w}x{h} viewport, 3 s of scene updates ...")
        run.small = measure_small_viewport(server, page)
    measure_end_to_end(server, page, run, args)


def measure_all(args) -> AppRun:
    """One run of the benchmark with the options of bench_app.py."""
    t_start = time.monotonic()
    run = AppRun(load_at_start=load_average(), skip=skip_reason(args.no_browser))
    workdir = Path(tempfile.mkdtemp(prefix="bench_app_"))
    log(f"starting the server subprocess (preset {args.preset!r}) ...")
    server = Server(args.preset, workdir)
    page: Browser | None = None
    try:
        run.ready = server.rpc("ready", timeout=180)
        run.startup = time.monotonic() - server.started
        meter = CpuMeter(server)
        log(f"  up at {run.ready['url']} after {run.startup:.1f} s (pid {run.ready['pid']})")
        log(f"unpaced engine without a browser, {args.unpaced_seconds:g} s ...")
        run.unpaced_alone = measure_unpaced(server, meter, args.unpaced_seconds, None)
        server.command("Reset")
        page = open_browser(run)
        run.played_from = start_playing(server, page)
        time.sleep(args.settle)
        log(f"real-time window: {args.window:g} s at 1x ...")
        run.window = measure_window(server, meter, page, args.window)
        log(f"in-process latency, {args.latency_samples} samples ...")
        run.latency = server.rpc("latency", timeout=120, n=args.latency_samples, index=1, max_gap=0.015)
        if page:
            measure_with_browser(server, meter, page, run, args)
        server.command("Pause")
        run.final = server.snap()
    finally:
        if page:
            page.close()
        server.close()
        shutil.rmtree(workdir, ignore_errors=True)
    run.total = time.monotonic() - t_start
    return run
