"""The arm drawn with NumPy alone: ``render_mode="rgb_array"`` (no display, no extra dependency).

The backbone (`octarm_app.core.model.section_samples`) is stamped as discs along
densely sampled points, one colour per section (the app's), on a white
image of the x-z plane seen from -y (x to the right, z up); the base is a grey
bar at x = 0 and the target a red disc.
"""

from __future__ import annotations

import numpy as np

from ..core.model import section_samples

SECTION_COLORS = np.array([(231, 111, 81), (42, 157, 143), (38, 70, 83)], dtype=np.uint8)
TARGET_COLOR = np.array((220, 30, 30), dtype=np.uint8)
BASE_COLOR = np.array((120, 120, 120), dtype=np.uint8)
POINTS_PER_SECTION = 200


def _disc(radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel offsets (rows, cols) of a disc of ``radius`` pixels."""
    r = np.arange(-radius, radius + 1)
    dr, dc = np.meshgrid(r, r, indexing="ij")
    inside = dr**2 + dc**2 <= radius**2
    return dr[inside], dc[inside]


class ArmPicture:
    """Images (height, width, 3) uint8 of the arm in a fixed view of ``reach`` [m] (the arm's length)."""

    def __init__(self, reach: float, width: int = 480, height: int = 480):
        self.width, self.height = width, height
        # The view: x from -0.25 reach to 1.25 reach, z centred, square pixels.
        self.scale = width / (1.5 * reach)  # [pixels / m]
        self.x0 = -0.25 * reach
        self.thickness = max(2, width // 120)
        self._arm_disc = _disc(self.thickness)
        self._target_disc = _disc(2 * self.thickness)

    def pixels(self, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of points (n, 2) [m] in the x-z plane."""
        cols = np.round((xz[:, 0] - self.x0) * self.scale).astype(np.int64)
        rows = np.round(self.height / 2 - xz[:, 1] * self.scale).astype(np.int64)
        return rows, cols

    def _stamp(self, image: np.ndarray, xz: np.ndarray, disc, color: np.ndarray) -> None:
        rows, cols = self.pixels(xz)
        r = (rows[:, None] + disc[0][None, :]).ravel()
        c = (cols[:, None] + disc[1][None, :]).ravel()
        keep = (r >= 0) & (r < self.height) & (c >= 0) & (c < self.width)
        image[r[keep], c[keep]] = color

    def draw(self, q: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """The arm at pose q [m x3, 1/m x3] and the target (x, z) [m] as a new image."""
        image = np.full((self.height, self.width, 3), 255, dtype=np.uint8)
        base = np.column_stack([np.zeros(9), np.linspace(-0.06, 0.06, 9)])
        self._stamp(image, base, self._arm_disc, BASE_COLOR)
        if target is not None:
            self._stamp(image, np.asarray(target, dtype=float).reshape(1, 2), self._target_disc, TARGET_COLOR)
        xyz, _ = section_samples(q, POINTS_PER_SECTION)
        for i in range(3):
            self._stamp(image, xyz[i][:, [0, 2]], self._arm_disc, SECTION_COLORS[i])
        return image
