"""A preset run headless with the command's overrides: what `simulate` and `check` share."""

from __future__ import annotations

import argparse
import sys

from ..core.model import tip_pose
from ..core.preset import Preset
from ..core.trajectory import Trajectory
from ..core.user_controller import ControllerError, UserController, held_torque_function
from ..io.presets import METHODS
from ..sim.simulate import SimulationError, simulate, simulate_preset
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


def run_preset(
    preset: Preset, args: argparse.Namespace, controller: UserController | None = None
) -> tuple[Trajectory, SimulationError | None]:
    """Simulate the preset with the command's overrides; returns (trajectory, error or None).

    With ``controller``, it drives the arm instead of the preset's inputs (`user_controlled_run`).
    """
    t_end = args.t_end if args.t_end is not None else preset.t_end
    progress = Progress(t_end, preset.name, enabled=not args.no_progress)
    run = dict(t_end=args.t_end, dt=args.dt, method=args.method, progress=progress)
    try:
        # Always pass a callback: the run goes in chunks and Ctrl-C stops it between them.
        if controller is None:
            return simulate_preset(preset, **run), None
        return user_controlled_run(preset, controller, **run), None
    except SimulationError as exc:
        if controller is not None:
            exc.trajectory.info["controller"] = controller.describe()
        return exc.trajectory, exc
    except ValueError as exc:  # bad t_end/dt combination, etc.
        raise UsageError(f"{preset.source}: {exc}") from None
    finally:
        progress.close()


def user_controlled_run(
    preset: Preset, controller: UserController, *, t_end, dt, method, progress
) -> Trajectory:
    """The preset's arm driven by a Python controller at its period, saturated at `Preset.torque_limits`.

    Its tip target is the preset controller's (a point or a path in time), else where the tip starts.
    The sidecar names the controller (`UserController.describe`).
    """
    if preset.controller is not None and preset.controller.q_target is None:
        spec = preset.controller

        def target_at(t: float) -> tuple[float, float]:
            x, z = spec.target_at(t)  # pyright: ignore[reportGeneralTypeIssues]  (a tip target: not None)
            return float(x), float(z)
    else:
        x0, z0, _ = tip_pose(preset.q0)

        def target_at(t: float) -> tuple[float, float]:
            return x0, z0

    try:
        controller.reset()
    except ControllerError as exc:
        raise ValueError(f"controller {controller.label}: {exc}") from None
    traj = simulate(
        preset.params,
        preset.q0,
        preset.qd0,
        tau=held_torque_function(controller, target_at, preset.torque_limits),
        t_end=preset.t_end if t_end is None else t_end,
        dt=preset.dt if dt is None else dt,
        method=preset.method if method is None else method,
        progress=progress,
        control_period=controller.period,
    )
    traj.info["controller"] = controller.describe()
    return traj
