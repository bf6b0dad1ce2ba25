"""Tube meshes around the backbone (viser has no tube primitive).

Pure geometry on arrays: rings of vertices in the plane normal to the
backbone tangent, and the triangle faces that join consecutive rings.
"""

from __future__ import annotations

import numpy as np

RING_VERTICES = 24  # vertices around each ring


def tube_faces(n_rings: int, n_around: int = RING_VERTICES) -> np.ndarray:
    """Triangles (2 (n_rings - 1) n_around, 3) joining consecutive rings; fixed for a given size."""
    ring = np.arange(n_rings - 1)[:, None] * n_around
    j = np.arange(n_around)[None, :]
    a = ring + j
    b = ring + (j + 1) % n_around
    c = a + n_around
    d = b + n_around
    faces = np.stack([np.stack([a, c, b], -1), np.stack([b, c, d], -1)], axis=2)
    return faces.reshape(-1, 3).astype(np.uint32)


def tube_vertices(points: np.ndarray, headings: np.ndarray, radius: float, n_around: int = RING_VERTICES):
    """Ring vertices (n * n_around, 3) float32 around points (n, 3) with in-plane headings (n,).

    The tangent is (cos h, 0, sin h); each ring spans the in-plane normal
    (-sin h, 0, cos h) and the bending axis y.
    """
    angle = 2.0 * np.pi * np.arange(n_around) / n_around
    ca, sa = np.cos(angle)[None, :], np.sin(angle)[None, :]
    nx, nz = -np.sin(headings)[:, None], np.cos(headings)[:, None]
    verts = np.empty((points.shape[0], n_around, 3), dtype=np.float32)
    verts[..., 0] = points[:, None, 0] + radius * ca * nx
    verts[..., 1] = points[:, None, 1] + radius * sa
    verts[..., 2] = points[:, None, 2] + radius * ca * nz
    return verts.reshape(-1, 3)
