"""Meshes the viewer draws: sphere template, wall patches, cylinders, STL walls, regions.

All lengths in metres. Wall meshes are built once in the wall's frame at time zero; the
viewer moves them by the wall's displacement (plane point, cylinder point, mesh offset).
"""
from __future__ import annotations

import math

import numpy as np
import trimesh


def sphere_mesh(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere (radius 1): vertices (V,3), faces (F,3)."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)


from dem.walls.drawing import _basis, cylinder_tube, plane_patch, triangles_mesh  # noqa: F401  (the kinds draw with them)


def box_mesh(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    m = trimesh.creation.box(bounds=np.array([lo, hi], float))
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.uint32)


def region_mesh(region) -> tuple[np.ndarray, np.ndarray]:
    """Surface of a measurement region (``dem.measure.Region``) in world coordinates."""
    if region.shape == "sphere":
        v, f = sphere_mesh(2)
        return np.asarray(v, float) * region.radius + region.center, f
    if region.shape == "box":
        return box_mesh(region.lo, region.hi)
    v, f = cylinder_tube(region.axis, region.radius, 0.0, region.length, segments=32, rings=1)
    return v + region.center, f


def visible_faces(vertices: np.ndarray, faces: np.ndarray, normal, offset: float) -> np.ndarray:
    """Faces whose centroid is not beyond the section plane dot(x, normal) = offset."""
    if len(faces) == 0:
        return faces
    cen = np.asarray(vertices, float)[faces].mean(axis=1)
    return faces[cen @ np.asarray(normal, float) <= offset]
