"""Time integration: velocity Verlet (kick–drift–force–kick) with PFC local damping;
clumps move as rigid bodies (``clump_motion``).

A step is ``kick_drift`` (first half kick and drift) then ``advance`` (walls, forces,
final half kick), which returns 1 when the neighbour list must be rebuilt before the next
step. Between two steps whose state nobody reads, ``advance`` runs on from the final half
kick of one step into the first half kick and drift of the next (``fuse``) in the same
pass over the balls: the same arithmetic in the same order, and a run's step is one
kernel launch with one loop over the balls instead of two (scenes without clumps).
"""
import taichi as ti

from .forces import E_BODY, E_LOCAL


class IntegratorKernels:
    """Mixin of an engine (``@ti.data_oriented``)."""

    @ti.func
    def _kick_drift_ball(self, i, v, w, F, T, dt, g):
        """First half kick of free ball i from velocity v (m/s) and spin w (rad/s) with the
        last pass's force F (N) and torque T (N·m), drift by dt (s), and its force reset to
        its body force for the coming pass; returns the new position (m)."""
        v = v + 0.5 * dt * F * self.inv_mass[i]
        dw = 0.5 * dt * T * self.inv_inertia[i]
        if ti.static(self.features.viscous):
            # dashpots see the velocity at the end of the step, not the half-step one,
            # so their work is second-order accurate in dt
            self.vel_pred[i] = v + 0.5 * dt * F * self.inv_mass[i]
            self.omega_pred[i] = w + 2.0 * dw
        self.omega[i] = w + dw
        x = self.pos[i] + dt * v
        self.pos[i] = x
        self.vel[i] = v
        body = self._body_force(i, g)
        self.force[i] = body
        self.torque[i] = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.features.energy):
            self.energy_acc[i][E_BODY] += body.dot(v) * dt
        return x

    @ti.func
    def _body_force(self, i, g):
        """Gravity (g: m/s²) and any applied body force on free ball i (N)."""
        body = self.mass[i] * g
        if ti.static(self.features.body_forces):
            body += self.body_force[i]
        return body

    @ti.func
    def _kick_drift(self, dt):
        g = self.gravity[None]
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            if self._is_free(i):
                self._kick_drift_ball(i, self.vel[i], self.omega[i], self.force[i], self.torque[i], dt, g)
            else:
                # a clump member: its clump moves it and carries gravity
                self.force[i] = ti.Vector([0.0, 0.0, 0.0])
                self.torque[i] = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.features.clumps):
            self._clump_kick_drift(dt)

    @ti.func
    def _is_free(self, i):
        """True for a ball that is not a clump member (always, in scenes without clumps)."""
        free = True
        if ti.static(self.features.clumps):
            free = self.ball_clump[i] < 0
        return free

    @ti.func
    def _move_walls(self, dt):
        """Each wall kind moves its walls (``WallGroup.move``); nothing without walls."""
        if ti.static(len(self.walls.groups) > 0):
            ti.loop_config(serialize=True)
            for _ in range(1):
                for grp in ti.static(self.walls.groups):
                    for w in range(grp.count):
                        grp.move(w, dt)

    @ti.func
    def _final_kick(self, dt, alpha, fuse, dt_next):
        """Each ball gathers its contacts and takes its final half kick of dt (s); with
        fuse = 1 (never in clump scenes) it goes straight on to the next step's first half
        kick and drift of dt_next (s)."""
        # a ball that moved farther than thr since the last rebuild may have met a partner
        # the list lacks: 2 d > skin, or d + a wall's travel > skin
        thr = self.wall_travel_threshold(0.5 * self.skin)
        if thr <= 0.0:
            self.rebuild_flag[None] = 1
        thr2 = thr * thr
        g = self.gravity[None]
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            # the ball's contacts (its sides of its pairs, its wall contacts) join its force
            # here, in the same pass as its kick (no separate loop over the balls)
            f_j, t_j, deep, code = self._ball_side(i, dt)
            F = self.force[i] + f_j
            T = self.torque[i] + t_j
            x = self.pos[i]
            # its velocity this step (m/s), for the health check's displacement per step
            v_end = self.vel[i]
            if self._is_free(i):
                v = self.vel[i]
                w = self.omega[i]
                if ti.static(self.features.local_damping):
                    # PFC local damping: a force −α|F| sign(v) per component, same for moments
                    Fd = -alpha * ti.abs(F) * ti.math.sign(v)
                    Td = -alpha * ti.abs(T) * ti.math.sign(w)
                    F += Fd
                    T += Td
                    if ti.static(self.features.energy):
                        self.energy_acc[i][E_LOCAL] += -(Fd.dot(v) + Td.dot(w)) * dt
                v = v + 0.5 * dt * F * self.inv_mass[i]
                w = w + 0.5 * dt * T * self.inv_inertia[i]
                v_end = v
                fused = False
                if ti.static(not self.features.clumps):
                    if fuse:
                        x = self._kick_drift_ball(i, v, w, F, T, dt_next, g)
                        fused = True
                if not fused:
                    self.vel[i] = v
                    self.omega[i] = w
                    self.force[i] = F
                    self.torque[i] = T
            else:
                self.force[i] = F
                self.torque[i] = T
            self._note_peaks(i, deep, code, v_end.norm_sqr() * dt * dt)
            if (x - self.ref_pos[i]).norm_sqr() > thr2:
                # a plain store of the same value by any thread, rarely taken: no atomic
                # on one shared address per ball, which two threads fight over
                self.rebuild_flag[None] = 1
        if ti.static(self.features.clumps):
            self._clump_final_kick(dt, alpha)

    @ti.kernel
    def kick_drift(self, dt: float):
        """First half kick and drift of a step of ``dt`` (s), from a synchronised state."""
        self._kick_drift(dt)

    @ti.kernel
    def advance(self, dt: float, alpha: float, fuse: ti.i32, dt_next: float) -> ti.i32:
        """The rest of a step of ``dt`` (s) whose first half kick and drift are taken (wall
        motion, forces, final kick with local damping ``alpha``); 1 if the list needs a
        rebuild. fuse = 1 (scenes without clumps): end with the next step's first half kick
        and drift, of ``dt_next`` (s), instead of a synchronised state.
        """
        self._move_walls(dt)
        self._pair_forces(dt, self.lanes)
        if ti.static(self.features.bonds):
            self._bond_forces(dt)
        self._final_kick(dt, alpha, fuse, dt_next)
        return self.rebuild_flag[None]

    def step(self, dt: float, alpha: float) -> int:
        """Advance by ``dt`` (s) with local damping ``alpha`` from and to a synchronised
        state; 1 if the list needs a rebuild."""
        self.kick_drift(dt)
        return self.advance(dt, alpha, 0, 0.0)

    @property
    def can_fuse(self) -> bool:
        """Whether one step's final kick may run on into the next one's first half (not in
        clump scenes: members wait for their clump's sums between the two)."""
        return not self.features.clumps

    @ti.kernel
    def prime_forces(self):
        """Evaluate forces at the current state without advancing (start of a run)."""
        g = self.gravity[None]
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            body = ti.Vector([0.0, 0.0, 0.0])
            if self._is_free(i):
                body = self._body_force(i, g)
            self.force[i] = body
            self.torque[i] = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.features.clumps):
            self._clump_prime_start()
        self._move_walls(0.0)
        # once per run: one lane compiles in half the time of four (same law, round-off aside)
        self._pair_forces(0.0, 1)
        if ti.static(self.features.bonds):
            self._bond_forces(0.0)
        self._gather_ball_sides(0.0)
        if ti.static(self.features.clumps):
            self._clump_prime_end()
