"""Mesh walls: triangle meshes (STL/OBJ/PLY files or arrays), touched on either side at
the closest point of the surface; each ball keeps a list of candidate triangles."""

import functools  # (no __future__ annotations: Taichi reads the kernels' ti.template() annotations)

import numpy as np

from ..builder import _vec3, load_triangles
from ..errors import ConfigError
from ..keys import Key
from . import drawing
from .registry import WallKind, register


class Mesh(WallKind):
    name = "mesh"
    doc = "triangle mesh from a file, touched on either side"
    keys = {
        "file": Key("str", None, "-", "STL/OBJ/PLY file (relative to the scene file)"),
        "scale": Key("float", 1.0, "-", "factor applied to the file's coordinates (1e-3 for mm)"),
        "offset": Key("vec3", [0.0, 0.0, 0.0], "m", "translation applied after scaling"),
    }
    required = ("file",)

    def validate(self, where, triangles=None, scale=1.0, offset=(0.0, 0.0, 0.0)) -> dict:
        tris = load_triangles(triangles, f"{where}.file")
        return {"triangles": tris * float(scale) + _vec3(offset, f"{where}.offset", "m")}

    def add(self, builder, entry, where, base_dir):
        import os
        if entry["file"] is None:
            raise ConfigError(f"{where}.file", None, "is required for a mesh wall")
        path = entry["file"] if os.path.isabs(entry["file"]) else os.path.join(base_dir, entry["file"])
        return builder.add_wall(self.name, entry["name"], entry["material"], entry["velocity"], where,
                                triangles=path, scale=entry["scale"], offset=entry["offset"])

    def table(self, walls):
        return {"mesh_triangles": np.concatenate([w["triangles"] for w in walls]),
                "mesh_of_triangle": np.concatenate([np.full(len(w["triangles"]), k, np.int32)
                                                    for k, w in enumerate(walls)]),
                "mesh_origin": np.array([w["triangles"].reshape(-1, 3).mean(axis=0) for w in walls]),
                "mesh_velocity": np.array([w["velocity"] for w in walls]),
                "mesh_material": np.array([w["mat"] for w in walls], np.int32)}

    def points(self, table):
        return [table["mesh_triangles"].reshape(-1, 3)]

    def near(self, table, x, r, skin):
        # by bounding box
        total = 0
        for m in range(len(table["mesh_origin"])):
            tri = table["mesh_triangles"][table["mesh_of_triangle"] == m].reshape(-1, 3)
            lo, hi = tri.min(axis=0), tri.max(axis=0)
            pad = (r + skin)[:, None]
            total += int(np.count_nonzero(np.all((x > lo - pad) & (x < hi + pad), axis=1)))
        return total

    def reference(self, table, k):
        # the triangles' centroid, where ``position`` starts: the viewer and the VTK export
        # draw the triangles where they are and move them by the displacement from it
        return np.asarray(table["mesh_origin"][k], float)

    def surface(self, table, k, lo, hi, radius=None):
        return drawing.triangles_mesh(table["mesh_triangles"][table["mesh_of_triangle"] == k])


