"""Drawing data of walls (numpy, Taichi-free): patches, tubes and triangle soups that the
wall kinds hand to the viewer. All lengths in metres."""
from __future__ import annotations

import math

import numpy as np


def _basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(n, float) / np.linalg.norm(n)
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def plane_patch(point, normal, center, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Square patch of half-width ``half`` on the plane (point, normal), centred on the
    projection of ``center`` onto the plane. Vertices are relative to ``point``."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    p = np.asarray(point, float)
    c = np.asarray(center, float)
    c = c - np.dot(c - p, n) * n - p
    e1, e2 = _basis(n)
    v = np.array([c - half * e1 - half * e2, c + half * e1 - half * e2, c + half * e1 + half * e2,
                  c - half * e1 + half * e2])
    return v, np.array([[0, 1, 2], [0, 2, 3]], np.uint32)


def cylinder_tube(axis, radius: float, start: float, stop: float, segments: int = 48,
                  rings: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Open tube around ``axis`` through the origin from ``start`` to ``stop`` (m along the
    axis), ``rings`` bands high (so a section plane can cut it finely)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    e1, e2 = _basis(a)
    th = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    circle = radius * (np.outer(np.cos(th), e1) + np.outer(np.sin(th), e2))
    hs = np.linspace(start, stop, rings + 1)
    v = np.concatenate([circle + h * a for h in hs])
    faces = []
    for r in range(rings):
        for s in range(segments):
            a0, a1 = r * segments + s, r * segments + (s + 1) % segments
            b0, b1 = a0 + segments, a1 + segments
            faces += [[a0, a1, b1], [a0, b1, b0]]
    return v, np.array(faces, np.uint32)


def triangles_mesh(tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangle soup (T,3,3) → vertices (3T,3), faces (T,3)."""
    tris = np.asarray(tris, float).reshape(-1, 3, 3)
    return tris.reshape(-1, 3), np.arange(3 * len(tris), dtype=np.uint32).reshape(-1, 3)
