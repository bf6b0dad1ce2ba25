"""Sweep throughput: runs per second of the paper's 5 s step scenario with mass and tau3 swept.

    python benchmarks/bench_sweep.py [--quick] [--no-dask] [--no-soromox]

The scenario is the `paper_step_extension` preset cut to 5 s (the step's
length: ``[run] t_end = 5.0`` in the sweep file), with ``params.mass`` drawn
in [1, 2] kg and ``inputs.tau3[0].value`` in [0.5e-4, 2e-4] N (random, seed 1);
10,000 runs with the adaptive integrator and 500 with RK4 (dt = 1 ms),
summary rows only (no trajectories), nothing written to disk.

Rows (each a wall time around `octarm_app.sweeps.run_sweep`, after a warm-up,
best of the repeats; runs/s = runs / time):

- the baseline: a Python loop over `simulate` (a new ArmParams and Schedule
  per run, as a user would write it), on a subset of the runs;
- this machine: 1 and 2 workers with the default strategy (threads), and the
  other strategies at 2 workers ("prange": Numba threads; "processes": a
  process pool, started for each sweep, as `octarm-app sweep` would);
- Dask: a `distributed.LocalCluster` of 2 single-threaded worker processes,
  and a separately started ``dask scheduler`` with two ``dask worker --nthreads
  1`` processes (subprocesses); both started and warmed up (each worker has
  loaded the kernels from Numba's cache) before the timing;
- with the ``bench`` extra: SoRoMoX's PlanarPCS (`bench_soromox.py`'s
  mapping), ``jax.vmap`` over a batch of 1024 step amplitudes, Tsit5
  (final state only) and RK4 (dt = 1 ms), after its JIT compile.

Ratios are against the baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from common import (
    Table,
    child_env,
    end_process,
    load_average,
    log,
    machine_summary,
    versions,
    versions_line,
)

from octarm_app import Schedule, Segment, simulate
from octarm_app.io.presets import preset_dir
from octarm_app.sweeps import load_sweep, run_sweep
from octarm_app.sweeps.plan import Plan, run_chunk

N_ADAPTIVE = 10_000
N_RK4 = 500
TARGET_ADAPTIVE = 8_000.0  # runs/s, local, 2 cores
TARGET_RK4 = 50.0
TARGET_SCALING = 1.7  # 1 -> 2 workers
TARGET_DASK = 0.8  # of local throughput

SWEEP = """
base = "{base}"
[run]
t_end = 5.0
method = "{method}"
[sweep]
method = "random"
samples = {samples}
seed = 1
[[sweep.axis]]
key = "params.mass"
range = [1.0, 2.0]
[[sweep.axis]]
key = "inputs.tau3[0].value"
range = [0.5e-4, 2.0e-4]
"""


def make_spec(folder: Path, method: str, samples: int):
    path = folder / f"bench_{method}_{samples}.toml"
    base = preset_dir() / "paper_step_extension.toml"
    path.write_text(textwrap.dedent(SWEEP.format(base=base, method=method, samples=samples)))
    return load_sweep(path)


def timed(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def serial_loop(spec, method: str, n: int) -> float:
    """Runs/s of a Python loop over `simulate` for the first n runs of the spec."""
    base = spec.base

    def loop(values):
        for mass, tau3 in values:
            params = base.params.replace(mass=float(mass))
            tau = Schedule(((), (), (Segment("step", value=float(tau3), end=5.0),), (), (), ()))
            simulate(params, base.q0, base.qd0, tau=tau, t_end=5.0, dt=base.dt, method=method)

    loop(spec.values[:3])  # warm-up
    return n / timed(lambda: loop(spec.values[:n]), 1)


def _warm(plan) -> int:
    """Run on each Dask worker: load the kernels (Numba's cache) with one run."""
    return int(run_chunk(plan, 0, 0, np.array([[1.5, 1e-4]])).counts[0, 2])


@contextlib.contextmanager
def separate_cluster(folder: Path):
    """`dask scheduler` and two `dask worker --nthreads 1` subprocesses; yields the scheduler's address."""
    dask = Path(sys.executable).parent / "dask"
    file = folder / "scheduler.json"
    env = child_env()
    procs = [
        subprocess.Popen(
            [str(dask), "scheduler", "--scheduler-file", str(file), "--port", "0", "--no-dashboard"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not file.exists():
            assert time.monotonic() < deadline, "dask scheduler did not start"
            time.sleep(0.1)
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [str(dask), "worker", "--scheduler-file", str(file), "--nthreads", "1", "--no-dashboard"],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        import json

        yield json.loads(file.read_text())["address"]
    finally:
        for proc in reversed(procs):
            end_process(proc, grace=10.0, terminate_first=True)


def dask_rate(address: str, spec, method: str, repeats: int) -> float:
    import distributed

    with distributed.Client(address) as client:
        client.wait_for_workers(2, timeout=120)
        plan = Plan.build(spec.keys, spec.base, spec.base_raw, method, None)
        client.run(_warm, plan)
        return spec.n_runs / timed(lambda: run_sweep(spec, scheduler=address, method=method), repeats)


def soromox_rows(table: Table) -> None:
    try:
        import bench_soromox as bs
    except ImportError as exc:
        table.add("SoRoMoX vmap batch", f"not measured: {exc}")
        return
    import jax
    import jax.numpy as jnp

    robot = bs.build_robot(exact_nodes=False, n_nodes=bs.DEFAULT_NODES)
    q0 = np.r_[bs.L_REST, bs.K0]
    p0, pd0 = bs.from_ours(q0, np.zeros(6))
    y0 = jnp.asarray(np.r_[p0, pd0])
    amplitudes = np.random.default_rng(1).uniform(0.5e-4, 2e-4, 1024)
    for label, solver, controller in (
        ("Tsit5 adaptive, final state", bs.diffrax.Tsit5(), bs.diffrax.PIDController(rtol=1e-8, atol=1e-10)),
        ("RK4 dt = 1 ms, final state", bs.RK4(), bs.diffrax.ConstantStepSize()),
    ):
        fn = bs._rollout(solver, controller, 5.0)
        for batch in (64, 1024):
            us = jnp.asarray(np.outer(amplitudes[:batch], bs.generalized_input() / bs.F_STEP))
            batched = bs.eqx.filter_jit(jax.vmap(lambda u, fn=fn: fn(robot, y0, u)))
            t0 = time.perf_counter()
            jax.block_until_ready(batched(us))
            first = time.perf_counter() - t0
            best = timed(lambda batched=batched, us=us: jax.block_until_ready(batched(us)), 2)
            table.add(
                f"SoRoMoX PlanarPCS, jax.vmap batch of {batch}, {label}",
                f"{batch / best:,.0f} runs/s (JIT + first batch {first:.1f} s)",
            )
            if batch == 64 and best * 1024 / 64 > 120:
                table.add(f"  batch of 1024, {label}", f"not measured: {best * 16:.0f} s per batch expected")
                break


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repeat, smaller baselines")
    parser.add_argument("--no-dask", action="store_true")
    parser.add_argument("--no-soromox", action="store_true")
    args = parser.parse_args()
    repeats = 1 if args.quick else 2
    load_start = load_average()
    table = Table()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for method, n, n_serial, target in (
            ("adaptive", N_ADAPTIVE, 2_000, TARGET_ADAPTIVE),
            ("rk4", N_RK4, 30 if args.quick else 60, TARGET_RK4),
        ):
            spec = make_spec(folder, method, n)
            table.section(f"{method}: {n:,} runs of the paper's 5 s step, mass and tau3 swept, summary only")
            log(f"{method}: warm-up ...")
            run_sweep(make_spec(folder, method, 64), method=method, workers=2)
            base = serial_loop(spec, method, n_serial)
            table.add(
                f"baseline: a Python loop over simulate ({n_serial:,} of the runs)", f"{base:,.0f} runs/s"
            )
            rates = {}
            for workers in (1, 2):
                rates[workers] = n / timed(lambda w=workers, spec=spec: run_sweep(spec, workers=w), repeats)
                table.add(
                    f"local, {workers} worker{'s' * (workers > 1)} (threads, the default)",
                    f"{rates[workers]:,.0f} runs/s ({rates[workers] / base:.1f}x the baseline)",
                    f">= {target:,.0f} runs/s" if workers == 2 else "",
                    rates[workers] >= target if workers == 2 else None,
                )
            scaling = rates[2] / rates[1]
            table.add(
                "scaling 1 -> 2 workers",
                f"{scaling:.2f}x",
                f">= {TARGET_SCALING}x",
                scaling >= TARGET_SCALING,
            )
            for strategy in ("prange", "processes"):
                rate = n / timed(
                    lambda s=strategy, spec=spec: run_sweep(spec, workers=2, strategy=s), repeats
                )
                table.add(
                    f"local, 2 workers, strategy {strategy!r}",
                    f"{rate:,.0f} runs/s ({rate / rates[2]:.2f}x threads)",
                )
            if not args.no_dask:
                import distributed

                log(f"{method}: Dask LocalCluster ...")
                with distributed.LocalCluster(
                    n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
                ) as cluster:
                    rate = dask_rate(cluster.scheduler_address, spec, method, repeats)
                share = rate / rates[2]
                table.add(
                    "Dask LocalCluster, 2 single-threaded worker processes",
                    f"{rate:,.0f} runs/s ({share:.0%} of local)",
                    ">= 80% of local" if method == "adaptive" else "",
                    share >= TARGET_DASK if method == "adaptive" else None,
                )
                log(f"{method}: dask scheduler + 2 dask worker processes ...")
                with separate_cluster(folder) as address:
                    rate = dask_rate(address, spec, method, repeats)
                share = rate / rates[2]
                table.add(
                    "`dask scheduler` + 2 `dask worker --nthreads 1` (subprocesses)",
                    f"{rate:,.0f} runs/s ({share:.0%} of local)",
                    ">= 80% of local" if method == "adaptive" else "",
                    share >= TARGET_DASK if method == "adaptive" else None,
                )
    if not args.no_soromox:
        table.section("SoRoMoX, the same arm and step (its default quadrature), batched")
        soromox_rows(table)
    print(
        f"Machine: {machine_summary()}; load average {load_start} at the start, {load_average()} at the end"
    )
    mods = ["numpy", "numba", "pyarrow"] + ([] if args.no_dask else ["distributed"])
    print(
        f"Versions: {versions_line(versions(*mods))}; {time.strftime('%Y-%m-%d')}; "
        f"os.cpu_count() = {os.cpu_count()}"
    )
    print()
    print(table.render())


if __name__ == "__main__":
    main()
