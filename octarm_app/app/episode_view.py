"""A learning environment's episode shown live in the browser: ``render_mode="human"`` (`octarm_app.envs`).

The app's scene (`ArmScene`: backbone, tubes, tip frame, motion plane) and a
red target sphere on a viser server of its own, bound to loopback; the
environment moves them after every step. Nothing is read back from the page.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import viser

from .scene import ArmScene

TARGET_RADIUS = 0.015  # [m]


class EpisodeView:
    """A viser server on 127.0.0.1 (``port`` 0: any free one) drawing one arm and its target."""

    def __init__(self, q: np.ndarray, radius: float, port: int = 0):
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner; the environment prints the URL
            self.server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
        self.radius = radius
        self.scene = ArmScene(self.server, q, radius)
        self.target = self.server.scene.add_icosphere(
            "/target", radius=TARGET_RADIUS, color=(220, 30, 30), position=(0.0, 0.0, 0.0)
        )

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def draw(self, q: np.ndarray, target_xz: np.ndarray) -> None:
        """The arm at pose q [m x3, 1/m x3], the target at (x, z) [m]."""
        with self.server.atomic():
            self.scene.draw(q, self.radius)
            self.target.position = (float(target_xz[0]), 0.0, float(target_xz[1]))

    def close(self) -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
