"""``octarm-app modes``: the vibration modes of a preset's arm about its equilibrium, as a table."""

from __future__ import annotations

import argparse
import math

from ..core.modes import modes
from .common import EXIT_FAIL, EXIT_OK, load
from .equilibrium import solve_preset


def add_parser(sub) -> None:
    p = sub.add_parser(
        "modes",
        help="natural frequencies, damping ratios and mode shapes about a preset's equilibrium",
        description=(
            "The vibration modes of the preset's arm about its equilibrium under its inputs at "
            "t = 0 (as `equilibrium` finds it): per mode the undamped natural frequency [Hz], "
            "the damped poles' natural frequency [Hz] and damping ratio, and the coordinates "
            "that carry most of the mode's kinetic energy. Exit code 0, 1 if no equilibrium "
            "is found, 2 for bad input."
        ),
    )
    p.add_argument("preset", help="a shipped preset's name or a .toml path")


def _number(x: float, fmt: str) -> str:
    return fmt.format(x) if math.isfinite(x) else "-"


def run(args: argparse.Namespace) -> int:
    preset = load(args.preset)
    print(f"preset: {preset.name} ({preset.source})")
    eq = solve_preset(preset)
    if eq is None:
        return EXIT_FAIL
    result = modes(preset.params, eq.q)
    print(f"about the equilibrium q = {' '.join(f'{x:+.6f}' for x in eq.q)} [m x3, 1/m x3] ({eq.stability})")
    header = f"{'mode':>4}  {'f [Hz]':>9}  {'poles f [Hz]':>12}  {'damping ratio':>13}  dominant coordinates"
    print(header)
    print("-" * len(header))
    for i in range(6):
        shares = ", ".join(f"{name} {100 * share:.0f}%" for name, share in result.dominant(i, 3))
        print(
            f"{i + 1:>4}  {_number(result.frequencies_hz[i], '{:9.4f}'):>9}  "
            f"{_number(result.pole_frequencies_hz[i], '{:12.4f}'):>12}  "
            f"{_number(result.damping_ratios[i], '{:13.3f}'):>13}  {shares}"
        )
    print(
        "f: undamped, from K_s phi = omega^2 M phi; poles f and damping ratio: from the mode's two "
        "eigenvalues of A; dominant coordinates: shares of the mode's kinetic energy"
    )
    return EXIT_OK
