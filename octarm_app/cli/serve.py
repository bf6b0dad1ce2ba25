"""``octarm-app [serve]``: the browser app (the command run when none is named)."""

from __future__ import annotations

import argparse
import sys

from ..io.controller_file import ControllerFileError, load_controller
from ..io.presets import DEFAULT_PRESET
from ..live.control import python_period_samples
from ..live.inputs import InvalidCommandError, check_preset_fits
from ..live.state import PHYSICS_DT
from .common import EXIT_FAIL, EXIT_OK, PROG, UsageError, load, port_number


def add_serve_options(p: argparse.ArgumentParser, suppress: bool) -> None:
    """The serve options. ``suppress``: no defaults, so that `serve`'s own parser keeps the values
    given before the word ``serve`` (``octarm-app --port 7000 serve``)."""
    default = (lambda v: argparse.SUPPRESS) if suppress else (lambda v: v)
    p.add_argument(
        "--host",
        default=default("127.0.0.1"),
        help="interface to listen on (default 127.0.0.1; 0.0.0.0 listens on all, e.g. in a container)",
    )
    p.add_argument("--port", type=port_number, default=default(8080), help="TCP port (default 8080)")
    p.add_argument(
        "--download-port",
        type=port_number,
        default=default(None),
        help="TCP port of the downloads, plain HTTP (default: the app's port + 1, or any free one)",
    )
    p.add_argument(
        "--preset",
        default=default(DEFAULT_PRESET),
        help=f"preset name or .toml path to start with (default {DEFAULT_PRESET})",
    )
    p.add_argument(
        "--controller",
        metavar="FILE.py:NAME",
        default=default(None),
        help="offer the Python controller NAME(t, q, qd, target) -> tau of FILE.py as a control mode "
        "(docs/control.md, 'Your own controller'); only the command line can name a file",
    )
    p.add_argument(
        "--paused",
        action="store_true",
        default=default(False),
        help="start with the simulation paused (default: it starts playing)",
    )


def add_parser(sub) -> None:
    p = sub.add_parser("serve", help="serve the browser app (the default command)")
    add_serve_options(p, suppress=True)


def run(args: argparse.Namespace) -> int:
    try:  # a bad preset, or one the app's widgets cannot show, is a usage error before anything starts
        check_preset_fits(load(args.preset))
    except InvalidCommandError as exc:
        raise UsageError(str(exc)) from None
    controller = None
    if args.controller is not None:
        try:
            controller = load_controller(args.controller)
            python_period_samples(controller, PHYSICS_DT)
        except (ControllerFileError, InvalidCommandError) as exc:
            raise UsageError(str(exc)) from None
    try:
        # deferred: the UI (viser and its web client) loads only for `serve`, never for a headless run
        from octarm_app.app import serve
    except ImportError as exc:
        print(f"{PROG}: the browser app is not available: {exc}", file=sys.stderr)
        return EXIT_FAIL
    try:
        serve(
            host=args.host,
            port=args.port,
            preset=args.preset,
            paused=args.paused,
            download_port=args.download_port,
            controller=controller,
        )
    except KeyboardInterrupt:
        print(f"{PROG}: stopped", file=sys.stderr)
    return EXIT_OK
