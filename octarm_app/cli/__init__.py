"""The ``octarm-app`` command: serve the browser app, list presets, run scenarios headless.

    octarm-app [--host H] [--port P] [--preset NAME] [--paused]   serve the browser app (= `serve`)
    octarm-app serve [--host H] [--port P] [--preset NAME] [--paused]
    octarm-app presets                                   list the shipped presets
    octarm-app simulate PRESET_OR_PATH -o out.csv [--t-end T] [--dt DT] [--method M]
    octarm-app check PRESET_OR_PATH [--t-end T] [--dt DT] [--method M]
    octarm-app equilibrium PRESET_OR_PATH                the static pose under the inputs at t = 0
    octarm-app modes PRESET_OR_PATH                      natural frequencies and shapes about it
    octarm-app verify OUT.csv                            check a CSV against its .json sidecar
    octarm-app render RUN.csv -o RUN.viser [--fps F]     a run as a viser recording (or .html)
    octarm-app sweep SWEEP_OR_PATH -o OUT_DIR [--workers N] [--scheduler ADDRESS] [--method M]
    octarm-app fit MEASURED.csv --base PRESET --fit KEYS -o FITTED.toml [--plot FILE.png]

Exit codes: 0 success, 1 a simulation stopped early, a check failed or a CSV
does not match its sidecar, 2 bad input (unknown preset, bad preset file, bad
option), 130 interrupted by SIGINT (Ctrl-C), 143 stopped by SIGTERM (e.g.
``kill``, ``docker stop``). `simulate` and `check` handle both signals the same
way: the run stops between chunks, no partial CSV is left, a one-line message
says so. A signal that arrives while the files are being written is held back
until they are complete (the exit code still says it came). `sweep` stops on
either signal with the chunks completed so far in OUT_DIR (each written
atomically); the same command resumes it.

Each subcommand is a module of this package with ``add_parser(sub)`` and
``run(args) -> exit code``; `common` holds what they share (exit codes,
errors, argument types, signal handling), `preset_run` the headless run of
`simulate` and `check`. This module builds the parser and maps errors and
signals to exit codes.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Callable, Sequence

from .._version import __version__
from . import check, equilibrium, fit, modes, presets, render, serve, simulate, sweep, verify
from .common import (
    EXIT_FAIL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    EXIT_USAGE,
    PROG,
    Terminated,
    UsageError,
    print_error,
    sigterm_as_interrupt,
)

__all__ = [
    "EXIT_FAIL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "PROG",
    "build_parser",
    "main",
]

# The subcommands in the order `--help` lists them; each module adds its parser and runs it.
SUBCOMMANDS = (serve, presets, simulate, check, equilibrium, modes, verify, render, sweep, fit)
COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "serve": serve.run,
    "presets": presets.run,
    "simulate": simulate.run,
    "check": check.run,
    "equilibrium": equilibrium.run,
    "modes": modes.run,
    "verify": verify.run,
    "render": render.run,
    "sweep": sweep.run,
    "fit": fit.run,
}
# Commands during which SIGTERM is handled like Ctrl-C (`serve` handles it itself).
SIGTERM_AS_INTERRUPT = ("simulate", "check", "sweep", "fit")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "Simulator of a planar 3-section extensible continuum arm (OCTARM-like). "
            "Without a command it serves the browser app."
        ),
        epilog="Run 'octarm-app COMMAND --help' for a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    serve.add_serve_options(parser, suppress=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def _interrupted_message(command: str | None, how: str, args: argparse.Namespace) -> str:
    if command == "simulate":
        return f"{PROG}: {how}; no CSV written"
    if command == "fit":
        return f"{PROG}: {how} before the first simulation finished; nothing written"
    if command == "sweep":
        return (
            f"{PROG}: {how}; the completed chunks are kept in {args.output}: "
            "run the same command again to resume"
        )
    return f"{PROG}: {how}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``octarm-app`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (argparse printed it)
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_USAGE)
    command = COMMANDS[args.command or "serve"]
    guard = sigterm_as_interrupt() if args.command in SIGTERM_AS_INTERRUPT else contextlib.nullcontext()
    try:
        with guard:
            return command(args)
    except UsageError as exc:
        print_error(str(exc))
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        how = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(_interrupted_message(args.command, how, args), file=sys.stderr)
        return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `octarm-app presets | head -1`
        with contextlib.suppress(OSError):  # no error at interpreter exit when stdout is flushed
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
