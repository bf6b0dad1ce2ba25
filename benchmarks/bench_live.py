#!/usr/bin/env python
"""Benchmark of the live engine and the browser app: CPU, downloads, start-up, browsers agreeing.

    .venv/bin/python benchmarks/bench_live.py                         # everything, about 8 minutes
    .venv/bin/python benchmarks/bench_live.py --no-startup --no-clients

Five tables, printed as plain text to stdout (progress goes to stderr):

1. CPU of the engine thread per simulated second, at the default preset and at
   the costliest corner of the declared input box, at 1x and 10x, against
   fixed-step RK4 (`simulate(method="rk4")`) measured in the same run.
2. Downloading a full recording (30 min at 200 Hz) while the arm runs at 1x:
   time, extra memory, sizes, and whether simulated time keeps up, against the
   whole-trajectory CSV (`csv_bytes(engine.trajectory())`).
3. Start-up of ``python -m octarm_app --port 0`` with an empty and with a
   filled Numba cache: time to the URL line and to "arm live".
4. Five protocol-level browsers (tests/viser_ws.py) edit the same sliders at
   random; time from the last edit until all of them show the engine's values.
5. Where Chromium is installed, bench_first_minute.py's two tables, run from
   here, in a real browser: start-up to the page drawn, the arm
   live, the controllers and readouts ready; and the full recording's download
   from a click in Chromium to the file on disk.

One module of live/ makes each table (live/engine_cpu.py, live/downloads.py,
live/startup.py, live/clients.py). The process memory comes from psutil (the
`bench` extra). See benchmarks/README.md, "Live engine and app".
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time

from common import load_average, machine_summary, versions, versions_line
from live.clients import clients_table
from live.downloads import download_table
from live.engine_cpu import LIVE_SECONDS, engine_table
from live.startup import startup_table


def header(found: dict[str, str], load_start: str, load_end: str, seconds: float) -> str:
    return "\n".join([
        "octarm_app live engine and app benchmark",
        f"Machine: {machine_summary()}",
        f"Versions: {versions_line(found)}",
        f"Load average (1/5/15 min) at start: {load_start}; at end: {load_end}",
        f"Date: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; total time {seconds:.0f} s",
    ])  # fmt: skip


def browser_tables(args) -> list[str]:
    """bench_first_minute.py's start-up and download tables in Chromium, or a line saying why not."""
    from octarm_app.app.headless import chromium_path

    if chromium_path() is None:
        return ["5. In a real browser: skipped (no chromium; apt-get install chromium)"]
    import bench_first_minute as first_minute
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        found = [] if args.no_startup else [first_minute.start_up_table(pw, warm_runs=2)]
        if not args.no_download:
            found.append(first_minute.download_table(pw))
    return [f"5. In a real browser\n{table}" for table in found]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=LIVE_SECONDS, help="wall seconds per live run (10)")
    parser.add_argument("--no-engine", action="store_true", help="skip table 1")
    parser.add_argument("--no-download", action="store_true", help="skip table 2")
    parser.add_argument("--no-startup", action="store_true", help="skip table 3 (a cold start compiles)")
    parser.add_argument("--no-clients", action="store_true", help="skip table 4")
    parser.add_argument("--no-browser", action="store_true", help="skip table 5 (Chromium)")
    args = parser.parse_args(argv)

    from octarm_app.live import engine as eng

    found = versions("numpy", "numba", "viser", "octarm_app", "psutil")  # first: without psutil, fail now
    load_start, started = load_average(), time.monotonic()
    eng.warm_up()  # compile or load the kernels before anything is timed
    tables = []
    if not args.no_engine:
        tables.append(engine_table(args.seconds))
    if not args.no_download:
        tables.append(download_table())
    if not args.no_startup:
        tables.append(startup_table())
    if not args.no_clients:
        tables.append(clients_table())
    if not args.no_browser:
        tables.extend(browser_tables(args))
    print(header(found, load_start, load_average(), time.monotonic() - started))
    for table in tables:
        print()
        print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
