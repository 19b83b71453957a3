"""The engine: Taichi fields of one scene and the kernels that advance it.

``Engine`` owns the fields (``state.allocate``) and compiles its kernels for the scene's
features. It knows nothing about files, recorders or protocols; ``Simulation`` drives it.
"""
from __future__ import annotations

import math
import time

import numpy as np
import taichi as ti

from . import pairtable, readout
from . import state as state_mod
from .bonds import BondKernels
from .broadphase import BroadphaseKernels
from .clump_motion import ClumpKernels
from .errors import CapacityError
from .forces import ForceKernels, S_BALL_CONTACTS, S_WALL_CONTACTS, S_MAX_OVERLAP, S_MAX_FN, S_MAX_RATIO, S_STRAIN
from .integrate import IntegratorKernels
from .model import Model
from .probe import ProbeKernels
from .walls.kernels import WallKernels
from .walls.state import WallState

MAX_CELLS = 1 << 23
SERIAL_BELOW = 15000
# hierarchical grid: one level per factor LEVEL_RATIO of radius, at most MAX_LEVELS
LEVEL_RATIO = 2.0
MAX_LEVELS = 4


def default_capacities(model: Model, skin: float, levels: int | None = None) -> state_mod.Capacities:
    """Table sizes from the initial scene: 1.25 × the pairs and ball–wall entries found now,
    but at least what a settled packing needs (3.5 pairs and 0.6 wall entries per ball), so
    a pour from a loose cloud does not outgrow them; a table that still fills up is grown
    by the simulation (at the cost of a recompile)."""
    from scipy.spatial import cKDTree
    n = model.n_balls
    grid = grid_levels(model, skin, levels)
    pairs = 0
    if n > 1 and len(grid) == 1:
        rmax = float(model.radius.max())
        tree = cKDTree(model.position)
        pairs = int(tree.count_neighbors(tree, 2 * rmax + skin) - n) // 2
    elif n > 1:
        pairs = _level_pair_estimate(model, skin, grid)
    went = _wall_entries(model, skin)
    return state_mod.Capacities(pairs=int(max(1.25 * pairs, 3.5 * n)) + 64,
                                wall_entries=int(max(1.25 * went, 0.6 * n if model.walls.count else 0)) + 64,
                                cells=sum(g["cells"] for g in grid), triangles=8, skin=skin)


def _level_pair_estimate(model: Model, skin: float, grid: list[dict]) -> int:
    """Upper bound of the pairs within r_i + r_j + skin, level by level (each ball against
    the balls of its own and of larger levels within r_i + b_L + skin)."""
    from scipy.spatial import cKDTree
    x, r = model.position, model.radius
    lev = level_of(r, grid)
    total = 0
    for L, g in enumerate(grid):
        sel = lev == L
        if not sel.any():
            continue
        tree = cKDTree(x[sel])
        low = lev <= L
        cnt = tree.query_ball_point(x[low], r[low] + g["rmax"] + skin, return_length=True)
        same = lev[low] == L
        total += int(cnt[~same].sum()) + (int(cnt[same].sum()) - int(same.sum())) // 2
    return total


def level_bounds(radius: np.ndarray, levels: int | None = None) -> list[float]:
    """Upper radius bound (m) of each grid level, smallest first. ``levels`` None: one level
    per factor LEVEL_RATIO between the smallest and largest radius (at most MAX_LEVELS), so a
    monodisperse or narrow scene gets the single-level grid."""
    if len(radius) == 0:
        return [1.0]
    rmin, rmax = float(radius.min()), float(radius.max())
    ratio = rmax / rmin
    if levels is None:
        levels = 1 if ratio <= LEVEL_RATIO else min(MAX_LEVELS, int(math.ceil(math.log(ratio) / math.log(LEVEL_RATIO))))
    levels = max(1, int(levels))
    return [rmin * ratio ** ((k + 1) / levels) for k in range(levels - 1)] + [rmax]


def level_of(radius: np.ndarray, grid: list[dict]) -> np.ndarray:
    """Level of each ball, as the kernels assign it (first level whose bound it fits)."""
    lev = np.zeros(len(radius), np.int32)
    for g in grid[:-1]:
        lev += radius > g["rmax"]
    return lev


