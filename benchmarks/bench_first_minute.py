#!/usr/bin/env python
"""The first minute and the big download, measured where the user is: in a real browser.

1. Start-up: ``python -m octarm_app --port 0`` in a fresh process with an empty
   Numba cache (a first start) and with the cache it left (a later start);
   headless Chromium opens the page as soon as the URL is printed. Seconds
   from launching the process to: the URL printed, the page connected, the
   page drawn (every folder and the arm in the scene), the arm live, the
   controllers and readouts ready. The baseline in the same run is the warm
   start.
2. Download: the app served in this process, its recording filled (30 min at
   200 Hz, unpaced), then at 1x a click on "Download CSV (.csv.gz)" in
   Chromium; seconds from the click to the complete file on disk, the server
   process's peak extra memory meanwhile, and the engine's real-time factor.
   The baseline in the same run is building the same bytes in memory (what
   the download used to do before sending them through the websocket).

    python benchmarks/bench_first_minute.py            # both tables (about 2-4 minutes)
    python benchmarks/bench_first_minute.py --no-download
"""

from __future__ import annotations

import argparse
import gzip
import math
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from common import (
    REPO,
    Sampler,
    app_milestone,
    child_env,
    end_process,
    load_average,
    log,
    machine_summary,
    mb,
    release_memory,
    rss_bytes,
    text_table,
)

from octarm_app.app.headless import launch_options

FOLDERS = ("Run", "Control", "Inputs", "Arm", "Data", "Runs", "Readouts", "Plots")
DRAWN = "window.__viserSceneTree?.getState()['/arm/backbone'] !== undefined && " + " && ".join(
    f"document.body.innerText.includes('{f}')" for f in FOLDERS
)
TIMEOUT = 300.0


def start_up(pw, cache_dir: str) -> dict[str, float]:
    """Seconds from launch to each milestone of one start of the app (see the module docstring)."""
    marks: dict[str, float] = {}
    started = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "octarm_app", "--port", "0"],
        cwd=REPO,
        env=child_env(NUMBA_CACHE_DIR=cache_dir),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url: list[str] = []
    got_url = threading.Event()
    done = threading.Event()

    def read() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            milestone = app_milestone(line)
            if milestone is None or milestone in marks:
                continue
            marks[milestone] = time.monotonic() - started
            if milestone == "URL printed":
                url.append(line.split("open ", 1)[1].split()[0])
                got_url.set()
            if milestone == "readouts ready":
                done.set()
        got_url.set()
        done.set()

    threading.Thread(target=read, daemon=True).start()
    browser = pw.chromium.launch(**launch_options())
    try:
        if not got_url.wait(TIMEOUT) or not url:
            raise RuntimeError("the app printed no URL")
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(url[0])
        page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=TIMEOUT * 1e3)
        marks["page connected"] = time.monotonic() - started
        page.wait_for_function(DRAWN, timeout=TIMEOUT * 1e3)
        marks["page drawn"] = time.monotonic() - started
        done.wait(TIMEOUT)
    finally:
        browser.close()
        end_process(proc, grace=30.0, terminate_first=True)
    return marks


def start_up_table(pw, warm_runs: int) -> str:
    log("1. start-up")
    order = ("URL printed", "page connected", "page drawn", "arm live", "controllers ready", "readouts ready")
    with tempfile.TemporaryDirectory(prefix="octarm-numba-") as cache:
        cold = start_up(pw, cache)
        warm = [start_up(pw, cache) for _ in range(warm_runs)]
    best = {k: min(w.get(k, math.nan) for w in warm) for k in order}
    rows = []
    for key in order:
        c = cold.get(key, math.nan)
        rows.append([key, f"{c:.2f} s", f"{best[key]:.2f} s", f"{c / best[key]:.1f}x" if best[key] else "-"])
    after = [f"{m['page drawn'] - m['page connected']:.2f} s" for m in (cold, best)]
    rows.append(["page drawn after the page connected", *after, ""])
    title = (
        "1. Start-up: seconds from launching `python -m octarm_app --port 0` (Chromium opens the URL)\n"
        f"   first start (empty Numba cache) against a later start (best of {warm_runs}, the baseline)"
    )
    return text_table(["milestone", "first start", "later start", "first / later"], rows, title)


