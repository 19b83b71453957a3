"""Broad phase: dense cell grid with counting sort, and a half Verlet list (CSR) with a skin.

The list holds every pair (i < j) closer than r_i + r_j + skin, in the row of the smaller
slot; it stays valid until some ball has moved more than skin/2 since the last build.

Rebuilding carries each pair's contact history (tangential spring, rolling moment, last
force) over to the new list.

Polydisperse scenes use a hierarchical grid (``engine.n_levels`` > 1, fixed at compile
time): balls are binned by size class into levels with cells of their own size
(h_l = 2 b_l + skin, b_l the level's largest radius) and stored level by level (smallest
balls first, cell order within a level). A ball searches its own level (partners j > i)
and every level of larger balls, in each only the cells its cut-off sphere's bounding box
touches (1 or 2 a direction, where the single-level grid visits 3), so each pair is found
once, from the smaller ball. Smaller levels have smaller slots, so that ball is also the
smaller slot: the row-of-min(i, j) rule that the history carry-over, the transposed list,
the bond links and the readers rely on holds unchanged. A single-level scene compiles to
the plain dense grid.
Wall kinds do their own per-ball work first (mesh walls: a list of candidate triangles closer
than r + skin, ``WallGroup.prepare``).
"""
import taichi as ti

from . import pairtable


