"""A preset run headless with the command's overrides: what `simulate` and `check` share."""

from __future__ import annotations

import argparse
import sys

from ..core.preset import Preset
from ..core.trajectory import Trajectory
from ..io.presets import METHODS
from ..sim.simulate import SimulationError, simulate_preset
from .common import UsageError, positive_number

PROGRESS_DELAY = 1.0  # [s] wall time before a progress bar appears


def add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("preset", metavar="PRESET_OR_PATH", help="a shipped preset's name or a preset .toml file")
    p.add_argument("--t-end", type=positive_number, help="duration [s] (default: the preset's)")
    p.add_argument(
        "--dt", type=positive_number, help="time step / output spacing [s] (default: the preset's)"
    )
    p.add_argument("--method", choices=METHODS, help="integrator (default: the preset's)")
    p.add_argument("--no-progress", action="store_true", help="never show a progress bar")


class Progress:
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


def run_preset(preset: Preset, args: argparse.Namespace) -> tuple[Trajectory, SimulationError | None]:
    """Simulate the preset with the command's overrides; returns (trajectory, error or None)."""
    t_end = args.t_end if args.t_end is not None else preset.t_end
    progress = Progress(t_end, preset.name, enabled=not args.no_progress)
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
