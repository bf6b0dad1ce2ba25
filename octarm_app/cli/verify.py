"""``octarm-app verify``: whether a trajectory CSV and its .json sidecar belong together."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..io.trajectory_csv import sidecar_path, verify_trajectory_files
from .common import EXIT_FAIL, EXIT_OK, PROG


def add_parser(sub) -> None:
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


def run(args: argparse.Namespace) -> int:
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