def grid_levels(model: Model, skin: float, levels: int | None = None) -> list[dict]:
    """The broad-phase grid, one dict a level: rmax (its radius bound, m), lo (m), h (m),
    dims, cells and off (its first cell). One level is the plain grid of ``_grid_shape``."""
    bounds = level_bounds(model.radius, levels)
    if len(bounds) == 1:
        lo, h, ncell, dims = _grid_shape(model, skin)
        return [{"rmax": bounds[0], "lo": lo, "h": h, "dims": dims, "cells": ncell, "off": 0}]
    out, off = [], 0
    counts = np.bincount(level_of(model.radius, [{"rmax": b} for b in bounds]), minlength=len(bounds))
    for b, nl in zip(bounds, counts):
        # a hair over 2 b + skin, so a radius rounded to f32 still fits its level's cells
        lo, h, ncell, dims = _grid_shape(model, skin, rmax=b * (1 + 1e-6), n=int(nl))
        out.append({"rmax": b, "lo": lo, "h": h, "dims": dims, "cells": ncell, "off": off})
        off += ncell
    return out


def _wall_entries(model: Model, skin: float) -> int:
    """Ball–wall pairs closer than the skin in the initial scene, as each wall kind counts
    them (``WallKind.near``: a cylinder's rims included, meshes by bounding box)."""
    if model.n_balls == 0 or not model.walls.count:
        return 0
    from .walls import registry
    return sum(registry.get(k).near(t, model.position, model.radius, skin) for k, t in model.walls.tables.items())


def _grid_shape(model: Model, skin: float, rmax: float | None = None, n: int | None = None):
    if rmax is None:
        rmax = float(model.radius.max()) if model.n_balls else 1.0
    h = 2.0 * rmax + skin
    lo, hi = model.domain(pad=h)
    ext = np.maximum(hi - lo, h)
    n = model.n_balls if n is None else n
    # at most a few cells per ball and never more than MAX_CELLS
    limit = min(MAX_CELLS, max(64, 8 * n))
    while np.prod(np.ceil(ext / h)) > limit:
        h *= 1.25
    dims = np.ceil(ext / h).astype(int)
    return lo, h, int(np.prod(dims)), dims


