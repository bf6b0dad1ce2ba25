"""Table 1 of bench_live.py: CPU of the engine thread per simulated second.

The real engine thread runs the default preset and the costliest corner of the
declared input box, at 1x and 10x, against fixed-step RK4
(`simulate(method="rk4")`) measured in the same run.
"""

from __future__ import annotations

import math
import time

from common import log, ratio, text_table, thread_cpu, thread_wait

from . import default_preset, post_all, running_engine

ENGINE_THREAD = "octarm-engine"
LIVE_SECONDS = 10.0  # [s] wall time of each live-engine run
BASELINE_SECONDS = 5.0  # [s] simulated by the RK4 baseline


def corner_commands(engine) -> list:
    """The costliest corner of the box: lightest, thinnest, no springs, most damping, -max torques."""
    from octarm_app.live import engine as eng
    from octarm_app.live import inputs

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
    from octarm_app.live import engine as eng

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
