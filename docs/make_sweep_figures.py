"""Figures for docs/sweeps.md: the two shipped sweeps, run with the command line.

Runs ``python -m octarm_app sweep NAME -o DIR`` for workspace_map and
paper_step_monte_carlo, reads each summary.parquet back with pandas and plots

- sweep_workspace_map.png: the tip at t = 5 s over the grid of inputs
  (tau4 x tau5, one panel per tau3), with a few arm shapes;
- sweep_monte_carlo.png: d3(5 s) over the mass and the spring on d3, and its histogram.

    pip install -e ".[docs]"          # matplotlib
    python docs/make_sweep_figures.py [--out docs/figures] [--runs-dir DIR]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent


def run_cli(name: str, out: Path) -> pd.DataFrame:
    cmd = [sys.executable, "-m", "octarm_app", "sweep", name, "-o", str(out), "--no-progress"]
    print("$", " ".join(cmd[1:]))
    subprocess.run(cmd, check=True)
    return pd.read_parquet(out / "summary.parquet")


def fig_workspace(df: pd.DataFrame, out: Path, plt) -> Path:
    from octarm_app import backbone

    tau3s = sorted(df["inputs.tau3[0].value"].unique())
    fig, axes = plt.subplots(
        1, len(tau3s), figsize=(12, 4.2), sharex=True, sharey=True, constrained_layout=True
    )
    for ax, tau3 in zip(axes, tau3s):
        part = df[df["inputs.tau3[0].value"] == tau3]
        sc = ax.scatter(
            part["tip_x"],
            part["tip_z"],
            c=part["inputs.tau4[0].value"],
            cmap="coolwarm",
            s=14,
            vmin=-3,
            vmax=3,
        )
        # Lines of constant tau5 through the grid.
        for _, line in part.groupby("inputs.tau5[0].value"):
            line = line.sort_values("inputs.tau4[0].value")
            ax.plot(line["tip_x"], line["tip_z"], color="0.75", lw=0.5, zorder=0)
        for _, row in part[
            (part["inputs.tau5[0].value"].abs() == 1.2) & (part["inputs.tau4[0].value"].abs() == 3.0)
        ].iterrows():
            q = row[["d1", "d2", "d3", "k1", "k2", "k3"]].to_numpy(dtype=float)
            pts = backbone(q, n=64)
            ax.plot(pts[:, 0], pts[:, 2], color="k", lw=1.2)
        ax.plot([0], [0], "ks", ms=5)
        ax.set_title(f"tau3 = {tau3:g} N", fontsize=10)
        ax.set_xlabel("tip x [m]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("tip z [m]")
    fig.colorbar(sc, ax=axes, label="tau4 [N m^2] (grey lines: constant tau5)", shrink=0.8)
    fig.suptitle(
        f"workspace_map: tip at t = 5 s over {len(df):,} constant inputs (octarm_interactive); "
        "black: the arm at the corners |tau4| = 3, |tau5| = 1.2",
        fontsize=10,
    )
    path = out / "sweep_workspace_map.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_monte_carlo(df: pd.DataFrame, out: Path, plt) -> Path:
    ok = df[df["status"] == "ok"]
    d3 = ok["d3"].to_numpy()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    sc = a.scatter(ok["params.mass"], ok["params.stiffness[2]"], c=d3, s=8, cmap="viridis")
    fig.colorbar(sc, ax=a, label="d3 at t = 5 s [m]")
    a.set_xlabel("mass [kg]")
    a.set_ylabel("stiffness on d3 [N/m]")
    a.set_title("Latin hypercube: each point one run", fontsize=10)
    b.hist(d3, bins=40, color="#1f77b4")
    lo, hi = np.percentile(d3, [5, 95])
    for x in (lo, hi):
        b.axvline(x, color="k", ls="--", lw=1)
    b.set_xlabel("d3 at t = 5 s [m]")
    b.set_ylabel("runs")
    b.set_title(
        f"d3(5 s): mean {d3.mean():.4f} m, std {d3.std():.4f} m, 5-95 %: {lo:.4f} .. {hi:.4f} m", fontsize=10
    )
    fig.suptitle(
        f"paper_step_monte_carlo: the paper's step (tau3 = 1e-4 N) under mass and stiffness uncertainty, "
        f"{len(ok):,} runs",
        fontsize=10,
    )
    path = out / "sweep_monte_carlo.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "figures")
    parser.add_argument("--runs-dir", type=Path, help="keep the sweeps' output folders here")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        runs = args.runs_dir or Path(tmp)
        ws = run_cli("workspace_map", runs / "workspace_map")
        mc = run_cli("paper_step_monte_carlo", runs / "paper_step_monte_carlo")
        for path in (fig_workspace(ws, args.out, plt), fig_monte_carlo(mc, args.out, plt)):
            print("wrote", path)
        d3 = mc.loc[mc["status"] == "ok", "d3"]
        print(
            f"d3(5 s): mean {d3.mean():.5f} m, std {d3.std():.5f} m, min {d3.min():.5f}, max {d3.max():.5f}"
        )
        print(
            f"workspace: tip x {ws['tip_x'].min():.3f} .. {ws['tip_x'].max():.3f} m, "
            f"z {ws['tip_z'].min():.3f} .. {ws['tip_z'].max():.3f} m; "
            f"statuses {ws['status'].value_counts().to_dict()}"
        )


if __name__ == "__main__":
    main()
