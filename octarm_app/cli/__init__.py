"""The ``octarm-app`` command: serve the browser app, list presets, run scenarios headless.

    octarm-app [--host H] [--port P] [--preset NAME] [--paused]   serve the browser app (= `serve`)
    octarm-app serve [--host H] [--port P] [--preset NAME] [--paused]
    octarm-app presets                                   list the shipped presets
    octarm-app simulate PRESET_OR_PATH -o out.csv [--t-end T] [--dt DT] [--method M]
    octarm-app check PRESET_OR_PATH [--t-end T] [--dt DT] [--method M]
    octarm-app verify OUT.csv                            check a CSV against its .json sidecar
    octarm-app render RUN.csv -o RUN.viser [--fps F]     a run as a viser recording (or .html)
    octarm-app sweep SWEEP_OR_PATH -o OUT_DIR [--workers N] [--scheduler ADDRESS] [--method M]

Exit codes: 0 success, 1 a simulation stopped early, a check failed or a CSV
does not match its sidecar, 2 bad input (unknown preset, bad preset file, bad
option), 130 interrupted by SIGINT (Ctrl-C), 143 stopped by SIGTERM (e.g.
``kill``, ``docker stop``). `simulate` and `check` handle both signals the same
way: the run stops between chunks, no partial CSV is left, a one-line message
says so. A signal that arrives while the files are being written is held back
until they are complete (the exit code still says it came). `sweep` stops on
either signal with the chunks completed so far in OUT_DIR (each written
atomically); the same command resumes it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

from .._version import __version__
from ..core.checks import check_trajectory
from ..core.preset import Preset
from ..io.presets import DEFAULT_PRESET, METHODS, PresetError, load_preset, preset_dir, preset_names
from ..io.run_csv import MAX_RUN_BYTES, RunFileError, read_run, sidecar_params
from ..io.trajectory_csv import atomic_write_bytes, sidecar_path, verify_trajectory_files, write_trajectory
from ..live.inputs import InvalidCommandError, check_preset_fits
from ..sim.simulate import SimulationError, simulate_preset

PROG = "octarm-app"
EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143  # 128 + SIGINT, 128 + SIGTERM (the shells' convention)
PROGRESS_DELAY = 1.0  # [s] wall time before a progress bar appears
LARGE_CSV = 200_000  # samples: say so before writing a CSV this long (a few seconds)

# Pass criteria of `check`.
MAX_SKEW_RESIDUAL = 1e-6
MAX_ENERGY_ERROR = 1e-3


class UsageError(Exception):
    """Bad input: print the message and exit with code 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that it takes the same clean path."""


def _error(message: str) -> None:
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {port}")
    return port


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return x


def _count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def _add_serve_options(p: argparse.ArgumentParser, suppress: bool) -> None:
    default = (lambda v: argparse.SUPPRESS) if suppress else (lambda v: v)
    p.add_argument(
        "--host",
        default=default("127.0.0.1"),
        help="interface to listen on (default 127.0.0.1; 0.0.0.0 listens on all, e.g. in a container)",
    )
    p.add_argument("--port", type=_port, default=default(8080), help="TCP port (default 8080)")
    p.add_argument(
        "--preset",
        default=default(DEFAULT_PRESET),
        help=f"preset name or .toml path to start with (default {DEFAULT_PRESET})",
    )
    p.add_argument(
        "--paused",
        action="store_true",
        default=default(False),
        help="start with the simulation paused (default: it starts playing)",
    )


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("preset", metavar="PRESET_OR_PATH", help="a shipped preset's name or a preset .toml file")
    p.add_argument("--t-end", type=_positive, help="duration [s] (default: the preset's)")
    p.add_argument("--dt", type=_positive, help="time step / output spacing [s] (default: the preset's)")
    p.add_argument("--method", choices=METHODS, help="integrator (default: the preset's)")
    p.add_argument("--no-progress", action="store_true", help="never show a progress bar")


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
    _add_serve_options(parser, suppress=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("serve", help="serve the browser app (the default command)")
    _add_serve_options(p, suppress=True)

    p = sub.add_parser("presets", help="list the shipped presets")
    p.add_argument("--paths", action="store_true", help="also show each preset's file")

    p = sub.add_parser(
        "simulate",
        help="run a preset headless and write the trajectory CSV",
        description=(
            "Run a preset headless and write the trajectory CSV (and its .json sidecar). "
            "The files are written atomically: an interrupted run leaves no partial CSV."
        ),
    )
    _add_run_options(p)
    p.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.csv", help="CSV file to write")
    p.add_argument("--no-metadata", action="store_true", help="do not write the .json sidecar")
    p.add_argument(
        "--keep-partial",
        action="store_true",
        help="if the run stops early (e.g. a section reaches its minimum length), "
        "write the valid part of the trajectory anyway (exit code is still 1)",
    )

    p = sub.add_parser(
        "check",
        help="run a preset and print the model checks along it",
        description=(
            "Run a preset and print the model checks along it: min det M, max skew-symmetry "
            "residual of M' - 2V, energy balance error, minimum section length. Exit code 0 "
            "if all pass, 1 otherwise."
        ),
    )
    _add_run_options(p)
    p.add_argument(
        "--energy-tol",
        type=_positive,
        default=MAX_ENERGY_ERROR,
        help=f"largest relative energy balance error that passes (default {MAX_ENERGY_ERROR:g})",
    )

    p = sub.add_parser(
        "verify",
        help="check that a trajectory CSV and its .json sidecar belong together",
        description=(
            "Check that a trajectory CSV and its .json sidecar (out.csv -> out.json; "
            "out.csv.gz -> out.json) belong together: the sidecar names the file and records "
            "its number of data rows and the SHA-256 of its (uncompressed) bytes. Exit code 0 "
            "if they match, 1 otherwise."
        ),
    )
    p.add_argument("csv", type=Path, metavar="OUT.csv", help="the CSV file (.csv or .csv.gz)")

    p = sub.add_parser(
        "render",
        help="write a run (a trajectory CSV) as a viser scene recording (.viser) or a self-contained .html",
        description=(
            "Write the run in RUN.csv (this project's CSV, or any CSV with t, d1, d2, d3, k1, k2, k3) "
            "as a viser scene recording: the arm moving through the whole run at its real timing, "
            "which viser's static client plays with a timeline (README, 'Replay and share'). "
            "OUT.viser is the recording; OUT.html is a self-contained page with it. The parameters "
            "(the tube's radius) come from RUN.json beside the CSV if there is one."
        ),
    )
    p.add_argument("csv", type=Path, metavar="RUN.csv", help="the run (.csv or .csv.gz)")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.viser", help=".viser or .html")
    p.add_argument("--fps", type=_positive, default=30.0, help="frames per second of the run's time (30)")

    p = sub.add_parser(
        "sweep",
        help="run a sweep file: many runs of a preset with some of its numbers varied",
        description=(
            "Run a sweep file (docs/sweeps.md) into OUT_DIR: summary.parquet (one row per run), "
            "manifest.json, and trajectories/ if the file asks for them. Chunks are written as they "
            "complete; rerunning the same command into the same OUT_DIR runs only the missing ones."
        ),
    )
    p.add_argument("spec", metavar="SWEEP_OR_PATH", help="a shipped sweep's name or a sweep .toml file")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="OUT_DIR", help="output folder")
    p.add_argument(
        "--workers", type=_count, help="cores to use, or LocalCluster workers (default: all cores)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask cluster: its scheduler's address (tcp://HOST:8786), or 'local' for a "
        "LocalCluster started for this sweep (needs octarm_app[dask])",
    )
    p.add_argument("--method", choices=METHODS, help="integrator of every run (default: the base preset's)")
    p.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    return parser


# --------------------------------------------------------------------------- helpers


def _load(name_or_path: str) -> Preset:
    try:
        return load_preset(name_or_path)
    except PresetError as exc:
        raise UsageError(str(exc)) from None


class _Progress:
    """A tqdm bar over simulated time that appears only after PROGRESS_DELAY seconds."""

    def __init__(self, t_end: float, label: str, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=t_end,
                desc=label,
                unit="s",
                delay=PROGRESS_DELAY,
                file=sys.stderr,
                leave=False,
                dynamic_ncols=True,
                bar_format=(
                    "{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s simulated "
                    "[{elapsed}<{remaining}]"
                ),
            )

    def __call__(self, t_done: float, t_end: float) -> None:
        if self.bar is not None:
            self.bar.update(t_done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _run(preset: Preset, args: argparse.Namespace):
    """Simulate the preset with the command's overrides; returns (trajectory, error or None)."""
    t_end = args.t_end if args.t_end is not None else preset.t_end
    progress = _Progress(t_end, preset.name, enabled=not args.no_progress)
    try:
        # Always pass a callback: the run goes in chunks and Ctrl-C stops it between them.
        traj = simulate_preset(preset, t_end=args.t_end, dt=args.dt, method=args.method, progress=progress)
        return traj, None
    except SimulationError as exc:
        return exc.trajectory, exc
    except ValueError as exc:  # bad t_end/dt combination, etc.
        raise UsageError(f"{preset.source}: {exc}") from None
    finally:
        progress.close()


