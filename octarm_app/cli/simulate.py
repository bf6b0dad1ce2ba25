"""``octarm-app simulate``: a preset run headless, written as a trajectory CSV and its .json sidecar."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from ..io.controller_file import ControllerFileError, load_controller
from ..io.trajectory_csv import sidecar_path, write_trajectory
from .common import (
    EXIT_FAIL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    PROG,
    UsageError,
    load,
    print_error,
    signals_deferred,
)
from .preset_run import add_run_options, run_preset

LARGE_CSV = 200_000  # samples: say so before writing a CSV this long (a few seconds)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="run a preset headless and write the trajectory CSV",
        description=(
            "Run a preset headless and write the trajectory CSV (and its .json sidecar). "
            "The files are written atomically: an interrupted run leaves no partial CSV."
        ),
    )
    add_run_options(p)
    p.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.csv", help="CSV file to write")
    p.add_argument(
        "--controller",
        metavar="FILE.py:NAME",
        help="drive the arm by the Python controller NAME(t, q, qd, target) -> tau of FILE.py "
        "(docs/control.md, 'Your own controller'), at its control_period, instead of the preset's inputs",
    )
    p.add_argument("--no-metadata", action="store_true", help="do not write the .json sidecar")
    p.add_argument(
        "--keep-partial",
        action="store_true",
        help="if the run stops early (e.g. a section reaches its minimum length), "
        "write the valid part of the trajectory anyway (exit code is still 1)",
    )


def run(args: argparse.Namespace) -> int:
    preset = load(args.preset)
    out: Path = args.output
    if out.suffix.lower() != ".csv":
        raise UsageError(f"{out}: the output file must end in .csv")
    if not out.parent.is_dir():
        raise UsageError(f"{out}: folder {out.parent} does not exist")
    if out.is_dir():
        raise UsageError(f"{out}: is a folder")
    controller = None
    if args.controller is not None:
        try:
            controller = load_controller(args.controller)
        except ControllerFileError as exc:
            raise UsageError(str(exc)) from None
    traj, failure = run_preset(preset, args, controller)
    if failure is not None:
        print(f"{PROG}: simulation stopped: {failure}", file=sys.stderr)
        if not args.keep_partial:
            print(f"{PROG}: no CSV written (use --keep-partial to write the valid part)", file=sys.stderr)
            return EXIT_FAIL
        if len(traj) == 0:
            print(f"{PROG}: no valid samples, no CSV written", file=sys.stderr)
            return EXIT_FAIL
    if len(traj) > LARGE_CSV and not args.no_progress:
        print(f"writing {len(traj)} samples to {out} ...", file=sys.stderr)
    with signals_deferred() as caught:
        try:
            write_trajectory(traj, out, metadata=not args.no_metadata)
        except OSError as exc:
            print_error(f"{out}: cannot write: {exc.strerror or exc}")
            return EXIT_FAIL
    what = f"{out}" + ("" if args.no_metadata else f" and {sidecar_path(out)}")
    part = " (partial)" if failure is not None else ""
    print(f"wrote {what}{part}: {len(traj)} samples, t = 0 .. {traj.t[-1]:.6g} s")
    if caught:
        how = "terminated" if signal.SIGTERM in caught else "interrupted"
        print(f"{PROG}: {how} after the run; the files were written completely", file=sys.stderr)
        return EXIT_TERMINATED if signal.SIGTERM in caught else EXIT_INTERRUPTED
    return EXIT_FAIL if failure is not None else EXIT_OK