def download_table(pw) -> str:
    log("2. download of a full recording")
    from octarm_app.app import serve
    from octarm_app.io.downloads import csv_gz_bytes
    from octarm_app.live import engine as eng

    engines: list = []
    real_engine = eng.SimEngine

    class KeptEngine(real_engine):  # serve() builds eng.SimEngine: keep a handle on it
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            engines.append(self)

    eng.SimEngine = KeptEngine  # type: ignore[misc]
    stop = threading.Event()
    ready: dict = {}
    thread = threading.Thread(
        target=serve, kwargs={"port": 0, "stop": stop, "on_ready": lambda u: ready.setdefault("url", u)}
    )
    thread.start()
    try:
        while "url" not in ready:
            time.sleep(0.1)
        engine = engines[0]
        engine.post(eng.SetTauVector((0.0, 0.0, 2.0, 0.5, -0.3, 0.2)))
        engine.post(eng.SetSpeed(math.inf))
        engine.post(eng.Play())
        fill = time.monotonic()
        while engine.snapshot().recorded < eng.RECORDER_CAPACITY:
            time.sleep(0.2)
        fill = time.monotonic() - fill
        engine.post(eng.SetSpeed(1.0))
        time.sleep(1.0)
        rows_recorded = engine.snapshot().recorded

        def measured(work) -> dict:
            release_memory()
            time.sleep(0.3)
            base = rss_bytes()
            with Sampler(rss_bytes, 0.01) as mem, Sampler(engine.snapshot, 0.05) as snaps:
                t0 = time.perf_counter()
                size = work()
                seconds = time.perf_counter() - t0
            (w0, s0), (w1, s1) = snaps.samples[0], snaps.samples[-1]
            return {
                "seconds": seconds,
                "extra": max(v for _, v in mem.samples) - base,
                "size": size,
                "rtf": (s1.t - s0.t) / (w1 - w0),
            }

        def build_in_memory() -> int:
            _, chunks = engine.export()
            data, _, _ = csv_gz_bytes(chunks)
            return len(data)

        browser = pw.chromium.launch(**launch_options())
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800}, accept_downloads=True)
            page.goto(ready["url"])
            page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
            page.wait_for_function(DRAWN, timeout=60_000)
            out = Path(tempfile.mkdtemp(prefix="octarm-download-")) / "octarm_trajectory.csv.gz"

            # A mouse click where the button is, as a user's: a locator's click() first waits until
            # the button's box is the same over two animation frames, which took up to 5 s here while
            # the page re-rendered under load (the wait is Playwright's, not the app's).
            button = page.get_by_role("button", name="Download CSV (.csv.gz)")
            button.scroll_into_view_if_needed()
            box = button.bounding_box()
            assert box is not None

            def click_to_disk() -> int:
                with page.expect_download(timeout=120_000) as info:
                    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
                info.value.save_as(out)
                return out.stat().st_size

            browser_run = measured(click_to_disk)
            rows_on_disk = gzip.decompress(out.read_bytes()).count(b"\n") - 1
            memory_run = measured(build_in_memory)
        finally:
            browser.close()
    finally:
        stop.set()
        thread.join(60)
        eng.SimEngine = real_engine  # type: ignore[misc]
    rows = []
    for name, r in (("click in Chromium -> file on disk (HTTP stream)", browser_run),
                    ("build the same bytes in memory (the baseline)", memory_run)):  # fmt: skip
        rows.append([name, f"{r['seconds']:.2f} s", mb(r["extra"]), mb(r["size"]), f"{r['rtf']:.3f}x",
                     f"{r['seconds'] / memory_run['seconds']:.2f}x"])  # fmt: skip
    title = (
        f"2. Download of a full recording ({rows_recorded:,} rows recorded, filled unpaced in {fill:.0f} s; "
        f"{rows_on_disk:,} rows in the file) while the engine runs at 1x"
    )
    return text_table(
        ["download", "time", "peak extra RSS", "size", "engine RTF", "vs baseline"], rows, title
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--warm-runs", type=int, default=2, help="later starts measured (2)")
    parser.add_argument("--no-download", action="store_true", help="skip the download table")
    parser.add_argument("--no-startup", action="store_true", help="skip the start-up table")
    args = parser.parse_args(argv)
    from playwright.sync_api import sync_playwright

    print(machine_summary())
    print(f"load average at the start: {load_average()}")
    with sync_playwright() as pw:
        if not args.no_startup:
            print(start_up_table(pw, args.warm_runs))
        if not args.no_download:
            print(download_table(pw))
    print(f"load average at the end: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
