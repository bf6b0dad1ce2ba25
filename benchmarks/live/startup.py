"""Table 3 of bench_live.py: start-up of ``python -m octarm_app --port 0``.

With an empty and with a filled Numba cache: seconds from starting the process
to its URL line and to "arm live".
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

from common import REPO, child_env, end_process, fmt_time, log, text_table

from . import STARTUP_TARGET, STARTUP_TIMEOUT


def start_app(cache_dir: str) -> dict:
    """Start ``python -m octarm_app --port 0``; seconds to the URL line and to "arm live"; then stop it."""
    env = child_env(NUMBA_CACHE_DIR=cache_dir)
    started = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "octarm_app", "--port", "0"],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    seen: dict = {"lines": []}
    live = threading.Event()

    def read():
        for line in proc.stdout:
            now = time.monotonic() - started
            seen["lines"].append(line.rstrip())
            if "open http://" in line:
                seen.setdefault("url", now)
            if "arm live" in line:
                seen.setdefault("live", now)
                match = re.search(r"kernels ready in ([\d.]+) s", line)
                seen["kernels"] = float(match.group(1)) if match else math.nan
                live.set()
        live.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    live.wait(STARTUP_TIMEOUT)
    end_process(proc, grace=30.0, terminate_first=True)
    reader.join(5.0)
    if "live" not in seen:
        raise RuntimeError("the app did not go live:\n" + "\n".join(seen["lines"][-20:]))
    return seen


def startup_table(warm_runs: int = 2) -> str:
    log("3. start-up (python -m octarm_app --port 0)")
    rows = []
    with tempfile.TemporaryDirectory(prefix="octarm-numba-") as cache:
        for k in range(1 + warm_runs):
            kind = "cold (empty NUMBA_CACHE_DIR)" if k == 0 else f"warm {k} (same cache folder)"
            log(f"  {kind}")
            r = start_app(cache)
            files = sum(1 for p in Path(cache).rglob("*") if p.is_file())
            target = "arm live <= 3 s" if k else ""
            ok = "" if not k else ("PASS" if r["live"] <= STARTUP_TARGET else "MISS")
            rows.append([kind, fmt_time(r["url"]), fmt_time(r["live"]), f"{r['kernels']:.1f} s", str(files),
                         target, ok])  # fmt: skip
    headers = ["start", "URL printed", "arm live", "kernels ready (app's line)", "cache files after",
               "target", "result"]  # fmt: skip
    return text_table(headers, rows, "3. Start-up of the app, seconds after the process is started")
