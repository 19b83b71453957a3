"""Cylinder walls: a tube about an axis, balls inside or outside it; a finite cylinder
also has the two rim circles at its ends. The radius may move (radial velocity, servo), and
so may a finite cylinder's length (its far end, at ``point + length·axis``, moves along
the axis at the length rate: a ring of a triaxial test's stacked lateral boundary that
follows the platens)."""
from __future__ import annotations

import functools
import math

import numpy as np

from ..builder import _positive, _unit, _vec3
from ..errors import ConfigError
from ..keys import Key
from . import drawing
from .registry import WallKind, register

# lengths at or above this are unbounded (inf, or 1e300 in the fields; f32 turns 1e300 to inf)
UNBOUNDED = 1e30


def gap(rel: np.ndarray, r: np.ndarray, a: np.ndarray, radius: float, length: float, inside: bool) -> np.ndarray:
    """Surface gap (m, negative for an overlap) of balls of radii ``r`` centred at ``rel``
    (m, from the axis point) to the cylinder, its rims included: numpy twin of the kernels'
    ``cylinder_contact``, for sizing the ball–wall table."""
    h = rel @ a
    rho = np.linalg.norm(rel - np.outer(h, a), axis=1)
    face = (radius - rho - r) if inside else (rho - radius - r)
    if not length < UNBOUNDED:
        return face
    beyond = np.where(h < 0.0, -h, h - length)
    rim = np.hypot(np.maximum(beyond, 0.0), radius - rho) - r
    return np.where(beyond <= 0.0, face, rim)


class Cylinder(WallKind):
    name = "cylinder"
    doc = "tube about an axis, balls inside or outside, with rim circles when finite"
    keys = {
        "point": Key("vec3", [0.0, 0.0, 0.0], "m", "a point on the axis"),
        "axis": Key("vec3", None, "-", "axis direction (non-zero)"),
        "radius": Key("float", None, "m", "radius"),
        "inside": Key("bool", True, "-", "balls inside (true) or outside (false)"),
        "length": Key("float|inf", math.inf, "m", "extent along the axis from point (inf: unbounded)"),
        "angular_velocity": Key("float", 0.0, "rad/s", "spin about its axis"),
    }
    required = ("axis", "radius")
    radial = True
    radius_key = "cyl_radius"

    def validate(self, where, point=(0.0, 0.0, 0.0), axis=None, radius=None, inside=True, length=math.inf,
                 angular_velocity=0.0) -> dict:
        length = float(length)
        if not length > 0:
            raise ConfigError(f"{where}.length", length, "must be > 0 (m) or inf")
        return {"point": _vec3(point, f"{where}.point", "m"), "axis": _unit(axis, f"{where}.axis"),
                "radius": _positive(radius, f"{where}.radius", "m"), "inside": bool(inside), "length": length,
                "angular_velocity": float(angular_velocity)}

    def table(self, walls):
        return {"cyl_point": np.array([w["point"] for w in walls]),
                "cyl_axis": np.array([w["axis"] for w in walls]),
                "cyl_radius": np.array([w["radius"] for w in walls]),
                "cyl_length": np.array([w["length"] for w in walls]),     # inf: unbounded
                "cyl_inside": np.array([int(w["inside"]) for w in walls], np.int32),
                "cyl_velocity": np.array([w["velocity"] for w in walls]),
                "cyl_spin": np.array([w["angular_velocity"] for w in walls]),   # rad/s about the axis
                "cyl_material": np.array([w["mat"] for w in walls], np.int32)}

    def points(self, table):
        return [np.array([p - r, p + r, p + a * length - r, p + a * length + r])
                for p, a, length, r in zip(table["cyl_point"], table["cyl_axis"], table["cyl_length"],
                                           table["cyl_radius"]) if np.isfinite(length)]

    def near(self, table, x, r, skin):
        return sum(int(np.count_nonzero(gap(x - p, r, a, rad, length, bool(inside)) < skin))
                   for p, a, rad, length, inside in zip(table["cyl_point"], table["cyl_axis"], table["cyl_radius"],
                                                        table["cyl_length"], table["cyl_inside"]))

    def reference(self, table, k):
        return np.asarray(table["cyl_point"][k], float)

    def geometry(self, table, k) -> dict:
        return {"axis": np.asarray(table["cyl_axis"][k], float), "length": float(table["cyl_length"][k]),
                "inside": bool(table["cyl_inside"][k])}

    def surface(self, table, k, lo, hi, radius=None, length=None):
        # an unbounded tube is drawn over the domain's extent along its axis
        p, a = np.asarray(table["cyl_point"][k], float), np.asarray(table["cyl_axis"][k], float)
        length = float(table["cyl_length"][k] if length is None else length)
        if np.isfinite(length) and length < UNBOUNDED:
            start, stop = 0.0, length
        else:
            corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
            h = (corners - p) @ (a / np.linalg.norm(a))
            start, stop = float(h.min()), float(h.max())
        v, f = drawing.cylinder_tube(a, float(table["cyl_radius"][k] if radius is None else radius), start, stop)
        return v + p, f


