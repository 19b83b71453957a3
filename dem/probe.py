"""Readings that need a pass over the state: kinetic energy, health, critical time step."""
import taichi as ti

from . import pairtable
from .contact.springs import spring
from .rigid import world_angular_velocity
from .forces import S_BALL_CONTACTS, S_WALL_CONTACTS, S_MAX_OVERLAP, S_MAX_FN, S_MAX_RATIO, S_STRAIN

# rotational inertia factor of a solid sphere's tangential mode: 1 + m r² / I
SPHERE_TANGENTIAL = 3.5
# reductions over the balls run in this many blocks, each into locals, then once into the total
REDUCE_BLOCKS = 64


class ProbeKernels:
    """Mixin of an engine (``@ti.data_oriented``)."""

    @ti.kernel
    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy (J) of free balls and clumps."""
        e = 0.0
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            if self._is_free(i):
                e += 0.5 * self.mass[i] * self.vel[i].norm_sqr()
                e += 0.5 * self.omega[i].norm_sqr() / self.inv_inertia[i]
        if ti.static(self.features.clumps):
            ti.loop_config(serialize=self.serial)
            for c in range(self.n_clumps):
                w = world_angular_velocity(self.clump_quat[c], self.clump_L[c], self.clump_inv_inertia[c])
                e += 0.5 * self.clump_mass[c] * self.clump_vel[c].norm_sqr() + 0.5 * self.clump_L[c].dot(w)
        return e

    @ti.kernel
    def compute_wall_totals(self):
        """Fill ``wall_force`` (N) and ``wall_moment`` (N·m, about each wall's reference
        point) from the ball–wall entries of the last force pass. Kept out of the force
        pass: two threads adding into the same few walls cost about a tenth of a step."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            self._sum_wall_totals()

    @ti.func
    def _sum_wall_totals(self):
        zero = ti.Vector([0.0, 0.0, 0.0])
        for g in range(self.n_walls):
            self.walls.wall_force[g] = zero
            self.walls.wall_moment[g] = zero
        for i in range(self.n_balls):
            for k in range(self.walls.wrow_start[i], self.walls.wrow_start[i + 1]):
                g = self.walls.went_wall[k]
                f = self.walls.went_force[k]
                m = zero
                if ti.static(self.features.rolling):
                    m = self.walls.went_mr[k]
                self.walls.wall_force[g] -= f
                lever = ti.cast(self.pos[i] - self.wall_reference(g), self.real) + self.walls.went_branch[k]
                self.walls.wall_moment[g] -= lever.cross(f) + m

    @ti.func
    def _block(self, b):
        """Balls lo … hi−1 of reduction block b (of REDUCE_BLOCKS)."""
        return b * self.n_balls // REDUCE_BLOCKS, (b + 1) * self.n_balls // REDUCE_BLOCKS

    @ti.kernel
    def compute_contact_stats(self):
        """Fill ``stats``: contact counts, max overlap (m), max normal force (N), max overlap
        over radius and the strain energy (J) of the current contacts. Kept out of the force
        pass; each block of balls reduces into locals and meets the shared totals once
        (an atomic per contact on the same few addresses made two threads 20 × slower)."""
        for k in range(8):
            self.stats[k] = 0.0
        ti.loop_config(serialize=self.serial)
        for b in range(REDUCE_BLOCKS):
            lo, hi = self._block(b)
            n_ball, n_wall, max_ov, max_fn, max_ratio, strain = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            for i in range(lo, hi):
                ri = self.radius[i]
                for k in range(self.row_start[i], self.row_start[i + 1]):
                    j = self.nbr[k]
                    rj = self.radius[j]
                    dvec = ti.cast(self.pos[j] - self.pos[i], self.real)
                    dist = dvec.norm()
                    delta = ri + rj - dist
                    if ti.static(self.features.bond_links):
                        if self._link_active(k):
                            delta = -1.0   # counted with the bonds
                    if delta > 0.0 and dist > 0.0:
                        mr = ti.Vector([0.0, 0.0, 0.0])
                        if ti.static(self.features.rolling):
                            mr = pairtable.get(self.pair_mr, k)
                        n_ball += 1.0
                        max_ov = ti.max(max_ov, delta)
                        max_fn = ti.max(max_fn, -pairtable.get(self.pair_force, k).dot(dvec / dist))
                        max_ratio = ti.max(max_ratio, delta / ti.min(ri, rj))
                        strain += self._strain(self.laws[self.material[i], self.material[j]], ri * rj / (ri + rj),
                                               delta, pairtable.get(self.pair_xi, k), mr)
                for k in range(self.walls.wrow_start[i], self.walls.wrow_start[i + 1]):
                    delta, n, v, mat = self.wall_geometry(i, self.walls.went_wall[k])
                    if delta > 0.0:
                        mr = ti.Vector([0.0, 0.0, 0.0])
                        if ti.static(self.features.rolling):
                            mr = self.walls.went_mr[k]
                        n_wall += 1.0
                        max_ov = ti.max(max_ov, delta)
                        max_fn = ti.max(max_fn, -self.walls.went_force[k].dot(n))
                        max_ratio = ti.max(max_ratio, delta / ri)
                        strain += self._strain(self.laws[self.material[i], mat], ri, delta, self.walls.went_xi[k], mr)
            self.stats[S_BALL_CONTACTS] += n_ball
            self.stats[S_WALL_CONTACTS] += n_wall
            ti.atomic_max(self.stats[S_MAX_OVERLAP], max_ov)
            ti.atomic_max(self.stats[S_MAX_FN], max_fn)
            ti.atomic_max(self.stats[S_MAX_RATIO], max_ratio)
            self.stats[S_STRAIN] += strain

    @ti.kernel
    def contact_critical_step(self) -> float:
        """Smallest critical step (s) of the current ball–ball and ball–wall contacts:
        min √(m*/sn) and √(m*/(3.5 st)), and of the intact bonds; 1e300 when nothing touches."""
        self.scratch[0] = 1e300
        ti.loop_config(serialize=self.serial)
        for b in range(REDUCE_BLOCKS):
            lo, hi = self._block(b)
            crit = 1e300
            for i in range(lo, hi):
                ri = self.radius[i]
                mi = self.mass[i]
                for k in range(self.row_start[i], self.row_start[i + 1]):
                    j = self.nbr[k]
                    rj = self.radius[j]
                    delta = ri + rj - ti.cast(self.pos[j] - self.pos[i], self.real).norm()
                    if delta > 0.0:
                        m_eff = mi * self.mass[j] / (mi + self.mass[j])
                        law = self.laws[self.material[i], self.material[j]]
                        fe, sn, st = spring(law, ri * rj / (ri + rj), delta, self.features)
                        crit = ti.min(crit, self._crit(m_eff, sn, st))
                for k in range(self.walls.wrow_start[i], self.walls.wrow_start[i + 1]):
                    delta, n, v, mat = self.wall_geometry(i, self.walls.went_wall[k])
                    if delta > 0.0:
                        law = self.laws[self.material[i], mat]
                        fe, sn, st = spring(law, ri, delta, self.features)
                        crit = ti.min(crit, self._crit(mi, sn, st))
            ti.atomic_min(self.scratch[0], crit)
        if ti.static(self.features.bonds):
            self._bond_critical()
        return self.scratch[0]

    @ti.func
    def _crit(self, m_eff, sn, st):
        dt = 1e300
        if sn > 0.0:
            dt = ti.sqrt(m_eff / sn)
        if ti.static(self.features.friction):
            if st > 0.0:
                dt = ti.min(dt, ti.sqrt(m_eff / (SPHERE_TANGENTIAL * st)))
        return dt
