"""Walls: per-kind geometry (``plane``, ``cylinder``, ``mesh``), the public handle
``Simulation.walls`` (``handle``) and the servo controller (``servo``).

The engine's kernels still dispatch on the kind numbers (0 plane, 1 cylinder, 2 mesh) in
``dem.forces.wall_geometry`` and its neighbours; the kind modules hold the geometry those
branches call, so a new kind is a new module plus a branch in each of those places.
"""
from .mesh import closest_on_triangle
from .cylinder import cylinder_contact

__all__ = ["closest_on_triangle", "cylinder_contact"]
