#!/usr/bin/env python
"""Performance benchmark of the dynamics core (its performance targets).

Prints one table, measured in one run; every ratio is against a baseline
measured in the same run. Times are the minimum over several repeats after a
warm-up (time.perf_counter), which resists a noisy shared machine.

    python benchmarks/bench_dynamics.py            # main venv: SoRoMoX section skipped
    /opt/bench-venv/bin/python benchmarks/bench_dynamics.py   # with the `bench` extra

Options: --quick (fewer repeats), --cpu N (pin the process to core N),
--no-soromox, --no-compile (skip the cold/warm import subprocesses).
See benchmarks/README.md for what each row measures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import (
    ADAPTIVE_RTOL,
    DT,
    Q0,
    REF_ATOL,
    REF_RTOL,
    SCENARIO_PARAMS,
    T_END,
    TARGET_ADAPTIVE_RTF,
    TARGET_FD_US,
    TARGET_NUMPY_SPEEDUP,
    TARGET_RK4_S,
    TAU_STEP,
    Table,
    best_time,
    child_env,
    fmt_time,
    interleaved_best,
    load_average,
    log,
    machine_summary,
    versions,
    versions_line,
)
from numba import njit
from numpy_baseline import NumpyArm

from octarm_app import ArmParams, Schedule, forward_dynamics, simulate
from octarm_app.kernels import arm as karm
from octarm_app.kernels import integrators as kint

# ---------------------------------------------------------------- reporting


def machine_header(extra: dict[str, str], load_at_start: str) -> str:
    found = {**versions("numpy", "numba", "scipy", "octarm_app"), **extra}
    lines = [
        "## octarm_app dynamics benchmark",
        "",
        f"- Machine: {machine_summary('usable by this process')}",
        f"- Versions: {versions_line(found)}",
        f"- Load average (1/5/15 min) at start: {load_at_start}; at end: {load_average()}",
        f"- Date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
    ]
    return "\n".join(lines)


def max_state_error(traj, ref) -> float:
    return float(max(np.abs(traj.q - ref.q).max(), np.abs(traj.qd - ref.qd).max()))


# ---------------------------------------------------------------- compiled loops


@njit(nogil=True)
def _fd_loop(Q, QD, tau, pvec, n_rep, qdd, M, bias, G, rhs):
    """n_rep sweeps of forward_dynamics_into over the states (Q, QD); returns a checksum."""
    acc = 0.0
    for _ in range(n_rep):
        for j in range(Q.shape[0]):
            karm.forward_dynamics_into(Q[j], QD[j], tau, pvec, qdd, M, bias, G, rhs)
            acc += qdd[0] + qdd[5]
    return acc


@njit(nogil=True)
def _terms_loop(Q, QD, pvec, n_rep, M, bias, G):
    """The same sweeps over arm_terms alone (M, h, G; no force assembly, no solve)."""
    acc = 0.0
    for _ in range(n_rep):
        for j in range(Q.shape[0]):
            karm.arm_terms(Q[j], QD[j], pvec, M, bias, G)
            acc += M[0, 0] + bias[5]
    return acc


def random_states(n: int, seed: int = 1):
    """States like the app's: d in [0.15, 0.45] m, |theta_i| <= 2 rad, moderate rates."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.15, 0.45, (n, 3))
    theta = rng.uniform(-2.0, 2.0, (n, 3))
    Q = np.ascontiguousarray(np.hstack([d, theta / d]))
    QD = np.ascontiguousarray(rng.normal(0.0, 0.2, (n, 6)))
    return Q, QD


# ---------------------------------------------------------------- sections


