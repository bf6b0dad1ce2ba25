"""Fitting to a recorded run (`octarm_app.fitting`): cost, and recovery in standard errors.

    python benchmarks/bench_fit.py [--quick]

The record: `ARM` (the app's default arm, springs and damping, a step on every
input channel at a different time), 10 s sampled at 200 Hz (2001 samples),
simulated with its schedule, white noise of 0.5 mm on the lengths and
0.01 1/m on the curvatures added (seeded); the CSV carries the inputs as
tau1..tau6 columns, which the fit holds between samples.

Rows:

- a fit of 6 parameters (`KEYS`) from 30 % off: wall time, evaluations,
  Jacobians, simulations, the time in the batch kernel against the rest, and
  the wall time in single simulations of the record (the baseline, measured
  in the same run);
- one Jacobian (6 runs in one batch) on 1 Numba thread and on all: the
  parallel speed-up;
- recovery: for several parameter sets and noise levels, each recovered
  parameter's error in its standard errors (the largest |error| per fit);
- single shooting on a lightly damped arm (damping / 10): whether the fit
  from 30 % off still recovers the parameters, over 10 s and 30 s records.
"""

from __future__ import annotations

import argparse
import tempfile
import textwrap
import time
from pathlib import Path

import numba
import numpy as np
from common import Table, load_average, log, machine_summary, versions, versions_line

from octarm_app import load_preset, simulate_preset
from octarm_app.fitting import fit
from octarm_app.fitting.model import RecordModel
from octarm_app.fitting.record import held_schedule, read_record
from octarm_app.fitting.unknowns import base_document, resolve_unknowns

KEYS = [
    "params.stiffness[0]",
    "params.stiffness[3]",
    "params.stiffness[5]",
    "params.damping[0]",
    "params.damping[3]",
    "params.mass",
]
NOISE = (5e-4, 0.01)  # [m], [1/m]
TARGET_WALL = 20.0  # [s] the 6-parameter fit on this machine
ARM = """
description = "benchmark arm: the app's default arm, a step on every channel"

[params]
mass = {mass}
radius = 0.03
stiffness = {stiffness}
rest_pose = [0.3, 0.3, 0.3, 0.0, 0.0, 0.0]
damping = {damping}

[initial]
q0 = [0.3, 0.3, 0.3, 0.0, 0.0, 0.0]

[run]
t_end = {t_end}
dt = 0.005
method = "adaptive"

[inputs]
tau1 = [{{kind = "step", value = 3.0, start = 0.5, end = 3.0}}]
tau2 = [{{kind = "step", value = -2.0, start = 1.0, end = 5.0}}]
tau3 = [{{kind = "step", value = 2.0, start = 0.2, end = 6.0}}]
tau4 = [{{kind = "step", value = 0.3, start = 2.0, end = 7.0}}]
tau5 = [{{kind = "step", value = 0.2, start = 3.0, end = 8.0}}]
tau6 = [{{kind = "step", value = 0.06, start = 4.0, end = 9.0}}]
"""
DEFAULT = {
    "mass": 1.5,
    "stiffness": [100.0, 100.0, 100.0, 1.0, 0.4, 0.1],
    "damping": [17.3, 13.1, 6.5, 0.233, 0.0687, 0.00726],
}


def make_record(folder: Path, name: str, arm: dict, seed: int, noise=NOISE, t_end: float = 10.0):
    """(base preset path, CSV path, the true values of KEYS) of one synthetic record."""
    base = folder / f"{name}.toml"
    base.write_text(textwrap.dedent(ARM.format(t_end=t_end, **arm)))
    preset = load_preset(base)
    truth = simulate_preset(preset)
    rng = np.random.default_rng(seed)
    q = truth.q + rng.normal(0.0, 1.0, truth.q.shape) * np.repeat(noise, 3)
    data = folder / f"{name}_{seed}.csv"
    header = "t,d1,d2,d3,k1,k2,k3,tau1,tau2,tau3,tau4,tau5,tau6"
    np.savetxt(
        data, np.column_stack([truth.t, q, truth.tau]), delimiter=",", header=header, comments="", fmt="%.17g"
    )
    true = []
    for key in KEYS:
        field, _, index = key.removeprefix("params.").partition("[")
        value = getattr(preset.params, field)
        true.append(float(value[int(index[:-1])] if index else value))
    return base, data, np.array(true)


def start_values(true: np.ndarray) -> dict[str, float]:
    return {k: v * (1.3 if i % 2 == 0 else 0.7) for i, (k, v) in enumerate(zip(KEYS, true))}


def one_simulation_seconds(base: Path, data: Path, repeats: int) -> tuple[float, RecordModel]:
    preset, raw = base_document(base)
    record = read_record(data, preset.params)
    schedule = held_schedule(record.t, record.tau)
    model = RecordModel(
        resolve_unknowns(KEYS, preset, raw), record.t, record.q, np.repeat(NOISE, 3),
        np.concatenate([preset.q0, preset.qd0]), preset.params.to_vector(), np.array(schedule.table),
        schedule.breakpoints(record.t[-1]), True, preset.params,
    )  # fmt: skip
    values = np.array([u.start for u in model.unknowns])
    model.run_one(values)  # compile or load
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.run_one(values)
        best = min(best, time.perf_counter() - t0)
    return best, model