class BroadphaseKernels:
    """Mixin of an engine (``@ti.data_oriented``) that owns the fields from ``state.allocate``."""

    @ti.func
    def cell_coords(self, x):
        c = ti.cast(ti.floor((x - self.grid_lo[None]) / self.grid_h[None]), ti.i32)
        d = self.grid_dims[None]
        return ti.Vector([ti.min(ti.max(c[0], 0), d[0] - 1), ti.min(ti.max(c[1], 0), d[1] - 1),
                          ti.min(ti.max(c[2], 0), d[2] - 1)])

    @ti.func
    def cell_id(self, c):
        d = self.grid_dims[None]
        return c[0] + d[0] * (c[1] + d[1] * c[2])

    @ti.func
    def _level_of(self, r):
        """Grid level of a ball of radius ``r`` (0: smallest balls)."""
        lev = 0
        for L in ti.static(range(self.n_levels - 1)):
            if r > self.lvl_rmax[L]:
                lev = L + 1
        return lev

    @ti.func
    def _lvl_coords(self, x, L):
        c = ti.cast(ti.floor((x - self.lvl_lo[L]) / self.lvl_h[L]), ti.i32)
        d = self.lvl_dims[L]
        return ti.Vector([ti.min(ti.max(c[0], 0), d[0] - 1), ti.min(ti.max(c[1], 0), d[1] - 1),
                          ti.min(ti.max(c[2], 0), d[2] - 1)])

    @ti.func
    def _lvl_cell(self, c, L):
        d = self.lvl_dims[L]
        return self.lvl_off[L] + c[0] + d[0] * (c[1] + d[1] * c[2])

    @ti.func
    def _ball_cell(self, i):
        """Cell of ball ``i`` (cells of all levels are numbered level after level)."""
        c = 0
        if ti.static(self.n_levels == 1):
            c = self.cell_id(self.cell_coords(self.pos[i]))
        else:
            lev = self._level_of(self.radius[i])
            c = self._lvl_cell(self._lvl_coords(self.pos[i], lev), lev)
        return c

    @ti.func
    def _may_touch(self, i, j):
        """False for two members of one clump (rigidly joined: never in contact)."""
        ok = True
        if ti.static(self.features.clumps):
            ci = self.ball_clump[i]
            ok = ci < 0 or ci != self.ball_clump[j]
        return ok

    @ti.func
    def _bin(self):
        """Counting sort of the balls into cells: cell_start, cell_balls, ball_cell."""
        ncell = self.grid_dims[None][0] * self.grid_dims[None][1] * self.grid_dims[None][2]
        if ti.static(self.n_levels > 1):
            ncell = self.lvl_off[self.n_levels]
        ti.loop_config(serialize=self.serial)
        for c in range(ncell):
            self.cell_count[c] = 0
            self.cell_fill[c] = 0
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            c = self._ball_cell(i)
            self.ball_cell[i] = c
            ti.atomic_add(self.cell_count[c], 1)
        ti.loop_config(serialize=True)
        for _ in range(1):
            s = 0
            for c in range(ncell):
                self.cell_start[c] = s
                s += self.cell_count[c]
            self.cell_start[ncell] = s
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            c = self.ball_cell[i]
            slot = ti.atomic_add(self.cell_fill[c], 1)
            self.cell_balls[self.cell_start[c] + slot] = i

    @ti.func
    def _take_pair(self, i, j, xi, ri, skin, k, a, write: ti.template()):
        """Entry ``k`` for the pair (i, j) if it is within the cut-off; returns the next k.
        write: store it (with the history carried from the old list), else only count."""
        kk = k
        if self._may_touch(i, j):
            cut = ri + self.radius[j] + skin
            if (self.pos[j] - xi).norm_sqr() < cut * cut:
                if ti.static(write):
                    self._store_pair(k, j, a)
                kk = k + 1
        return kk

    @ti.func
    def _store_pair(self, k, j, a):
        self.nbr_new[k] = j
        zero = ti.Vector([0.0, 0.0, 0.0])
        self.pair_xi_new[k] = zero
        self.pair_force_new[k] = zero
        if ti.static(self.features.rolling):
            self.pair_mr_new[k] = zero
        # the old list held this pair in the row of the smaller old slot; seen from the
        # other side the history vectors change sign
        b = self.perm[j]
        lo = ti.min(a, b)
        hi = ti.max(a, b)
        sign = 1.0
        if a > b:
            sign = -1.0
        for p in range(self.row_start[lo], self.row_start[lo + 1]):
            if self.nbr[p] == hi:
                self.pair_xi_new[k] = sign * pairtable.get(self.pair_xi, p)
                self.pair_force_new[k] = sign * pairtable.get(self.pair_force, p)
                if ti.static(self.features.rolling):
                    self.pair_mr_new[k] = sign * pairtable.get(self.pair_mr, p)

    @ti.func
    def _scan_row(self, i, skin, k0, write: ti.template()):
        """Visit the partners of ball ``i`` (each pair once, see the module doc) starting at
        entry ``k0``; returns the entry after the last one."""
        k = k0
        xi = self.pos[i]
        ri = self.radius[i]
        a = 0
        if ti.static(write):
            a = self.perm[i]     # ball i's slot in the old list
        if ti.static(self.n_levels == 1):
            ci = self.cell_coords(xi)
            d = self.grid_dims[None]
            for dz in range(-1, 2):
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        cc = ci + ti.Vector([dx, dy, dz])
                        if 0 <= cc[0] < d[0] and 0 <= cc[1] < d[1] and 0 <= cc[2] < d[2]:
                            cid = self.cell_id(cc)
                            for q in range(self.cell_start[cid], self.cell_start[cid + 1]):
                                j = self.cell_balls[q]
                                if j > i:
                                    k = self._take_pair(i, j, xi, ri, skin, k, a, write)
        else:
            li = self._level_of(ri)
            for L in range(li, self.n_levels):
                # only the cells that the cut-off sphere's bounding box touches: 1 or 2 per
                # axis (at most r_i + b_L + skin ≤ the cell size), instead of 27 cells
                reach = (ri + self.lvl_rmax[L] + skin) * (1.0 + 1e-6)
                c0 = self._lvl_coords(xi - reach, L)
                c1 = self._lvl_coords(xi + reach, L)
                for cz in range(c0[2], c1[2] + 1):
                    for cy in range(c0[1], c1[1] + 1):
                        for cx in range(c0[0], c1[0] + 1):
                            cid = self._lvl_cell(ti.Vector([cx, cy, cz]), L)
                            for q in range(self.cell_start[cid], self.cell_start[cid + 1]):
                                j = self.cell_balls[q]
                                # own level: j > i; larger balls' levels: every ball
                                if L > li or j > i:
                                    k = self._take_pair(i, j, xi, ri, skin, k, a, write)
        return k

    @ti.func
    def _count_rows(self, skin):
        """Partners of each ball within r_i + r_j + skin → row_start_new; the total."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            self.nbr_count[i] = self._scan_row(i, skin, 0, False)
        ti.loop_config(serialize=True)
        for _ in range(1):
            s = 0
            for i in range(self.n_balls):
                self.row_start_new[i] = s
                s += self.nbr_count[i]
            self.row_start_new[self.n_balls] = s
        return self.row_start_new[self.n_balls]

    @ti.kernel
    def _bin_and_count(self, skin: ti.template()) -> ti.i32:
        """Sort balls into cells and count the neighbour pairs (in the current order)."""
        self._bin()
        return self._count_rows(skin)

    @ti.func
    def _permute_vec(self, f):
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            self.tmp_vec[s] = f[self.perm[s]]
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            f[s] = ti.cast(self.tmp_vec[s], f.dtype)   # tmp_vec holds positions' precision

    @ti.func
    def _permute_real(self, f):
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            self.tmp_real[s] = f[self.perm[s]]
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            f[s] = self.tmp_real[s]

    @ti.func
    def _permute_int(self, f):
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            self.tmp_int[s] = f[self.perm[s]]
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            f[s] = self.tmp_int[s]

    @ti.kernel
    def _reorder_and_count(self, skin: ti.template()) -> ti.i32:
        """Store the balls in cell order (neighbours close in memory), then count the rows.

        perm[new slot] = old slot; the pair and wall tables still use old slots until
        ``_fill_and_carry`` translates them through perm.
        """
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            self.perm[s] = self.cell_balls[s]
        self._permute_vec(self.pos)
        self._permute_vec(self.vel)
        self._permute_vec(self.omega)
        self._permute_vec(self.force)
        self._permute_vec(self.torque)
        if ti.static(self.features.viscous):
            # set by the first half kick, which may come before the rebuild (fused steps)
            self._permute_vec(self.vel_pred)
            self._permute_vec(self.omega_pred)
        self._permute_real(self.radius)
        self._permute_real(self.mass)
        self._permute_real(self.inv_mass)
        self._permute_real(self.inv_inertia)
        self._permute_int(self.material)
        self._permute_int(self.ball_id)
        self._permute_int(self.ball_cell)
        self._permute_vec(self.peak)
        if ti.static(self.features.body_forces):
            self._permute_vec(self.body_force)
        if ti.static(self.features.clumps):
            self._permute_int(self.ball_clump)
            self._permute_vec(self.member_offset)
        ti.loop_config(serialize=self.serial)
        for s in range(self.n_balls):
            self.cell_balls[s] = s
            self.slot_of[self.ball_id[s]] = s
        return self._count_rows(skin)

    @ti.kernel
    def _fill_and_carry(self, skin: ti.template(), total: ti.i32):
        """Write the new rows and carry the history of pairs that were already listed."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            self._scan_row(i, skin, self.row_start_new[i], True)
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls + 1):
            self.row_start[i] = self.row_start_new[i]
        ti.loop_config(serialize=self.serial)
        for k in range(total):
            self.nbr[k] = self.nbr_new[k]
            pairtable.put(self.pair_xi, k, self.pair_xi_new[k])
            pairtable.put(self.pair_force, k, self.pair_force_new[k])
            if ti.static(self.features.rolling):
                pairtable.put(self.pair_mr, k, self.pair_mr_new[k])
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            self.ref_pos[i] = self.pos[i]
            self.tcount[i] = 0
        # the transposed rows are filled through atomics: in a serial scene these loops run
        # serially too, so the order of each row, and the partner-side sums, repeat exactly
        ti.loop_config(serialize=self.serial)
        for k in range(total):
            ti.atomic_add(self.tcount[self.nbr[k]], 1)
        ti.loop_config(serialize=True)
        for _ in range(1):
            s = 0
            for i in range(self.n_balls):
                self.trow_start[i] = s
                s += self.tcount[i]
                self.tcount[i] = 0
            self.trow_start[self.n_balls] = s
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            for k in range(self.row_start[i], self.row_start[i + 1]):
                j = self.nbr[k]
                slot = ti.atomic_add(self.tcount[j], 1)
                self.tpairs[self.trow_start[j] + slot] = k
        self.n_pairs[None] = total
        self.rebuild_flag[None] = 0
        self._index_pair_balls()

    @ti.func
    def _index_pair_balls(self):
        """Each pair's row ball (the force pass runs over pairs, not rows)."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            for k in range(self.row_start[i], self.row_start[i + 1]):
                self.pair_ball[k] = i

    @ti.kernel
    def index_pair_balls(self):
        """``_index_pair_balls`` after a restored list."""
        self._index_pair_balls()

    @ti.kernel
    def _count_wall_entries(self, skin: ti.template()) -> ti.i32:
        """Count, per ball, the walls closer than the skin; return the total."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            cnt = 0
            for g in range(self.n_walls):
                delta, n, v, mat = self.wall_geometry(i, g)
                if delta > -skin:
                    cnt += 1
            self.walls.wcount[i] = cnt
        ti.loop_config(serialize=True)
        for _ in range(1):
            s = 0
            for i in range(self.n_balls):
                self.walls.wrow_start_new[i] = s
                s += self.walls.wcount[i]
            self.walls.wrow_start_new[self.n_balls] = s
        return self.walls.wrow_start_new[self.n_balls]

    @ti.kernel
    def _fill_wall_entries(self, skin: ti.template(), total: ti.i32):
        """Write the ball–wall entries, carrying the history of those already listed."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls):
            k = self.walls.wrow_start_new[i]
            o0 = self.walls.wrow_start[self.perm[i]]
            o1 = self.walls.wrow_start[self.perm[i] + 1]
            for g in range(self.n_walls):
                delta, n, v, mat = self.wall_geometry(i, g)
                if delta > -skin:
                    zero = ti.Vector([0.0, 0.0, 0.0])
                    self.walls.went_wall_new[k] = g
                    self.walls.went_xi_new[k] = zero
                    self.walls.went_force_new[k] = zero
                    self.walls.went_branch_new[k] = zero
                    if ti.static(self.features.rolling):
                        self.walls.went_mr_new[k] = zero
                    for p in range(o0, o1):
                        if self.walls.went_wall[p] == g:
                            self.walls.went_xi_new[k] = self.walls.went_xi[p]
                            self.walls.went_force_new[k] = self.walls.went_force[p]
                            self.walls.went_branch_new[k] = self.walls.went_branch[p]
                            if ti.static(self.features.rolling):
                                self.walls.went_mr_new[k] = self.walls.went_mr[p]
                    k += 1
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_balls + 1):
            self.walls.wrow_start[i] = self.walls.wrow_start_new[i]
        ti.loop_config(serialize=self.serial)
        for k in range(total):
            self.walls.went_wall[k] = self.walls.went_wall_new[k]
            self.walls.went_xi[k] = self.walls.went_xi_new[k]
            self.walls.went_force[k] = self.walls.went_force_new[k]
            self.walls.went_branch[k] = self.walls.went_branch_new[k]
            if ti.static(self.features.rolling):
                self.walls.went_mr[k] = self.walls.went_mr_new[k]
        self.walls.n_wall_entries[None] = total
