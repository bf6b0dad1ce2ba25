#!/usr/bin/env python
"""Benchmark of a Python controller: its cost per control step in `simulate` and in the live app.

Prints one table, measured in one run; ratios are against baselines measured
in the same run (the same run open loop, and the same engine under the sliders).

    python benchmarks/bench_pycontrol.py           # both sections
    python benchmarks/bench_pycontrol.py --quick   # fewer repeats, a shorter live run

Sections (benchmarks/README.md, "A Python controller"):
1. `simulate(tau=callable, control_period=...)` on the default preset, 2 s at
   dt = 1 ms: wall time per control step (one Python call, one kernel call
   over the period) for a trivial law (what the loop itself costs) and for
   docs/pd_controller.py's tip PD, at control periods of 1 ms (the default,
   ``control_period = dt``: what every callable cost before there was a
   period), 2, 5 and 10 ms; against the same run open loop (a constant
   torque, one kernel call for the whole run) and the built-in joint PD (its
   closed loop in Numba), per 1 ms of simulated time;
2. the live engine playing at 1x with the tip PD at 1 ms: CPU of the engine
   thread per simulated second against the same engine under the sliders, the
   achieved real-time factor, and the controller's median call.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from common import (
    REPO,
    Table,
    best_time,
    fmt_time,
    load_average,
    machine_summary,
    ratio,
    thread_cpu,
    versions,
    versions_line,
)

from octarm_app import simulate
from octarm_app.core.control import JointPD
from octarm_app.core.user_controller import UserController, held_torque_function
from octarm_app.io.controller_file import load_controller
from octarm_app.io.presets import load_preset
from octarm_app.live import engine as eng

EXAMPLE = f"{REPO / 'docs' / 'pd_controller.py'}:tip_pd"
T_END = 2.0  # [s]
DT = 1e-3  # [s]
PERIODS = (1e-3, 2e-3, 5e-3, 1e-2)  # [s]
TARGET = (0.75, 0.25)  # [m]
ENGINE_THREAD = "octarm-engine"
DAMPING = np.array([2.0, 2.0, 2.0, 0.02, 0.005, 0.0005])  # the trivial law's gains [N s/m x3, N m^3 s x3]


def trivial(t, q, qd, target):
    return -DAMPING * qd


def simulate_costs(table: Table, quick: bool) -> None:
    for method in ("rk4", "adaptive"):
        table.section(f"1. simulate, default preset, {T_END:g} s at dt = 1 ms, method {method!r}")
        _method_costs(table, method, 2 if quick else 5)


def _method_costs(table: Table, method: str, repeats: int) -> None:
    preset = load_preset("octarm_interactive")
    p, q0, limits = preset.params, preset.q0, preset.torque_limits
    samples = round(T_END / DT)
    tau0 = preset.schedule(0.0)
    open_loop = best_time(lambda: simulate(p, q0, tau=tau0, t_end=T_END, dt=DT, method=method), repeats)
    per_ms = open_loop / samples
    table.add("baseline: open loop (a constant torque), per 1 ms simulated", fmt_time(per_ms))
    pd = JointPD(target=TARGET, tau_limit=limits)
    builtin = best_time(lambda: simulate(p, q0, tau=pd, t_end=T_END, dt=DT, method=method), repeats)
    table.add(
        "built-in joint PD (Numba closed loop), per 1 ms step",
        fmt_time(builtin / samples),
        f"{ratio(builtin / samples, per_ms)} open loop",
    )
    for label, controller in (
        ("trivial law", UserController(trivial, "bench", "trivial")),
        ("tip PD (docs/pd_controller.py)", load_controller(EXAMPLE)),
    ):
        call = best_time(lambda c=controller: c.torque(0.0, q0, np.zeros(6), TARGET), repeats, 1000)
        table.add(f"{label}: one call alone (with its checks)", fmt_time(call))
        for period in PERIODS:
            steps = round(T_END / period)

            def run(c=controller, period=period):
                c.reset()
                tau = held_torque_function(c, lambda t: TARGET, limits)
                simulate(p, q0, tau=tau, t_end=T_END, dt=DT, method=method, control_period=period)

            wall = best_time(run, repeats)
            default = " (the default, = dt)" if period == DT else ""
            table.add(
                f"{label}, period {1e3 * period:g} ms{default}: per control step",
                fmt_time(wall / steps),
                f"{ratio(wall / samples, per_ms)} open loop per ms; RTF {T_END / wall:.0f}x",
            )


def _engine(controller: UserController | None, seconds: float) -> tuple[float, float, list[float]]:
    """(engine thread CPU per simulated s, achieved real-time factor, the controller's last calls [s])."""
    engine = eng.SimEngine(load_preset("octarm_interactive"), controller=controller)
    engine.start()
    try:
        commands = [eng.SetControlMode("python"), eng.SetTarget(*TARGET)] if controller else []
        for command in [*commands, eng.Play()]:
            engine.wait_applied(engine.post(command))
        time.sleep(1.0)  # past the start-up transient
        cpu0, s0 = thread_cpu(ENGINE_THREAD), engine.snapshot()
        time.sleep(seconds)
        cpu1, s1 = thread_cpu(ENGINE_THREAD), engine.snapshot()
        calls = list(engine._state.control.budget.calls)  # the engine's own timing of its calls
        if controller is not None and s1.control_mode != "python":
            raise RuntimeError(f"the controller was switched off: {s1.notice}")
    finally:
        engine.stop()
    return (cpu1 - cpu0) / (s1.t - s0.t), s1.realtime_factor, calls


def live(table: Table, quick: bool) -> None:
    table.section("2. The live engine, default preset, playing at 1x")
    seconds = 3.0 if quick else 8.0
    manual, rtf_manual, _ = _engine(None, seconds)
    table.add(
        "baseline: engine thread CPU per simulated s, sliders", fmt_time(manual), f"RTF {rtf_manual:.2f}x"
    )
    controlled, rtf, calls = _engine(load_controller(EXAMPLE), seconds)
    table.add(
        "engine thread CPU per simulated s, tip PD at 1 ms",
        f"{fmt_time(controlled)} ({ratio(controlled, manual)} of the sliders')",
        "real-time factor 1.00x",
        abs(rtf - 1.0) < 0.02,
    )
    table.add("  per control step (1 ms)", fmt_time(controlled / 1000.0))
    table.add("achieved real-time factor with the controller", f"{rtf:.2f}x")
    if calls:
        table.add(
            "the controller's call in the engine thread, median of its last calls",
            fmt_time(statistics.median(calls)),
            "budget: 50 % of its period (median)",
            statistics.median(calls) < 0.5e-3,
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, a shorter live run")
    parser.add_argument("--no-live", action="store_true", help="skip the live engine")
    args = parser.parse_args()
    table = Table()
    print(f"# A Python controller\n\n{machine_summary()}, load {load_average()}")
    print(f"{versions_line(versions('numpy', 'numba'))}\n")
    simulate_costs(table, args.quick)
    if not args.no_live:
        live(table, args.quick)
    print(table.render())
    return 0


if __name__ == "__main__":
    sys.exit(main())