def jacobian_seconds(model: RecordModel, threads: int, repeats: int) -> float:
    values = np.array([u.start for u in model.unknowns]) * 1.01  # not the cached run: p + 1 runs
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            model.jacobian(values)
            best = min(best, time.perf_counter() - t0)
    finally:
        numba.set_num_threads(previous)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer recovery cases")
    args = parser.parse_args()
    load_start = load_average()
    table = Table()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        base, data, true = make_record(folder, "default", DEFAULT, seed=0)
        log("warm-up (compile or load the batch kernel) ...")
        single, model = one_simulation_seconds(base, data, repeats=3)
        table.section("6 parameters, 10 s record at 200 Hz (2001 samples), 30 % off at the start")
        result = fit(data, base, KEYS, start=start_values(true))
        z = (result.values - true) / result.standard_errors
        ok = result.wall_seconds < TARGET_WALL
        table.add("wall time of the fit", f"{result.wall_seconds:.2f} s", f"< {TARGET_WALL:.0f} s", ok)
        table.add(
            "evaluations / Jacobians / simulations",
            f"{result.evaluations} / {result.jacobians} / {result.simulations}",
        )
        rest = result.wall_seconds - result.kernel_seconds
        table.add(
            "time in the batch kernel / the rest (least squares, residuals, statistics, file)",
            f"{result.kernel_seconds:.2f} s ({result.kernel_seconds / result.wall_seconds:.0%}) "
            f"/ {rest:.2f} s",
        )
        table.add(
            "one simulation of the record (baseline) / the fit in simulations' time",
            f"{single * 1e3:.0f} ms / {result.wall_seconds / single:.0f}x one simulation "
            f"({result.simulations} run)",
        )
        table.add(
            "largest |error| in standard errors",
            f"{np.max(np.abs(z)):.2f}",
            "< 3",
            bool(np.all(np.abs(z) < 3)),
        )
        serial = jacobian_seconds(model, 1, 3)
        parallel = jacobian_seconds(model, numba.config.NUMBA_NUM_THREADS, 3)
        table.add(
            f"one Jacobian (7 runs): 1 thread / {numba.config.NUMBA_NUM_THREADS} threads",
            f"{serial:.2f} s / {parallel:.2f} s ({serial / parallel:.2f}x)",
        )
        table.section("recovery: error of each parameter in standard errors (6 parameters, 30 % off)")
        halved = [d / 2 for d in DEFAULT["damping"]]
        cases = [
            ("default arm", DEFAULT),
            ("stiffer (K x 2)", {**DEFAULT, "stiffness": [2 * k for k in DEFAULT["stiffness"]]}),
            ("heavier, less damped (m x 1.5, D / 2)", {**DEFAULT, "mass": 2.25, "damping": halved}),
        ]
        levels = [(0.5, "half"), (1.0, "nominal"), (2.0, "twice")]
        if args.quick:
            cases, levels = cases[:2], levels[1:2]
        for c, (name, arm) in enumerate(cases):
            for n, (factor, label) in enumerate(levels):
                noise = (NOISE[0] * factor, NOISE[1] * factor)
                log(f"recovery: {name}, noise {label} ...")
                b, d, t = make_record(folder, name.split()[0], arm, seed=11 + 10 * c + n, noise=noise)
                r = fit(d, b, KEYS, start=start_values(t))
                z = (r.values - t) / r.standard_errors
                shown = ", ".join(f"{x:+.2f}" for x in z)
                table.add(
                    f"{name}, noise {label} ({noise[0] * 1e3:.2g} mm, {noise[1]:.2g} 1/m)",
                    f"[{shown}]; max {np.max(np.abs(z)):.2f}; {r.evaluations} evaluations",
                    "each < 3",
                    bool(np.all(np.abs(z) < 3)),
                )
        table.section("single shooting on a lightly damped arm (D / 10), 30 % off")
        light = {**DEFAULT, "damping": [d / 10 for d in DEFAULT["damping"]]}
        for t_end in (10.0, 30.0):
            log(f"lightly damped, {t_end:.0f} s ...")
            b, d, t = make_record(folder, f"light{t_end:.0f}", light, seed=12, t_end=t_end)
            r = fit(d, b, KEYS, start=start_values(t), max_evaluations=200)
            z = (r.values - t) / r.standard_errors
            table.add(
                f"{t_end:.0f} s record: converged / largest |error| in standard errors",
                f"{r.converged} / {np.max(np.abs(z)):.3g}; {r.evaluations} evaluations, "
                f"{r.wall_seconds:.1f} s",
            )
    print(
        f"Machine: {machine_summary()}; load average {load_start} at the start, {load_average()} at the end"
    )
    print(f"Versions: {versions_line(versions('numpy', 'numba', 'scipy'))}; {time.strftime('%Y-%m-%d')}")
    print()
    print(table.render())


if __name__ == "__main__":
    main()
