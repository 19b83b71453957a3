"""Engine side of a wall kind: the fields of the walls of one kind in a scene and the
Taichi functions the engine's kernels call for them (``WallState`` holds the groups).

A kind's module subclasses ``WallGroup`` (``@ti.data_oriented``) and gives ``contact``,
``reference``, ``move``, ``travel`` and ``mark``; the engine unrolls a ``ti.static`` loop
over the groups present, so a scene compiles the code of its own kinds only.
"""
from __future__ import annotations

import numpy as np
import taichi as ti


def load(field, arr) -> None:
    """``field.from_numpy`` with the array cast to the field's own type."""
    arr = np.asarray(arr)
    if arr.dtype.kind == "f":
        arr = arr.astype(np.float32 if field.dtype == ti.f32 else np.float64, copy=False)
    elif arr.dtype.kind in "iu" or arr.dtype.kind == "b":
        arr = arr.astype(np.int32, copy=False)
    field.from_numpy(np.ascontiguousarray(arr))


@ti.data_oriented
class WallGroup:
    """The walls of one kind: ``count`` of them, scene indices ``gid``, kind ``code``.
    Fields named in ``STATE`` change while the scene runs and are saved in snapshots and
    checkpoints under their own names; ``velocity_field`` is the field of the walls'
    translational velocity (m/s). ``STATIC`` fields are uploaded from the model table
    (same names) once."""

    STATE: tuple = ()
    STATIC: tuple = ()
    velocity_field = "velocity"
    radial = False          # a radius that moves (``radius_field``, ``radial_velocity_field``)

    def __init__(self, kind, table: dict, code: int, gids: list[int], real, preal, n_balls: int, caps):
        self.kind, self.table, self.code = kind, table, int(code)
        self.count, self.gid = len(gids), list(gids)
        self.real, self.preal = real, preal
        self.allocate(n_balls, caps)

    # ---- Python side ---------------------------------------------------------------------
    def allocate(self, n_balls: int, caps) -> None:
        """Create the fields (sizes fixed for the scene's life)."""
        raise NotImplementedError

    def upload(self) -> None:
        """Copy the model table into the fields (``STATIC`` and the initial ``STATE``)."""
        for name in self.STATIC + self.STATE:
            if name in self.table:
                load(getattr(self, name), self.table[name])

    def snapshot(self, out: dict) -> None:
        for name in self.STATE:
            out[name] = getattr(self, name).to_numpy()

    def restore(self, snap: dict) -> None:
        for name in self.STATE:
            if name in snap:
                load(getattr(self, name), snap[name])

    def prepare(self, e, skin: float) -> dict[str, int]:
        """Per-ball work before the ball–wall entries are listed (a rebuild); returns the
        capacities it needs (``Capacities`` field → entries), checked by the engine."""
        return {}

    def velocity(self, k: int) -> np.ndarray:
        return np.array(getattr(self, self.velocity_field)[k], float)

    def set_velocity(self, k: int, v) -> None:
        getattr(self, self.velocity_field)[k] = [float(c) for c in v]

    def position(self, k: int) -> np.ndarray:
        """Reference point (m) of wall k now."""
        raise NotImplementedError

    # ---- Taichi side ---------------------------------------------------------------------
    @ti.func
    def contact(self, w, i, x, r):
        """Overlap (m, negative for a gap) of wall w with ball slot i at x (m) of radius r
        (m), the unit normal from the ball to the wall, the wall's velocity at the contact
        point (m/s) and its material."""
        raise NotImplementedError

    @ti.func
    def reference(self, w):
        """Reference point (m) of wall w, about which its moment is taken."""
        raise NotImplementedError

    @ti.func
    def move(self, w, dt):
        """Advance wall w's prescribed motion by dt (s)."""
        raise NotImplementedError

    @ti.func
    def travel(self, w):
        """How far (m) wall w may have come towards its balls since ``mark``: a ball that
        moved d and a wall that moved t meet unlisted only if d + t > skin."""
        raise NotImplementedError

    @ti.func
    def mark(self, w):
        """Remember where wall w is at this rebuild (``travel``)."""
        raise NotImplementedError

    @ti.func
    def radial_push(self, w, x, f):
        """Radial kinds: the outward radial component (N) of the push of a ball at x (m)
        that feels the force f (N) from wall w."""
        return 0.0
