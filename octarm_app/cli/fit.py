"""``octarm-app fit``: a preset's parameters fitted to a measured run, written as a complete preset."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from ..fitting import FitError, FitInputError, fit
from ..fitting.plot import MISSING_MATPLOTLIB, have_matplotlib, plot_fit
from ..fitting.solve import DEFAULT_MAX_EVALUATIONS
from ..io.atomic_files import atomic_write_bytes
from .common import (
    EXIT_FAIL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    PROG,
    Terminated,
    UsageError,
    count,
    print_error,
    signals_deferred,
)


def _number(text: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: not a number: {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"{what}: must be finite, got {text}")
    return x


def key_value(text: str) -> tuple[str, float]:
    """KEY=VALUE, e.g. params.mass=1.2."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, e.g. params.mass=1.2, got {text!r}")
    return key.strip(), _number(value, key.strip())


def key_bounds(text: str) -> tuple[str, tuple[float, float]]:
    """KEY=LOW:HIGH, e.g. params.mass=0.5:3."""
    key, sep, rest = text.partition("=")
    low, colon, high = rest.partition(":")
    if not sep or not colon or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=LOW:HIGH, e.g. params.mass=0.5:3, got {text!r}")
    return key.strip(), (_number(low, key.strip()), _number(high, key.strip()))


def noise_levels(text: str) -> tuple[float, ...]:
    """SIGMA_LENGTH,SIGMA_CURVATURE [m, 1/m], or six numbers."""
    values = tuple(_number(x, "--noise") for x in text.split(","))
    if len(values) not in (2, 6) or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"expected 2 (or 6) numbers > 0 [m, 1/m], got {text!r}")
    return values


def add_parser(sub) -> None:
    p = sub.add_parser(
        "fit",
        help="fit a preset's parameters to a measured run and write the fitted preset",
        description=(
            "Fit numbers of a base preset (sweep keys: params.stiffness, params.damping[3], "
            "initial.q0[2], ...) so that the model reproduces a measured run's q, by "
            "output-error least squares over the simulator (docs/fit.md). Writes a complete "
            "preset that 'octarm-app simulate' runs. Exit codes: 0 fitted, 1 the fit did not "
            "converge or cannot run (nothing written), 2 bad input (nothing written), 130 "
            "interrupted (the best fit so far is written)."
        ),
    )
    p.add_argument("data", type=Path, metavar="MEASURED.csv", help="t, d1..d3, k1..k3 [, tau1..tau6] CSV")
    p.add_argument("--base", required=True, metavar="PRESET", help="base preset: a shipped name or a .toml")
    p.add_argument("--fit", required=True, metavar="KEYS", help="comma-separated keys, e.g. params.mass")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="FITTED.toml", help="preset to write")
    p.add_argument(
        "--start",
        type=key_value,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="start value of a key (default: the base preset's); repeatable",
    )
    p.add_argument(
        "--bound",
        type=key_bounds,
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH",
        help="bounds of a key (or of each entry of an array key), inside the preset's; repeatable",
    )
    p.add_argument(
        "--noise",
        type=noise_levels,
        metavar="SIGMA_D,SIGMA_K",
        help="noise levels of the lengths [m] and curvatures [1/m] (default: estimated)",
    )
    p.add_argument(
        "--inputs",
        choices=("auto", "data", "schedule"),
        default="auto",
        help="the tau columns held between samples, or the base preset's schedule "
        "(auto: the columns if present)",
    )
    p.add_argument(
        "--max-evaluations",
        type=count,
        default=DEFAULT_MAX_EVALUATIONS,
        metavar="N",
        help=f"residual evaluations before giving up (default {DEFAULT_MAX_EVALUATIONS})",
    )
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="also draw measured against fitted")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _check_output(path: Path, suffix: str, what: str) -> None:
    if path.suffix.lower() != suffix:
        raise UsageError(f"{path}: the {what} must end in {suffix}")
    if not path.parent.is_dir():
        raise UsageError(f"{path}: folder {path.parent} does not exist")
    if path.is_dir():
        raise UsageError(f"{path}: is a folder")


def run(args: argparse.Namespace) -> int:
    _check_output(args.output, ".toml", "output file")
    if args.plot is not None:
        _check_output(args.plot, ".png", "plot")
        if not have_matplotlib():
            raise UsageError(MISSING_MATPLOTLIB)
    try:
        result = fit(
            args.data,
            args.base,
            args.fit,
            start=dict(args.start),
            bounds=dict(args.bound),
            noise=args.noise,
            inputs=args.inputs,
            max_evaluations=args.max_evaluations,
            progress=not args.no_progress,
        )
    except FitInputError as exc:
        raise UsageError(str(exc)) from None
    except FitError as exc:
        print_error(f"{exc}; nothing written")
        return EXIT_FAIL
    print(result.summary())
    if not result.converged and not result.interrupted:
        print_error(
            f"the fit did not converge after {result.evaluations} evaluations ({result.message}); "
            "nothing written: raise --max-evaluations, fit fewer keys, or start nearer"
        )
        return EXIT_FAIL
    with signals_deferred() as caught:
        try:
            atomic_write_bytes(args.output, result.to_toml().encode("utf-8"))
            if args.plot is not None:
                plot_fit(result, args.plot)
        except OSError as exc:
            print_error(f"cannot write: {exc.strerror or exc}")
            return EXIT_FAIL
    plotted = "" if args.plot is None else f" and {args.plot}"
    if result.interrupted:
        print(f"{PROG}: interrupted: wrote the best fit so far to {args.output}{plotted}", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(result.interruption, Terminated) else EXIT_INTERRUPTED
    print(f"wrote {args.output}{plotted}")
    if caught:
        return EXIT_TERMINATED if signal.SIGTERM in caught else EXIT_INTERRUPTED
    return EXIT_OK
