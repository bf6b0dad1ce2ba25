#!/usr/bin/env python
"""Benchmark of the live engine and the browser app: CPU, downloads, start-up, browsers agreeing.

    .venv/bin/python benchmarks/bench_live.py                         # everything, about 2 minutes
    .venv/bin/python benchmarks/bench_live.py --no-startup --no-clients

Four tables, printed as plain text to stdout (progress goes to stderr):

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

The process memory comes from psutil (the `bench` extra). See
benchmarks/README.md, "Live engine and app".
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import datetime
import gc
import itertools
import math
import multiprocessing
import os
import random
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from common import (
    REPO,
    child_env,
    end_process,
    fmt_time,
    load_average,
    log,
    machine_summary,
    rss_bytes,
    run_queue_wait,
    text_table,
    versions,
    versions_line,
)

ENGINE_THREAD = "octarm-engine"
LIVE_SECONDS = 10.0  # [s] wall time of each live-engine run
BASELINE_SECONDS = 5.0  # [s] simulated by the RK4 baseline
RSS_PERIOD = 0.010  # [s] memory sampling during a download
SNAPSHOT_PERIOD = 0.050  # [s] engine sampling during a download (20 Hz)
N_CLIENTS = 5
EDIT_SECONDS = 3.0  # [s] of random edits per round
EDIT_ROUNDS = 3
AGREE_TIMEOUT = 10.0  # [s] after the last edit
STARTUP_TIMEOUT = 900.0  # [s]; a cold start compiles every kernel
STARTUP_TARGET = 3.0  # [s] from process start to "arm live" with a warm cache
EDITED = [f"tau_{i + 1}" for i in range(6)] + ["mass [kg]", "speed factor"]


# ---------------------------------------------------------------------- process statistics


def release_memory() -> None:
    """Collect garbage and hand freed heap back to the OS, so that RSS starts from a clean floor."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _thread(name: str) -> threading.Thread:
    for thread in threading.enumerate():
        if thread.name == name and thread.ident is not None:
            return thread
    raise LookupError(f"no running thread named {name!r}")


def thread_cpu(name: str) -> float:
    """CPU seconds (user + system) used so far by the running thread called ``name``.

    Read from the thread's own CPU clock, in nanoseconds: psutil's per-thread
    times are in clock ticks (10 ms), too coarse for the default preset's
    ~30 ms of engine CPU per simulated second.
    """
    return time.clock_gettime(time.pthread_getcpuclockid(_thread(name).ident))


def thread_wait(name: str) -> float:
    """Seconds the thread called ``name`` has been runnable but waiting for a CPU (nan without schedstat)."""
    return run_queue_wait(_thread(name).native_id)


class Sampler:
    """Calls ``fn()`` every ``period`` seconds in a thread; ``samples`` holds (monotonic, value)."""

    def __init__(self, fn, period: float):
        self.fn, self.period = fn, period
        self.samples: list[tuple[float, object]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-sampler", daemon=True)

    def _run(self) -> None:
        while True:
            self.samples.append((time.monotonic(), self.fn()))
            if self._stop.wait(self.period):
                return

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.samples.append((time.monotonic(), self.fn()))


def mb(n: float) -> str:
    return f"{n / 1e6:.1f} MB"


def ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}x" if b > 0 and math.isfinite(a) else "n/a"


# ---------------------------------------------------------------------- 1. engine CPU


def default_preset():
    from octarm_app.io.presets import DEFAULT_PRESET, load_preset

    return load_preset(DEFAULT_PRESET)


@contextlib.contextmanager
def running_engine():
    """A started `SimEngine` of the default preset, stopped on the way out."""
    from octarm_app import engine as eng

    engine = eng.SimEngine(default_preset())
    engine.start()
    try:
        yield engine
    finally:
        engine.stop()


def post_all(engine, *commands) -> None:
    """Post commands, wait until applied, and fail loudly if the engine refused one."""
    before = engine.snapshot().notice_seq
    seq = 0
    for command in commands:
        seq = engine.post(command)
    if not engine.wait_applied(seq, 30.0):
        raise RuntimeError(f"engine did not apply {commands} within 30 s")
    snap = engine.snapshot()
    if snap.notice_seq != before:
        raise RuntimeError(f"engine refused a command: {snap.notice}")


def corner_commands(engine) -> list:
    """The costliest corner of the box: lightest, thinnest, no springs, most damping, -max torques."""
    from octarm_app import engine as eng
    from octarm_app import inputs

    tau = tuple(-spec.max for spec in engine.snapshot().tau_inputs)
    changes = {
        "mass": inputs.MASS.min,
        "radius": inputs.RADIUS.min,
        "stiffness": tuple(s.min for s in inputs.STIFFNESS),
        "damping": tuple(s.max for s in inputs.DAMPING),
    }
    return [eng.UpdateParams(changes), eng.SetTauVector(tau)]


