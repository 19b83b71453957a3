"""Bond pass: contact bonds, parallel bonds and Burgers links over the bond table.

The bond table is separate from the neighbour list and fixed in size (the bonds installed
by ``SceneBuilder.add_bonds``). It names its balls by scene index and maps them to storage
slots through ``slot_of`` every step, since balls are re-sorted at each rebuild. Links
that replace the ordinary contact of their pair (an intact contact bond, a Burgers link)
are marked in ``pair_link`` after every rebuild so the pair pass skips that pair; parallel
bonds add to the ordinary contact.

Everything here is compiled only into scenes that have bonds (``Features.bonds``); the
kernels of a bond-free scene contain none of it. Laws: ``dem.contact.contact_bond``,
``parallel_bond`` and ``burgers``; parameters and installation: ``dem.bondlaws``.
"""

import numpy as np
import taichi as ti

from . import pairtable
from .bondlaws import (BIG, BROKEN_SHEAR, BROKEN_TENSION, INTACT, KIND_BURGERS, KIND_CONTACT, KIND_PARALLEL, N_PAR,
                       P_BN, P_BS, P_MU, P_NSTR, P_PCOH, P_PKN, P_PKS, P_PTEN, P_SSTR, P_TENSION)
from .contact.burgers import burgers_step, kelvin_step
from .contact.contact_bond import contact_bond, contact_bond_energy
from .contact.follow import follow
from .contact.parallel_bond import bond_section, parallel_bond, parallel_bond_energy
from .contact.springs import COL_KN, COL_KS

# bond_energy_acc slots: Burgers dashpots and slider (J), strain energy released by breaks (J)
B_BURGERS, B_BREAK = 0, 1
SPHERE_TANGENTIAL = 3.5

# per-bond state saved in snapshots and checkpoints
BOND_STATE_FIELDS = ["bond_status", "pb_fn", "pb_fs", "pb_mn", "pb_ms", "cb_xi", "bu_fn", "bu_ukn", "bu_fs",
                     "bu_uks", "bond_force", "bond_moment", "bond_where", "bond_energy_acc"]


def allocate(e, model, caps, real) -> None:
    """Bond fields of engine ``e`` (size 1 where the scene has none of that kind)."""
    f = model.features
    bonds = getattr(model, "bonds", None)
    e.n_bonds = bonds.count if (bonds is not None and f.bonds) else 0
    nb = max(e.n_bonds, 1)
    ng = max(len(bonds.params), 1) if bonds is not None else 1
    vec = ti.types.vector(3, real)
    for name in ("bond_a", "bond_b", "bond_group", "bond_status", "bond_pair"):
        setattr(e, name, ti.field(ti.i32, nb))
    e.bond_rbar = ti.field(real, nb)
    e.bond_par = ti.Vector.field(N_PAR, real, ng)
    for name, on in (("pb", f.parallel_bonds), ("bu", f.burgers)):
        k = nb if on else 1
        setattr(e, name + "_fn", ti.field(real, k))
        setattr(e, name + "_fs", ti.Vector.field(3, real, k))
        setattr(e, "pb_mn" if name == "pb" else "bu_ukn", ti.field(real, k))
        setattr(e, "pb_ms" if name == "pb" else "bu_uks", ti.Vector.field(3, real, k))
    e.cb_xi = ti.Vector.field(3, real, nb if f.contact_bonds else 1)
    for name in ("bond_force", "bond_moment", "bond_where"):
        setattr(e, name, vec.field(shape=nb))
    e.pair_link = ti.field(ti.i32, caps.pairs if f.bond_links else 1)
    # per bond, so two threads never add into the same place; totals are the column sums
    e.bond_energy_acc = ti.Vector.field(2, real, nb if f.energy else 1)


def upload(e, model, load) -> None:
    if not e.n_bonds:
        return
    bd = model.bonds
    load(e.bond_a, bd.a)
    load(e.bond_b, bd.b)
    load(e.bond_group, bd.group)
    load(e.bond_rbar, bd.rbar)
    load(e.bond_par, bd.params)


