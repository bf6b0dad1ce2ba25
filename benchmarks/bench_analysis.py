#!/usr/bin/env python
"""Benchmark of the analysis tools: the cost of one call, against one `forward_dynamics` call.

Prints one table, measured in one run, interleaved (each round calls every
function once, so a change of load hits all alike); each value is the minimum
over the rounds. The baseline is the public `octarm_app.forward_dynamics`
(input checks, one M, h, G and a Cholesky solve); the tools are timed through
their public functions too, at the default preset's equilibrium.

    python benchmarks/bench_analysis.py            # 300 rounds
    python benchmarks/bench_analysis.py --quick    # 50 rounds

Rows (docs/analysis.md, "Cost"):
- `linearize` (12 complex-step evaluations of M, h, G, then the Cholesky solves);
- `static_stiffness` (the same kernel, K + dG/dq);
- `modes` (the kernel, `scipy.linalg.eigh` of (K_s, M), `scipy.linalg.eig` of A
  and the pairing of poles to modes);
- `equilibrium` from the preset's initial pose (least squares, a few
  evaluations of the static forces and K_s);
- what the live readouts add: `modes` once every `DIAGNOSTICS_SECONDS` of wall
  time, as a fraction of one core.
"""

from __future__ import annotations

import argparse

import numpy as np
from common import Table, fmt_time, interleaved_best, load_average, machine_summary, versions, versions_line

from octarm_app import equilibrium, forward_dynamics, linearize, load_preset, modes, static_stiffness
from octarm_app.live.diagnostics import DIAGNOSTICS_SECONDS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--quick", action="store_true", help="50 rounds instead of 300")
    args = parser.parse_args()
    rounds = 50 if args.quick else 300

    preset = load_preset("octarm_interactive")
    params = preset.params
    tau = preset.schedule(0.0)
    eq = equilibrium(params, tau, preset.q0)
    q = eq.q
    qd = np.array([0.01, -0.02, 0.005, 0.1, -0.2, 0.3])  # a moving state: h and dh/dq' are not zero
    fns = {
        "forward_dynamics": lambda: forward_dynamics(q, qd, tau, params),
        "linearize": lambda: linearize(params, q, qd, tau),
        "static_stiffness": lambda: static_stiffness(params, q),
        "modes": lambda: modes(params, q),
        "equilibrium": lambda: equilibrium(params, tau, preset.q0),
    }
    for fn in fns.values():  # compile (or load from Numba's cache) and warm up
        fn()
    print(machine_summary(), flush=True)
    print(versions_line(versions("numpy", "numba", "scipy")), flush=True)
    print(f"load average at the start: {load_average()}", flush=True)
    best = interleaved_best(fns, rounds)
    base = best["forward_dynamics"]
    table = Table()
    table.add("forward_dynamics (the baseline), one call", fmt_time(base))
    for name in ("linearize", "static_stiffness", "modes", "equilibrium"):
        table.add(f"{name}, one call", f"{fmt_time(best[name])} ({best[name] / base:.0f}x forward_dynamics)")
    share = best["modes"] / DIAGNOSTICS_SECONDS
    every = f"live readouts: modes every {DIAGNOSTICS_SECONDS:g} s of wall time"
    table.add(every, f"{100 * share:.2f} % of one core")
    print(f"load average at the end: {load_average()}", flush=True)
    print(table.render())


if __name__ == "__main__":
    main()