def _on_sigterm(signum, frame) -> None:
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises `Terminated` (a KeyboardInterrupt) as Ctrl-C would."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[list]:
    """Hold back SIGINT and SIGTERM while the files are written; yields a list of those that came."""
    caught: list = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in previous:
        signal.signal(sig, lambda signum, frame: caught.append(signum))
    try:
        yield caught
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


# --------------------------------------------------------------------------- commands


def cmd_serve(args: argparse.Namespace) -> int:
    try:  # a bad preset, or one the app's widgets cannot show, is a usage error before anything starts
        check_preset_fits(_load(args.preset))
    except InvalidCommandError as exc:
        raise UsageError(str(exc)) from None
    try:
        # deferred: the UI (viser and its web client) loads only for `serve`, never for a headless run
        from octarm_app.app import serve
    except ImportError as exc:
        print(f"{PROG}: the browser app is not available: {exc}", file=sys.stderr)
        return EXIT_FAIL
    try:
        serve(host=args.host, port=args.port, preset=args.preset, paused=args.paused)
    except KeyboardInterrupt:
        print(f"{PROG}: stopped", file=sys.stderr)
    return EXIT_OK


def cmd_presets(args: argparse.Namespace) -> int:
    names = preset_names()
    if not names:
        _error("no presets found")
        return EXIT_FAIL
    presets = [_load(name) for name in names]
    width = max(len(p.name) for p in presets)
    for p in presets:
        line = f"{p.name:<{width}}  {p.description}"
        if args.paths:
            line += f"  [{preset_dir() / (p.name + '.toml')}]"
        print(line)
    from ..sweeps import SweepError, load_sweep, sweep_dir, sweep_names  # deferred: pyarrow loads in 0.2 s

    sweeps = []
    for name in sweep_names():
        try:
            sweeps.append(load_sweep(name))
        except SweepError as exc:
            raise UsageError(str(exc)) from None
    if sweeps:
        print("\nSweeps (octarm-app sweep NAME -o OUT_DIR):")
        width = max(len(s.name) for s in sweeps)
        for s in sweeps:
            line = f"{s.name:<{width}}  {s.description} ({s.n_runs:,} runs of {s.base.name})"
            if args.paths:
                line += f"  [{sweep_dir() / (s.name + '.toml')}]"
            print(line)
    return EXIT_OK


