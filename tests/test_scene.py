"""The 3D scene's tip frame: its orientation is the tip heading, +x turned toward +z about -y."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import viser

from octarm_app.app.scene import ArmScene
from octarm_app.io.presets import load_preset
from octarm_app.live import engine as eng

LENGTHS = (0.3, 0.25, 0.4)  # [m]
HEADINGS = (0.0, 0.4, -1.3, 2.9, -5.0)  # tip headings [rad], beyond +-pi too


def expected_wxyz(angle: float) -> np.ndarray:
    """(w, x, y, z) of the turn by ``angle`` about -y: cos(angle/2), and sin(angle/2) times -y."""
    return np.array([math.cos(angle / 2), 0.0, -math.sin(angle / 2), 0.0])


def rotate(wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v turned by the unit quaternion wxyz: v + 2 w (u x v) + 2 u x (u x v), u the vector part."""
    w, u = wxyz[0], wxyz[1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def configuration(heading: float) -> np.ndarray:
    """Equal curvatures k with k (d1 + d2 + d3) = heading."""
    k = heading / sum(LENGTHS)
    return np.array([*LENGTHS, k, k, k])


@pytest.fixture(scope="module")
def scene():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        snapshot = eng.SimEngine(load_preset("octarm_interactive")).snapshot()
        yield ArmScene(server, snapshot.q, snapshot.params.radius), snapshot
    finally:
        server.stop()


def test_expected_quaternion_turns_x_toward_z():
    """The test's own formula means what the scene needs: +x goes to (cos a, 0, sin a), y stays."""
    for angle in HEADINGS:
        q = expected_wxyz(angle)
        np.testing.assert_allclose(
            rotate(q, np.array([1.0, 0.0, 0.0])), [math.cos(angle), 0.0, math.sin(angle)], atol=1e-15
        )
        np.testing.assert_allclose(rotate(q, np.array([0.0, 1.0, 0.0])), [0.0, 1.0, 0.0], atol=1e-15)


def test_initial_tip_frame_follows_the_heading(scene):
    arm_scene, snapshot = scene
    angle = snapshot.diagnostics.tip[2]
    np.testing.assert_allclose(arm_scene.tip.wxyz, expected_wxyz(angle), rtol=0, atol=1e-15)


@pytest.mark.parametrize("heading", HEADINGS)
def test_tip_frame_follows_the_heading(scene, heading):
    arm_scene, snapshot = scene
    arm_scene.update(dataclasses.replace(snapshot, q=configuration(heading)))
    wxyz = np.asarray(arm_scene.tip.wxyz, dtype=float)
    np.testing.assert_allclose(wxyz, expected_wxyz(heading), rtol=0, atol=1e-15)
    x_axis = rotate(wxyz, np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(x_axis, [math.cos(heading), 0.0, math.sin(heading)], atol=1e-14)
