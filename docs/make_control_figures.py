"""Figures for docs/control.md: the three laws tracking a tip circle on the default arm.

Runs ``python -m octarm_app simulate control_tip_circle -o CSV`` (tip impedance, the
preset's own controller) through the command line, and the other two laws
through the Python API with the same circle, then plots the tip's path against
the circle and the tip error over time.

    pip install -e ".[docs]"          # matplotlib
    python docs/make_control_figures.py [--out docs/figures]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
COLORS = {"tip impedance": "#d62728", "computed torque": "#1f77b4", "joint PD": "#2ca02c"}


def runs() -> dict[str, dict[str, np.ndarray]]:
    from octarm_app import simulate
    from octarm_app.core.control import ComputedTorque, JointPD
    from octarm_app.io.presets import load_preset
    from octarm_app.io.trajectory_csv import read_trajectory_csv

    preset = load_preset("control_tip_circle")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "circle.csv"
        cmd = [sys.executable, "-m", "octarm_app", "simulate", "control_tip_circle", "-o", str(csv)]
        print("$", " ".join(cmd[1:]))
        subprocess.run([*cmd, "--no-progress"], check=True)
        out["tip impedance"] = read_trajectory_csv(csv)
    assert preset.controller is not None
    for name, law in (("computed torque", ComputedTorque), ("joint PD", JointPD)):
        controller = law(path=preset.controller.path, tau_limit=preset.tau_range)
        traj = simulate(preset.params, preset.q0, tau=controller, t_end=preset.t_end, dt=preset.dt)
        out[name] = {
            "t": traj.t,
            "tip_x": traj.tip[:, 0],
            "tip_z": traj.tip[:, 1],
            "target_x": traj.control[:, 0],
            "target_z": traj.control[:, 1],
            "tip_error": traj.control[:, 8],
        }
    return out


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "figures")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    data = runs()
    fig, (ax_path, ax_err) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.5]})
    ref = data["tip impedance"]
    ax_path.plot(ref["target_x"], ref["target_z"], color="0.6", lw=6, alpha=0.5, label="target circle")
    for name, run in data.items():
        ax_path.plot(run["tip_x"], run["tip_z"], color=COLORS[name], lw=1.2, label=name)
        ax_err.semilogy(run["t"], np.maximum(1e3 * run["tip_error"], 1e-4), color=COLORS[name], label=name)
    ax_path.set(xlabel="tip x [m]", ylabel="tip z [m]", title="tip path from the straight arm (0.9, 0)")
    ax_path.set_aspect("equal")
    ax_path.legend(fontsize=8, loc="lower left")
    ax_err.axvline(5.0, color="0.5", ls=":", lw=1)
    ax_err.set(
        xlabel="t [s]",
        ylabel="|tip - target| [mm]",
        title="tip error (after the first period: right of the dotted line)",
    )
    ax_err.legend(fontsize=8)
    fig.tight_layout()
    path = args.out / "control_circle.png"
    fig.savefig(path, dpi=110)
    print("wrote", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