@functools.cache
def _group_class():
    import taichi as ti
    from .group import WallGroup, load

    @ti.func
    def cylinder_contact(rel, r, a, radius, length, inside):
        """Contact of a ball of radius ``r`` (m) centred at ``rel`` (m, from the axis point)
        with a cylinder of unit axis ``a``, ``radius`` (m) and ``length`` (m; ≥ UNBOUNDED: no
        ends); ``inside`` 1 when the balls are inside it. Returns the overlap δ (m, negative
        for a gap), the unit normal from the ball towards the wall, and the unit radial
        direction u of the ball from the axis (along which a change of radius moves the wall).

        Within the length the tube's face is the nearest part. Beyond an end of a finite
        cylinder the nearest part is that end's rim circle, point at radius R on the ball's
        side: without it a ball slips round the end (a lifted-mould repose test gave 16.8°
        against 18.9° with the same tube as a mesh wall)."""
        h = rel.dot(a)
        radial = rel - h * a
        rho = radial.norm()
        delta = -1e300
        n = a
        u = a
        if rho > 0.0:
            u = radial / rho
            if length >= UNBOUNDED or (0.0 <= h and h <= length):
                if inside == 1:
                    delta = r + rho - radius
                    n = u
                else:
                    delta = radius + r - rho
                    n = -u
            else:
                # nearest point of the rim circle at the end the ball is beyond
                end = ti.select(h < 0.0, 0.0, length)
                d = (end - h) * a + (radius - rho) * u
                dist = d.norm()
                if dist > 0.0:
                    delta = r - dist
                    n = d / dist
        return delta, n, u

    @ti.data_oriented
    class CylinderWalls(WallGroup):
        STATE = ("cyl_point", "cyl_velocity", "cyl_spin", "cyl_angle", "cyl_radius", "cyl_radial_velocity",
                 "cyl_point_ref", "cyl_radius_ref", "cyl_length", "cyl_length_rate", "cyl_length_ref")
        STATIC = ("cyl_axis", "cyl_inside", "cyl_material")
        velocity_field = "cyl_velocity"
        radius_field = "cyl_radius"
        radial_velocity_field = "cyl_radial_velocity"      # dR/dt (m/s)
        length_field = "cyl_length"                        # live length (m; ≥ UNBOUNDED: none)
        length_rate_field = "cyl_length_rate"              # dL/dt (m/s)
        radial = True

        def allocate(self, n_balls, caps):
            n, real, preal = self.count, self.real, self.preal
            self.cyl_point = ti.Vector.field(3, preal, n)
            self.cyl_axis = ti.Vector.field(3, real, n)
            self.cyl_radius = ti.field(real, n)
            self.cyl_length = ti.field(real, n)
            self.cyl_inside = ti.field(ti.i32, n)
            self.cyl_velocity = ti.Vector.field(3, real, n)
            self.cyl_spin = ti.field(real, n)
            self.cyl_angle = ti.field(real, n)
            self.cyl_material = ti.field(ti.i32, n)
            self.cyl_radial_velocity = ti.field(real, n)
            self.cyl_length_rate = ti.field(real, n)
            # axis point, radius and length at the last rebuild (``travel``)
            self.cyl_point_ref = ti.Vector.field(3, preal, n)
            self.cyl_radius_ref = ti.field(real, n)
            self.cyl_length_ref = ti.field(real, n)

        def upload(self):
            super().upload()
            length = np.asarray(self.table["cyl_length"], float)
            # unbounded: 1e300 in f64, inf in f32 (where 1e300 would overflow the cast)
            big = 1e300 if self.cyl_length.dtype == ti.f64 else np.inf
            load(self.cyl_length, np.where(np.isfinite(length), length, big))
            load(self.cyl_length_ref, np.where(np.isfinite(length), length, big))

        def position(self, k):
            return np.array(self.cyl_point[k], float)

        @ti.func
        def contact(self, w, i, x, r):
            a = self.cyl_axis[w]
            rel = ti.cast(x - self.cyl_point[w], self.real)
            delta, n, u = cylinder_contact(rel, r, a, self.cyl_radius[w], self.cyl_length[w], self.cyl_inside[w])
            arm = rel + (r - 0.5 * ti.max(delta, 0.0)) * n    # axis point → contact point
            # the face and the rims move with the axis, the spin and the change of radius
            v_wall = (self.cyl_velocity[w] + (self.cyl_spin[w] * a).cross(arm)
                      + self.cyl_radial_velocity[w] * u)
            # beyond the far end the rim moves with the length too (only a changing length
            # touches the sum: a fixed cylinder's contacts are computed as before)
            if self.cyl_length_rate[w] != 0.0 and rel.dot(a) > self.cyl_length[w]:
                v_wall += self.cyl_length_rate[w] * a
            return delta, n, v_wall, self.cyl_material[w]

        @ti.func
        def reference(self, w):
            return self.cyl_point[w]

        @ti.func
        def move(self, w, dt):
            self.cyl_point[w] += dt * self.cyl_velocity[w]
            self.cyl_radius[w] += dt * self.cyl_radial_velocity[w]
            self.cyl_angle[w] += dt * self.cyl_spin[w]
            if self.cyl_length_rate[w] != 0.0:
                self.cyl_length[w] += dt * self.cyl_length_rate[w]

        @ti.func
        def travel(self, w):
            # the axis point's travel plus the change of radius and (the far rim) of length
            t = (ti.cast(self.cyl_point[w] - self.cyl_point_ref[w], self.real).norm()
                 + ti.abs(self.cyl_radius[w] - self.cyl_radius_ref[w]))
            if self.cyl_length[w] != self.cyl_length_ref[w]:
                t += ti.abs(self.cyl_length[w] - self.cyl_length_ref[w])
            return t

        @ti.func
        def mark(self, w):
            self.cyl_point_ref[w] = self.cyl_point[w]
            self.cyl_radius_ref[w] = self.cyl_radius[w]
            self.cyl_length_ref[w] = self.cyl_length[w]

        @ti.func
        def radial_push(self, w, x, f):
            a = self.cyl_axis[w]
            rel = ti.cast(x - self.cyl_point[w], self.real)
            radial = rel - rel.dot(a) * a
            rho = radial.norm()
            out = 0.0
            if rho > 0.0:
                side = ti.select(self.cyl_inside[w] == 1, 1.0, -1.0)
                # the wall takes −(force on the ball)
                out = -side * f.dot(radial / rho)
            return out

    return CylinderWalls


CYLINDER = register(Cylinder(_group_class))
