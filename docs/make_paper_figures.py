"""Figures for docs/paper_experiments.md: the paper's two experiments, from the CLI's CSV.

Runs ``python -m octarm_app simulate PRESET -o CSV`` for the presets
paper_step_extension and paper_bend_extend, reads the CSVs back and plots the
section lengths and curvatures over time like the paper's Figs. 3-7.

    pip install -e ".[docs]"          # matplotlib
    python docs/make_paper_figures.py [--out docs/figures] [--csv-dir DIR]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PRESETS = ("paper_step_extension", "paper_bend_extend")
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c")


def run_cli(preset: str, csv: Path) -> dict[str, np.ndarray]:
    """Simulate a preset with the command line and read its CSV back."""
    from octarm_app.io.trajectory_csv import read_trajectory_csv

    cmd = [sys.executable, "-m", "octarm_app", "simulate", preset, "-o", str(csv), "--no-progress"]
    print("$", " ".join(cmd[1:]))
    subprocess.run(cmd, check=True)
    return read_trajectory_csv(csv)


def bending_change_deg(data, i: int) -> np.ndarray:
    """k_i d_i - k_i(0) d_i(0) [deg]."""
    angle = data[f"k{i}"] * data[f"d{i}"]
    return np.degrees(angle - angle[0])


def _lines(ax, t, series, labels, ylabel, title):
    for y, label, color in zip(series, labels, COLORS):
        ax.plot(t, y, label=label, color=color, lw=1.6)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)


def fig_step(data, out: Path, plt) -> list[Path]:
    t = data["t"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    _lines(
        a,
        t,
        [data[f"d{i}"] for i in (1, 2, 3)],
        ["$d_1$", "$d_2$", "$d_3$"],
        "section length [m]",
        "Section lengths (cf. paper Fig. 3)",
    )
    a.axvspan(0, 5, color="0.9", zorder=0, label="_")
    a.text(2.5, a.get_ylim()[0], r"$\tau_3 = 10^{-4}$ N", ha="center", va="bottom", fontsize=8)
    theta = [bending_change_deg(data, i) for i in (1, 2, 3)]
    _lines(
        b,
        t,
        theta,
        [r"$\Delta(\kappa_1 d_1)$", r"$\Delta(\kappa_2 d_2)$", r"$\Delta(\kappa_3 d_3)$"],
        "change of bending angle [deg]",
        "Bending angles: the changes stay below 1 degree",
    )
    fig.suptitle("Experiment 1 (preset paper_step_extension): step on $\\tau_3$ for 5 s", fontsize=11)
    path = out / "paper_step_extension.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def fig_bend(data, out: Path, plt) -> list[Path]:
    from octarm_app import backbone

    t = data["t"]
    paths = []

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    _lines(
        a,
        t,
        [data[f"tau{i}"] * 1e3 for i in (1, 2, 3)],
        [r"$\tau_1$", r"$\tau_2$", r"$\tau_3$"],
        r"input [$10^{-3}$ N]",
        "Inputs on the lengths (cf. paper Fig. 4)",
    )
    _lines(
        b,
        t,
        [data[f"tau{i}"] * 1e6 for i in (4, 5, 6)],
        [r"$\tau_4$", r"$\tau_5$", r"$\tau_6$"],
        r"input [$10^{-6}$ N m$^2$]",
        "Inputs on the curvatures (cf. paper Fig. 5)",
    )
    fig.suptitle("Experiment 2 (preset paper_bend_extend): designed rest-to-rest inputs", fontsize=11)
    paths.append(out / "paper_bend_extend_inputs.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    _lines(
        a,
        t,
        [data[f"d{i}"] for i in (1, 2, 3)],
        ["$d_1$", "$d_2$", "$d_3$"],
        "section length [m]",
        "Section lengths (cf. paper Fig. 6)",
    )
    _lines(
        b,
        t,
        [data[f"d{i}"] - data[f"d{i}"][0] for i in (1, 2)],
        [r"$d_1 - d_1(0)$", r"$d_2 - d_2(0)$"],
        "change of length [m]",
        "Coupling: sections 1 and 2 (no net input moves them)",
    )
    fig.suptitle("Experiment 2 (preset paper_bend_extend): section 3 extends by 0.1 m", fontsize=11)
    paths.append(out / "paper_bend_extend_lengths.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    _lines(
        a,
        t,
        [data[f"k{i}"] for i in (1, 2, 3)],
        [r"$\kappa_1$", r"$\kappa_2$", r"$\kappa_3$"],
        "curvature [1/m]",
        "Curvatures (cf. paper Fig. 7)",
    )
    _lines(
        b,
        t,
        [1.0 / data[f"k{i}"] for i in (1, 2, 3)],
        ["$1/\\kappa_1$", "$1/\\kappa_2$", "$1/\\kappa_3$"],
        "radius of curvature [m]",
        "Radii of curvature",
    )
    b.set_yscale("log")
    for r in (10.0, 0.85):
        b.axhline(r, color="0.5", lw=0.8, ls="--")
    b.text(t[-1], 0.85, "0.85 m ", ha="right", va="bottom", fontsize=8)
    b.text(t[-1], 10.0, "10 m ", ha="right", va="bottom", fontsize=8)
    fig.suptitle(
        "Experiment 2 (preset paper_bend_extend): section 3 bends to R = 0.85 m, "
        "sections 1, 2 stay near 10 m",
        fontsize=11,
    )
    paths.append(out / "paper_bend_extend_curvatures.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8.5, 2.9), constrained_layout=True)
    q = np.column_stack([data[s] for s in ("d1", "d2", "d3", "k1", "k2", "k3")])
    times = (0.0, 3.0, 4.5, 6.0, 10.0)
    shades = np.linspace(0.25, 1.0, len(times))
    for time, shade in zip(times, shades):
        i = int(np.argmin(np.abs(t - time)))
        pts = backbone(q[i], 96)
        # colour each section: the backbone is equally spaced in arc length, so split by length
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        bounds = np.cumsum(q[i, :3])
        for j, color in enumerate(COLORS):
            lo = 0.0 if j == 0 else bounds[j - 1]
            sel = (s >= lo - 1e-12) & (s <= bounds[j] + 1e-12)
            ax.plot(pts[sel, 0], pts[sel, 2], color=color, alpha=shade, lw=2.5)
        ax.annotate(f"{t[i]:g} s", pts[-1, [0, 2]], fontsize=8, xytext=(4, 0), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlim(-0.02, 1.08)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.grid(True, alpha=0.3)
    ax.set_title(
        "Experiment 2: backbone at 0, 3, 4.5, 6 and 10 s (sections 1, 2, 3 in blue, orange, green)",
        fontsize=10,
    )
    paths.append(out / "paper_bend_extend_shapes.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "figures", help="folder for the PNGs")
    parser.add_argument("--csv-dir", type=Path, help="keep the CSVs here (default: a temporary folder)")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        csv_dir = args.csv_dir or Path(tmp)
        csv_dir.mkdir(parents=True, exist_ok=True)
        data = {p: run_cli(p, csv_dir / f"{p}.csv") for p in PRESETS}
        written = fig_step(data["paper_step_extension"], args.out, plt)
        written += fig_bend(data["paper_bend_extend"], args.out, plt)
    for path in written:
        print("wrote", path)
    step, bend = data["paper_step_extension"], data["paper_bend_extend"]
    worst = max(float(np.max(np.abs(bending_change_deg(step, i)))) for i in (1, 2, 3))
    print(
        f"experiment 1: d3 {step['d3'][0]:.4f} -> {step['d3'][-1]:.4f} m, "
        f"max |change of k_i d_i| = {worst:.3f} deg"
    )
    radii = [round(float(1.0 / bend[f"k{i}"][-1]), 4) for i in (1, 2, 3)]
    print(f"experiment 2: final radii {radii} m, d3 {bend['d3'][-1]:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
