#!/usr/bin/env python
"""Benchmark of the arm's world: the right-hand side with loads and contact, the live engine and
the integrators' accuracy with contact active.

    .venv/bin/python benchmarks/bench_world.py              # about 2 minutes
    .venv/bin/python benchmarks/bench_world.py --seconds 4 --repeats 1

Three tables, printed as plain text to stdout (progress goes to stderr):

1. One right-hand side (`kernels.arm.forward_dynamics_kernel`: M, h, G, the
   world's forces and the Cholesky solve) at a pose with the tip below a floor:
   the plain arm, with a tip payload, with two obstacles far from the arm, and
   with two obstacles in contact; the ratio is against the plain arm measured
   in the same run (best of ``--repeats`` x 20,000 calls).
2. The real engine thread at 1x on the shipped contact presets, with DP5(4)
   only, Rodas4 only and the engine's choice: real-time factor and the engine
   thread's CPU per simulated second (ratio against DP5(4) in the same run).
3. Accuracy over 5 s of each contact preset, every sample against SciPy DOP853
   at rtol 1e-12: RK4 at 1 ms, DP5(4) and Rodas4 at the live engine's
   tolerances.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from common import load_average, log, machine_summary, ratio, text_table, thread_cpu
from live import post_all
from live.engine_cpu import ENGINE_THREAD

CONTACT_PRESETS = ("world_floor_rest", "world_disc_push")
MODES = ("adaptive", "implicit", None)  # DP5(4) only, Rodas4 only, the engine's choice
MODE_NAMES = {"adaptive": "DP5(4) only", "implicit": "Rodas4 only", None: "engine's choice"}


def rhs_table(repeats: int) -> str:
    from octarm_app import ArmParams
    from octarm_app.core.world import Disc, Plane
    from octarm_app.kernels import arm, world

    q = np.array([0.3, 0.3, 0.3, -0.8, -0.6, -0.2])
    qd = np.full(6, 0.1)
    J = np.empty((2, 6))
    tip = world.point_jacobian(q, 2, 1.0, J)
    base = ArmParams(gravity=(0.0, -9.81))
    near = (
        Plane(point=(0.0, tip[1] + 0.01), normal=(0.0, 1.0)),
        Disc(center=(tip[0] + 0.05, tip[1]), radius=0.024),
    )
    far = (Plane(point=(0.0, -5.0), normal=(0.0, 1.0)), Disc(center=(5.0, 5.0), radius=0.05))
    cases = {
        "plain arm": base,
        "tip payload 0.3 kg": base.replace(payload=0.3),
        "2 obstacles, far from the arm": base.replace(obstacles=far),
        "2 obstacles, in contact": base.replace(obstacles=near),
    }
    rows, plain = [], None
    for name, params in cases.items():
        pvec, tau, out = params.to_vector(), np.zeros(6), np.empty(6)
        arm.forward_dynamics_kernel(q, qd, tau, pvec, out)
        touching = world.world_contacts(q, qd, pvec, np.zeros(6), np.empty((2, 6))) if params.obstacles else 0
        best = np.inf
        for _ in range(repeats):
            started = time.perf_counter()
            for _ in range(20_000):
                arm.forward_dynamics_kernel(q, qd, tau, pvec, out)
            best = min(best, (time.perf_counter() - started) / 20_000)
        plain = best if plain is None else plain
        rows.append([name, str(touching), f"{best * 1e6:.2f} us", ratio(best, plain)])
    return text_table(["right-hand side", "points in contact", "per call (best)", "vs plain"], rows,
                      f"1. One right-hand side (best of {repeats} x 20,000 calls)")  # fmt: skip


def live_run(name: str, mode: str | None, seconds: float) -> dict:
    from octarm_app import load_preset
    from octarm_app.live import engine as eng
    from octarm_app.live import integrator_choice

    integrator_choice.IntegratorChoice.fixed = mode
    engine = eng.SimEngine(load_preset(name))
    engine.start()
    try:
        post_all(engine, eng.Play())
        s0, cpu0, w0 = engine.snapshot(), thread_cpu(ENGINE_THREAD), time.monotonic()
        s1, cpu1, w1 = s0, cpu0, w0
        while w1 - w0 < seconds:
            time.sleep(0.02)
            s1, cpu1, w1 = engine.snapshot(), thread_cpu(ENGINE_THREAD), time.monotonic()
            if s1.failure is not None:
                break
    finally:
        engine.stop()
        integrator_choice.IntegratorChoice.fixed = None
    return {"sim": s1.t - s0.t, "wall": w1 - w0, "cpu": cpu1 - cpu0, "failure": s1.failure}


def engine_table(seconds: float, repeats: int) -> str:
    rows = []
    for name in CONTACT_PRESETS:
        base = None
        for mode in MODES:
            log(f"  {name}, {MODE_NAMES[mode]}: {repeats} x {seconds:g} s")
            runs = [live_run(name, mode, seconds) for _ in range(repeats)]
            rtf = [r["sim"] / r["wall"] for r in runs]
            per = [r["cpu"] / r["sim"] if r["sim"] > 0 else float("inf") for r in runs]
            med = statistics.median(per)
            base = med if mode == "adaptive" else base
            failed = " (stopped)" if runs[-1]["failure"] else ""
            spread = f"{min(rtf):.3f}-{max(rtf):.3f}x"
            rows.append([f"{name}, {MODE_NAMES[mode]}{failed}", f"{statistics.median(rtf):.3f}x", spread,
                         f"{med * 1e3:.1f} ms", ratio(med, base)])  # fmt: skip
    headers = ["preset (1x)", "achieved RTF", "spread", "CPU per sim s", "CPU vs DP5(4)"]
    return text_table(
        headers, rows, f"2. Live engine thread at 1x, contact active ({seconds:g} s wall, {repeats} runs)"
    )


def accuracy_table() -> str:
    from octarm_app import load_preset, simulate
    from octarm_app.live.stepper import LIVE_ATOL, LIVE_RTOL

    rows = []
    live = {"rtol": LIVE_RTOL, "atol": LIVE_ATOL}
    for name in CONTACT_PRESETS:
        log(f"  accuracy, {name}")
        p = load_preset(name)
        tau = p.controller if p.controller is not None else p.schedule

        def run(method, p=p, tau=tau, **kw):
            started = time.perf_counter()
            traj = simulate(p.params, p.q0, p.qd0, tau=tau, t_end=5.0, dt=1e-3, method=method, **kw)
            return traj, time.perf_counter() - started

        methods = [("RK4, 1 ms", "rk4", {}), ("DP5(4), live tolerances", "adaptive", live)]
        if p.controller is None:  # the built-in controllers' closed loop runs RK4 or DP5(4)
            methods.append(("Rodas4, live tolerances", "implicit", live))
            ref, _ = run("scipy", rtol=1e-12, atol=1e-14)
        else:
            ref, _ = run("adaptive", rtol=1e-12, atol=1e-14)
        y_ref = np.hstack([ref.q, ref.qd])
        base = None
        for label, method, kw in methods:
            run(method, **kw)  # compile or load from the cache
            traj, wall = run(method, **kw)
            err = np.abs(np.hstack([traj.q, traj.qd]) - y_ref).max(axis=0)
            q_err = float(err[:6].max())
            base = q_err if base is None else base
            rows.append([f"{name}: {label}", f"{q_err:.2e}", f"{float(err[6:].max()):.2e}",
                         f"{wall * 1e3:.0f} ms", f"{q_err / base:.1e}x"])  # fmt: skip
    headers = ["preset: integrator", "max |q error|", "max |q' error|", "wall", "q error vs RK4"]
    title = ("3. Accuracy over 5 s vs DOP853 rtol 1e-12 (a closed loop: vs DP5(4) at rtol 1e-12, "
             "the same held torques)")  # fmt: skip
    return text_table(headers, rows, title)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="wall time of each live run [s]")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from octarm_app.live import engine as eng

    log("warming up")
    eng.warm_up()
    load = load_average()
    tables = [rhs_table(max(args.repeats, 5)), engine_table(args.seconds, args.repeats), accuracy_table()]
    print(f"{machine_summary()}; load average {load} -> {load_average()}\n")
    print("\n\n".join(tables))
    return 0


if __name__ == "__main__":
    sys.exit(main())