def cmd_simulate(args: argparse.Namespace) -> int:
    preset = _load(args.preset)
    out: Path = args.output
    if out.suffix.lower() != ".csv":
        raise UsageError(f"{out}: the output file must end in .csv")
    if not out.parent.is_dir():
        raise UsageError(f"{out}: folder {out.parent} does not exist")
    if out.is_dir():
        raise UsageError(f"{out}: is a folder")
    traj, failure = _run(preset, args)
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
    with _signals_deferred() as caught:
        try:
            write_trajectory(traj, out, metadata=not args.no_metadata)
        except OSError as exc:
            _error(f"{out}: cannot write: {exc.strerror or exc}")
            return EXIT_FAIL
    what = f"{out}" + ("" if args.no_metadata else f" and {sidecar_path(out)}")
    part = " (partial)" if failure is not None else ""
    print(f"wrote {what}{part}: {len(traj)} samples, t = 0 .. {traj.t[-1]:.6g} s")
    if caught:
        how = "terminated" if signal.SIGTERM in caught else "interrupted"
        print(f"{PROG}: {how} after the run; the files were written completely", file=sys.stderr)
        return EXIT_TERMINATED if signal.SIGTERM in caught else EXIT_INTERRUPTED
    return EXIT_FAIL if failure is not None else EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    preset = _load(args.preset)
    traj, failure = _run(preset, args)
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


