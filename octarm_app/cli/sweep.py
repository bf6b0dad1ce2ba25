"""``octarm-app sweep``: a sweep file's runs into an output folder, resumable chunk by chunk."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..io.presets import METHODS
from .common import EXIT_FAIL, EXIT_OK, UsageError, count, print_error


def add_parser(sub) -> None:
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
    p.add_argument("--workers", type=count, help="cores to use, or LocalCluster workers (default: all cores)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask cluster: its scheduler's address (tcp://HOST:8786), or 'local' for a "
        "LocalCluster started for this sweep (needs octarm_app[dask])",
    )
    p.add_argument("--method", choices=METHODS, help="integrator of every run (default: the base preset's)")
    p.add_argument("--no-progress", action="store_true", help="never show a progress bar")


def run(args: argparse.Namespace) -> int:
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
        print_error(f"{out}: {exc}" if isinstance(exc, OSError) and exc.filename else str(exc))
        return EXIT_FAIL
    status = table.column("status").to_pylist()
    ok = sum(s == "ok" for s in status)
    invalid = sum(s.startswith("invalid: ") for s in status)
    print(
        f"wrote {out / 'summary.parquet'}: {len(status):,} runs, {ok:,} ok, "
        f"{len(status) - ok - invalid:,} stopped early, {invalid:,} refused"
    )
    return EXIT_OK