def engine_clocks(engine) -> tuple:
    """(engine thread CPU s, its run-queue wait s, a snapshot, monotonic time), read together."""
    return thread_cpu(ENGINE_THREAD), thread_wait(ENGINE_THREAD), engine.snapshot(), time.monotonic()


def live_run(corner: bool, speed: float, seconds: float) -> dict:
    """Run the real engine thread for ``seconds`` of wall time; CPU of that thread and what it achieved."""
    from octarm_app import engine as eng

    with running_engine() as engine:
        if corner:
            post_all(engine, *corner_commands(engine))
        post_all(engine, eng.SetSpeed(speed), eng.Play())
        cpu0, q0, s0, w0 = engine_clocks(engine)
        time.sleep(seconds)
        cpu1, q1, s1, w1 = engine_clocks(engine)
    sim = s1.t - s0.t
    return {
        "sim": sim,
        "cpu": cpu1 - cpu0,
        "queued": q1 - q0,
        "wall": w1 - w0,
        "resyncs": s1.resyncs - s0.resyncs,
        "steps": s1.integrator_steps - s0.integrator_steps,
        "rejected": s1.rejected_steps - s0.rejected_steps,
        "failure": s1.failure,
        "rtf_end": s1.realtime_factor,
    }


def rk4_cpu_per_second(repeats: int = 3) -> float:
    """Thread CPU of `simulate(method="rk4", dt=1 ms)` per simulated second, default preset (best of 3)."""
    from octarm_app import simulate

    preset = default_preset()

    def run():
        simulate(preset.params, preset.q0, preset.qd0, tau=preset.schedule,
                 t_end=BASELINE_SECONDS, dt=1e-3, method="rk4")  # fmt: skip

    run()  # compile or load from the cache
    best = math.inf
    for _ in range(repeats):
        c0 = time.thread_time()
        run()
        best = min(best, time.thread_time() - c0)
    return best / BASELINE_SECONDS


def engine_table(seconds: float) -> str:
    log("1. engine CPU per simulated second")
    base = rk4_cpu_per_second()
    rows = [["RK4 1 ms, simulate(), default preset", "-", f"{BASELINE_SECONDS:.2f}", f"{base * 1e3:.1f} ms",
             "-", "-", "-", "-", "-", f"{1 / 1e-3:,.0f}", "1.00x"]]  # fmt: skip
    for corner in (False, True):
        for speed in (1.0, 10.0):
            name = "worst corner of the box" if corner else "default preset (octarm_interactive)"
            log(f"  live engine, {name}, {speed:g}x, {seconds:g} s")
            r = live_run(corner, speed, seconds)
            per = r["cpu"] / r["sim"] if r["sim"] > 0 else math.inf
            note = f" (stopped: {r['failure']})" if r["failure"] else ""
            rows.append([
                f"live engine, {name}{note}", f"{speed:g}x", f"{r['sim']:.2f}", f"{per * 1e3:.1f} ms",
                f"{100 * r['cpu'] / r['wall']:.0f} %", f"{100 * r['queued'] / r['wall']:.0f} %",
                f"{r['sim'] / r['wall']:.3f}x", f"{r['rtf_end']:.3f}x", str(r["resyncs"]),
                f"{r['steps'] / r['sim']:,.0f}" if r["sim"] > 0 else "-", ratio(per, base),
            ])  # fmt: skip
    headers = ["run", "speed", "sim s", "CPU per sim s", "CPU/wall", "waiting for a CPU", "achieved RTF",
               "RTF, last 1 s", "resyncs", "accepted steps per sim s", "CPU vs RK4"]  # fmt: skip
    title = f"1. Engine thread CPU per simulated second ({seconds:g} s wall per live run)"
    return text_table(headers, rows, title)


# ---------------------------------------------------------------------- 2. downloads


def fill_recorder(engine) -> float:
    """Run unpaced until the recorder is full; then 1x. Returns the wall seconds it took."""
    from octarm_app import engine as eng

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


# ---------------------------------------------------------------------- 3. start-up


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


# ---------------------------------------------------------------------- 4. browsers agree