def bench_forward_dynamics(table: Table, repeats: int) -> dict:
    table.section("Forward dynamics q'' = M^-1 (tau - h) (M, h, Cholesky solve), per evaluation")
    params = SCENARIO_PARAMS
    pvec = params.to_vector()
    n_states = 1000
    Q, QD = random_states(n_states)
    tau = np.array([0.0, 0.0, 1e-4, 0.0, 0.0, 1e-6])
    qdd = np.empty(6)
    M = np.empty((6, 6))
    bias = np.empty(6)  # the bias forces h(q, q')
    G = np.empty(6)
    rhs = np.empty(6)
    _fd_loop(Q, QD, tau, pvec, 1, qdd, M, bias, G, rhs)  # compile
    _terms_loop(Q, QD, pvec, 1, M, bias, G)
    n_rep = 20

    def loop():
        _fd_loop(Q, QD, tau, pvec, n_rep, qdd, M, bias, G, rhs)

    best = interleaved_best(
        {"loop": loop, "terms": lambda: _terms_loop(Q, QD, pvec, n_rep, M, bias, G)}, repeats
    )
    t_loop = best["loop"] / (n_rep * n_states)
    t_terms = best["terms"] / (n_rep * n_states)
    table.add(
        "compiled loop: `forward_dynamics_into` in an @njit loop over 1000 states",
        fmt_time(t_loop),
        f"<= {TARGET_FD_US} us",
        t_loop * 1e6 <= TARGET_FD_US,
    )
    table.add(
        "  of which `arm_terms` (M, h, G by quadrature)",
        f"{fmt_time(t_terms)} ({100 * t_terms / t_loop:.0f}%)",
    )
    q0, qd0 = Q[0].copy(), QD[0].copy()
    t_wrap = best_time(lambda: forward_dynamics(q0, qd0, tau, params), repeats, number=2000)
    table.add(
        "Python wrapper `octarm_app.forward_dynamics` (checks + kernel)",
        f"{fmt_time(t_wrap)} ({t_wrap / t_loop:.1f}x the compiled loop)",
    )
    return {"t_loop": t_loop, "t_wrap": t_wrap, "Q": Q, "QD": QD, "tau": tau, "loop": loop,
            "loop_evals": n_rep * n_states}  # fmt: skip


def bench_numpy_baseline(table: Table, repeats: int, fd: dict) -> None:
    table.section("Vectorised NumPy baseline of the same right-hand side (benchmarks/numpy_baseline.py)")
    Q, QD, tau = fd["Q"], fd["QD"], fd["tau"]
    worst = 0.0
    checks = [
        SCENARIO_PARAMS,
        ArmParams(mass=1.0, radius=0.03, mass_distribution="per_section"),
        ArmParams(
            mass=2.0,
            radius=0.05,
            gravity=(1.0, -9.81),
            stiffness=(1.0, 2.0, 3.0, 0.1, 0.2, 0.3),
            damping=(0.1, 0.2, 0.3, 0.01, 0.02, 0.03),
        ),
    ]
    for params in checks:
        base = NumpyArm(params)
        for j in range(0, 200, 10):
            ours = forward_dynamics(Q[j], QD[j], tau, params)
            theirs = base.forward_dynamics(Q[j], QD[j], tau)
            worst = max(worst, float(np.abs(ours - theirs).max() / np.abs(ours).max()))
    assert worst < 1e-8, f"NumPy baseline disagrees with forward_dynamics: {worst:.3g} relative"
    table.add(
        "agreement with `forward_dynamics` (max rel. |dq''|, 60 states, 3 parameter sets)",
        f"{worst:.1e}",
        "<= 1e-8 (asserted)",
        True,
    )
    base = NumpyArm(SCENARIO_PARAMS)
    states = [(Q[j], QD[j]) for j in range(50)]

    def sweep():
        for q, qd in states:
            base.forward_dynamics(q, qd, tau)

    sweep()
    # Interleaved with the compiled loop, so that both see the same machine load.
    best = interleaved_best({"numpy": sweep, "numba": fd["loop"]}, repeats, per_round={"numpy": 3})
    t_np = best["numpy"] / len(states)
    t_nb = best["numba"] / fd["loop_evals"]
    ratio = t_np / t_nb
    table.add("NumPy baseline, per evaluation", fmt_time(t_np))
    table.add(
        "speed-up of the compiled loop over NumPy (measured interleaved)",
        f"{ratio:.0f}x ({fmt_time(t_np)} / {fmt_time(t_nb)})",
        f">= {TARGET_NUMPY_SPEEDUP:.0f}x",
        ratio >= TARGET_NUMPY_SPEEDUP,
    )
    table.add("speed-up of the Python wrapper over NumPy", f"{t_np / fd['t_wrap']:.0f}x")


