"""``octarm-app render``: a run (a trajectory CSV) as a viser scene recording or a self-contained page."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..io.run_csv import MAX_RUN_BYTES, RunFileError, read_run, sidecar_params
from ..io.trajectory_csv import atomic_write_bytes
from .common import EXIT_OK, UsageError, positive_number


def add_parser(sub) -> None:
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
    p.add_argument(
        "--fps", type=positive_number, default=30.0, help="frames per second of the run's time (30)"
    )


def run(args: argparse.Namespace) -> int:
    out: Path = args.output
    if out.suffix not in (".viser", ".html"):
        raise UsageError(f"{out}: the output must end in .viser or .html")
    try:
        size = args.csv.stat().st_size
        if size > MAX_RUN_BYTES:
            raise RunFileError(
                f"{args.csv}: {size / 2**20:.0f} MB, more than the {MAX_RUN_BYTES // 2**20} MB limit"
            )
        loaded = read_run(args.csv.read_bytes(), str(args.csv), sidecar_params(args.csv))
    except OSError as exc:
        raise UsageError(f"{args.csv}: cannot read ({exc.strerror})") from None
    except RunFileError as exc:
        raise UsageError(str(exc)) from None
    # deferred: viser (the scene and its serializer) loads only for `render` and `serve`
    from ..app.recording import record_run

    serializer = record_run(loaded, fps=args.fps)
    data = serializer.as_html().encode() if out.suffix == ".html" else serializer.serialize()
    atomic_write_bytes(out, data)
    print(
        f"wrote {out}: {len(loaded):,} samples, t = {loaded.t[0]:g} .. {loaded.t[-1]:g} s, "
        f"{len(data) / 1e6:.1f} MB"
    )
    return EXIT_OK
