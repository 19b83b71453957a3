"""Time-varying state of a scene as flat Taichi fields (structure of arrays).

``allocate`` creates every field of an engine from a ``Model`` and capacities;
``snapshot``/``restore`` move the complete state (contact history included) to and from
numpy, for checkpoints and for growing a full neighbour table.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import taichi as ti

from . import pairtable

from . import bonds as bonds_mod


@dataclass
class Capacities:
    """Sizes of the tables that hold a variable number of entries."""
    pairs: int          # half neighbour list entries (ball pairs within cut-off)
    wall_entries: int   # ball–wall entries (ball within cut-off of a wall)
    cells: int          # broad-phase cells
    triangles: int = 1  # mesh-wall candidate triangles per ball
    skin: float = 0.0   # Verlet skin (m); compiled into the kernels


# fields saved in a snapshot: name -> (is per-pair table, count attribute)
# vel_pred and omega_pred (viscous scenes) hold a first half kick taken before a rebuild
_BALL_FIELDS = ["pos", "vel", "omega", "force", "torque", "ref_pos", "energy_acc", "vel_pred", "omega_pred", "peak"]
_BALL_STATIC = ["radius", "mass", "inv_mass", "inv_inertia", "material", "ball_id", "slot_of", "body_force",
                "ball_clump", "member_offset"]
_CLUMP_FIELDS = ["clump_pos", "clump_vel", "clump_quat", "clump_L", "clump_omega", "clump_force", "clump_torque"]
_PAIR_FIELDS = ["nbr", "pair_xi", "pair_mr", "pair_force", "tpairs"]
_GROUPED = {"pair_xi", "pair_mr", "pair_force"}   # stored by lane groups (pairtable)


def allocate(e, model, caps: Capacities, real, position_real=None) -> None:
    """Create the fields of engine ``e`` for ``model`` (sizes fixed for the scene's life).
    ``real``: contact arithmetic, velocities, forces, histories; ``position_real``: absolute
    positions of balls, clumps and walls (default ``real``)."""
    n = max(model.n_balls, 1)
    vec = ti.types.vector(3, real)
    preal = position_real or real
    e.real, e.vec3, e.preal = real, vec, preal
    e.n_balls = model.n_balls
    e.caps = caps
    # static per ball
    e.inv_mass = ti.field(real, n)
    e.inv_inertia = ti.field(real, n)
    # storage order: balls are kept in cell order; ball_id[slot] is the scene index
    e.ball_id = ti.field(ti.i32, n)
    e.slot_of = ti.field(ti.i32, n)
    e.perm = ti.field(ti.i32, n)
    e.tmp_vec = ti.Vector.field(3, preal, n)      # holds positions while balls are re-sorted
    e.tmp_real = ti.field(real, n)
    e.tmp_int = ti.field(ti.i32, n)
    # dynamic per ball
    # what a contact reads of its partner ball sits in one record per ball (array of
    # structures): a partner costs one or two cache lines, not one line per field, and the
    # few address streams of a row stay within what the hardware prefetcher follows.
    # Velocities predicted at the end of the step, for dashpots, exist in viscous scenes only.
    viscous = model.features.viscous
    e.pos = ti.Vector.field(3, preal)
    e.vel, e.omega = (ti.Vector.field(3, real) for _ in range(2))
    e.radius, e.mass = ti.field(real), ti.field(real)
    e.material = ti.field(ti.i32)
    record = [e.pos, e.vel, e.omega]
    if viscous:
        e.vel_pred, e.omega_pred = ti.Vector.field(3, real), ti.Vector.field(3, real)
        record += [e.vel_pred, e.omega_pred]
    ti.root.dense(ti.i, n).place(*record, e.radius, e.mass, e.material)
    if not viscous:
        e.vel_pred = ti.Vector.field(3, real, 1)
        e.omega_pred = ti.Vector.field(3, real, 1)
    for name in ("force", "torque"):
        setattr(e, name, ti.Vector.field(3, real, n))
    e.ref_pos = ti.Vector.field(3, preal, n)
    # the health check's per-ball peaks since it last looked (ForceKernels._note_peaks):
    # the largest overlap of the ball's contacts (m), the largest (|v| dt)² of a step (m²)
    # and the other body of that overlap (scene ball ≥ 0, −1 − wall, or a pair's code);
    # raised by the ball's own thread in the final kick, reset by the check. In f64 in
    # every precision, so the code is an exact integer; one record, one store a step
    e.peak = ti.Vector.field(3, ti.f64, n)
    # constant external body force per ball (N), only in scenes that use one
    e.body_force = ti.Vector.field(3, real, n if model.features.body_forces else 1)
    # rigid clumps: members are balls; each clump integrates its centroid and orientation.
    # Per ball: its clump (−1 free) and centre in the clump's principal frame (m)
    clumps = model.features.clumps
    nc = max(model.n_clumps, 1) if clumps else 1
    e.n_clumps = model.n_clumps if clumps else 0
    e.ball_clump = ti.field(ti.i32, n if clumps else 1)
    e.member_offset = ti.Vector.field(3, real, n if clumps else 1)
    e.clump_pos = ti.Vector.field(3, preal, nc)       # centroid (m)
    e.clump_vel = ti.Vector.field(3, real, nc)        # m/s
    e.clump_quat = ti.Vector.field(4, real, nc)       # body → world, (w, x, y, z)
    e.clump_L = ti.Vector.field(3, real, nc)          # world angular momentum (kg·m²/s)
    e.clump_omega = ti.Vector.field(3, real, nc)      # world angular velocity (rad/s)
    e.clump_force = ti.Vector.field(3, real, nc)      # N
    e.clump_torque = ti.Vector.field(3, real, nc)     # about the centroid (N·m)
    e.clump_mass = ti.field(real, nc)
    e.clump_inv_mass = ti.field(real, nc)
    e.clump_inv_inertia = ti.Vector.field(3, real, nc)   # principal, body frame (1/(kg·m²))
    e.clump_first = ti.field(ti.i32, nc + 1)          # member scene balls first[c] … first[c+1]−1
    # material-pair table
    nm = len(model.materials.materials)
    ncol = model.materials.array().shape[2]
    e.laws = ti.Vector.field(ncol, real, (nm, nm))
    # broad phase
    e.n_cells = caps.cells
    e.cell_count = ti.field(ti.i32, caps.cells)
    e.cell_start = ti.field(ti.i32, caps.cells + 1)
    e.cell_fill = ti.field(ti.i32, caps.cells)
    e.cell_balls = ti.field(ti.i32, n)
    e.ball_cell = ti.field(ti.i32, n)
    e.grid_lo = ti.Vector.field(3, preal, ())
    e.grid_h = ti.field(real, ())
    e.grid_dims = ti.Vector.field(3, ti.i32, ())
    # half neighbour list (CSR) and its contact history; *_new are the rebuild buffers
    e.row_start = ti.field(ti.i32, n + 1)
    e.row_start_new = ti.field(ti.i32, n + 1)
    e.nbr_count = ti.field(ti.i32, n)
    e.n_pairs = ti.field(ti.i32, ())
    e.nbr = ti.field(ti.i32, caps.pairs)
    e.nbr_new = ti.field(ti.i32, caps.pairs)
    e.pair_xi_new = ti.Vector.field(3, real, caps.pairs)
    rolling_pairs = caps.pairs if model.features.rolling else 1
    # what the force pass reads and writes of a pair is grouped by its lanes in f64, where
    # four lanes fill a 256-bit register that takes two shuffles per value to take apart
    # (pairtable); f32 lanes fill 128 bits, cheap to take apart, and the final kick's
    # gather does better with each pair's record in one piece (group of one)
    L = e.lanes if real == ti.f64 else 1
    e.pair_mr = pairtable.field(3, L, real, rolling_pairs)
    e.pair_mr_new = ti.Vector.field(3, real, rolling_pairs)
    e.pair_force_new = ti.Vector.field(3, real, caps.pairs)
    e.pair_xi = pairtable.field(3, L, real, caps.pairs)
    e.pair_force = pairtable.field(3, L, real, caps.pairs)       # on ball i (N)
    # what each ball gathers of a pair (its row ball i, n × F and half the overlap, from
    # which both torques follow; the work of its dashpots and slider when energy is tracked)
    # and the transposed list (pairs where a ball is j): the force pass needs no atomics
    e.pair_ball = ti.field(ti.i32, caps.pairs)
    e.pair_nxf = pairtable.field(3, L, real, caps.pairs)          # n × F (N)
    e.pair_half_overlap = pairtable.field(1, L, real, caps.pairs)  # δ/2 (m)
    e.pair_work = pairtable.field(2, L, real, caps.pairs if model.features.energy else 1)   # J
    e.trow_start = ti.field(ti.i32, n + 1)
    e.tcount = ti.field(ti.i32, n)
    e.tpairs = ti.field(ti.i32, caps.pairs)
    e.skin = caps.skin
    # scalars: gravity, rebuild state, energy accumulators, statistics (engine precision)
    e.gravity = ti.Vector.field(3, real, ())
    e.rebuild_flag = ti.field(ti.i32, ())   # 1 once a ball moved far enough to need a new list
    # energy books per ball (J): 0 body work, 1 boundary work, 2 viscous damping, 3 local
    # damping, 4 friction; each loop adds to the ball it owns (a clump's terms go to its
    # first member), so two threads never add into the same place. Totals: the column sums.
    e.energy_acc = ti.Vector.field(5, real, n if model.features.energy else 1)
    # per force pass: 0 ball contacts, 1 wall contacts, 2 max overlap (m), 3 max normal force (N),
    # 4 max overlap / radius, 5 strain energy (J)
    e.stats = ti.field(real, 8)
    e.scratch = ti.field(real, 8)
    # bond table (dem.bonds); size 1 in a bond-free scene
    bonds_mod.allocate(e, model, caps, real)


def _load(field, arr) -> None:
    """``field.from_numpy`` with the array cast to the field's own type (no f64 → f32 warnings)."""
    arr = np.asarray(arr)
    if arr.dtype.kind == "f":
        arr = arr.astype(np.float32 if field.dtype == ti.f32 else np.float64, copy=False)
    elif arr.dtype.kind in "iu":
        arr = arr.astype(np.int32, copy=False)
    field.from_numpy(np.ascontiguousarray(arr))


def upload(e, model, gravity) -> None:
    """Copy the static model and initial state into the fields."""
    if model.n_balls:
        _load(e.radius, model.radius)
        _load(e.mass, model.mass)
        _load(e.inv_mass, 1.0 / model.mass)
        _load(e.inv_inertia, 1.0 / model.inertia)
        _load(e.material, model.material.astype(np.int32))
        _load(e.pos, model.position)
        _load(e.vel, model.velocity)
        _load(e.omega, model.angular_velocity)
        _load(e.ball_id, np.arange(model.n_balls))
        if model.features.body_forces:
            _load(e.body_force, model.body_force)
        _load(e.slot_of, np.arange(model.n_balls))
    if model.features.clumps and model.n_clumps:
        cs = model.clumps
        _load(e.ball_clump, cs.ball_clump)
        _load(e.member_offset, cs.member_offset)
        _load(e.clump_pos, cs.position)
        _load(e.clump_vel, cs.velocity)
        _load(e.clump_quat, cs.orientation)
        _load(e.clump_L, cs.angular_momentum())
        _load(e.clump_omega, cs.angular_velocity)
        _load(e.clump_mass, cs.mass)
        _load(e.clump_inv_mass, 1.0 / cs.mass)
        _load(e.clump_inv_inertia, 1.0 / cs.moments)
        _load(e.clump_first, cs.first)
    _load(e.laws, model.materials.array())
    e.gravity[None] = [float(g) for g in gravity]
    bonds_mod.upload(e, model, _load)


def _books(field, arr):
    """Energy books of a checkpoint written when they were one total per term (shape (k,)):
    the totals go to the first row of the per-ball (per-bond) table."""
    arr = np.asarray(arr)
    if (arr.ndim == 1 and isinstance(field, ti.lang.matrix.MatrixField) and len(field.shape) == 1
            and field.m == 1 and field.n == arr.shape[0]):
        rows = np.zeros((field.shape[0], arr.shape[0]))
        rows[0] = arr
        return rows
    return arr


def snapshot(e) -> dict[str, np.ndarray]:
    """Complete dynamic state as numpy arrays (pair tables cut to the used length)."""
    out = {name: getattr(e, name).to_numpy() for name in _BALL_FIELDS + _BALL_STATIC + _CLUMP_FIELDS}
    for count, rows, names in (("n_pairs", "row_start", _PAIR_FIELDS),):
        k = int(getattr(e, count)[None])
        out[count] = np.array(k)
        out[rows] = getattr(e, rows).to_numpy()
        for name in names:
            f = getattr(e, name)
            out[name] = pairtable.to_numpy(f, k) if name in _GROUPED else f.to_numpy()[:k]
    out["trow_start"] = e.trow_start.to_numpy()
    for name in bonds_mod.BOND_STATE_FIELDS:
        out[name] = getattr(e, name).to_numpy()
    return out


def restore(e, snap: dict[str, np.ndarray]) -> None:
    """Load a ``snapshot`` (possibly into an engine with larger tables)."""
    for name in _BALL_FIELDS + _BALL_STATIC + _CLUMP_FIELDS:
        if name in snap:     # checkpoints written before clumps existed lack the clump fields
            _load(getattr(e, name), _books(getattr(e, name), snap[name]))
    for count, rows, names in (("n_pairs", "row_start", _PAIR_FIELDS),):
        getattr(e, count)[None] = int(snap[count])
        _load(getattr(e, rows), snap[rows])
        for name in names:
            f = getattr(e, name)
            if name in _GROUPED:
                pairtable.load(f, np.asarray(snap[name]))
                continue
            arr = f.to_numpy()
            src = np.asarray(snap[name])
            k = min(len(src), arr.shape[0])
            arr[:k] = src[:k]
            _load(f, arr)
    _load(e.trow_start, np.asarray(snap["trow_start"], np.int32))
    for name in bonds_mod.BOND_STATE_FIELDS:
        if name in snap:
            _load(getattr(e, name), _books(getattr(e, name), snap[name]))
