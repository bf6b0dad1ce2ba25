#!/usr/bin/env python
"""Benchmark of the controllers: cost per physics step, tracking accuracy, and the live app.

Prints one table, measured in one run; ratios are against baselines measured
in the same run (a forward-dynamics call; the engine without a controller).

    python benchmarks/bench_control.py            # all three sections
    python benchmarks/bench_control.py --quick    # fewer repeats, shorter live runs

Sections (benchmarks/README.md, "Controllers"):
1. cost of one control step (`kernels.control.control_torque`, which computes
   J, J' q', M, V q', G and the law) per law, in a Numba loop, against one
   forward-dynamics evaluation;
2. tracking of a tip circle (radius 5 cm, period 5 s) on the default preset:
   RMS and max tip error after the first period, and set-point settling time to
   1 mm, per law (`simulate`, RK4 at 1 ms);
3. the live engine with tip impedance on: CPU of the engine thread per
   simulated second against the same engine under the sliders, the achieved
   real-time factor, and the time from a target drag (a gizmo pose sent over
   viser's websocket, as a browser sends it) to the tip moving in the scene
   the server sends back.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time

import numpy as np
from common import (
    REPO,
    Table,
    best_time,
    fmt_time,
    machine_summary,
    ratio,
    thread_cpu,
    versions,
    versions_line,
)
from numba import njit

from octarm_app import simulate
from octarm_app.core.control import Circle, ComputedTorque, JointPD, TipImpedance, control_vector, new_state
from octarm_app.io.presets import load_preset
from octarm_app.kernels import layout
from octarm_app.kernels.arm import forward_dynamics_kernel
from octarm_app.kernels.control import control_torque
from octarm_app.kernels.kinematics import tip_bias_acceleration, tip_jacobian
from octarm_app.live import engine as eng

LAWS = (JointPD, ComputedTorque, TipImpedance)
CIRCLE = Circle(center=(0.8, 0.15), radius=0.05, period=5.0)
SET_POINT = (0.75, 0.25)
TARGET_STEP_US = 5.0
TARGET_RMS_MM = 2.0
ENGINE_THREAD = "octarm-engine"


@njit(cache=False, nogil=True)
def _control_loop(n, y0, pvec, cvec, cstate, tau, row):
    """n control steps 1 ms apart on states that drift, so that nothing is constant-folded."""
    y = y0.copy()
    acc = 0.0
    for i in range(n):
        y[3] = y0[3] + 1e-4 * (i % 100)
        control_torque(1e-3 * i, y, pvec, cvec, cstate, tau, row)
        acc += tau[0]
    return acc


@njit(cache=False, nogil=True)
def _dynamics_loop(n, y0, tau, pvec, qdd):
    acc = 0.0
    q = y0[:6].copy()
    for i in range(n):
        q[3] = y0[3] + 1e-4 * (i % 100)
        forward_dynamics_kernel(q, y0[6:], tau, pvec, qdd)
        acc += qdd[0]
    return acc


@njit(cache=False, nogil=True)
def _kinematics_loop(n, y0, J, bias):
    acc = 0.0
    q = y0[:6].copy()
    for i in range(n):
        q[3] = y0[3] + 1e-4 * (i % 100)
        tip_jacobian(q, J)
        tip_bias_acceleration(q, y0[6:], bias)
        acc += J[0, 0] + bias[0]
    return acc


def step_costs(table: Table, quick: bool) -> None:
    table.section("1. Cost of one control step (J, J' q', M, V q', G and the law), Numba")
    preset = load_preset("octarm_interactive")
    pvec = preset.params.to_vector()
    y0 = np.r_[0.29, 0.3, 0.31, 0.5, -0.4, 1.0, 0.01, -0.02, 0.01, 0.3, -0.2, 0.4]
    n = 20_000 if quick else 100_000
    repeats = 3 if quick else 7
    qdd = np.empty(6)
    base = best_time(lambda: _dynamics_loop(n, y0, np.zeros(6), pvec, qdd), repeats) / n
    table.add("baseline: forward dynamics q'' (one evaluation)", fmt_time(base))
    J, bias = np.empty((3, 6)), np.empty(3)
    kin = best_time(lambda: _kinematics_loop(n, y0, J, bias), repeats) / n
    table.add("tip Jacobian J and J' q' alone", fmt_time(kin), f"{ratio(kin, base)} of q''")
    for law in LAWS:
        cvec = control_vector(law(target=SET_POINT, tau_limit=preset.tau_range), preset.params, preset.q0)
        tau, row = np.empty(6), np.empty(layout.N_CONTROL_COLUMNS)

        def run(cvec=cvec, tau=tau, row=row):
            return _control_loop(n, y0, pvec, cvec, new_state(), tau, row)

        cost = best_time(run, repeats) / n
        table.add(
            f"{law.__name__}: one control step",
            f"{fmt_time(cost)} ({ratio(cost, base)} of q''; {100 * cost / 1e-3:.2f} % of a core at 1 kHz)",
            f"<= {TARGET_STEP_US:g} us",
            cost <= TARGET_STEP_US * 1e-6,
        )


def _settling_time(t, error, tolerance=1e-3) -> float:
    outside = np.nonzero(error > tolerance)[0]
    if outside.size == 0:
        return 0.0
    return float(t[outside[-1] + 1]) if outside[-1] + 1 < t.size else float("inf")


def tracking(table: Table) -> None:
    table.section(
        "2. Tracking on the default preset (octarm_interactive, RK4 at 1 ms, torque limits = sliders)"
    )
    preset = load_preset("octarm_interactive")
    for law in LAWS:
        traj = simulate(
            preset.params, preset.q0, tau=law(path=CIRCLE, tau_limit=preset.tau_range), t_end=15.0
        )
        after = traj.t >= CIRCLE.period
        error = np.linalg.norm(traj.tip[after, :2] - CIRCLE.at(traj.t[after]), axis=1)
        rms, worst = float(np.sqrt(np.mean(error**2))), float(error.max())
        target = f"RMS < {TARGET_RMS_MM:g} mm" if law is TipImpedance else ""
        ok = rms < TARGET_RMS_MM * 1e-3 if law is TipImpedance else None
        saturated = float(np.mean(traj.control[:, layout.K_SATURATED]))
        table.add(
            f"{law.__name__}: circle r = 5 cm, T = 5 s, after the first period",
            f"RMS {1e3 * rms:.3f} mm, max {1e3 * worst:.3f} mm (saturated {100 * saturated:.0f} % of steps)",
            target,
            ok,
        )
    for law in LAWS:
        traj = simulate(
            preset.params, preset.q0, tau=law(target=SET_POINT, tau_limit=preset.tau_range), t_end=8.0
        )
        error = np.linalg.norm(traj.tip[:, :2] - np.asarray(SET_POINT), axis=1)
        table.add(
            f"{law.__name__}: set point (0.75, 0.25) m from straight, settling to 1 mm",
            f"{_settling_time(traj.t, error):.2f} s (start {1e3 * error[0]:.0f} mm away)",
        )


def _engine_cpu_per_sim_second(controlled: bool, seconds: float) -> tuple[float, float]:
    engine = eng.SimEngine(load_preset("octarm_interactive"))
    engine.start()
    try:
        commands = [eng.SetControlMode("tip_impedance"), eng.SetTarget(*SET_POINT)] if controlled else []
        for command in [*commands, eng.Play()]:
            engine.wait_applied(engine.post(command))
        time.sleep(1.0)  # past the start-up transient
        cpu0, s0 = thread_cpu(ENGINE_THREAD), engine.snapshot()
        time.sleep(seconds)
        cpu1, s1 = thread_cpu(ENGINE_THREAD), engine.snapshot()
    finally:
        engine.stop()
    return (cpu1 - cpu0) / (s1.t - s0.t), s1.realtime_factor


def _drag_latencies(drags: int) -> list[float]:
    """Seconds from a gizmo pose sent over the websocket to the first backbone frame whose tip moved."""
    sys.path.insert(0, str(REPO / "tests"))
    from viser import _messages as vm
    from viser_ws import ViserClient

    from octarm_app.app import serve

    stop, ready = threading.Event(), {}
    thread = threading.Thread(
        target=serve, kwargs={"port": 0, "stop": stop, "on_ready": lambda url: ready.setdefault("url", url)}
    )
    thread.start()
    try:
        while "url" not in ready:
            time.sleep(0.05)
        latencies = []
        with ViserClient(ready["url"]) as client:
            client.set_value(client.find("mode").uuid, "tip impedance")
            time.sleep(2.0)

            def tip():
                points = client.scene.get("/arm/backbone", {}).get("points")
                return None if points is None else np.asarray(points, dtype=float).reshape(-1, 3)[-1]

            for i in range(drags):
                target = (0.7, 0.25) if i % 2 == 0 else (0.8, 0.05)
                with client.lock:
                    before = tip()
                sent = time.perf_counter()
                client.send_message(
                    vm.TransformControlsUpdateMessage(
                        "/control/target", wxyz=(1.0, 0.0, 0.0, 0.0), position=(target[0], 0.0, target[1])
                    )
                )

                def moved(before=before, target=target):
                    now = tip()
                    if now is None or before is None:
                        return False
                    d0 = np.hypot(before[0] - target[0], before[2] - target[1])
                    d1 = np.hypot(now[0] - target[0], now[2] - target[1])
                    return d0 - d1 > 0.5e-3  # half a millimetre nearer the new target

                if client.wait_for(moved, 5.0):
                    latencies.append(time.perf_counter() - sent)
                time.sleep(2.0)  # let it settle before the next drag
    finally:
        stop.set()
        thread.join(30)
    return latencies


def live(table: Table, quick: bool) -> None:
    table.section("3. The live app with a controller (default preset, 1x)")
    seconds = 3.0 if quick else 8.0
    manual, rtf_manual = _engine_cpu_per_sim_second(False, seconds)
    table.add(
        "baseline: engine thread CPU per simulated s, sliders", fmt_time(manual), f"RTF {rtf_manual:.2f}x"
    )
    controlled, rtf = _engine_cpu_per_sim_second(True, seconds)
    table.add(
        "engine thread CPU per simulated s, tip impedance at 1 kHz",
        f"{fmt_time(controlled)} ({ratio(controlled, manual)} of the sliders')",
        "real-time factor 1.00x",
        abs(rtf - 1.0) < 0.02,
    )
    table.add("achieved real-time factor with the controller", f"{rtf:.2f}x")
    latencies = _drag_latencies(4 if quick else 10)
    if latencies:
        table.add(
            "target drag -> tip moving (0.5 mm) in the scene sent back",
            f"median {1e3 * statistics.median(latencies):.0f} ms, max {1e3 * max(latencies):.0f} ms "
            f"({len(latencies)} drags)",
        )
    else:
        table.add("target drag -> tip moving", "no drag moved the tip", "", False)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, shorter live runs")
    parser.add_argument("--no-live", action="store_true", help="skip section 3 (the live engine and server)")
    args = parser.parse_args()
    table = Table()
    print(machine_summary(), flush=True)
    print(versions_line(versions("numpy", "numba", "viser")), flush=True)
    step_costs(table, args.quick)
    tracking(table)
    if not args.no_live:
        live(table, args.quick)
    print(table.render())
    return 0


if __name__ == "__main__":
    sys.exit(main())
