"""Mastic shapes: aggregate geometry without Taichi (numpy, scipy, trimesh).

Random convex polyhedra and ellipsoids, closed-mesh import (STL/OBJ/PLY), principal
dimensions and sieve fractions, shape parameters, and sphere-filled clump templates whose
mass properties come from the exact shape.  All lengths are in metres (sieve sizes given in
millimetres where the name says ``_mm``), volumes in m^3, inertia per unit density in m^5.

Names load on first use (as in ``dem``): ``mastic --help`` builds the shape sub-commands'
parser without importing trimesh and scipy.
"""
import importlib

from .errors import ShapeError

_LAZY = {
    **dict.fromkeys(["fill_spheres", "surface_samples"], "clump_fill"),
    **dict.fromkeys(["ConvexDepth", "MeshDepth", "depth_function", "is_convex"], "distance"),
    **dict.fromkeys(["ellipsoid_inertia", "ellipsoid_mesh", "ellipsoid_surface_area", "ellipsoid_volume"],
                    "ellipsoid"),
    **dict.fromkeys(["MESH_SUFFIXES", "atomic_write_bytes", "load_mesh", "save_npz", "save_stl", "validate_closed"],
                    "io"),
    **dict.fromkeys(["OrientedBox", "oriented_box"], "obb"),
    **dict.fromkeys(["MassProperties", "mass_properties", "principal_frame", "to_principal_frame"], "mass"),
    **dict.fromkeys(["PARAM_NAMES", "ShapeParams", "clump_params", "ellipsoid_params", "params_from_measures",
                     "shape_params", "summarize"], "params"),
    **dict.fromkeys(["random_polyhedron"], "polyhedron"),
    **dict.fromkeys(["box", "box_inertia", "regular_octahedron", "regular_tetrahedron", "star_prism"], "solids"),
    **dict.fromkeys(["Fraction", "assign_fraction", "principal_dimensions", "scale_to_fraction", "scale_to_volume",
                     "sieve_size", "sieve_size_from_dimensions"], "sieve"),
    **dict.fromkeys(["distance_to_union", "union_mass_properties", "union_surface"], "sphere_union"),
    **dict.fromkeys(["ClumpTemplate", "FillReport"], "template"),
}

__all__ = [
    "ClumpTemplate", "ConvexDepth", "FillReport", "Fraction", "MESH_SUFFIXES", "MassProperties",
    "MeshDepth", "PARAM_NAMES", "ShapeError", "ShapeParams", "assign_fraction",
    "atomic_write_bytes", "clump_params", "depth_function", "distance_to_union",
    "ellipsoid_inertia", "ellipsoid_mesh", "ellipsoid_params", "ellipsoid_surface_area",
    "ellipsoid_volume", "fill_spheres", "is_convex", "load_mesh", "mass_properties",
    "params_from_measures", "principal_dimensions", "principal_frame", "random_polyhedron",
    "save_npz", "save_stl", "scale_to_fraction", "scale_to_volume", "shape_params",
    "sieve_size", "sieve_size_from_dimensions", "summarize", "surface_samples",
    "to_principal_frame", "union_mass_properties", "union_surface", "validate_closed",
    "OrientedBox", "oriented_box", "box", "box_inertia", "regular_octahedron", "regular_tetrahedron", "star_prism",
]


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'shapes' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