def bench_integrators(table: Table, repeats: int) -> dict:
    table.section(
        "The paper's 5 s step-extension scenario (m = 1 kg, r = 0.03 m, q0 = [0.3 0.3 0.3 1 1 1], "
        "tau3 = 1e-4 N)"
    )
    params = SCENARIO_PARAMS
    pvec = params.to_vector()
    y0 = np.concatenate([Q0, np.zeros(6)])
    t_grid = np.arange(round(T_END / DT) + 1) * DT
    table_tau = Schedule.constant(TAU_STEP).table
    out_y = np.zeros((t_grid.size, 12))
    out_tau = np.zeros((t_grid.size, 6))
    n_steps = t_grid.size - 1
    written, status = kint.rk4_integrate(y0, t_grid, pvec, table_tau, out_y, out_tau)
    assert status == 0 and written == t_grid.size
    t_raw = best_time(lambda: kint.rk4_integrate(y0, t_grid, pvec, table_tau, out_y, out_tau), repeats)
    table.add(
        "RK4 steps per second (`rk4_integrate`, 4 evaluations per step)",
        f"{n_steps / t_raw:,.0f} steps/s ({fmt_time(t_raw / (4 * n_steps))} per evaluation)",
    )

    def run(method, **kw):
        return simulate(params, Q0, tau=TAU_STEP, t_end=T_END, dt=DT, method=method, **kw)

    traj_rk4 = run("rk4")
    t_rk4 = best_time(lambda: run("rk4"), repeats)
    table.add(
        "`simulate(method='rk4', dt=1e-3)` wall time after compilation",
        f"{fmt_time(t_rk4)} ({T_END / t_rk4:,.0f}x real time)",
        f"< {TARGET_RK4_S * 1e3:.0f} ms (100x)",
        t_rk4 < TARGET_RK4_S,
    )
    traj_ad = run("adaptive", rtol=ADAPTIVE_RTOL)
    t_ad = best_time(lambda: run("adaptive", rtol=ADAPTIVE_RTOL), 5 * repeats)  # < 1 ms: repeat more
    rtf = T_END / t_ad
    # The same run through the kernel alone (what `simulate` adds is input checks, the
    # schedule table, output arrays and the Trajectory).
    breaks = Schedule.constant(TAU_STEP).breakpoints(T_END)
    stats = np.zeros(3, dtype=np.int64)

    def dp54(grid):
        h_init, h_min, max_steps = (
            kint.first_step(0.0, T_END),
            kint.min_step(T_END),
            10_000_000,
        )  # as `simulate`
        return kint.dp54_integrate(
            y0, grid, breaks, pvec, table_tau, ADAPTIVE_RTOL, 1e-10, h_init, h_min, max_steps,
            out_y, out_tau, stats,
        )  # fmt: skip

    t_dp54 = best_time(lambda: dp54(t_grid), 5 * repeats)
    t_dp54_end = best_time(lambda: dp54(t_grid[[0, -1]]), 5 * repeats)
    log("  scipy DOP853 reference ...")
    t0 = time.perf_counter()
    ref = run("scipy", rtol=REF_RTOL, atol=REF_ATOL)
    t_ref = time.perf_counter() - t0
    err_ad = max_state_error(traj_ad, ref)
    err_rk4 = max_state_error(traj_rk4, ref)
    info = traj_ad.info
    table.add(
        f"`simulate(method='adaptive', rtol={ADAPTIVE_RTOL:g})` wall time (DP5(4), 5001 dense outputs)",
        f"{fmt_time(t_ad)} ({rtf:,.0f}x real time; {info['steps']} steps, "
        f"{info['rejected_steps']} rejected, {info['rhs_evaluations']} evaluations)",
        f">= {TARGET_ADAPTIVE_RTF:,.0f}x",
        rtf >= TARGET_ADAPTIVE_RTF,
    )
    table.add(
        "  of which the `dp54_integrate` kernel (5001 outputs / final state only)",
        f"{fmt_time(t_dp54)} / {fmt_time(t_dp54_end)}",
    )
    table.add(
        f"  max state error of 'adaptive' vs SciPy DOP853 (rtol {REF_RTOL:g}, atol {REF_ATOL:g})",
        f"{err_ad:.1e}",
    )
    table.add("  max state error of 'rk4' (dt = 1e-3) vs the same reference", f"{err_rk4:.1e}")
    table.add(
        "  the SciPy DOP853 reference run itself (one run, Python callback per evaluation)",
        f"{fmt_time(t_ref)} ({t_ref / t_ad:,.0f}x the 'adaptive' run; {ref.info['rhs_evaluations']} "
        "evaluations)",
    )
    return {"ref": ref}


