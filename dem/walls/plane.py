"""Plane walls: infinite planes through a point, touched on their normal's side."""
from __future__ import annotations

import functools

import numpy as np

from ..builder import _unit, _vec3
from ..keys import Key
from . import drawing
from .registry import WallKind, register


class Plane(WallKind):
    name = "plane"
    doc = "infinite plane through point, balls on the normal's side"
    keys = {
        "point": Key("vec3", [0.0, 0.0, 0.0], "m", "a point on it"),
        "normal": Key("vec3", None, "-", "normal towards the balls (non-zero)"),
    }
    required = ("normal",)

    def validate(self, where, point=(0.0, 0.0, 0.0), normal=None) -> dict:
        return {"point": _vec3(point, f"{where}.point", "m"), "normal": _unit(normal, f"{where}.normal")}

    def table(self, walls):
        return {"plane_point": np.array([w["point"] for w in walls]),
                "plane_normal": np.array([w["normal"] for w in walls]),
                "plane_velocity": np.array([w["velocity"] for w in walls]),
                "plane_material": np.array([w["mat"] for w in walls], np.int32)}

    def near(self, table, x, r, skin):
        return sum(int(np.count_nonzero((x - p) @ nrm < r + skin))
                   for p, nrm in zip(table["plane_point"], table["plane_normal"]))

    def reference(self, table, k):
        return np.asarray(table["plane_point"][k], float)

    def geometry(self, table, k) -> dict:
        return {"normal": np.asarray(table["plane_normal"][k], float)}

    def surface(self, table, k, lo, hi, radius=None):
        # a square patch, half-width 0.6 × the larger in-plane extent of the domain's box
        p, nrm = table["plane_point"][k], table["plane_normal"][k]
        corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
        size = max(float(np.linalg.norm(hi - lo)), 1e-9)
        e1, e2 = drawing._basis(nrm)
        span = max(float(np.ptp(corners @ e1)), float(np.ptp(corners @ e2)), 1e-3 * size)
        v, f = drawing.plane_patch(p, nrm, 0.5 * (lo + hi), 0.6 * span)
        return v + p, f


@functools.cache
def _group_class():
    import taichi as ti
    from .group import WallGroup

    @ti.data_oriented
    class PlaneWalls(WallGroup):
        STATE = ("plane_point", "plane_velocity", "plane_point_ref")
        STATIC = ("plane_normal", "plane_material")
        velocity_field = "plane_velocity"

        def allocate(self, n_balls, caps):
            n = self.count
            self.plane_point = ti.Vector.field(3, self.preal, n)
            self.plane_normal = ti.Vector.field(3, self.real, n)
            self.plane_velocity = ti.Vector.field(3, self.real, n)
            self.plane_material = ti.field(ti.i32, n)
            # where the planes were at the last rebuild (``travel``)
            self.plane_point_ref = ti.Vector.field(3, self.preal, n)

        def position(self, k):
            return np.array(self.plane_point[k], float)

        @ti.func
        def contact(self, w, i, x, r):
            nrm = self.plane_normal[w]
            delta = r - ti.cast(x - self.plane_point[w], self.real).dot(nrm)
            return delta, -nrm, self.plane_velocity[w], self.plane_material[w]

        @ti.func
        def reference(self, w):
            return self.plane_point[w]

        @ti.func
        def move(self, w, dt):
            self.plane_point[w] += dt * self.plane_velocity[w]

        @ti.func
        def travel(self, w):
            # towards its balls only: a plane moving away meets no one
            return ti.cast(self.plane_point[w] - self.plane_point_ref[w], self.real).dot(self.plane_normal[w])

        @ti.func
        def mark(self, w):
            self.plane_point_ref[w] = self.plane_point[w]

    return PlaneWalls


PLANE = register(Plane(_group_class))