@ti.data_oriented
class Engine(BroadphaseKernels, ForceKernels, IntegratorKernels, ClumpKernels, ProbeKernels, BondKernels,
             WallKernels):
    """Fields and kernels of one scene. ``skin`` (m) is the Verlet-list margin; ``lanes``:
    pairs per iteration of the force pass (default 4 on the CPU, 1 on a GPU)."""

    def __init__(self, model: Model, real, gravity, skin: float, caps: state_mod.Capacities | None = None,
                 parallel: bool | None = None, levels: int | None = None, position_real=None,
                 lanes: int | None = None):
        self.model = model
        self.features = model.features
        # a parallel task costs 60–100 µs to launch on a 2-core CPU and a step has ~10 of them:
        # below ~15 000 balls one thread is faster (dense lattice: 7.0e6 vs 3.1e6 p-s/s at 2 000)
        self.serial = (model.n_balls < SERIAL_BELOW) if parallel is None else not parallel
        # pairs per iteration of the force pass: on the CPU four interleave their square
        # roots and divisions and share SIMD registers (1.3–1.4 × the pass of one); a GPU
        # thread is a lane already
        self.lanes = int(lanes) if lanes else (4 if ti.cfg.arch == ti.cpu else 1)
        # one material: its law is read once per group of pairs, not once per pair
        self.n_materials = len(model.materials.materials)
        caps = caps or default_capacities(model, skin, levels)
        caps.skin = float(skin)
        # broad-phase levels (1: the plain dense grid); compiled in as a constant
        self.grid = grid_levels(model, skin, levels)
        self.n_levels = len(self.grid)
        state_mod.allocate(self, model, caps, real, position_real)
        state_mod.upload(self, model, gravity)
        # the walls: a group of fields and Taichi functions per wall kind in the scene
        self.n_walls = model.walls.count
        self.walls = WallState(model, caps, real, self.preal)
        self.walls.upload(model)
        ncell = sum(g["cells"] for g in self.grid)
        if ncell > caps.cells:
            raise CapacityError("cells", ncell, caps.cells)
        g0 = self.grid[0]
        self.grid_lo[None] = [float(v) for v in g0["lo"]]
        self.grid_h[None] = float(g0["h"])
        self.grid_dims[None] = [int(v) for v in g0["dims"]]
        nl = self.n_levels
        self.lvl_lo, self.lvl_h, self.lvl_rmax = ti.Vector.field(3, self.preal, nl), ti.field(real, nl), ti.field(real, nl)
        self.lvl_dims, self.lvl_off = ti.Vector.field(3, ti.i32, nl), ti.field(ti.i32, nl + 1)
        state_mod._load(self.lvl_lo, np.array([g["lo"] for g in self.grid], float))
        state_mod._load(self.lvl_h, np.array([g["h"] for g in self.grid], float))
        state_mod._load(self.lvl_rmax, np.array([g["rmax"] for g in self.grid], float))
        state_mod._load(self.lvl_dims, np.array([g["dims"] for g in self.grid], np.int32))
        state_mod._load(self.lvl_off, np.array([g["off"] for g in self.grid] + [ncell], np.int32))
        self.rebuilds = 0
        self.rebuild_time = 0.0   # s spent in rebuild()

    # ---- neighbour list ----------------------------------------------------------------
    def rebuild(self) -> None:
        """Rebuild the neighbour and wall lists; raises ``CapacityError`` if a table is full."""
        t0 = time.perf_counter()
        self.resolve_peak_partners()     # they point into the pair table about to change
        skin = self.skin
        self._prepare_walls(skin)
        total = int(self._bin_and_count(skin))
        if total > self.caps.pairs:
            raise CapacityError("pairs", total, self.caps.pairs)
        went = int(self._count_wall_entries(skin)) if self.n_walls else 0
        if went > self.caps.wall_entries:
            raise CapacityError("wall_entries", went, self.caps.wall_entries)
        # the tables fit: store the balls in cell order and build the lists in that order
        self._reorder_and_count(skin)
        self._prepare_walls(skin)
        self._fill_and_carry(skin, total)
        if self.n_walls:
            self._count_wall_entries(skin)
            self._fill_wall_entries(skin, went)
            self.walls.mark_references()
        if self.features.bonds:
            self._link_pairs()
        self.rebuilds += 1
        self.rebuild_time += time.perf_counter() - t0

    def _prepare_walls(self, skin: float) -> None:
        """Each wall kind's per-ball work before its entries are listed (a mesh: candidate
        triangles); a table it outgrows raises ``CapacityError``."""
        for grp in self.walls.groups:
            for what, most in grp.prepare(self, skin).items():
                if most > getattr(self.caps, what):
                    raise CapacityError(what, most, getattr(self.caps, what))

    # ---- readings ----------------------------------------------------------------------
    def contact_stats(self) -> dict[str, float]:
        """Counts, max overlap (m), max normal force (N), max overlap/radius and strain
        energy (J) of the current contacts (forces as of the last force pass)."""
        self.compute_contact_stats()
        s = self.stats.to_numpy()
        return {"ball_contacts": int(s[S_BALL_CONTACTS]), "wall_contacts": int(s[S_WALL_CONTACTS]),
                "max_overlap": float(s[S_MAX_OVERLAP]), "max_normal_force": float(s[S_MAX_FN]),
                "max_overlap_ratio": float(s[S_MAX_RATIO]), "strain": float(s[S_STRAIN])}

    def peaks(self) -> dict[str, np.ndarray]:
        """Per ball (scene order), the largest since ``reset_peaks``: overlap of its contacts
        over its own radius (-), the other body of that contact (ball index ≥ 0, −1 − wall
        index) and displacement in one step over its radius, |v| dt / r (-)."""
        n = self.n_balls
        self.resolve_peak_partners()
        slot = self.slot_of.to_numpy()[:n]
        p = self.peak.to_numpy()[:n][slot]
        r = self.radius.to_numpy()[:n][slot]
        return {"overlap_ratio": p[:, 0] / r, "partner": np.rint(p[:, 2]).astype(np.int64),
                "step_travel": np.sqrt(p[:, 1]) / r}

    def reset_peaks(self) -> None:
        """Start the per-ball peaks of ``peaks`` afresh (the health check has read them)."""
        self.peak.fill(0.0)

    def tables(self) -> dict:
        """Copies of the arrays the contact list is made of, in storage order (balls in cell
        order: ``ball_id`` maps a slot to its scene ball, ``slot_of`` back): positions (m),
        radii (m), the half neighbour list with its forces on ball i (N), the ball–wall
        entries (force on the ball, N; centre → contact, m) and the bonds (``bond_arrays``)
        with the pairs they replace. ``dem.readout.contacts`` makes the contacts of them."""
        n = self.n_balls
        npairs = int(self.n_pairs[None])
        t = {"pos": self.pos.to_numpy()[:n], "radius": self.radius.to_numpy()[:n],
             "ball_id": self.ball_id.to_numpy()[:n], "slot_of": self.slot_of.to_numpy()[:n].astype(np.intp),
             "row_start": self.row_start.to_numpy()[: n + 1], "nbr": self.nbr.to_numpy()[:npairs],
             "pair_force": pairtable.to_numpy(self.pair_force, npairs),
             "n_wall_entries": int(self.walls.n_wall_entries[None])}
        nw = t["n_wall_entries"]
        if nw:
            w = self.walls
            t.update(wrow_start=w.wrow_start.to_numpy()[: n + 1], went_force=w.went_force.to_numpy()[:nw],
                     went_branch=w.went_branch.to_numpy()[:nw], went_wall=w.went_wall.to_numpy()[:nw])
        if self.features.bonds:
            t["bonds"] = self.bond_arrays()
            if self.features.bond_links:
                t["pair_link"] = self.pair_link.to_numpy()[:npairs]
                t["bond_status"] = self.bond_status.to_numpy()
        return t

    def contacts(self) -> dict[str, np.ndarray]:
        """Active contacts as numpy arrays (``dem.readout.contacts``).

        i, j: ball indices (j = -1 - wall index for ball–wall contacts); force: on ball i (N);
        point: contact point (m); normal: unit vector from i towards j.
        """
        return readout.contacts(self.tables())

    def ball_arrays(self) -> dict[str, np.ndarray]:
        """Positions (m), velocities (m/s), angular velocities (rad/s), radii (m), masses (kg)."""
        n = self.n_balls
        slot = self.slot_of.to_numpy()[:n]       # scene order
        return {"position": self.pos.to_numpy()[:n][slot], "velocity": self.vel.to_numpy()[:n][slot],
                "angular_velocity": self.omega.to_numpy()[:n][slot], "radius": self.radius.to_numpy()[:n][slot],
                "mass": self.mass.to_numpy()[:n][slot], "force": self.force.to_numpy()[:n][slot]}

    def clump_arrays(self) -> dict[str, np.ndarray]:
        """Clumps (scene order): template index, centroid position (m), orientation
        (w, x, y, z), velocity (m/s), angular velocity (rad/s, world), angular momentum
        (kg·m²/s, world), material, scale (factor on the template's lengths), and per ball
        its clump (−1 for a free ball)."""
        cs = self.model.clumps
        m = self.n_clumps
        if not m:
            return {"template": np.zeros(0, np.int32), "position": np.zeros((0, 3)), "orientation": np.zeros((0, 4)),
                    "velocity": np.zeros((0, 3)), "angular_velocity": np.zeros((0, 3)),
                    "angular_momentum": np.zeros((0, 3)), "material": np.zeros(0, np.int32), "scale": np.zeros(0),
                    "ball_clump": -np.ones(self.n_balls, np.int32)}
        return {"template": cs.template.copy(), "position": self.clump_pos.to_numpy()[:m],
                "orientation": self.clump_quat.to_numpy()[:m], "velocity": self.clump_vel.to_numpy()[:m],
                "angular_velocity": self.clump_omega.to_numpy()[:m], "angular_momentum": self.clump_L.to_numpy()[:m],
                "material": cs.material.copy(), "scale": cs.scale.copy(), "ball_clump": cs.ball_clump.copy()}

    def slot(self, ball: int) -> int:
        """Storage slot of scene ball ``ball`` (balls are kept in cell order)."""
        return int(self.slot_of[ball])

    def snapshot(self) -> dict[str, np.ndarray]:
        self.compute_wall_totals()
        out = state_mod.snapshot(self)
        self.walls.snapshot(out)
        return out

    def restore(self, snap) -> None:
        state_mod.restore(self, snap)
        self.walls.restore(snap)
        self.index_pair_balls()
        if self.features.bonds:
            self._link_pairs()


def grown(caps: state_mod.Capacities, err: CapacityError) -> state_mod.Capacities:
    """Capacities with the full table enlarged to twice what was needed (a growth recompiles)."""
    new = state_mod.Capacities(**vars(caps))
    setattr(new, err.what, int(math.ceil(err.needed * 2.0)) + 16)
    return new