_COMPILE_SNIPPET = """
import json, time
t0 = time.perf_counter()
import octarm_app
t1 = time.perf_counter()
octarm_app.simulate(octarm_app.ArmParams(mass=1.0, radius=0.03), [0.3, 0.3, 0.3, 1.0, 1.0, 1.0],
                    tau=[0, 0, 1e-4, 0, 0, 0], t_end=0.01, dt=1e-3, method="rk4")
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first_run": t2 - t1}))
"""


def bench_compile(table: Table) -> None:
    table.section(
        "First use in a fresh process: `import octarm_app; simulate(...)` of a 10-step RK4 run "
        "(NUMBA_CACHE_DIR = a new temp dir)"
    )

    def fresh(cache_dir: str) -> dict:
        env = child_env(NUMBA_CACHE_DIR=cache_dir)
        t0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", _COMPILE_SNIPPET], env=env, capture_output=True, text=True, check=True
        )
        result = json.loads(out.stdout.strip().splitlines()[-1])
        result["process"] = time.perf_counter() - t0
        return result

    with tempfile.TemporaryDirectory(prefix="octarm-numba-cache-") as cache_dir:
        cold = fresh(cache_dir)
        n_files = sum(1 for _ in Path(cache_dir).rglob("*.nbc"))
        warm = min((fresh(cache_dir) for _ in range(2)), key=lambda r: r["import"] + r["first_run"])
    for name, r in (("cold (empty cache: compiles)", cold), ("warm (same cache dir: loads)", warm)):
        table.add(
            f"{name}: import + first run",
            f"{fmt_time(r['import'] + r['first_run'])} (import {fmt_time(r['import'])}, "
            f"first run {fmt_time(r['first_run'])}; whole process {fmt_time(r['process'])})",
        )
    table.add(
        "  cache effect on import + first run",
        f"{(cold['import'] + cold['first_run']) / (warm['import'] + warm['first_run']):.0f}x faster warm "
        f"({n_files} cached kernels)",
    )


# ---------------------------------------------------------------- main


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    parser.add_argument("--cpu", type=int, default=None, help="pin this process to one core")
    parser.add_argument("--no-soromox", action="store_true", help="skip the SoRoMoX comparison")
    parser.add_argument("--no-compile", action="store_true", help="skip the cold/warm import runs")
    args = parser.parse_args(argv)
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    repeats = 3 if args.quick else 7
    t_start = time.perf_counter()

    soromox_mod = None
    extra_versions: dict[str, str] = {}
    if not args.no_soromox:
        try:
            import bench_soromox

            extra_versions = bench_soromox.versions()
            soromox_mod = bench_soromox
        except ImportError as exc:
            skip_reason = (
                f"SoRoMoX section skipped: {exc}; install the `bench` extra in a separate venv "
                "(benchmarks/README.md)"
            )
        else:
            skip_reason = ""
    else:
        skip_reason = "SoRoMoX section skipped (--no-soromox)"

    load_at_start = load_average()
    table = Table()
    fd = bench_forward_dynamics(table, repeats)
    bench_numpy_baseline(table, repeats, fd)
    bench_integrators(table, repeats)
    if not args.no_compile:
        bench_compile(table)
    if soromox_mod is not None:
        soromox_mod.run(table, repeats=max(3, repeats // 2 + 1))
    else:
        table.section(skip_reason)

    print()
    print(machine_header(extra_versions, load_at_start))
    print(
        f"- Total benchmark time: {time.perf_counter() - t_start:.0f} s"
        + (f"; pinned to core {args.cpu}" if args.cpu is not None else "")
    )
    print()
    print(table.render())
    return 0


if __name__ == "__main__":
    sys.exit(main())
