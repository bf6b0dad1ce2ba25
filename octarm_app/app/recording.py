"""A run as a viser scene recording: a `.viser` file (or a self-contained `.html`) that plays without us.

`record_run` draws the run with the app's own scene (`ArmScene`: backbone
spline, tubes, tip frame, motion plane) on a private viser server bound to
loopback, and records one frame every 1/``fps`` s of the run's time with
viser's scene serializer, so viser's static client plays the arm through the
whole run at its real timing, with a timeline. `octarm-app render` writes it;
`octarm_app.show` displays it in a notebook (viser's inline embedding).
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import viser
from viser.infra import StateSerializer

from ..core.trajectory import Trajectory
from ..io.run_csv import read_run, sidecar_params
from .scene import ArmScene

DEFAULT_FPS = 30.0  # frames per second of the run's time
MAX_FRAMES = 3_000  # a longer run is drawn at a lower frame rate (~9 kB a frame: 27 MB at most)


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Samples to draw: the first at or after each 1/fps step of the run's time, and the last one."""
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps must be a finite number > 0, got {fps!r}")
    duration = float(t[-1] - t[0])
    frames = min(MAX_FRAMES, int(duration * fps) + 1)
    wanted = t[0] + np.linspace(0.0, duration, frames) if frames > 1 else t[:1]
    picked = np.unique(np.minimum(np.searchsorted(t, wanted - 1e-12), t.shape[0] - 1))
    return np.unique(np.r_[picked, t.shape[0] - 1])


def record_run(traj: Trajectory, fps: float = DEFAULT_FPS) -> StateSerializer:
    """The run as a viser `StateSerializer`: ``.serialize()`` (.viser bytes), ``.as_html()``, ``.show()``."""
    if len(traj) < 1:
        raise ValueError("the run has no samples")
    with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: this server is never visited
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        picks = frame_indices(traj.t, fps)
        scene = ArmScene(server, traj.q[picks[0]], traj.params.radius)
        serializer = server.get_scene_serializer()
        for previous, i in zip(np.r_[picks[0], picks[:-1]], picks):
            serializer.insert_sleep(float(traj.t[i] - traj.t[previous]))
            scene.draw(traj.q[i], traj.params.radius)
        return serializer
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def show(run, fps: float = DEFAULT_FPS, height: int = 500) -> StateSerializer:
    """Display a run in a Jupyter notebook: the app's scene with a timeline (viser's inline embedding).

    Parameters
    ----------
    run : Trajectory, str or os.PathLike
        A trajectory (`octarm_app.sim.simulate`), or the path of a trajectory CSV
        (its sidecar's parameters are used when it has one).
    fps : float, optional
        Frames per second of the run's time (default 30).
    height : int, optional
        Height of the viewer [pixels] (default 500).

    Returns
    -------
    viser.infra.StateSerializer
        The recording (``.serialize()`` gives the .viser bytes). Outside a
        notebook, viser opens it in the default web browser instead.
    """
    if not isinstance(run, Trajectory):
        path = Path(run)
        run = read_run(path.read_bytes(), str(path), sidecar_params(path))
    serializer = record_run(run, fps=fps)
    serializer.show(height=height)
    return serializer
