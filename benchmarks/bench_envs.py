"""Learning environments (docs/envs.md): steps per second of one environment and of N at once.

    python benchmarks/bench_envs.py [--quick]

``octarm/Reach-v0`` on its default preset (`octarm_interactive`), 10 ms
control period, RK4 substeps of 1 ms (40 right-hand sides a step), random
actions in [-1, 1] drawn beforehand, episodes of 500 steps (resets included).

Rows (each the best of the repeats, after a warm-up):

- one environment from `gymnasium.make` (with the wrappers it adds) and
  unwrapped: steps/s and simulated seconds per wall second; the same with
  2 ms substeps (20 right-hand sides, the faster option);
- the native vector environment (`make_vec(..., "vector_entry_point")`, one
  Numba call per step over all cores) at N = 1, 16, 256, 1024: environment
  steps per second (N per vector step), against a Python loop over N single
  environments and Gymnasium's `SyncVectorEnv` of the same environment,
  measured in the same run; and at N = 256 on one Numba thread (scaling).

Ratios are against the loop measured in the same run. Each rate is also given
per CPU second of this process (`time.process_time`, all its threads): on a
machine shared with other work the wall rate falls and that one much less.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium
import numba
import numpy as np
from common import Table, load_average, log, machine_summary, versions, versions_line

import octarm_app.envs  # noqa: F401  (registers octarm/Reach-v0)

ENV_ID = "octarm/Reach-v0"
TARGET_SINGLE = 10_000  # steps/s, one environment at the 10 ms period
TARGET_VECTOR = 200_000  # environment steps/s at N = 256 on 2 cores
SIZES = (1, 16, 256, 1024)


def actions_for(shape: tuple[int, ...], steps: int) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, (steps, *shape)).astype(np.float32)


class Clock:
    """Wall and process CPU time of a block [s]: the CPU time shows what other processes took."""

    def __enter__(self) -> Clock:
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall = time.perf_counter() - self.wall
        self.cpu = time.process_time() - self.cpu


def best_rates(run, count: int, repeats: int) -> tuple[float, float]:
    """(count per wall second, count per CPU second of this process) of run(), best of ``repeats``."""
    wall = cpu = 0.0
    for _ in range(repeats):
        with Clock() as clock:
            run()
        wall, cpu = max(wall, count / clock.wall), max(cpu, count / max(clock.cpu, 1e-9))
    return wall, cpu


def single_rate(env, steps: int, repeats: int) -> tuple[float, float]:
    """Steps per second of one environment, resetting when an episode ends."""
    actions = actions_for((6,), steps)
    env.reset(seed=0)

    def run():
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return best_rates(run, steps, repeats)


def loop_rate(envs: list, steps: int, repeats: int) -> tuple[float, float]:
    """Environment steps per second of a Python loop over single environments."""
    actions = actions_for((len(envs), 6), steps)
    for i, env in enumerate(envs):
        env.reset(seed=i)

    def run():
        for a in actions:
            for env, ai in zip(envs, a):
                _, _, terminated, truncated, _ = env.step(ai)
                if terminated or truncated:
                    env.reset()

    return best_rates(run, steps * len(envs), repeats)


def vector_rate(envs, steps: int, repeats: int) -> tuple[float, float]:
    """Environment steps per second of a vector environment (it autoresets)."""
    actions = actions_for((envs.num_envs, 6), steps)
    envs.reset(seed=0)
    envs.step(actions[0])

    def run():
        for a in actions:
            envs.step(a)

    return best_rates(run, steps * envs.num_envs, repeats)


def steps_for(n: int, quick: bool, work: float) -> int:
    """Vector steps to time at N = n: about ``work`` environment steps in all, at least 3."""
    return max(3, int((work / 4 if quick else work) // n))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repeat, fewer steps")
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    load_start = load_average()
    table = Table()
    log("warm-up (Numba's cache or a compile) ...")
    gymnasium.make(ENV_ID).reset(seed=0)
    gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point").reset(seed=0)

    table.section("one environment, 10 ms control period")
    n_single = 500 if args.quick else 3000
    for label, options in (("RK4 substep 1 ms (the default)", {}), ("RK4 substep 2 ms", {"substep": 2e-3})):
        wrapped, wrapped_cpu = single_rate(gymnasium.make(ENV_ID, **options), n_single, repeats)
        bare, bare_cpu = single_rate(gymnasium.make(ENV_ID, **options).unwrapped, n_single, repeats)
        default = not options
        table.add(
            f"{label}: gymnasium.make / unwrapped",
            f"{wrapped:,.0f} / {bare:,.0f} steps/s = {wrapped * 0.01:,.0f} / {bare * 0.01:,.0f} simulated s"
            f" per wall s ({wrapped_cpu:,.0f} / {bare_cpu:,.0f} per CPU s)",
            f">= {TARGET_SINGLE:,} steps/s" if default else "",
            wrapped >= TARGET_SINGLE if default else None,
        )

    table.section(f"N environments, {numba.get_num_threads()} Numba threads: environment steps/s")
    for n in SIZES:
        native = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
        rate, rate_cpu = vector_rate(native, steps_for(n, args.quick, 60_000), repeats)
        singles = [gymnasium.make(ENV_ID) for _ in range(n)]
        loop, loop_cpu = loop_rate(singles, steps_for(n, args.quick, 6_000), 1)
        sync = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync")
        sync_rate, _ = vector_rate(sync, steps_for(n, args.quick, 6_000), 1)
        table.add(
            f"N = {n}: native vector / Python loop / SyncVectorEnv",
            f"{rate:,.0f} ({rate / loop:.1f}x) / {loop:,.0f} / {sync_rate:,.0f} ({sync_rate / loop:.2f}x);"
            f" per CPU s: {rate_cpu:,.0f} / {loop_cpu:,.0f}",
            f">= {TARGET_VECTOR:,}" if n == 256 else "",
            rate >= TARGET_VECTOR if n == 256 else None,
        )
        if n == 256:
            threads = numba.get_num_threads()
            numba.set_num_threads(1)
            one, _ = vector_rate(native, steps_for(n, args.quick, 30_000), repeats)
            numba.set_num_threads(threads)
            table.add(f"N = 256 on 1 Numba thread (scaling 1 -> {threads}: {rate / one:.2f}x)", f"{one:,.0f}")
    print(
        f"Machine: {machine_summary()}; load average {load_start} at the start, {load_average()} at the end"
    )
    print(
        f"Versions: {versions_line(versions('numpy', 'numba', 'gymnasium'))}; {time.strftime('%Y-%m-%d')}; "
        f"os.cpu_count() = {os.cpu_count()}"
    )
    print()
    print(table.render())


if __name__ == "__main__":
    main()
