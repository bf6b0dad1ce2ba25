#!/usr/bin/env python
"""Benchmark of the implicit integrator (Rodas4) against DP5(4), live and offline.

    .venv/bin/python benchmarks/bench_implicit.py              # about 2 minutes
    .venv/bin/python benchmarks/bench_implicit.py --seconds 5 --repeats 1

Two tables, printed as plain text to stdout (progress goes to stderr):

1. The real engine thread at 1x (and the corner once more at 4x: paced at 1x an
   engine cannot show more than 1.0x), at the default preset and at the costliest
   corner of the declared input box (benchmarks/live/engine_cpu.py), with
   DP5(4) only, Rodas4 only, and the engine's own choice between them
   (`octarm_app.live.integrator_choice`): the real-time factor achieved (until
   the physical stop, a section at its minimum length, if the corner reaches
   it), the engine thread's CPU per simulated second, the steps each method
   took; the ratio is against DP5(4) measured in the same run. Each cell is
   the median of ``--repeats`` runs, with the spread.
2. Accuracy at the default preset over 5 s, every 1 ms sample against SciPy
   DOP853 at rtol 1e-12: RK4 at 1 ms, DP5(4) and Rodas4 at the live engine's
   tolerances.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from common import load_average, log, machine_summary, ratio, text_table, thread_cpu
from live import default_preset, post_all, running_engine
from live.engine_cpu import ENGINE_THREAD, corner_commands

MODES = ("adaptive", "implicit", None)  # DP5(4) only, Rodas4 only, the engine's choice
MODE_NAMES = {"adaptive": "DP5(4) only", "implicit": "Rodas4 only", None: "engine's choice"}


def live_run(corner: bool, mode: str | None, seconds: float, speed: float = 1.0) -> dict:
    """The engine thread at ``speed`` x real time for ``seconds`` of wall time, or until it pauses itself
    (the corner). Polled every 2 ms: the wall time after a stop is counted until it is seen."""
    from octarm_app.live import engine as eng
    from octarm_app.live import integrator_choice

    integrator_choice.IntegratorChoice.fixed = mode
    try:
        with running_engine() as engine:
            if corner:
                post_all(engine, *corner_commands(engine))
            if speed != 1.0:
                post_all(engine, eng.SetSpeed(speed))
            post_all(engine, eng.Play())
            s0, cpu0, w0 = engine.snapshot(), thread_cpu(ENGINE_THREAD), time.monotonic()
            s1, cpu1, w1 = s0, cpu0, w0
            while w1 - w0 < seconds:
                time.sleep(0.002)
                s1, cpu1, w1 = engine.snapshot(), thread_cpu(ENGINE_THREAD), time.monotonic()
                if s1.failure is not None:
                    break
            choice = engine._state.integrator
            steps = dict(choice.steps)
    finally:
        integrator_choice.IntegratorChoice.fixed = None
    sim = s1.t - s0.t
    stopped = s1.failure is not None
    return {"sim": sim, "wall": w1 - w0, "cpu": cpu1 - cpu0, "steps": steps, "stopped": stopped}


def engine_table(seconds: float, repeats: int) -> str:
    rows = []
    for corner in (False, True):
        name = "worst corner of the box" if corner else "default preset (octarm_interactive)"
        base = None
        for mode in MODES:
            log(f"  {name}, {MODE_NAMES[mode]}: {repeats} x {seconds:g} s")
            runs = [live_run(corner, mode, seconds) for _ in range(repeats)]
            rtf = [r["sim"] / r["wall"] for r in runs]
            per = [r["cpu"] / r["sim"] if r["sim"] > 0 else float("inf") for r in runs]
            med = statistics.median(per)
            base = med if mode == "adaptive" else base
            last = runs[-1]
            stop = " (stopped: minimum length)" if last["stopped"] else ""
            rows.append([
                f"{name}, {MODE_NAMES[mode]}{stop}", f"{statistics.median(rtf):.3f}x",
                f"{min(rtf):.3f}-{max(rtf):.3f}x", f"{med * 1e3:.1f} ms",
                f"{min(per) * 1e3:.1f}-{max(per) * 1e3:.1f}",
                f"{last['sim']:.2f}", f"{last['steps']['adaptive']:,} / {last['steps']['implicit']:,}",
                ratio(med, base),
            ])  # fmt: skip
    # Paced at 1x the engine cannot exceed 1.0x: the same corner at 4x shows how far above it is.
    log(f"  worst corner of the box, engine's choice at 4x: {repeats} x {seconds:g} s")
    runs = [live_run(True, None, seconds, speed=4.0) for _ in range(repeats)]
    rtf = [r["sim"] / r["wall"] for r in runs]
    per = [r["cpu"] / r["sim"] for r in runs]
    last = runs[-1]
    rows.append([
        "worst corner of the box, engine's choice, paced at 4x" + (" (stopped)" if last["stopped"] else ""),
        f"{statistics.median(rtf):.3f}x", f"{min(rtf):.3f}-{max(rtf):.3f}x",
        f"{statistics.median(per) * 1e3:.1f} ms", f"{min(per) * 1e3:.1f}-{max(per) * 1e3:.1f}",
        f"{last['sim']:.2f}", f"{last['steps']['adaptive']:,} / {last['steps']['implicit']:,}",
        ratio(statistics.median(per), base),
    ])  # fmt: skip
    headers = ["run (1x unless said)", "achieved RTF", "spread", "CPU per sim s", "spread [ms]",
               "sim s (last)", "steps DP5(4) / Rodas4 (last)", "CPU vs DP5(4)"]  # fmt: skip
    title = f"1. Live engine thread ({seconds:g} s wall per run, {repeats} runs)"
    return text_table(headers, rows, title)


def accuracy_table() -> str:
    from octarm_app import simulate
    from octarm_app.live.stepper import LIVE_ATOL, LIVE_RTOL

    log("  accuracy at the default preset")
    p = default_preset()

    def run(method, **kw):
        started = time.perf_counter()
        traj = simulate(p.params, p.q0, p.qd0, tau=p.schedule, t_end=5.0, dt=1e-3, method=method, **kw)
        return traj, time.perf_counter() - started

    ref, _ = run("scipy", rtol=1e-12, atol=1e-14)
    y_ref = np.hstack([ref.q, ref.qd])
    rows = []
    base = None
    live = {"rtol": LIVE_RTOL, "atol": LIVE_ATOL}
    cases = (("RK4, 1 ms", "rk4", {}), ("DP5(4), rtol 1e-7, atol 1e-9", "adaptive", live),
             ("Rodas4, rtol 1e-7, atol 1e-9", "implicit", live))  # fmt: skip
    for label, method, kw in cases:
        run(method, **kw)  # compile or load from the cache
        traj, wall = run(method, **kw)
        err = np.abs(np.hstack([traj.q, traj.qd]) - y_ref).max(axis=0)
        q_err, qd_err = float(err[:6].max()), float(err[6:].max())
        base = q_err if base is None else base
        rows.append([label, f"{q_err:.2e}", f"{qd_err:.2e}", f"{traj.info['steps']:,}",
                     f"{traj.info['rhs_evaluations']:,}", f"{wall * 1e3:.1f} ms",
                     ratio(q_err, base)])  # fmt: skip
    headers = ["integrator", "max |q error|", "max |q' error|", "steps", "RHS calls", "wall",
               "q error vs RK4"]  # fmt: skip
    title = "2. Accuracy at the default preset, 5 s, every 1 ms sample vs DOP853 rtol 1e-12"
    return text_table(headers, rows, title)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="wall time of each live run [s]")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from octarm_app.live import engine as eng

    log("warming up")
    eng.warm_up()
    load = load_average()
    tables = [engine_table(args.seconds, args.repeats), accuracy_table()]
    print(f"{machine_summary()}; load average {load} -> {load_average()}\n")
    print("\n\n".join(tables))
    return 0


if __name__ == "__main__":
    sys.exit(main())
