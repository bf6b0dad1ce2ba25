"""``octarm-app equilibrium``: a preset's static pose under its inputs at t = 0, and its stability."""

from __future__ import annotations

import argparse

from ..core.equilibrium import Equilibrium, NoEquilibriumError, equilibrium
from ..core.preset import Preset
from .common import EXIT_FAIL, EXIT_OK, load, print_error

STABILITY_NOTES = {
    "stable": "the static stiffness K_s is positive definite: a strict minimum of the potential",
    "unstable": "K_s has a negative eigenvalue: a saddle or a maximum of the potential",
    "marginal": "K_s has a zero eigenvalue: a direction with neither spring nor gravity",
}


def add_parser(sub) -> None:
    p = sub.add_parser(
        "equilibrium",
        help="the static pose of a preset under its initial inputs, and its stability",
        description=(
            "Solve K (q - q0) + G(q) = tau for the preset's arm, with tau its input schedule at "
            "t = 0, starting from its initial pose. Prints the pose, the residual, whether it is "
            "stable and the eigenvalues of the static stiffness K_s = K + dG/dq. Exit code 0 if "
            "an equilibrium is found, 1 if not, 2 for bad input."
        ),
    )
    p.add_argument("preset", help="a shipped preset's name or a .toml path")


def solve_preset(preset: Preset) -> Equilibrium | None:
    """The equilibrium under ``preset.schedule(0)`` from ``preset.q0``; None (message printed) if none."""
    try:
        return equilibrium(preset.params, preset.schedule(0.0), preset.q0)
    except NoEquilibriumError as exc:
        print_error(f"{preset.name}: {exc}")
        return None


def _vec(values, fmt: str = "{:+.9f}") -> str:
    return " ".join(fmt.format(float(v)) for v in values)


def run(args: argparse.Namespace) -> int:
    preset = load(args.preset)
    print(f"preset: {preset.name} ({preset.source})")
    print(f"tau at t = 0 [N x3, N m^2 x3]: {_vec(preset.schedule(0.0), '{:+.6g}')}")
    eq = solve_preset(preset)
    if eq is None:
        return EXIT_FAIL
    print(f"d1 d2 d3 [m]:   {_vec(eq.q[:3])}")
    print(f"k1 k2 k3 [1/m]: {_vec(eq.q[3:])}")
    print(f"residual max |K (q - q0) + G(q) - tau| [N or N m^2]: {eq.residual:.2e}")
    print(f"stability: {eq.stability} ({STABILITY_NOTES[eq.stability]})")
    print(f"eigenvalues of K_s (mixed units; their signs decide): {_vec(eq.stiffness_eigenvalues, '{:.6g}')}")
    return EXIT_OK
