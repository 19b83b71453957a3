"""Engine side of the wall handle: the fields a moving or servo-driven wall needs, the
reading of each wall's current contacts, and the wall travel that forces a list rebuild."""
import taichi as ti

from ..contact.springs import spring

# fields of a wall's motion that change while it runs (saved in snapshots and checkpoints)
MOTION_FIELDS = ["cyl_radius", "cyl_radial_velocity", "plane_point_ref", "cyl_point_ref", "cyl_radius_ref"]


def allocate(e, model, real, preal) -> None:
    """Fields of engine ``e`` for moving walls and the per-wall contact readings."""
    w = model.walls
    nw = max(w.count, 1)
    npl, ncy = max(len(w.plane_point), 1), max(len(w.cyl_point), 1)
    e.cyl_radial_velocity = ti.field(real, ncy)        # dR/dt (m/s)
    # wall positions (m) at the last rebuild: a wall that travelled farther than the skin
    # from them may have reached balls its entries lack
    e.plane_point_ref = ti.Vector.field(3, preal, npl)
    e.cyl_point_ref = ti.Vector.field(3, preal, ncy)
    e.cyl_radius_ref = ti.field(real, ncy)
    # per wall, filled on demand by compute_wall_contacts
    e.wall_contact_count = ti.field(ti.i32, nw)
    e.wall_stiffness_sum = ti.field(real, nw)           # Σ normal tangent stiffness (N/m)
    e.wall_radial_force = ti.field(real, nw)            # cylinders: Σ radial push of the balls (N)


class WallKernels:
    """Mixin of an engine (``@ti.data_oriented``)."""

    @ti.kernel
    def compute_wall_contacts(self):
        """Fill, per wall, the number of touching balls, the sum of their normal tangent
        stiffnesses dF/dδ (N/m; Hertz: 2 E* √(R δ) at the current overlap) and, for a
        cylinder, the sum of the radial components of the forces the balls press it with
        (N; outwards for an inside cylinder, inwards for an outside one). Forces as of the
        last force pass. One serial pass, read on demand (a servo every few steps), so the
        step stays free of atomics on the few wall totals."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            for g in range(self.n_walls):
                self.wall_contact_count[g] = 0
                self.wall_stiffness_sum[g] = 0.0
                self.wall_radial_force[g] = 0.0
            for i in range(self.n_balls):
                ri = self.radius[i]
                for k in range(self.wrow_start[i], self.wrow_start[i + 1]):
                    g = self.went_wall[k]
                    delta, n, v, mat = self.wall_geometry(i, g)
                    if delta > 0.0:
                        fe, sn, st = spring(self.laws[self.material[i], mat], ri, delta, self.features)
                        self.wall_contact_count[g] += 1
                        self.wall_stiffness_sum[g] += sn
                        if ti.static(self.features.cylinders > 0):
                            if self.wall_kind[g] == 1:
                                c = self.wall_local[g]
                                a = self.cyl_axis[c]
                                rel = ti.cast(self.pos[i] - self.cyl_point[c], self.real)
                                radial = rel - rel.dot(a) * a
                                rho = radial.norm()
                                if rho > 0.0:
                                    side = ti.select(self.cyl_inside[c] == 1, 1.0, -1.0)
                                    # the wall takes −(force on the ball)
                                    self.wall_radial_force[g] += -side * self.went_force[k].dot(radial / rho)

    @ti.kernel
    def mark_wall_references(self):
        """Remember where the planes and cylinders are at this rebuild (``wall_travel``)."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            for p in range(self.features.planes):
                self.plane_point_ref[p] = self.plane_point[p]
            for c in range(self.features.cylinders):
                self.cyl_point_ref[c] = self.cyl_point[c]
                self.cyl_radius_ref[c] = self.cyl_radius[c]

    @ti.func
    def wall_travel_threshold(self, thr):
        """``thr`` (m) lowered to the skin less the farthest a plane (towards its balls) or a
        cylinder (its axis point plus its change of radius) has travelled since the last
        rebuild: a ball that moved d and a wall that moved t meet unlisted only if
        d + t > skin. Unrolled over the few walls; nothing in scenes without them."""
        if ti.static(self.features.planes > 0):
            for p in ti.static(range(self.features.planes)):
                t = ti.cast(self.plane_point[p] - self.plane_point_ref[p], self.real).dot(self.plane_normal[p])
                thr = ti.min(thr, self.skin - t)
        if ti.static(self.features.cylinders > 0):
            for c in ti.static(range(self.features.cylinders)):
                t = (ti.cast(self.cyl_point[c] - self.cyl_point_ref[c], self.real).norm()
                     + ti.abs(self.cyl_radius[c] - self.cyl_radius_ref[c]))
                thr = ti.min(thr, self.skin - t)
        return thr
