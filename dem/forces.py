"""Force pass: ball–ball contacts over the half neighbour list, ball–wall contacts.

The pair pass evaluates ``lanes`` pairs per iteration (4 on the CPU, 1 on a GPU, whose
threads are lanes already) and leaves each pair's result in the pair table; every ball then
gathers its own side (row, transposed row and wall contacts) in the final kick. Each phase
is a ``ti.func`` whose loop becomes a parallel task when the step kernel inlines it.
Features absent from the scene (contact laws, walls of a kind, two spring models,
several materials, energy tracking) are removed at compile time with ``ti.static``.
"""
import taichi as ti

from . import pairtable

from .contact.lanes import scale, norm_sqr, cross, pick, column, one_lane
from .contact import rolling
from .contact.registry import used_addons
from .contact.response import respond
from .contact.springs import spring, normal_strain_energy

E_BODY, E_BOUNDARY, E_DAMPING, E_LOCAL, E_FRICTION = range(5)
S_BALL_CONTACTS, S_WALL_CONTACTS, S_MAX_OVERLAP, S_MAX_FN, S_MAX_RATIO, S_STRAIN = range(6)


class ForceKernels:
    """Mixin of an engine (``@ti.data_oriented``)."""

    @ti.func
    def _respond(self, law, n, delta, r_eff, m_eff, v_rel, v_damp, w_rel, xi, mr, dt):
        return respond(law, n, delta, r_eff, m_eff, v_rel, v_damp, w_rel, xi, mr, dt, self.features)

    @ti.func
    def _pair_forces(self, dt, L: ti.template()):
        """Ball–ball contacts over the half list, L pairs per iteration (see
        ``contact.lanes``). Each pair keeps the force on its ball i (N), n × F (N), half its
        overlap (m) and, when tracked, its dashpot and slider work (J); both balls gather
        their sides from these in ``_ball_side`` (plain stores here, no atomics)."""
        total = self.n_pairs[None]
        ti.loop_config(serialize=self.serial)
        for q in range((total + L - 1) // L):
            # the last group's spare lanes repeat the last pair: same inputs, same stores
            ks = ti.Vector([ti.min(q * L + l, total - 1) for l in ti.static(range(L))])
            zero = ti.Matrix.zero(self.real, 3, L)
            ii = ti.Vector([self.pair_ball[ks[l]] for l in ti.static(range(L))])
            jj = ti.Vector([self.nbr[ks[l]] for l in ti.static(range(L))])
            # positions may be f64 ("mixed"): the difference is taken before the cast
            dvec = ti.Matrix.cols([ti.cast(self.pos[jj[l]] - self.pos[ii[l]], self.real) for l in ti.static(range(L))])
            vi = ti.Matrix.cols([self.vel[ii[l]] for l in ti.static(range(L))])
            vj = ti.Matrix.cols([self.vel[jj[l]] for l in ti.static(range(L))])
            wi = ti.Matrix.cols([self.omega[ii[l]] for l in ti.static(range(L))])
            wj = ti.Matrix.cols([self.omega[jj[l]] for l in ti.static(range(L))])
            xi_h = pairtable.get_group(self.pair_xi, q, ks)
            mr_h = zero
            if ti.static(self.features.rolling):
                mr_h = pairtable.get_group(self.pair_mr, q, ks)
            ri = ti.Vector([self.radius[ii[l]] for l in ti.static(range(L))])
            rj = ti.Vector([self.radius[jj[l]] for l in ti.static(range(L))])
            mi = ti.Vector([self.mass[ii[l]] for l in ti.static(range(L))])
            mj = ti.Vector([self.mass[jj[l]] for l in ti.static(range(L))])
            linked = ti.Vector.zero(ti.i32, L)
            if ti.static(self.features.bond_links):
                # an intact contact bond or Burgers link acts instead
                linked = ti.Vector([self._link_active(ks[l]) for l in ti.static(range(L))])
            mat_i = ti.Vector.zero(ti.i32, L)
            mat_j = ti.Vector.zero(ti.i32, L)
            if ti.static(self.n_materials > 1):
                mat_i = ti.Vector([self.material[ii[l]] for l in ti.static(range(L))])
                mat_j = ti.Vector([self.material[jj[l]] for l in ti.static(range(L))])
            law = self._lane_laws(mat_i, mat_j)
            dist = ti.sqrt(norm_sqr(dvec))
            delta = ri + rj - dist
            contact = (delta > 0.0) & (dist > 0.0) & (linked == 0)
            overlap = ti.select(contact, delta, 0.0)
            n = scale(1.0 / ti.max(dist, 1e-30), dvec)
            arm_i = ri - 0.5 * overlap
            arm_j = rj - 0.5 * overlap
            # ω_i × (arm_i n) + ω_j × (arm_j n): both contact points' spin velocities at once
            v_rel = vi - vj + cross(scale(arm_i, wi) + scale(arm_j, wj), n)
            v_damp = v_rel
            if ti.static(self.features.viscous):
                vpi = ti.Matrix.cols([self.vel_pred[ii[l]] for l in ti.static(range(L))])
                vpj = ti.Matrix.cols([self.vel_pred[jj[l]] for l in ti.static(range(L))])
                wpi = ti.Matrix.cols([self.omega_pred[ii[l]] for l in ti.static(range(L))])
                wpj = ti.Matrix.cols([self.omega_pred[jj[l]] for l in ti.static(range(L))])
                v_damp = vpi - vpj + cross(scale(arm_i, wpi) + scale(arm_j, wpj), n)
            force, moment, fn, xi, mr, ed, ef = self._respond(
                law, n, overlap, ri * rj / (ri + rj), mi * mj / (mi + mj), v_rel, v_damp, wi - wj,
                xi_h, mr_h, dt)
            force = pick(contact, force, zero)
            xi = pick(contact, xi, zero)
            nxf = cross(n, force)
            pairtable.put_group(self.pair_xi, q, ks, xi)
            pairtable.put_group(self.pair_force, q, ks, force)
            pairtable.put_group(self.pair_nxf, q, ks, nxf)
            pairtable.put_group(self.pair_half_overlap, q, ks, ti.Matrix.rows([0.5 * overlap]))
            if ti.static(self.features.rolling):
                pairtable.put_group(self.pair_mr, q, ks, pick(contact, mr, zero))
            if ti.static(self.features.energy):
                pairtable.put_group(self.pair_work, q, ks, ti.Matrix.rows([ti.select(contact, ed, 0.0),
                                                                          ti.select(contact, ef, 0.0)]))

    @ti.func
    def _lane_laws(self, mat_i, mat_j):
        """The pair laws of a group of pairs: the one row of a one-material scene (read once
        for all lanes), else ncol × L, a row per lane."""
        if ti.static(self.n_materials == 1):
            return self.laws[0, 0]
        else:
            law = ti.Matrix.zero(self.real, self.laws.n, mat_i.n)
            for l in ti.static(range(mat_i.n)):
                row = self.laws[mat_i[l], mat_j[l]]
                for c in ti.static(range(self.laws.n)):
                    law[c, l] = row[c]
            return law

    @ti.func
    def _ball_side(self, i, dt):
        """Force (N) and torque (N·m) on ball i from its contacts: its pairs as ball i (its
        row), as partner (through the transposed list) and its wall contacts; and for the
        health check (``_note_peaks``) half the overlap (m) of its deepest contact and
        that contact's code (``_pair_code``; a wall: −1 − its index)."""
        ri = self.radius[i]
        f_acc = ti.Vector([0.0, 0.0, 0.0])
        t_acc = ti.Vector([0.0, 0.0, 0.0])
        work = ti.Vector([0.0, 0.0])
        # the deepest contact, by selects: branches in the gather and kick cost up to 10 %
        deep, code = 0.0, 0
        for k in range(self.row_start[i], self.row_start[i + 1]):
            h = pairtable.get(self.pair_half_overlap, k)[0]
            f_acc += pairtable.get(self.pair_force, k)
            # (arm n) × F with the arm r − δ/2 of this ball
            t_acc += (ri - h) * pairtable.get(self.pair_nxf, k)
            code = ti.select(h > deep, self._pair_code(k, 0), code)
            deep = ti.max(deep, h)
            if ti.static(self.features.rolling):
                t_acc += pairtable.get(self.pair_mr, k)
            if ti.static(self.features.energy):
                work += pairtable.get(self.pair_work, k)   # each pair's work is booked to its ball i
        for q in range(self.trow_start[i], self.trow_start[i + 1]):
            k = self.tpairs[q]
            h = pairtable.get(self.pair_half_overlap, k)[0]
            f_acc -= pairtable.get(self.pair_force, k)
            t_acc += (ri - h) * pairtable.get(self.pair_nxf, k)
            code = ti.select(h > deep, self._pair_code(k, 1), code)
            deep = ti.max(deep, h)
            if ti.static(self.features.rolling):
                t_acc -= pairtable.get(self.pair_mr, k)
        if ti.static(self.features.energy):
            self.energy_acc[i][E_DAMPING] += work[0]
            self.energy_acc[i][E_FRICTION] += work[1]
        if ti.static(self.features.walls):
            f_w, t_w, wall_deep, wall_g = self._wall_contacts_of(i, dt)
            f_acc += f_w
            t_acc += t_w
            code = ti.select(wall_deep > deep, -1 - wall_g, code)
            deep = ti.max(deep, wall_deep)
        return f_acc, t_acc, deep, code

    @ti.func
    def _pair_code(self, k, side):
        """Code of pair entry k seen from its row ball (side 0) or its partner (side 1), for
        ``peak`` until ``resolve_peak_partners`` names the ball: below −n_walls."""
        return -1 - ti.static(self.n_walls) - 2 * k - side

    @ti.func
    def _note_peaks(self, i, deep, code, travel2):
        """Raise ball i's health peaks (``state.allocate``: ``peak``) with half the overlap
        (m) of its deepest contact and its code (from ``_ball_side``) and the square of its
        displacement this step (m²): one load, two maxima, a select and one store per ball,
        without a branch (a branch, or the code in a field of its own, cost 3–10 % of a step)."""
        p = self.peak[i]
        h = 2.0 * deep
        self.peak[i] = ti.Vector([ti.max(p[0], h), ti.max(p[1], travel2), ti.select(h > p[0], code, p[2])],
                                 dt=ti.f64)

    @ti.kernel
    def resolve_peak_partners(self):
        """Turn the pair codes in ``peak`` into the partners' scene indices, while the
        pair table they point into is still the one they were taken from (before a
        rebuild renumbers it, and before the peaks are read)."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            c = ti.cast(self.peak[i][2], ti.i32)
            if c < -ti.static(self.n_walls):
                e = -1 - ti.static(self.n_walls) - c
                k = e // 2
                slot = self.nbr[k]
                if e % 2 == 1:
                    slot = self.pair_ball[k]
                self.peak[i][2] = ti.cast(self.ball_id[slot], ti.f64)

    @ti.func
    def _gather_ball_sides(self, dt):
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            f_acc, t_acc, deep, code = self._ball_side(i, dt)
            self.force[i] = self.force[i] + f_acc
            self.torque[i] = self.torque[i] + t_acc
            self._note_peaks(i, deep, code, 0.0)

    @ti.func
    def wall_geometry(self, i, g):
        """Overlap (m, negative for a gap), unit normal from ball i to wall g, wall velocity
        at the contact point (m/s) and its material (the reference point: ``wall_reference``).
        One branch per wall kind in the scene (``WallGroup.contact``), unrolled at compile time."""
        x = self.pos[i]
        r = self.radius[i]
        kind = self.walls.wall_kind[g]
        w = self.walls.wall_local[g]
        delta = -1e300
        n = ti.Vector([0.0, 0.0, 1.0])
        v_wall = ti.Vector([0.0, 0.0, 0.0])
        mat = 0
        for grp in ti.static(self.walls.groups):
            if kind == ti.static(grp.code):
                delta, n, v_wall, mat = grp.contact(w, i, x, r)
        return delta, n, v_wall, mat

    @ti.func
    def wall_reference(self, g):
        """Reference point (m) of wall g, about which its moment is taken."""
        ref = ti.Vector([0.0, 0.0, 0.0], dt=self.preal)
        kind = self.walls.wall_kind[g]
        w = self.walls.wall_local[g]
        for grp in ti.static(self.walls.groups):
            if kind == ti.static(grp.code):
                ref = grp.reference(w)
        return ref

    @ti.func
    def _wall_contacts_of(self, i, dt):
        """Contacts of ball i with walls: force (N) and torque (N·m) on i, half the deepest
        overlap (m) and its wall. The walls' totals are summed from the entries when read
        (``compute_wall_totals``)."""
        ri = self.radius[i]
        wi = self.omega[i]
        f_acc = ti.Vector([0.0, 0.0, 0.0])
        t_acc = ti.Vector([0.0, 0.0, 0.0])
        deep, deep_g = 0.0, 0
        for k in range(self.walls.wrow_start[i], self.walls.wrow_start[i + 1]):
            g = self.walls.went_wall[k]
            delta, n, v_wall, mat = self.wall_geometry(i, g)
            zero = ti.Vector([0.0, 0.0, 0.0])
            if delta > 0.0:
                deep_g = ti.select(0.5 * delta > deep, g, deep_g)
                deep = ti.max(deep, 0.5 * delta)
                arm = ri - 0.5 * delta
                v_rel = self.vel[i] + wi.cross(arm * n) - v_wall
                v_damp = v_rel
                if ti.static(self.features.viscous):
                    v_damp = self.vel_pred[i] + self.omega_pred[i].cross(arm * n) - v_wall
                law = self.laws[self.material[i], mat]
                mr = zero
                if ti.static(self.features.rolling):
                    mr = self.walls.went_mr[k]
                f1, m1, fn1, xi1, mr1, ed1, ef1 = self._respond(
                    law, one_lane(n), ti.Vector([delta]), ti.Vector([ri]), ti.Vector([self.mass[i]]),
                    one_lane(v_rel), one_lane(v_damp), one_lane(wi), one_lane(self.walls.went_xi[k]), one_lane(mr), dt)
                force, moment, xi, mr = column(f1, 0), column(m1, 0), column(xi1, 0), column(mr1, 0)
                ed, ef = ed1[0], ef1[0]
                self.walls.went_xi[k] = xi
                if ti.static(self.features.rolling):
                    self.walls.went_mr[k] = mr
                branch = arm * n
                self.walls.went_force[k] = force
                self.walls.went_branch[k] = branch
                f_acc += force
                t_acc += branch.cross(force) + moment
                if ti.static(self.features.energy):
                    self.energy_acc[i][E_BOUNDARY] += force.dot(v_wall) * dt
                    self.energy_acc[i][E_DAMPING] += ed
                    self.energy_acc[i][E_FRICTION] += ef
            else:
                self.walls.went_xi[k] = zero
                self.walls.went_force[k] = zero
                if ti.static(self.features.rolling):
                    self.walls.went_mr[k] = zero
        return f_acc, t_acc, deep, deep_g

    @ti.func
    def _strain(self, law, r_eff, delta, xi, mr):
        """Elastic energy (J) stored in one contact: normal, shear and rolling springs, and the
        potential of added normal forces (cohesion's is negative)."""
        e = normal_strain_energy(law, r_eff, delta, self.features)
        for a in ti.static(used_addons(self.features, "normal_force")):
            e += a.ti.energy(law, r_eff, delta)
        if ti.static(self.features.friction):
            fe, sn, st = spring(law, r_eff, delta, self.features)
            e += 0.5 * st * xi.norm_sqr()
            if ti.static(self.features.rolling):
                e += rolling.LAW.ti.energy(st, r_eff, mr)
        return e
