"""Engine side of the wall handle: the reading of each wall's current contacts, and the
wall travel that forces a list rebuild, over the wall kinds in the scene."""
import taichi as ti

from ..contact.springs import spring


class WallKernels:
    """Mixin of an engine (``@ti.data_oriented``)."""

    @ti.kernel
    def compute_wall_readings(self):
        """Fill, per wall, the number of touching balls, the sum of their normal tangent
        stiffnesses dF/dδ (N/m; Hertz: 2 E* √(R δ) at the current overlap), for a radial
        kind (cylinder) the sum of the radial components of the forces the balls press it
        with (N; outwards for an inside cylinder, inwards for an outside one), and the
        totals of ``compute_wall_totals`` (force N, moment N·m), all as of the last force
        pass, packed per wall into ``wall_readings`` (count, stiffness sum, radial force,
        force xyz, moment xyz). One serial pass, read on demand (a servo every few steps),
        so the step stays free of atomics on the few wall totals; one launch and one copy
        to numpy, because on small scenes each launch and copy cost as much as the passes
        themselves (a third of a servo-controlled triaxial step on 1 400 balls before)."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            self._sum_wall_contacts()
            self._sum_wall_totals()
            for g in range(self.n_walls):
                self.walls.wall_readings[g, 0] = ti.cast(self.walls.wall_contact_count[g], self.real)
                self.walls.wall_readings[g, 1] = self.walls.wall_stiffness_sum[g]
                self.walls.wall_readings[g, 2] = self.walls.wall_radial_force[g]
                for c in ti.static(range(3)):
                    self.walls.wall_readings[g, 3 + c] = self.walls.wall_force[g][c]
                    self.walls.wall_readings[g, 6 + c] = self.walls.wall_moment[g][c]

    @ti.func
    def _sum_wall_contacts(self):
        for g in range(self.n_walls):
            self.walls.wall_contact_count[g] = 0
            self.walls.wall_stiffness_sum[g] = 0.0
            self.walls.wall_radial_force[g] = 0.0
        for i in range(self.n_balls):
            ri = self.radius[i]
            for k in range(self.walls.wrow_start[i], self.walls.wrow_start[i + 1]):
                g = self.walls.went_wall[k]
                delta, n, v, mat = self.wall_geometry(i, g)
                if delta > 0.0:
                    fe, sn, st = spring(self.laws[self.material[i], mat], ri, delta, self.features)
                    self.walls.wall_contact_count[g] += 1
                    self.walls.wall_stiffness_sum[g] += sn
                    for grp in ti.static(self.walls.groups):
                        if ti.static(grp.radial):
                            if self.walls.wall_kind[g] == ti.static(grp.code):
                                self.walls.wall_radial_force[g] += grp.radial_push(self.walls.wall_local[g], self.pos[i],
                                                                               self.walls.went_force[k])

    @ti.func
    def wall_travel_threshold(self, thr):
        """``thr`` (m) lowered to the skin less the farthest a wall has travelled (towards
        its balls) since the last rebuild (``WallGroup.travel``): a ball that moved d and a
        wall that moved t meet unlisted only if d + t > skin. Unrolled over the few walls;
        nothing in scenes without them."""
        for grp in ti.static(self.walls.groups):
            for w in ti.static(range(grp.count)):
                thr = ti.min(thr, self.skin - grp.travel(w))
        return thr
