"""Table 3 of bench_live.py: start-up of ``python -m octarm_app --port 0``.

With an empty and with a filled Numba cache: seconds from starting the process
to its URL line, to "arm live", and to the controllers and the readouts' checks
ready (they compile after the arm is live). No browser: bench_first_minute.py
measures the same start with Chromium drawing the page beside it.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from common import APP_MILESTONES, REPO, app_milestone, child_env, end_process, fmt_time, log, text_table

from . import COLD_CONTROLLERS_TARGET, COLD_TARGET, STARTUP_TARGET, STARTUP_TIMEOUT


def start_app(cache_dir: str) -> dict:
    """Start ``python -m octarm_app --port 0``; seconds to the URL line, to "arm live" and to the
    controllers and readouts ready; then stop it."""
    env = child_env(NUMBA_CACHE_DIR=cache_dir)
    started = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "octarm_app", "--port", "0"],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    seen: dict = {"lines": []}
    live = threading.Event()
    ready = threading.Event()

    def read():
        for line in proc.stdout:
            now = time.monotonic() - started
            seen["lines"].append(line.rstrip())
            milestone = app_milestone(line)
            if milestone is None or milestone in seen:
                continue
            seen[milestone] = now
            if milestone == "arm live":
                match = re.search(r"kernels ready in ([\d.]+) s", line)
                seen["kernels"] = float(match.group(1)) if match else math.nan
                live.set()
            if milestone == "readouts ready":
                ready.set()
        live.set()
        ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    live.wait(STARTUP_TIMEOUT)
    ready.wait(STARTUP_TIMEOUT)
    end_process(proc, grace=30.0, terminate_first=True)
    reader.join(5.0)
    if "arm live" not in seen:
        raise RuntimeError("the app did not go live:\n" + "\n".join(seen["lines"][-20:]))
    return seen


MILESTONES = tuple(name for _, name in APP_MILESTONES)


def startup_table(warm_runs: int = 2) -> str:
    log("3. start-up (python -m octarm_app --port 0)")
    rows = []
    with tempfile.TemporaryDirectory(prefix="octarm-numba-") as cache:
        for k in range(1 + warm_runs):
            kind = "cold (empty NUMBA_CACHE_DIR)" if k == 0 else f"warm {k} (same cache folder)"
            log(f"  {kind}")
            r = start_app(cache)
            files = sum(1 for p in Path(cache).rglob("*") if p.is_file())
            live, controllers = r["arm live"], r.get("controllers ready", math.inf)
            if k:
                target = f"arm live <= {STARTUP_TARGET:g} s"
                ok = live <= STARTUP_TARGET
            else:
                target = f"arm live <= {COLD_TARGET:g} s, controllers <= {COLD_CONTROLLERS_TARGET:g} s"
                ok = live <= COLD_TARGET and controllers <= COLD_CONTROLLERS_TARGET
            times = [fmt_time(r[name]) if name in r else "-" for name in MILESTONES]
            rows.append([kind, *times, f"{r['kernels']:.1f} s", str(files), target,
                         "PASS" if ok else "MISS"])  # fmt: skip
    headers = ["start", *MILESTONES, "kernels ready (app's line)", "cache files after", "target", "result"]
    return text_table(headers, rows, "3. Start-up of the app, seconds after the process is started")
