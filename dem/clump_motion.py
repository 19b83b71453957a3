"""Rigid clumps in the time step: gather member forces, integrate the clump, place members.

Members are ordinary balls in the contact passes. Per step a clump (1) takes the half
kick and drift of velocity Verlet for its centroid, turns by the free rotation of its
half-step angular momentum (``rigid.free_rotation``), and sets its members' positions and
velocities rigidly; (2) after the force pass sums its members' forces and moments about
its centroid, applies local damping to the sums, and takes the second half kick.
Members never touch each other: the broad phase leaves pairs of one clump out.
"""
import taichi as ti

from .forces import E_BODY, E_LOCAL
from .rigid import free_rotation, quat_matrix, world_angular_velocity


class ClumpKernels:
    """Mixin of an engine (``@ti.data_oriented``); used only when the scene has clumps."""

    @ti.func
    def _place_members(self, c, x, v, w, R, vp, wp):
        """Members of clump c rigidly at x + R·offset with velocity v + ω × r; in viscous
        scenes also their end-of-step velocities (vp, wp) for the dashpots."""
        for s in range(self.clump_first[c], self.clump_first[c + 1]):
            k = self.slot_of[s]
            r = R @ self.member_offset[k]
            self.pos[k] = x + r
            self.vel[k] = v + w.cross(r)
            self.omega[k] = w
            if ti.static(self.features.viscous):
                self.vel_pred[k] = vp + wp.cross(r)
                self.omega_pred[k] = wp

    @ti.func
    def _clump_kick_drift(self, dt):
        g = self.gravity[None]
        ti.loop_config(serialize=self.serial)
        for c in range(self.n_clumps):
            F = self.clump_force[c]
            T = self.clump_torque[c]
            inv_m = self.clump_inv_mass[c]
            inv_i = self.clump_inv_inertia[c]
            v = self.clump_vel[c] + 0.5 * dt * F * inv_m
            L = self.clump_L[c] + 0.5 * dt * T
            x = self.clump_pos[c] + dt * v
            q = free_rotation(self.clump_quat[c], L, inv_i, dt)
            R = quat_matrix(q)
            w = world_angular_velocity(q, L, inv_i)
            self.clump_pos[c] = x
            self.clump_vel[c] = v
            self.clump_quat[c] = q
            self.clump_L[c] = L
            self.clump_omega[c] = w
            # dashpots see the velocity predicted for the end of the step
            vp = v
            wp = w
            if ti.static(self.features.viscous):
                vp = v + 0.5 * dt * F * inv_m
                wp = world_angular_velocity(q, L + 0.5 * dt * T, inv_i)
            self._place_members(c, x, v, w, R, vp, wp)
            body = self.clump_mass[c] * g
            self.clump_force[c] = body
            self.clump_torque[c] = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(self.features.energy):
                self.energy_acc[self.slot_of[self.clump_first[c]]][E_BODY] += body.dot(v) * dt

    @ti.func
    def _clump_gather(self, c):
        """Total force (N) and moment about the centroid (N·m) on clump c: its own
        (gravity) plus its members' contact forces and moments."""
        F = self.clump_force[c]
        T = self.clump_torque[c]
        x = self.clump_pos[c]
        for s in range(self.clump_first[c], self.clump_first[c + 1]):
            k = self.slot_of[s]
            f = self.force[k]
            F += f
            T += ti.cast(self.pos[k] - x, self.real).cross(f) + self.torque[k]
        return F, T

    @ti.func
    def _clump_final_kick(self, dt, alpha):
        ti.loop_config(serialize=self.serial)
        for c in range(self.n_clumps):
            F, T = self._clump_gather(c)
            v = self.clump_vel[c]
            w = self.clump_omega[c]
            if ti.static(self.features.local_damping):
                Fd = -alpha * ti.abs(F) * ti.math.sign(v)
                Td = -alpha * ti.abs(T) * ti.math.sign(w)
                F += Fd
                T += Td
                if ti.static(self.features.energy):
                    self.energy_acc[self.slot_of[self.clump_first[c]]][E_LOCAL] += -(Fd.dot(v) + Td.dot(w)) * dt
            self.clump_force[c] = F
            self.clump_torque[c] = T
            v = v + 0.5 * dt * F * self.clump_inv_mass[c]
            L = self.clump_L[c] + 0.5 * dt * T
            w = world_angular_velocity(self.clump_quat[c], L, self.clump_inv_inertia[c])
            self.clump_vel[c] = v
            self.clump_L[c] = L
            self.clump_omega[c] = w
            # members' velocities at the end of the step, for readings and health checks
            x = self.clump_pos[c]
            for s in range(self.clump_first[c], self.clump_first[c + 1]):
                k = self.slot_of[s]
                self.vel[k] = v + w.cross(ti.cast(self.pos[k] - x, self.real))
                self.omega[k] = w

    @ti.func
    def _clump_prime_start(self):
        g = self.gravity[None]
        ti.loop_config(serialize=self.serial)
        for c in range(self.n_clumps):
            self.clump_force[c] = self.clump_mass[c] * g
            self.clump_torque[c] = ti.Vector([0.0, 0.0, 0.0])

    @ti.func
    def _clump_prime_end(self):
        ti.loop_config(serialize=self.serial)
        for c in range(self.n_clumps):
            F, T = self._clump_gather(c)
            self.clump_force[c] = F
            self.clump_torque[c] = T
