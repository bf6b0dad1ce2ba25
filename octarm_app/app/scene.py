"""The 3D scene: backbone spline, one tube mesh per section, base, tip frame, motion plane.

Nodes are created once and then updated in place (assigning ``.points``,
``.vertices``, ``.position``), which viser sends as small updates.
"""

from __future__ import annotations

import numpy as np
import viser
import viser.transforms as vtf

from ..core.model import backbone, section_samples
from ..live.engine import Snapshot
from .tube import tube_faces, tube_vertices

BACKBONE_POINTS = 96  # backbone samples drawn by the spline (exact model points)
SPLINE_SEGMENTS = 384  # Catmull-Rom segments (viser's default is only 20 for the whole curve)
RINGS_PER_SECTION = 24
SECTION_COLORS = ((231, 111, 81), (42, 157, 143), (38, 70, 83))  # sections 1, 2, 3
MIN_DRAWN_RADIUS = 0.002  # [m] a zero-radius arm is still drawn as a thin tube
GHOST_OPACITY = 0.35  # a loaded run's arm, drawn beside the live one


def motion_plane_lines(x_range=(-0.3, 1.5), z_range=(-0.9, 0.9), cell: float = 0.1) -> np.ndarray:
    """Segments (n, 2, 3) of a grid in the x-z plane (y = 0), the plane the arm moves in [m]."""
    xs = np.arange(x_range[0], x_range[1] + cell / 2, cell)
    zs = np.arange(z_range[0], z_range[1] + cell / 2, cell)
    vertical = [((x, 0.0, z_range[0]), (x, 0.0, z_range[1])) for x in xs]
    horizontal = [((x_range[0], 0.0, z), (x_range[1], 0.0, z)) for z in zs]
    return np.array(vertical + horizontal, dtype=np.float32)


def _tip_wxyz(angle: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of the tip frame: +x turned toward +z by the heading ``angle`` [rad].

    Turning +x toward +z is a rotation about -y (the right-hand rule about +y turns +z
    toward +x), hence the minus sign.
    """
    return vtf.SO3.from_y_radians(-angle).wxyz


class ArmScene:
    """The arm's nodes, created at pose q (radius [m]) and moved in place by `draw` / `update`.

    ``prefix`` names the nodes (``/arm``: the live arm); a ``ghost`` (a loaded
    run) is translucent, without the motion plane, the base and the camera set-up.
    ``interpreted`` draws pose q with the kernels run as plain Python
    (`core.model.backbone`): before a first start has compiled them.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        q: np.ndarray,
        radius: float,
        prefix: str = "/arm",
        ghost: bool = False,
        interpreted: bool = False,
    ):
        scene = server.scene
        self.prefix = prefix
        self._faces = tube_faces(RINGS_PER_SECTION)
        opacity = GHOST_OPACITY if ghost else None
        if not ghost:
            self._surroundings(server)
        self.spline = scene.add_spline_catmull_rom(
            f"{prefix}/backbone",
            backbone(q, BACKBONE_POINTS, interpreted=interpreted),
            segments=SPLINE_SEGMENTS,
            thickness=0.004,
            color=(120, 120, 120) if ghost else (20, 20, 20),
        )
        xyz, heading = section_samples(q, RINGS_PER_SECTION, interpreted=interpreted)
        radius = max(radius, MIN_DRAWN_RADIUS)
        self.tubes = [
            scene.add_mesh_simple(
                f"{prefix}/section{i + 1}",
                tube_vertices(xyz[i], heading[i], radius),
                self._faces,
                color=SECTION_COLORS[i],
                opacity=opacity,
                side="double",
                cast_shadow=False,  # shadows cost most of a software-rendered frame
                receive_shadow=False,
            )
            for i in range(3)
        ]
        x, z, angle = float(xyz[2, -1, 0]), float(xyz[2, -1, 2]), float(heading[2, -1])
        self.tip = scene.add_frame(
            f"{prefix}/tip", axes_length=0.06, axes_radius=0.004, position=(x, 0.0, z), wxyz=_tip_wxyz(angle)
        )
        if not ghost:
            self._frame_camera(server, q)

    def on_click(self, callback) -> None:
        """Call ``callback(event)`` when a browser clicks a section's tube (the event has the click's ray)."""
        for tube in self.tubes:
            tube.on_click(callback)

    def remove(self) -> None:
        for node in (self.spline, *self.tubes, self.tip):
            node.remove()

    @property
    def visible(self) -> bool:
        return self.spline.visible

    @visible.setter
    def visible(self, value: bool) -> None:
        for node in (self.spline, *self.tubes, self.tip):
            node.visible = value

    @staticmethod
    def _surroundings(server: viser.ViserServer) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        # The motion plane as plain line segments: viser's shader grid shades every pixel of
        # its plane, which dominates a software-rendered frame.
        scene.add_line_segments(
            "/motion_plane",
            motion_plane_lines(),
            colors=(190, 190, 190),
            thickness=1.0,
            thickness_units="screen",
        )
        scene.add_label("/motion_plane/label", "motion plane x-z (y: bending axis)", position=(0.0, 0.0, 0.3))
        scene.add_box(
            "/base", color=(120, 120, 120), dimensions=(0.02, 0.16, 0.16), position=(-0.01, 0.0, 0.0)
        )

    @staticmethod
    def _frame_camera(server: viser.ViserServer, q: np.ndarray) -> None:
        """Look at the arm from -y (x to the right, z up) from far enough to see it whole."""
        reach = float(np.sum(q[:3]))
        center = np.array([0.5 * reach, 0.0, 0.1 * reach])
        server.initial_camera.position = tuple(center + np.array([0.0, -1.25 * reach, 0.3 * reach]))
        server.initial_camera.look_at = tuple(center)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        for client in server.get_clients().values():  # browsers that opened the page during start-up
            client.camera.position = server.initial_camera.position
            client.camera.look_at = server.initial_camera.look_at
            client.camera.up_direction = (0.0, 0.0, 1.0)

    def update(self, snapshot: Snapshot) -> None:
        """Move every node to the snapshot's configuration (call inside server.atomic())."""
        self.draw(snapshot.q, snapshot.params.radius)

    def draw(self, q: np.ndarray, radius: float) -> None:
        """Move every node to pose q with tube radius ``radius`` [m]."""
        self.spline.points = backbone(q, BACKBONE_POINTS)
        xyz, heading = section_samples(q, RINGS_PER_SECTION)
        radius = max(radius, MIN_DRAWN_RADIUS)
        for i, tube in enumerate(self.tubes):
            tube.vertices = tube_vertices(xyz[i], heading[i], radius)
        angle = float(heading[2, -1])
        self.tip.position = (float(xyz[2, -1, 0]), 0.0, float(xyz[2, -1, 2]))
        self.tip.wxyz = _tip_wxyz(angle)
