"""Force pass: ball–ball contacts over the half neighbour list, ball–wall contacts.

Each phase is a ``ti.func`` whose loop becomes a parallel task when the step kernel
inlines it. Features absent from the scene (friction, rolling, walls of a kind, two
contact models, energy tracking) are removed at compile time with ``ti.static``.
"""
import taichi as ti

from .contact.response import respond
from .contact.springs import spring, normal_strain_energy
from .walls import closest_on_triangle

E_BODY, E_BOUNDARY, E_DAMPING, E_LOCAL, E_FRICTION = range(5)
S_BALL_CONTACTS, S_WALL_CONTACTS, S_MAX_OVERLAP, S_MAX_FN, S_MAX_RATIO, S_STRAIN = range(6)


class ForceKernels:
    """Mixin of an engine (``@ti.data_oriented``)."""

    @ti.func
    def _respond(self, law, n, delta, r_eff, m_eff, v_rel, v_damp, w_rel, xi, mr, dt):
        return respond(law, n, delta, r_eff, m_eff, v_rel, v_damp, w_rel, xi, mr, dt,
                       ti.static(self.features.linear), ti.static(self.features.hertz), ti.static(self.features.friction), ti.static(self.features.rolling))

    @ti.func
    def _ball_contacts_of_row(self, i, dt):
        """Contacts of ball i with its half-list partners: force (N) and torque (N·m) on i;
        each pair keeps the force and torque on its partner for ``_partner_side``."""
        xi_ = self.pos[i]
        vi = self.vel[i]
        wi = self.omega[i]
        ri = self.radius[i]
        mi = self.mass[i]
        mat_i = self.material[i]
        f_acc = ti.Vector([0.0, 0.0, 0.0])
        t_acc = ti.Vector([0.0, 0.0, 0.0])
        e_d = 0.0
        e_f = 0.0
        for k in range(self.row_start[i], self.row_start[i + 1]):
            j = self.nbr[k]
            dvec = ti.cast(self.pos[j] - xi_, self.real)   # positions may be f64 ("mixed")
            dist = dvec.norm()
            rj = self.radius[j]
            delta = ri + rj - dist
            if ti.static(self.features.bond_links):
                if self._link_active(k):
                    delta = -1.0   # an intact contact bond or Burgers link acts instead
            if delta > 0.0 and dist > 0.0:
                n = dvec * (1.0 / dist)
                arm_i = ri - 0.5 * delta
                arm_j = rj - 0.5 * delta
                v_rel = vi + wi.cross(arm_i * n) - (self.vel[j] + self.omega[j].cross(-arm_j * n))
                w_rel = wi - self.omega[j]
                v_damp = v_rel
                if ti.static(self.features.viscous):
                    v_damp = (self.vel_pred[i] + self.omega_pred[i].cross(arm_i * n)
                              - (self.vel_pred[j] + self.omega_pred[j].cross(-arm_j * n)))
                mj = self.mass[j]
                law = self.laws[mat_i, self.material[j]]
                mr = ti.Vector([0.0, 0.0, 0.0])
                if ti.static(self.features.rolling):
                    mr = self.pair_mr[k]
                force, moment, fn, xi, mr, ed, ef = self._respond(
                    law, n, delta, ri * rj / (ri + rj), mi * mj / (mi + mj), v_rel, v_damp, w_rel,
                    self.pair_xi[k], mr, dt)
                self.pair_xi[k] = xi
                if ti.static(self.features.rolling):
                    self.pair_mr[k] = mr
                self.pair_force[k] = force
                self.pair_torque_j[k] = (arm_j * n).cross(force) - moment
                f_acc += force
                t_acc += (arm_i * n).cross(force) + moment
                e_d += ed
                e_f += ef
            else:
                zero = ti.Vector([0.0, 0.0, 0.0])
                self.pair_xi[k] = zero
                self.pair_force[k] = zero
                self.pair_torque_j[k] = zero
                if ti.static(self.features.rolling):
                    self.pair_mr[k] = zero
        if ti.static(self.features.energy):
            self.energy_acc[i][E_DAMPING] += e_d
            self.energy_acc[i][E_FRICTION] += e_f
        return f_acc, t_acc

    @ti.func
    def _contact_forces(self, dt):
        """One pass over the balls: each adds its half-list contacts and its wall contacts
        to its own force and torque (only its row writes them: plain stores, no atomics)."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            f_acc, t_acc = self._ball_contacts_of_row(i, dt)
            if ti.static(self.features.walls):
                f_w, t_w = self._wall_contacts_of(i, dt)
                f_acc += f_w
                t_acc += t_w
            self.force[i] = self.force[i] + f_acc
            self.torque[i] = self.torque[i] + t_acc

    @ti.func
    def _partner_side(self, j):
        """Force (N) and torque (N·m) on ball j from the pairs where it is the partner,
        gathered through the transposed list."""
        f_acc = ti.Vector([0.0, 0.0, 0.0])
        t_acc = ti.Vector([0.0, 0.0, 0.0])
        for q in range(self.trow_start[j], self.trow_start[j + 1]):
            k = self.tpairs[q]
            f_acc -= self.pair_force[k]
            t_acc += self.pair_torque_j[k]
        return f_acc, t_acc

    @ti.func
    def _gather_partner_sides(self):
        ti.loop_config(serialize=self.serial)
        for j in range(self.n_balls):
            f_acc, t_acc = self._partner_side(j)
            self.force[j] = self.force[j] + f_acc
            self.torque[j] = self.torque[j] + t_acc

    @ti.func
    def wall_geometry(self, i, g):
        """Overlap (m, negative for a gap), unit normal from ball i to wall g, wall velocity
        at the contact point (m/s) and its material (the reference point: ``wall_reference``)."""
        x = self.pos[i]
        r = self.radius[i]
        kind = self.wall_kind[g]
        w = self.wall_local[g]
        delta = -1e300
        n = ti.Vector([0.0, 0.0, 1.0])
        v_wall = ti.Vector([0.0, 0.0, 0.0])
        mat = 0
        if ti.static(self.features.planes > 0):
            if kind == 0:
                nrm = self.plane_normal[w]
                delta = r - ti.cast(x - self.plane_point[w], self.real).dot(nrm)
                n = -nrm
                v_wall = self.plane_velocity[w]
                mat = self.plane_material[w]
        if ti.static(self.features.cylinders > 0):
            if kind == 1:
                a = self.cyl_axis[w]
                rel = ti.cast(x - self.cyl_point[w], self.real)
                h = rel.dot(a)
                radial = rel - h * a
                rho = radial.norm()
                if rho > 0.0 and 0.0 <= h <= self.cyl_length[w]:
                    u = radial / rho
                    if self.cyl_inside[w] == 1:
                        delta = r + rho - self.cyl_radius[w]
                        n = u
                    else:
                        delta = self.cyl_radius[w] + r - rho
                        n = -u
                arm = rel + (r - 0.5 * ti.max(delta, 0.0)) * n    # axis point → contact point
                v_wall = self.cyl_velocity[w] + (self.cyl_spin[w] * a).cross(arm)
                mat = self.cyl_material[w]
        if ti.static(self.features.meshes > 0):
            if kind == 2:
                off = self.mesh_disp[w]
                best = 1e300
                best_c = x
                for q in range(self.tri_cand_count[i]):
                    t = self.tri_cand[i, q]
                    if self.tri_mesh[t] == w:
                        c = closest_on_triangle(x, self.tri[t, 0] + off, self.tri[t, 1] + off,
                                                self.tri[t, 2] + off)
                        d2 = ti.cast((c - x).norm_sqr(), self.real)
                        if d2 < best:
                            best = d2
                            best_c = c
                if best < 1e299 and best > 0.0:
                    dist = ti.sqrt(best)
                    delta = r - dist
                    n = ti.cast(best_c - x, self.real) / dist
                v_wall = self.mesh_velocity[w]
                mat = self.mesh_material[w]
        return delta, n, v_wall, mat

    @ti.func
    def wall_reference(self, g):
        """Reference point (m) of wall g, about which its moment is taken."""
        ref = ti.Vector([0.0, 0.0, 0.0], dt=self.preal)
        kind = self.wall_kind[g]
        w = self.wall_local[g]
        if ti.static(self.features.planes > 0):
            if kind == 0:
                ref = self.plane_point[w]
        if ti.static(self.features.cylinders > 0):
            if kind == 1:
                ref = self.cyl_point[w]
        if ti.static(self.features.meshes > 0):
            if kind == 2:
                ref = self.mesh_origin[w] + self.mesh_disp[w]
        return ref

    @ti.func
    def _wall_contacts_of(self, i, dt):
        """Contacts of ball i with walls: force (N) and torque (N·m) on i. The walls' totals
        are summed from the entries when read (``compute_wall_totals``)."""
        ri = self.radius[i]
        wi = self.omega[i]
        f_acc = ti.Vector([0.0, 0.0, 0.0])
        t_acc = ti.Vector([0.0, 0.0, 0.0])
        for k in range(self.wrow_start[i], self.wrow_start[i + 1]):
            g = self.went_wall[k]
            delta, n, v_wall, mat = self.wall_geometry(i, g)
            zero = ti.Vector([0.0, 0.0, 0.0])
            if delta > 0.0:
                arm = ri - 0.5 * delta
                v_rel = self.vel[i] + wi.cross(arm * n) - v_wall
                v_damp = v_rel
                if ti.static(self.features.viscous):
                    v_damp = self.vel_pred[i] + self.omega_pred[i].cross(arm * n) - v_wall
                law = self.laws[self.material[i], mat]
                mr = zero
                if ti.static(self.features.rolling):
                    mr = self.went_mr[k]
                force, moment, fn, xi, mr, ed, ef = self._respond(
                    law, n, delta, ri, self.mass[i], v_rel, v_damp, wi, self.went_xi[k], mr, dt)
                self.went_xi[k] = xi
                if ti.static(self.features.rolling):
                    self.went_mr[k] = mr
                branch = arm * n
                self.went_force[k] = force
                self.went_branch[k] = branch
                f_acc += force
                t_acc += branch.cross(force) + moment
                if ti.static(self.features.energy):
                    self.energy_acc[i][E_BOUNDARY] += force.dot(v_wall) * dt
                    self.energy_acc[i][E_DAMPING] += ed
                    self.energy_acc[i][E_FRICTION] += ef
            else:
                self.went_xi[k] = zero
                self.went_force[k] = zero
                if ti.static(self.features.rolling):
                    self.went_mr[k] = zero
        return f_acc, t_acc

    @ti.func
    def _strain(self, law, r_eff, delta, xi, mr):
        """Elastic energy (J) stored in one contact: normal, shear and rolling springs."""
        e = normal_strain_energy(law, r_eff, delta, ti.static(self.features.linear), ti.static(self.features.hertz))
        if ti.static(self.features.friction):
            fe, sn, st = spring(law, r_eff, delta, ti.static(self.features.linear), ti.static(self.features.hertz))
            e += 0.5 * st * xi.norm_sqr()
            if ti.static(self.features.rolling):
                kr = st * r_eff * r_eff
                if kr > 0.0:
                    e += 0.5 * mr.norm_sqr() / kr
        return e