def cmd_verify(args: argparse.Namespace) -> int:
    path: Path = args.csv
    problems = verify_trajectory_files(path)
    if problems:
        for problem in problems:
            print(f"{PROG}: {' '.join(problem.split())}")
        return EXIT_FAIL
    side = sidecar_path(path)
    entry = json.loads(side.read_bytes())["csv"]  # verified just now: it matches the file
    print(f"ok: {path} matches {side}: {entry['rows']} data rows, sha256 {entry['sha256']}")
    return EXIT_OK


def cmd_render(args: argparse.Namespace) -> int:
    out: Path = args.output
    if out.suffix not in (".viser", ".html"):
        raise UsageError(f"{out}: the output must end in .viser or .html")
    try:
        size = args.csv.stat().st_size
        if size > MAX_RUN_BYTES:
            raise RunFileError(
                f"{args.csv}: {size / 2**20:.0f} MB, more than the {MAX_RUN_BYTES // 2**20} MB limit"
            )
        run = read_run(args.csv.read_bytes(), str(args.csv), sidecar_params(args.csv))
    except OSError as exc:
        raise UsageError(f"{args.csv}: cannot read ({exc.strerror})") from None
    except RunFileError as exc:
        raise UsageError(str(exc)) from None
    # deferred: viser (the scene and its serializer) loads only for `render` and `serve`
    from ..app.recording import record_run

    serializer = record_run(run, fps=args.fps)
    data = serializer.as_html().encode() if out.suffix == ".html" else serializer.serialize()
    atomic_write_bytes(out, data)
    print(f"wrote {out}: {len(run):,} samples, t = {run.t[0]:g} .. {run.t[-1]:g} s, {len(data) / 1e6:.1f} MB")
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    from ..sweeps import (  # deferred: only `sweep` needs pyarrow
        ResumeError,
        SweepError,
        load_sweep,
        run_sweep,
    )

    try:
        spec = load_sweep(args.spec)
    except SweepError as exc:
        raise UsageError(str(exc)) from None
    out: Path = args.output
    try:
        table = run_sweep(
            spec,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            method=args.method,
            progress=not args.no_progress,
        )
    except ResumeError as exc:
        raise UsageError(str(exc)) from None
    except ImportError as exc:  # --scheduler without dask installed
        raise UsageError(str(exc)) from None
    except (OSError, TimeoutError) as exc:
        _error(f"{out}: {exc}" if isinstance(exc, OSError) and exc.filename else str(exc))
        return EXIT_FAIL
    status = table.column("status").to_pylist()
    ok = sum(s == "ok" for s in status)
    invalid = sum(s.startswith("invalid: ") for s in status)
    print(
        f"wrote {out / 'summary.parquet'}: {len(status):,} runs, {ok:,} ok, "
        f"{len(status) - ok - invalid:,} stopped early, {invalid:,} refused"
    )
    return EXIT_OK


COMMANDS = {
    "serve": cmd_serve,
    "presets": cmd_presets,
    "simulate": cmd_simulate,
    "check": cmd_check,
    "verify": cmd_verify,
    "sweep": cmd_sweep,
    "render": cmd_render,
}
# Commands during which SIGTERM is handled like Ctrl-C (`serve` handles it itself).
SIGTERM_AS_INTERRUPT = ("simulate", "check", "sweep")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``octarm-app`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (argparse printed it)
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_USAGE)
    command = COMMANDS[args.command or "serve"]
    guard = _sigterm_as_interrupt() if args.command in SIGTERM_AS_INTERRUPT else contextlib.nullcontext()
    try:
        with guard:
            return command(args)
    except UsageError as exc:
        _error(str(exc))
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        how = "terminated" if isinstance(exc, Terminated) else "interrupted"
        if args.command == "simulate":
            print(f"{PROG}: {how}; no CSV written", file=sys.stderr)
        elif args.command == "sweep":
            print(
                f"{PROG}: {how}; the completed chunks are kept in {args.output}: "
                "run the same command again to resume",
                file=sys.stderr,
            )
        else:
            print(f"{PROG}: {how}", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `octarm-app presets | head -1`
        with contextlib.suppress(OSError):  # no error at interpreter exit when stdout is flushed
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