class BondKernels:
    """Mixin of an engine (``@ti.data_oriented``)."""

    # ---- pair bookkeeping ------------------------------------------------------------
    @ti.kernel
    def _link_pairs(self):
        """After a rebuild: the list entry of each bond's pair (``bond_pair``, −1 when the
        pair is not listed) and, for links that replace the contact, ``pair_link``."""
        if ti.static(self.features.bond_links):
            for k in range(self.n_pairs[None]):
                self.pair_link[k] = -1
        for b in range(self.n_bonds):
            sa = self.slot_of[self.bond_a[b]]
            sb = self.slot_of[self.bond_b[b]]
            lo = ti.min(sa, sb)
            hi = ti.max(sa, sb)
            self.bond_pair[b] = -1
            for p in range(self.row_start[lo], self.row_start[lo + 1]):
                if self.nbr[p] == hi:
                    self.bond_pair[b] = p
                    if ti.static(self.features.bond_links):
                        kind = ti.cast(self.bond_par[self.bond_group[b]][0], ti.i32)
                        if kind != KIND_PARALLEL:
                            self.pair_link[p] = b

    @ti.func
    def _link_active(self, k):
        """1 when pair entry ``k`` is replaced by an intact contact bond or Burgers link."""
        on = 0
        if ti.static(self.features.bond_links):
            b = self.pair_link[k]
            if b >= 0:
                if self.bond_status[b] == INTACT:
                    on = 1
        return on

    @ti.func
    def _bond_geometry(self, b):
        """Slots, unit normal a → b, overlap (m, negative across a gap) and lever arms (m)."""
        ia = self.slot_of[self.bond_a[b]]
        ib = self.slot_of[self.bond_b[b]]
        dvec = ti.cast(self.pos[ib] - self.pos[ia], self.real)
        dist = dvec.norm()
        n = ti.Vector([1.0, 0.0, 0.0])
        if dist > 0.0:
            n = dvec / dist
        ra = self.radius[ia]
        rb = self.radius[ib]
        delta = ra + rb - dist
        return ia, ib, n, delta, ra - 0.5 * delta, rb - 0.5 * delta

    # ---- the force pass --------------------------------------------------------------
    @ti.func
    def _bond_forces(self, dt):
        """Advance every intact bond by ``dt`` and add its force and moment to both balls."""
        zero = ti.Vector([0.0, 0.0, 0.0])
        ti.loop_config(serialize=self.serial)
        for b in range(self.n_bonds):
            if self.bond_status[b] == INTACT:
                ia, ib, n, delta, arm_a, arm_b = self._bond_geometry(b)
                wa = self.omega[ia]
                wb = self.omega[ib]
                v_rel = self.vel[ia] + wa.cross(arm_a * n) - (self.vel[ib] + wb.cross(-arm_b * n))
                w_rel = wa - wb
                vn = v_rel.dot(n)
                vt = v_rel - vn * n
                twist = 0.5 * (wa + wb).dot(n) * dt
                par = self.bond_par[self.bond_group[b]]
                kind = ti.cast(par[0], ti.i32)
                force = zero
                moment = zero
                status = INTACT
                e_diss = 0.0
                e_break = 0.0
                if ti.static(self.features.contact_bonds):
                    if kind == KIND_CONTACT:
                        law = self.laws[self.material[ia], self.material[ib]]
                        kn = law[COL_KN]
                        ks = law[COL_KS]
                        fn, xi, f = contact_bond(kn, ks, delta, n, vt, twist, self.cb_xi[b], dt)
                        self.cb_xi[b] = xi
                        force = f
                        if -fn >= par[P_NSTR]:
                            status = BROKEN_TENSION
                        elif ks * xi.norm() >= par[P_SSTR]:
                            status = BROKEN_SHEAR
                        if status != INTACT:
                            # the ordinary contact takes over: the compressive normal force
                            # stays for this step, the shear spring is handed to the pair
                            e_break = contact_bond_energy(kn, ks, delta, xi)
                            force = zero
                            if delta > 0.0:
                                force = -fn * n
                                e_break -= 0.5 * kn * delta * delta
                                k = self.bond_pair[b]
                                if ti.static(self.features.friction):
                                    if k >= 0:
                                        sign = 1.0
                                        if ia > ib:
                                            sign = -1.0
                                        pairtable.put(self.pair_xi, k, sign * xi)
                                        e_break -= 0.5 * ks * xi.norm_sqr()
                if ti.static(self.features.parallel_bonds):
                    if kind == KIND_PARALLEL:
                        kn = par[P_PKN]
                        ks = par[P_PKS]
                        rbar = self.bond_rbar[b]
                        fn, fs, mn, ms, f, m, sigma, tau = parallel_bond(
                            self.pb_fn[b], self.pb_fs[b], self.pb_mn[b], self.pb_ms[b], n, vn, vt, w_rel, twist,
                            dt, kn, ks, rbar)
                        if sigma >= par[P_PTEN]:
                            status = BROKEN_TENSION
                        elif tau >= par[P_PCOH]:
                            status = BROKEN_SHEAR
                        if status == INTACT:
                            force = f
                            moment = m
                        else:   # broken: its force and moment vanish, its strain is released
                            e_break = parallel_bond_energy(fn, fs, mn, ms, kn, ks, rbar)
                            fn, fs, mn, ms = 0.0, zero, 0.0, zero
                        self.pb_fn[b], self.pb_fs[b], self.pb_mn[b], self.pb_ms[b] = fn, fs, mn, ms
                if ti.static(self.features.burgers):
                    if kind == KIND_BURGERS:
                        force, e_diss, e_break, status = self._burgers(b, par, n, vn, vt, twist, dt)
                if status != INTACT:
                    self.bond_status[b] = status
                    self.bond_where[b] = ti.cast(self.pos[ia], self.real) + arm_a * n
                self.bond_force[b] = force
                self.bond_moment[b] = moment
                ti.atomic_add(self.force[ia], force)
                ti.atomic_add(self.force[ib], -force)
                ti.atomic_add(self.torque[ia], (arm_a * n).cross(force) + moment)
                ti.atomic_add(self.torque[ib], (arm_b * n).cross(force) - moment)
                if ti.static(self.features.energy):
                    self.bond_energy_acc[b][B_BURGERS] += e_diss
                    self.bond_energy_acc[b][B_BREAK] += e_break

    @ti.func
    def _burgers(self, b, par, n, vn, vt, twist, dt):
        """One step of a Burgers link; force on ball a, dissipated and released energy, status."""
        zero = ti.Vector([0.0, 0.0, 0.0])
        f0 = self.bu_fn[b]
        uk0 = self.bu_ukn[b]
        du = vn * dt
        f1, uk1 = burgers_step(f0, uk0, du, par[P_BN], par[P_BN + 1], par[P_BN + 3], par[P_BN + 4], dt)
        if par[P_TENSION] < 0.5 and f1 < 0.0:
            # tension cut-off: the opening beyond zero force goes into the Maxwell dashpot
            f1 = 0.0
            uk1 = kelvin_step(f0, f1, uk0, par[P_BN + 1], par[P_BN + 3], dt)
        g0 = follow(self.bu_fs[b], n, twist)
        vk0 = follow(self.bu_uks[b], n, twist)
        dus = vt * dt
        g1, vk1 = burgers_step(g0, vk0, dus, par[P_BS], par[P_BS + 1], par[P_BS + 3], par[P_BS + 4], dt)
        limit = par[P_MU] * ti.max(f1, 0.0)
        g1n = g1.norm()
        if par[P_MU] < 0.5 * BIG and g1n > limit:
            # friction slider: the shear force is held at the limit, the slip is dissipated
            g1 = g1 * (limit / g1n)   # g1n > limit ≥ 0
            vk1 = kelvin_step(g0, g1, vk0, par[P_BS + 1], par[P_BS + 3], dt)
        e0 = self._burgers_energy(par, f0, uk0, g0, vk0)
        e1 = self._burgers_energy(par, f1, uk1, g1, vk1)
        e_diss = 0.5 * (f0 + f1) * du + 0.5 * (g0 + g1).dot(dus) - (e1 - e0)
        status = INTACT
        if -f1 >= par[P_NSTR]:
            status = BROKEN_TENSION
        elif g1.norm() >= par[P_SSTR]:
            status = BROKEN_SHEAR
        force = -f1 * n - g1
        e_break = 0.0
        if status != INTACT:
            e_break = e1
            force = zero
            f1 = 0.0
            uk1 = 0.0
            g1 = zero
            vk1 = zero
        self.bu_fn[b] = f1
        self.bu_ukn[b] = uk1
        self.bu_fs[b] = g1
        self.bu_uks[b] = vk1
        return force, e_diss, e_break, status

    @ti.func
    def _burgers_energy(self, par, f, uk, g, vk):
        """Energy (J) in the springs of a Burgers link: ½F²/Km + ½Kk uk², both directions."""
        return 0.5 * (par[P_BN] * f * f + par[P_BN + 2] * uk * uk
                      + par[P_BS] * g.norm_sqr() + par[P_BS + 2] * vk.norm_sqr())

    # ---- readings --------------------------------------------------------------------
    @ti.kernel
    def bond_strain_energy(self) -> float:
        """Elastic energy (J) stored in the intact bonds."""
        e = 0.0
        ti.loop_config(serialize=self.serial)
        for b in range(self.n_bonds):
            if self.bond_status[b] == INTACT:
                par = self.bond_par[self.bond_group[b]]
                kind = ti.cast(par[0], ti.i32)
                if ti.static(self.features.contact_bonds):
                    if kind == KIND_CONTACT:
                        ia, ib, n, delta, arm_a, arm_b = self._bond_geometry(b)
                        law = self.laws[self.material[ia], self.material[ib]]
                        e += contact_bond_energy(law[COL_KN], law[COL_KS], delta, self.cb_xi[b])
                if ti.static(self.features.parallel_bonds):
                    if kind == KIND_PARALLEL:
                        e += parallel_bond_energy(self.pb_fn[b], self.pb_fs[b], self.pb_mn[b], self.pb_ms[b],
                                                  par[P_PKN], par[P_PKS], self.bond_rbar[b])
                if ti.static(self.features.burgers):
                    if kind == KIND_BURGERS:
                        e += self._burgers_energy(par, self.bu_fn[b], self.bu_ukn[b], self.bu_fs[b],
                                                  self.bu_uks[b])
        return e

    @ti.func
    def _bond_critical(self):
        """Critical step (s) of the intact bonds into ``scratch[0]`` (atomic min): the normal
        and shear–rotation modes √(m*/k), √(m*/(3.5 k)) and, for parallel bonds, the bending
        and twisting modes √(I*/(k̄n I)), √(I*/(k̄s J)); Burgers links by their Km."""
        ti.loop_config(serialize=self.serial)
        for b in range(self.n_bonds):
            if self.bond_status[b] == INTACT:
                ia = self.slot_of[self.bond_a[b]]
                ib = self.slot_of[self.bond_b[b]]
                ma = self.mass[ia]
                mb = self.mass[ib]
                m_eff = ma * mb / (ma + mb)
                ja = 1.0 / self.inv_inertia[ia]
                jb = 1.0 / self.inv_inertia[ib]
                i_eff = ja * jb / (ja + jb)
                par = self.bond_par[self.bond_group[b]]
                kind = ti.cast(par[0], ti.i32)
                kn = 0.0
                ks = 0.0
                rn = 0.0
                rs = 0.0
                if kind == KIND_CONTACT:
                    law = self.laws[self.material[ia], self.material[ib]]
                    kn = law[COL_KN]
                    ks = law[COL_KS]
                elif kind == KIND_PARALLEL:
                    area, inertia, polar = bond_section(self.bond_rbar[b])
                    kn = par[P_PKN] * area
                    ks = par[P_PKS] * area
                    rn = par[P_PKN] * inertia
                    rs = par[P_PKS] * polar
                else:
                    kn = 1.0 / par[P_BN]
                    ks = 1.0 / par[P_BS]
                dt = ti.sqrt(m_eff / kn)
                dt = ti.min(dt, ti.sqrt(m_eff / (SPHERE_TANGENTIAL * ks)))
                if rn > 0.0:
                    dt = ti.min(dt, ti.sqrt(i_eff / rn))
                    dt = ti.min(dt, ti.sqrt(i_eff / rs))
                ti.atomic_min(self.scratch[0], dt)

    def bond_arrays(self) -> dict[str, np.ndarray]:
        """Bonds for the viewer and for tests: ``i``, ``j`` (B,) scene ball indices, ``state``
        (B,) 0 intact, 1 broken in tension, 2 broken in shear, ``kind`` (B,) 0 contact,
        1 parallel, 2 Burgers, ``position`` (B,3) m: the bond centre (where it broke, for a
        broken one), ``force`` (B,3) N and ``moment`` (B,3) N·m on ball i."""
        nb = self.n_bonds
        if nb == 0:
            z = np.zeros(0, np.int64)
            return {"i": z, "j": z, "state": z, "kind": z, "position": np.zeros((0, 3)),
                    "force": np.zeros((0, 3)), "moment": np.zeros((0, 3))}
        bd = self.model.bonds
        state = self.bond_status.to_numpy()[:nb].astype(np.int64)
        slot = self.slot_of.to_numpy()[: self.n_balls]
        pos = self.pos.to_numpy()[: self.n_balls][slot]
        rad = self.radius.to_numpy()[: self.n_balls][slot]
        a, b = bd.a.astype(np.int64), bd.b.astype(np.int64)
        d = pos[b] - pos[a]
        dist = np.linalg.norm(d, axis=1)
        u = d / np.maximum(dist, 1e-300)[:, None]
        centre = pos[a] + (rad[a] + 0.5 * (dist - rad[a] - rad[b]))[:, None] * u
        where = self.bond_where.to_numpy()[:nb]
        broken = state != INTACT
        centre[broken] = where[broken]
        return {"i": a, "j": b, "state": state, "kind": bd.kind.astype(np.int64), "position": centre,
                "force": self.bond_force.to_numpy()[:nb], "moment": self.bond_moment.to_numpy()[:nb]}

    def bond_counts(self) -> dict[str, int]:
        """Bonds intact, broken (in tension, in shear) and installed."""
        s = self.bond_status.to_numpy()[: self.n_bonds]
        t, sh = int(np.count_nonzero(s == BROKEN_TENSION)), int(np.count_nonzero(s == BROKEN_SHEAR))
        return {"count": int(self.n_bonds), "intact": int(self.n_bonds) - t - sh, "broken": t + sh,
                "broken_tension": t, "broken_shear": sh}