@functools.cache
def _group_class():
    import taichi as ti
    from .group import WallGroup, load

    @ti.func
    def closest_on_triangle(p, a, b, c):
        """Closest point to p on triangle abc (Ericson, Real-Time Collision Detection 5.1.5)."""
        ab = b - a
        ac = c - a
        ap = p - a
        d1 = ab.dot(ap)
        d2 = ac.dot(ap)
        res = a
        done = False
        if d1 <= 0.0 and d2 <= 0.0:
            res = a
            done = True
        if not done:
            bp = p - b
            d3 = ab.dot(bp)
            d4 = ac.dot(bp)
            if d3 >= 0.0 and d4 <= d3:
                res = b
                done = True
            if not done:
                vc = d1 * d4 - d3 * d2
                if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
                    res = a + ab * (d1 / (d1 - d3))
                    done = True
                if not done:
                    cp = p - c
                    d5 = ab.dot(cp)
                    d6 = ac.dot(cp)
                    if d6 >= 0.0 and d5 <= d6:
                        res = c
                        done = True
                    if not done:
                        vb = d5 * d2 - d1 * d6
                        if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
                            res = a + ac * (d2 / (d2 - d6))
                            done = True
                        if not done:
                            va = d3 * d6 - d5 * d4
                            if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
                                res = b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))
                                done = True
                            if not done:
                                denom = 1.0 / (va + vb + vc)
                                res = a + ab * (vb * denom) + ac * (vc * denom)
        return res

    @ti.data_oriented
    class MeshWalls(WallGroup):
        STATE = ("mesh_disp", "mesh_velocity", "mesh_disp_ref")
        STATIC = ("mesh_origin", "mesh_material")
        velocity_field = "mesh_velocity"

        def allocate(self, n_balls, caps):
            n, real, preal = self.count, self.real, self.preal
            tris = self.table["mesh_triangles"]
            self.n_triangles = len(tris)
            self.capacity = int(caps.triangles)       # candidate triangles per ball
            self.tri = ti.Vector.field(3, preal, (self.n_triangles, 3))
            self.tri_mesh = ti.field(ti.i32, self.n_triangles)
            self.mesh_origin = ti.Vector.field(3, preal, n)
            self.mesh_disp = ti.Vector.field(3, preal, n)        # displacement since time zero (m)
            self.mesh_disp_ref = ti.Vector.field(3, preal, n)    # at the last rebuild
            self.mesh_velocity = ti.Vector.field(3, real, n)
            self.mesh_material = ti.field(ti.i32, n)
            nb = max(n_balls, 1)
            self.tri_cand_count = ti.field(ti.i32, nb)
            self.tri_cand = ti.field(ti.i32, (nb, self.capacity))
            self.tri_cand_max = ti.field(ti.i32, ())

        def upload(self):
            super().upload()
            load(self.tri, self.table["mesh_triangles"])
            load(self.tri_mesh, self.table["mesh_of_triangle"])

        def snapshot(self, out):
            super().snapshot(out)
            out["tri_cand_count"] = self.tri_cand_count.to_numpy()
            out["tri_cand"] = self.tri_cand.to_numpy()

        def restore(self, snap):
            super().restore(snap)
            if "tri_cand" not in snap:
                return
            cc, cand = np.asarray(snap["tri_cand_count"]), np.asarray(snap["tri_cand"])
            dst = self.tri_cand.to_numpy()
            if dst.shape[0] == cand.shape[0]:
                k = min(dst.shape[1], cand.shape[1])
                dst[:, :k] = cand[:, :k]
                load(self.tri_cand, dst)
                load(self.tri_cand_count, cc)

        def prepare(self, e, skin):
            return {"triangles": int(self._candidates(e, skin))}

        def position(self, k):
            return np.array(self.mesh_origin[k], float) + np.array(self.mesh_disp[k], float)

        @ti.kernel
        def _candidates(self, e: ti.template(), skin: ti.template()) -> ti.i32:
            """Per ball, the triangles closer than r + skin; returns the largest count found."""
            self.tri_cand_max[None] = 0
            ti.loop_config(serialize=e.serial)
            for i in range(e.n_balls):
                cnt = 0
                xi = e.pos[i]
                reach = e.radius[i] + skin
                for t in range(self.n_triangles):
                    off = self.mesh_disp[self.tri_mesh[t]]
                    c = closest_on_triangle(xi, self.tri[t, 0] + off, self.tri[t, 1] + off, self.tri[t, 2] + off)
                    if (c - xi).norm_sqr() < reach * reach:
                        if cnt < self.capacity:
                            self.tri_cand[i, cnt] = t
                        cnt += 1
                self.tri_cand_count[i] = ti.min(cnt, self.capacity)
                ti.atomic_max(self.tri_cand_max[None], cnt)
            return self.tri_cand_max[None]

        @ti.func
        def contact(self, w, i, x, r):
            off = self.mesh_disp[w]
            best = 1e300
            best_c = x
            delta = -1e300
            n = ti.Vector([0.0, 0.0, 1.0])
            for q in range(self.tri_cand_count[i]):
                t = self.tri_cand[i, q]
                if self.tri_mesh[t] == w:
                    c = closest_on_triangle(x, self.tri[t, 0] + off, self.tri[t, 1] + off, self.tri[t, 2] + off)
                    d2 = ti.cast((c - x).norm_sqr(), self.real)
                    if d2 < best:
                        best = d2
                        best_c = c
            if best < 1e299 and best > 0.0:
                dist = ti.sqrt(best)
                delta = r - dist
                n = ti.cast(best_c - x, self.real) / dist
            return delta, n, self.mesh_velocity[w], self.mesh_material[w]

        @ti.func
        def reference(self, w):
            return self.mesh_origin[w] + self.mesh_disp[w]

        @ti.func
        def move(self, w, dt):
            self.mesh_disp[w] += dt * self.mesh_velocity[w]

        @ti.func
        def travel(self, w):
            return ti.cast((self.mesh_disp[w] - self.mesh_disp_ref[w]).norm(), self.real)

        @ti.func
        def mark(self, w):
            self.mesh_disp_ref[w] = self.mesh_disp[w]

    return MeshWalls


MESH = register(Mesh(_group_class))
