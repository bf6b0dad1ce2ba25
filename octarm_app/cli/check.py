"""``octarm-app check``: a preset run headless and the model checks along it, each with PASS or FAIL."""

from __future__ import annotations

import argparse

from ..core.checks import check_trajectory
from .common import EXIT_FAIL, EXIT_OK, load, positive_number
from .preset_run import add_run_options, run_preset

# Pass criteria.
MAX_SKEW_RESIDUAL = 1e-6
MAX_ENERGY_ERROR = 1e-3


def add_parser(sub) -> None:
    p = sub.add_parser(
        "check",
        help="run a preset and print the model checks along it",
        description=(
            "Run a preset and print the model checks along it: min det M, max skew-symmetry "
            "residual of M' - 2V, energy balance error, minimum section length. Exit code 0 "
            "if all pass, 1 otherwise."
        ),
    )
    add_run_options(p)
    p.add_argument(
        "--energy-tol",
        type=positive_number,
        default=MAX_ENERGY_ERROR,
        help=f"largest relative energy balance error that passes (default {MAX_ENERGY_ERROR:g})",
    )


def run(args: argparse.Namespace) -> int:
    preset = load(args.preset)
    traj, failure = run_preset(preset, args)
    info = traj.info
    print(f"preset: {preset.name} ({preset.source})")
    print(
        f"run: {info.get('method')}, dt = {info.get('dt'):g} s, t_end = {info.get('t_end'):g} s, "
        f"{len(traj)} samples"
    )
    if len(traj) < 1:
        print(f"FAIL: simulation stopped before the first sample: {failure}")
        return EXIT_FAIL
    checks = check_trajectory(traj)
    limits = {
        "min det M": ("> 0", checks.min_det_mass_matrix > 0),
        "max skew": (f"< {MAX_SKEW_RESIDUAL:g}", checks.max_skew_residual < MAX_SKEW_RESIDUAL),
        "energy": (f"< {args.energy_tol:g}", checks.energy_balance_error < args.energy_tol),
        "min section": (
            f"> {preset.params.min_length:g}",
            checks.min_section_length > preset.params.min_length,
        ),
    }
    rows = checks.as_rows()
    width = max(len(label) for label, _ in rows)
    passed = failure is None
    for label, value in rows:
        limit = next((v for k, v in limits.items() if label.startswith(k)), None)
        if limit is None:
            print(f"  {label:<{width}}  {value:>12}")
            continue
        text, ok = limit
        passed &= bool(ok)
        print(f"  {label:<{width}}  {value:>12}  {text:<10} {'PASS' if ok else 'FAIL'}")
    if failure is not None:
        print(f"FAIL: simulation stopped early: {failure}")
    print("all checks passed" if passed else "some checks FAILED")
    return EXIT_OK if passed else EXIT_FAIL
