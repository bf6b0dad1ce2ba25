"""Table 2 of bench_live.py: downloading a full recording while the arm runs at 1x.

Time, extra memory, sizes, and whether simulated time keeps up, against the
whole-trajectory CSV (`csv_bytes(engine.trajectory())`).
"""

from __future__ import annotations

import itertools
import math
import time

from common import Sampler, fmt_time, log, mb, ratio, release_memory, rss_bytes, text_table

from . import post_all, running_engine

RSS_PERIOD = 0.010  # [s] memory sampling during a download
SNAPSHOT_PERIOD = 0.050  # [s] engine sampling during a download (20 Hz)


def fill_recorder(engine) -> float:
    """Run unpaced until the recorder is full; then 1x. Returns the wall seconds it took."""
    from octarm_app.live import engine as eng

    started = time.monotonic()
    post_all(engine, eng.SetSpeed(math.inf), eng.Play())
    while True:
        snap = engine.snapshot()
        if snap.recorded >= snap.recorder_capacity or snap.failure:
            break
        time.sleep(0.2)
    post_all(engine, eng.SetSpeed(1.0))
    if snap.failure:
        raise RuntimeError(f"the engine stopped while filling the recorder: {snap.failure}")
    return time.monotonic() - started


def measure_download(engine, build) -> dict:
    """Time ``build() -> (bytes, rows delivered, rows expected)``; peak extra RSS; how the engine kept up."""
    release_memory()
    time.sleep(0.2)
    base = rss_bytes()
    with Sampler(rss_bytes, RSS_PERIOD) as mem, Sampler(engine.snapshot, SNAPSHOT_PERIOD) as snaps:
        started = time.perf_counter()
        data, rows, expected = build()
        elapsed = time.perf_counter() - started
    size = len(data)
    del data
    (w0, s0), (w1, s1) = snaps.samples[0], snaps.samples[-1]
    lag = max((w - w0) * s.speed - (s.t - s0.t) for w, s in snaps.samples)
    stamps = [w for w, _ in mem.samples]  # a 100 Hz thread: its longest gap is how long no thread ran
    result = {
        "seconds": elapsed,
        "extra": max(v for _, v in mem.samples) - base,
        "size": size,
        "rows": rows,
        "expected": expected,
        "rtf": (s1.t - s0.t) / (w1 - w0),
        "lag": lag,
        "resyncs": s1.resyncs - s0.resyncs,
        "gap": max(b - a for a, b in itertools.pairwise(stamps)),
    }
    release_memory()
    return result


def download_builders(engine) -> dict:
    from octarm_app.io.downloads import csv_gz_bytes, run_zip_bytes
    from octarm_app.io.trajectory_csv import csv_bytes

    def gz():
        export, chunks = engine.export()
        data, rows, _ = csv_gz_bytes(chunks)
        return data, rows, export.rows

    def zipped():
        export, chunks = engine.export()
        data, rows = run_zip_bytes(chunks, "octarm_trajectory", export.params, export.info)
        return data, rows, export.rows

    def old():
        traj = engine.trajectory()
        data = csv_bytes(traj)
        return data, data.count(b"\n") - 1, len(traj.t)

    return {
        "csv.gz  csv_gz_bytes(export())": gz,
        "zip     run_zip_bytes(export())": zipped,
        "old     csv_bytes(trajectory())": old,
    }


def download_table(rounds: int = 2) -> str:
    log("2. full-recording download")
    with running_engine() as engine:
        fill = fill_recorder(engine)
        snap = engine.snapshot()
        log(f"  recorder full: {snap.recorded:,} rows ({snap.t:.0f} s simulated) in {fill:.1f} s; now at 1x")
        time.sleep(1.0)
        builders = download_builders(engine)
        runs: dict[str, list[dict]] = {name: [] for name in builders}
        for k in range(rounds):  # interleaved, so that a change of load hits every method
            for name, build in builders.items():
                log(f"  round {k + 1}: {name}")
                runs[name].append(measure_download(engine, build))
    worst = {
        name: {
            "seconds": min(r["seconds"] for r in rs),
            "extra": max(r["extra"] for r in rs),
            "size": rs[0]["size"],
            "rows": min(r["rows"] for r in rs),
            "expected": rs[0]["expected"],
            "rtf": min(r["rtf"] for r in rs),
            "lag": max(r["lag"] for r in rs),
            "resyncs": sum(r["resyncs"] for r in rs),
            "gap": max(r["gap"] for r in rs),
        }
        for name, rs in runs.items()
    }
    old = worst["old     csv_bytes(trajectory())"]
    rows = []
    for name, r in worst.items():
        rows.append([
            name, fmt_time(r["seconds"]), mb(r["extra"]), mb(r["size"]), f"{r['rows']:,} / {r['expected']:,}",
            f"{r['rtf']:.3f}x", f"{r['lag'] * 1e3:.0f} ms", str(r["resyncs"]), f"{r['gap'] * 1e3:.0f} ms",
            ratio(r["seconds"], old["seconds"]), ratio(r["extra"], old["extra"]),
        ])  # fmt: skip
    headers = ["download", "time", "peak extra RSS", "size", "rows / expected", "engine RTF", "max lag",
               "resyncs", "longest gap, 100 Hz thread", "time vs old", "memory vs old"]  # fmt: skip
    title = (
        f"2. Download of a full recording ({snap.recorded:,} rows = {snap.t / 60:.0f} min simulated; "
        f"filled unpaced in {fill:.1f} s = {snap.t / fill:.0f}x) while the engine runs at 1x\n"
        f"   best time / worst memory, RTF and lag of {rounds} interleaved rounds"
    )
    return text_table(headers, rows, title)
