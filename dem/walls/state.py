"""The walls' state container: one ``WallGroup`` per wall kind present in the scene, the
per-wall totals and readings, and the ball–wall entry table (CSR by ball slot, with its
contact history). Allocation, upload, snapshot and restore of all of it live here; the
engine's kernels reach it as ``self.walls``."""
from __future__ import annotations

import numpy as np
import taichi as ti

from . import registry
from .group import load

# the entry table: filled by the list rebuild, carried across it, saved with the state
ENTRY_FIELDS = ("went_wall", "went_xi", "went_mr", "went_force", "went_branch")
TOTAL_FIELDS = ("wall_force", "wall_moment")


@ti.data_oriented
class WallState:
    """Walls of one scene (``model.walls``) for an engine of ``n_balls`` ball slots and
    ``caps`` table sizes; ``real``/``preal``: arithmetic and position precision."""

    def __init__(self, model, caps, real, preal):
        w = model.walls
        n = max(model.n_balls, 1)
        self.count = w.count
        nw = max(w.count, 1)
        # the groups of the kinds present, in registration order (their ``code``)
        self.groups = tuple(
            registry.get(k).engine_group(w.tables[k], registry.get(k).code, w.of_kind(k), real, preal, model.n_balls,
                                         caps)
            for k in w.kinds_present())
        self.group_of = {g.kind.name: g for g in self.groups}
        self.wall_force = ti.Vector.field(3, real, nw)    # force on the wall (N)
        self.wall_moment = ti.Vector.field(3, real, nw)   # moment about its reference point (N·m)
        self.wall_kind = ti.field(ti.i32, nw)             # the kind's registry code
        self.wall_local = ti.field(ti.i32, nw)            # index within its kind
        # per wall, filled on demand by compute_wall_readings
        self.wall_contact_count = ti.field(ti.i32, nw)
        self.wall_stiffness_sum = ti.field(real, nw)      # Σ normal tangent stiffness (N/m)
        self.wall_radial_force = ti.field(real, nw)       # radial kinds: Σ radial push of the balls (N)
        # these and wall_force/wall_moment per wall in one table, for one copy to numpy
        self.wall_readings = ti.field(real, (nw, 9))
        # ball–wall entries (CSR by ball) with contact history; *_new are rebuild buffers
        cw = caps.wall_entries
        self.n_wall_entries = ti.field(ti.i32, ())
        self.wrow_start = ti.field(ti.i32, n + 1)
        self.wrow_start_new = ti.field(ti.i32, n + 1)
        self.wcount = ti.field(ti.i32, n)
        cwr = cw if model.features.rolling else 1
        for suffix in ("", "_new"):
            setattr(self, "went_wall" + suffix, ti.field(ti.i32, cw))
            setattr(self, "went_xi" + suffix, ti.Vector.field(3, real, cw))
            setattr(self, "went_mr" + suffix, ti.Vector.field(3, real, cwr))
            setattr(self, "went_force" + suffix, ti.Vector.field(3, real, cw))    # force on the ball (N)
            setattr(self, "went_branch" + suffix, ti.Vector.field(3, real, cw))   # centre → contact (m)

    def upload(self, model) -> None:
        w = model.walls
        if w.count:
            load(self.wall_kind, np.array([registry.get(k).code for k in w.kinds], np.int32))
            load(self.wall_local, np.asarray(w.local_index, np.int32))
        for g in self.groups:
            g.upload()

    def group(self, g: int):
        """(group, index within it) of scene wall ``g``."""
        for grp in self.groups:
            if g in grp.gid:
                return grp, grp.gid.index(g)
        raise KeyError(g)

    def snapshot(self, out: dict) -> None:
        for name in TOTAL_FIELDS:
            out[name] = getattr(self, name).to_numpy()
        k = int(self.n_wall_entries[None])
        out["n_wall_entries"] = np.array(k)
        out["wrow_start"] = self.wrow_start.to_numpy()
        for name in ENTRY_FIELDS:
            out[name] = getattr(self, name).to_numpy()[:k]
        for grp in self.groups:
            grp.snapshot(out)

    def restore(self, snap: dict) -> None:
        for name in TOTAL_FIELDS:
            if name in snap:
                load(getattr(self, name), snap[name])
        self.n_wall_entries[None] = int(snap["n_wall_entries"])
        load(self.wrow_start, snap["wrow_start"])
        for name in ENTRY_FIELDS:
            f = getattr(self, name)
            arr = f.to_numpy()
            src = np.asarray(snap[name])
            k = min(len(src), arr.shape[0])
            arr[:k] = src[:k]
            load(f, arr)
        for grp in self.groups:
            grp.restore(snap)

    @ti.kernel
    def mark_references(self):
        """Remember where every wall is at this rebuild (``WallGroup.travel``)."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            for grp in ti.static(self.groups):
                for w in range(grp.count):
                    grp.mark(w)
