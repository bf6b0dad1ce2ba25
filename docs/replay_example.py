"""Simulate -> show -> compare two runs: what a notebook session with octarm_app looks like.

Run it as a script (each `show` opens the recording in the default web browser)
or paste the cells into a Jupyter notebook (each `show` draws the scene inline,
with a timeline). It also writes the two runs as CSV and .viser files into
./replay_example/.

    python docs/replay_example.py
"""

# %% Two runs of the default arm: the sliders' constant inputs, and a closed loop to a set point.
from pathlib import Path

import numpy as np

import octarm_app
from octarm_app import TipImpedance, load_preset, simulate, simulate_preset, write_trajectory

arm = load_preset("octarm_interactive")
open_loop = simulate_preset(arm, t_end=5.0)
closed_loop = simulate(
    arm.params, arm.q0, tau=TipImpedance(target=(0.75, 0.25), tau_limit=arm.tau_range), t_end=5.0
)

# %% Look at one: the app's scene, played at the run's own timing.
octarm_app.show(closed_loop)

# %% Compare them: the tips' distance over time, and the final poses.
gap = np.linalg.norm(open_loop.tip[:, :2] - closed_loop.tip[:, :2], axis=1)
print(f"tip distance: {1e3 * gap[0]:.1f} mm at t = 0, {1e3 * gap[-1]:.1f} mm at t = 5 s")
print("final q, open loop:  ", np.round(open_loop.q[-1], 4))
print("final q, closed loop:", np.round(closed_loop.q[-1], 4))

# %% Keep them: CSV (+ sidecar) for the app's Runs folder, .viser for anyone without an install.
out = Path("replay_example")
out.mkdir(exist_ok=True)
for name, run in (("open_loop", open_loop), ("closed_loop", closed_loop)):
    csv = write_trajectory(run, out / f"{name}.csv")
    (out / f"{name}.viser").write_bytes(octarm_app.show(csv).serialize())  # show() also returns the recording
print(f"wrote {sorted(p.name for p in out.iterdir())}")
