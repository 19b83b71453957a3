"""Rigid clumps on the numpy side: templates, orientations and the clump table of a model.

A clump is a rigid body whose contact geometry is a set of member balls (overlapping
spheres) and whose mass properties come from the true shape it stands for. A template is
given in its principal frame: centroid at the origin, principal axes along x, y, z.
``shapes.ClumpTemplate`` (from ``mastic shape fill``) is one; ``template_from_spheres``
makes one from a PFC-style list of spheres, with the mass properties of their union.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError


@dataclass(frozen=True, eq=False)
class Template:
    """Clump template in its principal frame: member centres (m) and radii (m), volume (m³)
    and principal moments per unit density (m⁵) about x, y, z, and the true-shape triangle
    mesh (vertices in m, faces) for the viewer."""
    centres: np.ndarray
    radii: np.ndarray
    volume: float
    principal_moments: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""
    true_shape: bool = True     # the mesh is the shape (False: the spheres are the shape)

    @property
    def n_spheres(self) -> int:
        return int(len(self.radii))

    @property
    def bounding_radius(self) -> float:
        """Radius (m) of the sphere about the centroid that holds every member."""
        return float(np.max(np.linalg.norm(self.centres, axis=1) + self.radii))

    @property
    def shape_radius(self) -> float:
        """Radius (m) of the sphere about the centroid that holds the true shape."""
        reach = self.bounding_radius
        if self.true_shape and len(self.vertices):
            reach = max(reach, float(np.max(np.linalg.norm(self.vertices, axis=1))))
        return reach


def as_template(obj, key: str = "clumps.template") -> Template:
    """A ``Template`` from a ``Template``, a ``shapes.ClumpTemplate`` or a template file (.npz)."""
    if isinstance(obj, Template):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        from shapes import ClumpTemplate, ShapeError
        try:
            obj = ClumpTemplate.load(obj)
        except ShapeError as exc:
            raise ConfigError(key, str(obj), f"must be a clump template file from `mastic shape fill` ({exc})") from None
    needed = ("centres", "radii", "volume", "principal_moments")
    if not all(hasattr(obj, a) for a in needed):
        raise ConfigError(key, type(obj).__name__, "must be a Template, a shapes.ClumpTemplate or a .npz template file")
    centres = np.asarray(obj.centres, float).reshape(-1, 3)
    radii = np.asarray(obj.radii, float).reshape(-1)
    moments = np.asarray(obj.principal_moments, float).reshape(3)
    volume = float(obj.volume)
    if len(radii) == 0 or len(radii) != len(centres) or not np.all(radii > 0):
        raise ConfigError(key, len(radii), "a template needs at least one sphere with radius > 0")
    if not (volume > 0 and np.all(moments > 0)):
        raise ConfigError(key, [volume, *moments.tolist()], "volume and principal moments must be > 0")
    verts = np.asarray(getattr(obj, "vertices", np.zeros((0, 3))), float).reshape(-1, 3)
    faces = np.asarray(getattr(obj, "faces", np.zeros((0, 3))), np.int64).reshape(-1, 3)
    true_shape = bool(getattr(obj, "true_shape", True)) and len(faces) > 0
    if len(faces) == 0:
        verts, faces = _spheres_mesh(centres, radii)
    name = str(getattr(obj, "name", "") or getattr(obj, "source", ""))
    return Template(centres, radii, volume, moments, verts, faces, name, true_shape)


def inside_function(template: Template):
    """points (K,3) in the template frame (m) → bool mask of the points inside its true
    shape (convex hull planes for a convex mesh, exact signed distance otherwise)."""
    import trimesh
    from shapes import depth_function
    depth = depth_function(trimesh.Trimesh(vertices=template.vertices, faces=template.faces, process=False))
    return lambda points: depth(points) > 0.0


def template_from_spheres(centres, radii, name: str = "", n_lines: int = 256) -> Template:
    """Template of the rigid union of spheres (m): moved to the principal frame of the
    union, with the union's volume and moments of inertia (line integration, see
    ``shapes.union_mass_properties``)."""
    from shapes import union_mass_properties
    centres = np.asarray(centres, float).reshape(-1, 3)
    radii = np.asarray(radii, float).reshape(-1)
    if len(radii) == 0 or len(radii) != len(centres) or not np.all(radii > 0):
        raise ConfigError("clump.spheres", len(radii), "need at least one sphere, each with radius > 0 (m)")
    props = union_mass_properties(centres, radii, n_lines=n_lines)
    axes = np.asarray(props.principal_axes, float)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    local = (centres - props.centroid) @ axes
    verts, faces = _spheres_mesh(local, radii)
    return Template(local, radii, float(props.volume), np.asarray(props.principal_moments, float), verts, faces, name,
                    true_shape=False)


def _spheres_mesh(centres, radii, subdivisions: int = 2):
    """Triangle mesh of the member spheres (for drawing a clump without a true shape)."""
    import trimesh
    unit = trimesh.creation.icosphere(subdivisions=subdivisions)
    v0, f0 = np.asarray(unit.vertices), np.asarray(unit.faces)
    verts = np.concatenate([c + r * v0 for c, r in zip(centres, radii)])
    faces = np.concatenate([f0 + k * len(v0) for k in range(len(radii))])
    return verts, faces


# ---- orientations -------------------------------------------------------------------
def random_quaternions(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` uniformly distributed unit quaternions (w, x, y, z) (Shoemake's method)."""
    u1, u2, u3 = rng.random(n), rng.random(n), rng.random(n)
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    q = np.column_stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                         b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)])
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrix (body → world) of a unit quaternion (w, x, y, z); (...,4) → (...,3,3)."""
    q = np.asarray(q, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def unit_quaternion(value, key: str) -> np.ndarray:
    """A unit quaternion (w, x, y, z) from 4 numbers; ConfigError naming ``key`` otherwise."""
    try:
        q = np.asarray(value, float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(key, value, 'must be 4 numbers (w, x, y, z) or "random"') from None
    n = float(np.linalg.norm(q)) if q.shape == (4,) else 0.0
    if q.shape != (4,) or not np.all(np.isfinite(q)) or not n > 1e-12:
        raise ConfigError(key, value, 'must be a non-zero quaternion of 4 numbers (w, x, y, z) or "random"')
    return q / n


# ---- the clump table of a model ---------------------------------------------------------
@dataclass
class ClumpSet:
    """All clumps of a model (SI): per clump its template, centroid position (m),
    orientation (w, x, y, z), velocity (m/s), angular velocity (rad/s, world), mass (kg),
    principal moments (kg·m²), material, first member ball and scale (factor on the
    template's lengths); per ball its clump (−1 for
    a free ball) and its centre in the clump's principal frame (m)."""
    templates: list[Template] = field(default_factory=list)
    template: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    moments: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    material: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    first: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int32))   # (M+1,) member ball ranges
    scale: np.ndarray = field(default_factory=lambda: np.zeros(0))   # factor on the template's lengths
    ball_clump: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    member_offset: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def count(self) -> int:
        return int(len(self.mass))

    def angular_momentum(self) -> np.ndarray:
        """World angular momentum (kg·m²/s) of each clump about its centroid."""
        R = quaternion_matrix(self.orientation)
        wb = np.einsum("mji,mj->mi", R, self.angular_velocity)
        return np.einsum("mij,mj->mi", R, self.moments * wb)