def _app_child(conn) -> None:
    """The real `serve` in a child process; answers the engine's values of the edited widgets."""
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (serve's messages; the process ends with it)
    import octarm_app.engine as eng
    from octarm_app.app import serve

    engines: list = []

    class KeptEngine(eng.SimEngine):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            engines.append(self)

    eng.SimEngine = KeptEngine
    stop = threading.Event()

    def answer() -> None:
        while conn.recv() != "stop":
            s = engines[-1].snapshot()
            values = {f"tau_{i + 1}": float(s.tau_sliders[i]) for i in range(6)}
            conn.send({**values, "mass [kg]": float(s.params.mass), "speed factor": float(s.speed)})
        stop.set()

    def ready(url: str) -> None:
        conn.send(url)
        threading.Thread(target=answer, daemon=True).start()

    serve(host="127.0.0.1", port=0, stop=stop, on_ready=ready)


def edit_round(clients, ranges: dict, seed: int) -> tuple[int, float]:
    """Every client edits random widgets for EDIT_SECONDS; (edits sent, monotonic time of the last one)."""
    sent, last, errors = [0] * len(clients), [0.0] * len(clients), []

    def edit(k: int) -> None:
        rng = random.Random(seed + k)
        deadline = time.monotonic() + EDIT_SECONDS
        try:
            while time.monotonic() < deadline:
                label = rng.choice(EDITED)
                clients[k].set_value(clients[k].find(label).uuid, rng.uniform(*ranges[label]))
                sent[k] += 1
                last[k] = time.monotonic()
                time.sleep(rng.uniform(0.002, 0.03))
        except Exception as exc:
            errors.append(f"client {k}: {type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=edit, args=(k,)) for k in range(len(clients))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise RuntimeError("; ".join(errors))
    return sum(sent), max(last)


def seconds_to_agree(clients, ask, since: float) -> float | None:
    """Seconds after ``since`` until every client shows the engine's value of every edited widget."""
    while time.monotonic() - since < AGREE_TIMEOUT:
        truth = ask()
        agree = True
        for client in clients:
            with client.lock:
                shown = [client.find(label).value for label in EDITED]
            if any(not isinstance(v, (int, float)) or float(v) != truth[k] for v, k in zip(shown, EDITED)):
                agree = False
                break
        if agree:
            return time.monotonic() - since
        time.sleep(0.005)
    return None


def clients_table() -> str:
    log("4. browsers agree after concurrent edits")
    sys.path.insert(0, str(REPO / "tests"))
    try:
        from viser_ws import ViserClient
    except Exception as exc:  # the protocol client lives with the tests
        return f"4. Browsers agree: skipped, tests/viser_ws.py is not usable ({type(exc).__name__}: {exc})"
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_app_child, args=(child,), daemon=True)
    proc.start()
    try:
        if not parent.poll(STARTUP_TIMEOUT):
            raise RuntimeError("the app did not go live")
        url = parent.recv()

        def ask() -> dict:
            parent.send("truth")
            return parent.recv()

        clients = [ViserClient(url) for _ in range(N_CLIENTS)]
        try:
            els = {label: clients[0].find(label) for label in EDITED}
            ranges = {label: (float(el.props["min"]), float(el.props["max"])) for label, el in els.items()}
            rows = []
            for k in range(EDIT_ROUNDS):
                log(f"  round {k + 1}: {N_CLIENTS} clients edit for {EDIT_SECONDS:g} s")
                edits, last = edit_round(clients, ranges, seed=1000 * (k + 1))
                took = seconds_to_agree(clients, ask, last)
                rows.append([str(k + 1), f"{edits:,}", f"{edits / EDIT_SECONDS:.0f}",
                             "never" if took is None else fmt_time(took)])  # fmt: skip
                time.sleep(0.5)
            errors = [e for c in clients for e in c.errors]
        finally:
            for c in clients:
                c.close()
    finally:
        parent.send("stop")
        proc.join(30.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(10.0)
    title = (
        f"4. {N_CLIENTS} protocol clients edit {len(EDITED)} widgets (tau_1..tau_6, mass, speed) at random, "
        f"{EDIT_SECONDS:g} s per round;\n"
        "   time from the last edit until every client shows the engine's values"
        + (f"  [client decode errors: {errors[:3]}]" if errors else "")
    )
    return text_table(["round", "edits", "edits/s", "all clients agree after"], rows, title)


# ---------------------------------------------------------------------- main


def header(found: dict[str, str], load_start: str, load_end: str, seconds: float) -> str:
    return "\n".join([
        "octarm_app live engine and app benchmark",
        f"Machine: {machine_summary()}",
        f"Versions: {versions_line(found)}",
        f"Load average (1/5/15 min) at start: {load_start}; at end: {load_end}",
        f"Date: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; total time {seconds:.0f} s",
    ])  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=LIVE_SECONDS, help="wall seconds per live run (10)")
    parser.add_argument("--no-engine", action="store_true", help="skip table 1")
    parser.add_argument("--no-download", action="store_true", help="skip table 2")
    parser.add_argument("--no-startup", action="store_true", help="skip table 3 (a cold start compiles)")
    parser.add_argument("--no-clients", action="store_true", help="skip table 4")
    args = parser.parse_args(argv)

    from octarm_app import engine as eng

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
    print(header(found, load_start, load_average(), time.monotonic() - started))
    for table in tables:
        print()
        print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
