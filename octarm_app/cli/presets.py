"""``octarm-app presets``: the shipped presets and sweeps, one a line."""

from __future__ import annotations

import argparse

from ..io.presets import preset_dir, preset_names
from .common import EXIT_FAIL, EXIT_OK, UsageError, load, print_error


def add_parser(sub) -> None:
    p = sub.add_parser("presets", help="list the shipped presets")
    p.add_argument("--paths", action="store_true", help="also show each preset's file")


def run(args: argparse.Namespace) -> int:
    names = preset_names()
    if not names:
        print_error("no presets found")
        return EXIT_FAIL
    presets = [load(name) for name in names]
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
