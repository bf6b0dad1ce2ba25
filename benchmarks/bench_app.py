#!/usr/bin/env python
"""Performance benchmark of the browser app (its performance targets).

One run (about 90 s) starts the real app, connects one headless Chromium page
and prints one markdown table. Every ratio is between two numbers measured in
the same run.

    python benchmarks/bench_app.py              # the whole benchmark
    python benchmarks/bench_app.py --no-browser # engine and server only

Where things run:

- The **server** is a subprocess (this file run with ``--child``, so that its
  CPU use is that of one process): the real `octarm_app.app.serve` with
  measuring hooks installed from outside the package (app/hooks.py). Engine-level
  numbers (simulated time, re-synchronisations, command latency) are measured
  there.
- The **browser** is Debian's Chromium driven by playwright from this process,
  with counters inside the page (app/browser.py, app/page_counters.js).

app/measure.py makes the measurements and app/report.py writes the table.
Progress goes to stderr and the table to stdout. See benchmarks/README.md,
"bench_app.py", for what each row measures.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from app import PRESET, measure, report


def child(argv: list[str]) -> int:
    """``--child CTL_FILE [--preset NAME]``: the server process (app/hooks.py)."""
    parser = argparse.ArgumentParser(prog="bench_app.py --child")
    parser.add_argument("ctl_file")
    parser.add_argument("--preset", default=PRESET)
    args = parser.parse_args(argv)
    from app import hooks  # the server's modules (viser): only this process loads them

    return hooks.main(args.ctl_file, args.preset)


def run(args) -> int:
    result = measure.measure_all(args)
    table = report.table(result, args.unpaced_seconds)
    print()
    print(report.header(result))
    print()
    print(table.render())
    if args.json:
        raw = {
            "rows": table.rows,
            "page": result.window.get("page"),
            "publish": result.window.get("publish"),
            "latency": result.latency,
            "e2e": result.e2e,
            "e2e_rapid": result.e2e_rapid,
        }
        Path(args.json).write_text(json.dumps(raw, default=str, indent=1))
    return 0


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--child"]:
        return child(argv[1:])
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
