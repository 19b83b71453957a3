"""Balls and clumps added and removed during a run: the model and the engine's snapshot
edited in numpy (no Taichi), for ``Simulation.add_balls``, ``remove_balls``,
``add_clumps`` and ``remove_clumps``.

Scene indices: an addition appends (the new balls and clumps take the next indices, the
others keep theirs); a removal renumbers (the balls and clumps after a removed one move
down, in their order). The snapshot is in the engine's storage order (slots): the kept
slots keep their order and their records, new balls get the slots after the last, so
every contact, wall entry and bond that does not involve a removed ball keeps its history
bit for bit (tangential spring, rolling moment, bond forces, Burgers internal state).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .clumps import ClumpSet
from .errors import ConfigError
from .model import Model

# dynamic per-ball records (storage order) and the feature each exists under
_DYNAMIC = {"pos": None, "vel": None, "omega": None, "force": None, "torque": None, "ref_pos": None, "peak": None,
            "vel_pred": "viscous", "omega_pred": "viscous", "body_force": "body_forces", "energy_acc": "energy"}
# static per-ball records, remade from the new model in the new storage order
_STATIC = {"radius": None, "mass": None, "inv_mass": None, "inv_inertia": None, "material": None,
           "ball_clump": "clumps", "member_offset": "clumps"}
_CLUMP_DYNAMIC = ("clump_pos", "clump_vel", "clump_quat", "clump_L", "clump_omega", "clump_force", "clump_torque")
# per-bond records and the bond kind each exists for
_BOND = {"bond_status": None, "bond_force": None, "bond_moment": None, "bond_where": None,
         "pb_fn": "parallel_bonds", "pb_fs": "parallel_bonds", "pb_mn": "parallel_bonds", "pb_ms": "parallel_bonds",
         "cb_xi": "contact_bonds", "bu_fn": "burgers", "bu_ukn": "burgers", "bu_fs": "burgers", "bu_uks": "burgers",
         "bond_energy_acc": "energy"}


def _on(features, flag) -> bool:
    return flag is None or bool(getattr(features, flag))


def _fold(arr: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Rows ``keep`` of energy books, the dropped rows' sums added to the first row kept
    (the books are totals; the row a term sits in has no meaning)."""
    out = arr[keep].copy()
    if len(out) and (~keep).any():
        out[0] += arr[~keep].sum(axis=0)
    return out


def _pad(arr: np.ndarray, n: int) -> np.ndarray:
    """``arr`` to at least n ≥ 1 rows (a field is never empty), zeros appended."""
    if len(arr) >= max(n, 1):
        return arr
    return np.concatenate([arr, np.zeros((max(n, 1) - len(arr),) + arr.shape[1:], arr.dtype)])


def _csr_keep(row_start: np.ndarray, count: int, keep_row: np.ndarray, keep_entry: np.ndarray) -> np.ndarray:
    """New row starts of a CSR table whose rows ``keep_row`` and entries ``keep_entry`` stay."""
    rows = np.repeat(np.arange(len(keep_row)), np.diff(row_start[: len(keep_row) + 1]))[:count]
    per_row = np.bincount(rows[keep_entry], minlength=len(keep_row))[keep_row]
    return np.concatenate([[0], np.cumsum(per_row)]).astype(np.int32)


# ---- removal -----------------------------------------------------------------------------
def remove(model: Model, snap: dict, balls: np.ndarray, clumps: np.ndarray):
    """The model and snapshot without scene balls ``balls`` and clumps ``clumps`` (their
    members go too; every removed ball's contacts, wall entries and bonds with it).
    Returns them, ``new_ball`` and ``new_clump`` (old index → new one, −1 removed)."""
    n, cs = model.n_balls, model.clumps
    gone = np.zeros(n, bool)
    gone[balls] = True
    gone_clump = np.zeros(cs.count, bool)
    gone_clump[clumps] = True
    if cs.count:
        gone |= (cs.ball_clump >= 0) & gone_clump[np.maximum(cs.ball_clump, 0)]
    keep = ~gone
    new_ball = np.where(keep, np.cumsum(keep) - 1, -1)
    new_clump = np.where(~gone_clump, np.cumsum(~gone_clump) - 1, -1)
    m = int(keep.sum())

    # ---- storage order: slots of kept balls, in their order
    ball_id = np.asarray(snap["ball_id"])[:n]
    keep_slot = keep[ball_id]
    new_slot = np.where(keep_slot, np.cumsum(keep_slot) - 1, -1)
    out = dict(snap)
    feats = model.features
    for name, flag in _DYNAMIC.items():
        if _on(feats, flag) and name in snap:
            arr = np.asarray(snap[name])[:n]
            out[name] = _pad(_fold(arr, keep_slot) if name == "energy_acc" else arr[keep_slot], m)
    _renumber_peaks(out["peak"], new_ball)
    out["ball_id"] = _pad(new_ball[ball_id[keep_slot]].astype(np.int32), m)
    for table in (("n_pairs", "row_start", ("nbr", "pair_xi", "pair_mr", "pair_force"), "tpairs"),
                  ("n_wall_entries", "wrow_start", ("went_wall", "went_xi", "went_mr", "went_force", "went_branch"),
                   None)):
        count, rows, names, transposed = table
        k = int(snap[count])
        row_start = np.asarray(snap[rows])
        owner = np.repeat(np.arange(n), np.diff(row_start[: n + 1]))[:k]
        ok = keep_slot[owner]
        if count == "n_pairs":
            nbr = np.asarray(snap["nbr"])[:k]
            ok &= keep_slot[nbr]
        out[rows] = _pad(_csr_keep(row_start, k, keep_slot, ok), m + 1)
        out[count] = np.array(int(ok.sum()))
        for name in names:
            arr = np.asarray(snap[name])
            if len(arr) >= k and (name not in ("pair_mr", "went_mr") or feats.rolling):
                out[name] = arr[:k][ok]
        if count == "n_pairs":
            out["nbr"] = new_slot[np.asarray(snap["nbr"])[:k][ok]].astype(np.int32)
            out["tpairs"] = np.zeros(int(ok.sum()), np.int32)    # the rebuild that follows remakes it
    out["trow_start"] = np.zeros(max(m, 1) + 1, np.int32)
    if "mesh" in feats.wall_kinds:      # remade by the rebuild that follows
        tri = np.asarray(snap["tri_cand"])
        out["tri_cand"] = np.zeros((max(m, 1), tri.shape[1]), tri.dtype)
        out["tri_cand_count"] = np.zeros(max(m, 1), np.int32)

    # ---- clumps
    kc = ~gone_clump
    for name in _CLUMP_DYNAMIC:
        if feats.clumps and cs.count:
            out[name] = _pad(np.asarray(snap[name])[: cs.count][kc], int(kc.sum()))
    new_cs = cs
    if cs.count:
        owner = cs.ball_clump[keep]
        new_cs = dataclasses.replace(
            cs, template=cs.template[kc], position=snap_clumps(snap, "clump_pos", cs)[kc],
            orientation=snap_clumps(snap, "clump_quat", cs)[kc], velocity=snap_clumps(snap, "clump_vel", cs)[kc],
            angular_velocity=snap_clumps(snap, "clump_omega", cs)[kc], mass=cs.mass[kc], moments=cs.moments[kc],
            material=cs.material[kc], scale=cs.scale[kc],
            first=np.concatenate([new_ball[cs.first[:-1][kc]], [m]]).astype(np.int32) if kc.any()
            else np.array([m], np.int32),
            ball_clump=np.where(owner >= 0, new_clump[np.maximum(owner, 0)], -1).astype(np.int32),
            member_offset=cs.member_offset[keep])
    elif len(cs.ball_clump):
        new_cs = dataclasses.replace(cs, ball_clump=cs.ball_clump[keep], member_offset=cs.member_offset[keep])

    # ---- bonds (dem.bondlaws.Bonds: scene ball indices)
    bonds = model.bonds
    if bonds is not None and bonds.count:
        kb = keep[bonds.a] & keep[bonds.b]
        nb = int(kb.sum())
        for name, flag in _BOND.items():
            if feats.bonds and _on(feats, flag) and name in snap:
                arr = np.asarray(snap[name])[: bonds.count]
                out[name] = _pad(_fold(arr, kb) if name == "bond_energy_acc" else arr[kb], nb)
        bonds = dataclasses.replace(bonds, a=new_ball[bonds.a[kb]].astype(np.int32),
                                    b=new_ball[bonds.b[kb]].astype(np.int32), group=bonds.group[kb],
                                    kind=bonds.kind[kb], rbar=bonds.rbar[kb])

    x, v, w = _scene_order(snap, n)
    model = dataclasses.replace(
        model, radius=model.radius[keep], mass=model.mass[keep], inertia=model.inertia[keep],
        material=model.material[keep], position=x[keep], velocity=v[keep], angular_velocity=w[keep],
        body_force=None if model.body_force is None else model.body_force[keep], clumps=new_cs, bonds=bonds)
    _static(model, out)
    return model, out, new_ball, new_clump


def partners(model: Model, snap: dict, gone: np.ndarray) -> np.ndarray:
    """Scene balls with a contact carrying force, or a bond, to a ball of ``gone`` (mask)."""
    n = model.n_balls
    ids = np.asarray(snap["ball_id"])[:n]
    k = int(snap["n_pairs"])
    rows = ids[np.repeat(np.arange(n), np.diff(np.asarray(snap["row_start"])[: n + 1]))[:k]]
    cols = ids[np.asarray(snap["nbr"])[:k]]
    on = np.any(np.asarray(snap["pair_force"])[:k] != 0, axis=1)
    out = [rows[on & gone[cols]], cols[on & gone[rows]]]
    if model.bonds is not None and model.bonds.count:
        a, b = model.bonds.a, model.bonds.b
        out += [a[gone[b]], b[gone[a]]]
    return np.unique(np.concatenate(out)).astype(np.int64)


def snap_clumps(snap: dict, name: str, cs: ClumpSet) -> np.ndarray:
    """Clump records of the snapshot (clump order) as float arrays."""
    return np.asarray(snap[name], float)[: cs.count]


def _scene_order(snap: dict, n: int):
    """Current positions (m), velocities (m/s) and angular velocities (rad/s) by scene ball."""
    slot = np.asarray(snap["slot_of"])[:n]
    return tuple(np.asarray(snap[k], float)[:n][slot] for k in ("pos", "vel", "omega"))


def _static(model: Model, out: dict) -> None:
    """Static per-ball records and ``slot_of`` of the snapshot, from ``model`` in the
    snapshot's storage order (``ball_id``)."""
    n = model.n_balls
    ids = np.asarray(out["ball_id"])[:n]
    slot_of = np.zeros(max(n, 1), np.int32)
    slot_of[ids] = np.arange(n)
    out["slot_of"] = slot_of
    src = {"radius": model.radius, "mass": model.mass, "inv_mass": 1.0 / model.mass, "inv_inertia": 1.0 / model.inertia,
           "material": model.material, "ball_clump": model.clumps.ball_clump, "member_offset": model.clumps.member_offset}
    for name, flag in _STATIC.items():
        if _on(model.features, flag):
            out[name] = _pad(np.asarray(src[name])[ids], n)
        else:
            out.pop(name, None)       # the new engine's upload holds the placeholder


# ---- addition ------------------------------------------------------------------------------
def add(model: Model, snap: dict, extra: Model) -> tuple[Model, dict, np.ndarray]:
    """The model and snapshot with the balls and clumps of ``extra`` (a model built with
    the same materials, holding only the new ones). Scene order stays free balls first,
    then clump members (``Model``): new free balls follow the free balls, so the members'
    indices move up by their count; new members come last. Their records go to the slots
    after the last (forces zero: the caller evaluates them). Returns the model, the
    snapshot and ``new_ball`` (old scene index → new one)."""
    n, k = model.n_balls, extra.n_balls
    cs, ecs = model.clumps, extra.clumps
    member = cs.ball_clump >= 0 if len(cs.ball_clump) == n else np.zeros(n, bool)
    emember = ecs.ball_clump >= 0 if len(ecs.ball_clump) == k else np.zeros(k, bool)
    kf = int((~emember).sum())             # new free balls
    nf = int((~member).sum())              # free balls now: scene balls 0 … nf − 1
    new_ball = np.arange(n) + np.where(member, kf, 0)
    # scene index of each extra ball: its free balls after ours, its members at the end
    extra_id = np.where(emember, n + kf + np.cumsum(emember) - 1, nf + np.cumsum(~emember) - 1)
    order = np.empty(n + k, np.int64)      # new scene index → (old ball, or n + extra ball)
    order[new_ball] = np.arange(n)
    order[extra_id] = n + np.arange(k)

    def scene(old_arr, extra_arr):
        return np.concatenate([np.asarray(old_arr), np.asarray(extra_arr)])[order]

    x, v, w = _scene_order(snap, n)
    templates = list(cs.templates)
    tmap = []
    for t in ecs.templates:
        hit = [i for i, u in enumerate(templates) if u is t]
        if not hit:
            templates.append(t)
        tmap.append(hit[0] if hit else len(templates) - 1)
    tmap = np.array(tmap, np.int32)
    cur = {name: snap_clumps(snap, key, cs) for name, key in (("position", "clump_pos"), ("orientation", "clump_quat"),
                                                              ("velocity", "clump_vel"), ("angular_velocity", "clump_omega"))}
    old_owner = cs.ball_clump if len(cs.ball_clump) == n else -np.ones(n, np.int32)
    old_offset = cs.member_offset if len(cs.member_offset) == n else np.zeros((n, 3))
    efirst = ecs.first[1:] - ecs.first[0] + n + kf if ecs.count else np.zeros(0, np.int64)
    new_cs = ClumpSet(
        templates=templates, template=np.concatenate([cs.template, tmap[ecs.template]]).astype(np.int32),
        position=np.concatenate([cur["position"], ecs.position]).reshape(-1, 3),
        orientation=np.concatenate([cur["orientation"], ecs.orientation]).reshape(-1, 4),
        velocity=np.concatenate([cur["velocity"], ecs.velocity]).reshape(-1, 3),
        angular_velocity=np.concatenate([cur["angular_velocity"], ecs.angular_velocity]).reshape(-1, 3),
        mass=np.concatenate([cs.mass, ecs.mass]), moments=np.concatenate([cs.moments, ecs.moments]).reshape(-1, 3),
        material=np.concatenate([cs.material, ecs.material]).astype(np.int32),
        first=np.concatenate([cs.first[:-1] + kf, [n + kf], efirst]).astype(np.int32),
        scale=np.concatenate([cs.scale, ecs.scale]),
        ball_clump=scene(old_owner, np.where(emember, ecs.ball_clump + cs.count, -1)).astype(np.int32),
        member_offset=scene(old_offset, ecs.member_offset if len(ecs.member_offset) == k else np.zeros((k, 3))))
    # a new material brings its laws: the kernels are compiled with them too (never fewer)
    from .builder import law_features, needed_pairs
    wl = model.walls
    walls = {int(m) for m in np.asarray(wl.material).ravel()}
    laws = law_features(model.materials, needed_pairs({int(m) for m in np.concatenate([model.material,
                                                                                          extra.material])}, walls))
    feats = dataclasses.replace(model.features, clumps=new_cs.count > 0 or model.features.clumps,
                                contact=model.features.contact | laws)
    body = None if model.body_force is None else scene(model.body_force, np.zeros((k, 3)))
    new = dataclasses.replace(
        model, radius=scene(model.radius, extra.radius), mass=scene(model.mass, extra.mass),
        inertia=scene(model.inertia, extra.inertia), material=scene(model.material, extra.material).astype(np.int32),
        position=scene(x, extra.position), velocity=scene(v, extra.velocity),
        angular_velocity=scene(w, extra.angular_velocity), body_force=body, clumps=new_cs, features=feats)
    if model.bonds is not None and model.bonds.count:
        new.bonds = dataclasses.replace(model.bonds, a=new_ball[model.bonds.a].astype(np.int32),
                                        b=new_ball[model.bonds.b].astype(np.int32))

    out = dict(snap)
    old = model.features
    start = {"pos": extra.position, "vel": extra.velocity, "omega": extra.angular_velocity,
             "ref_pos": extra.position, "vel_pred": extra.velocity, "omega_pred": extra.angular_velocity}
    for name, flag in _DYNAMIC.items():
        if _on(feats, flag) and name in snap:
            arr = np.asarray(snap[name])[:n] if _on(old, flag) else np.zeros((n,) + np.asarray(snap[name]).shape[1:])
            rows = np.asarray(start[name], arr.dtype) if name in start else np.zeros((k,) + arr.shape[1:], arr.dtype)
            out[name] = _pad(np.concatenate([arr, rows]), n + k)
    _renumber_peaks(out["peak"], new_ball)
    out["ball_id"] = np.concatenate([new_ball[np.asarray(snap["ball_id"])[:n]], extra_id]).astype(np.int32)
    for count, rows in (("n_pairs", "row_start"), ("n_wall_entries", "wrow_start")):
        rs = np.asarray(snap[rows])[: n + 1]
        out[rows] = np.concatenate([rs, np.full(k, rs[-1])]).astype(np.int32)    # empty rows
    out["trow_start"] = np.zeros(n + k + 1, np.int32)
    if "mesh" in old.wall_kinds:
        tri = np.asarray(snap["tri_cand"])
        out["tri_cand"] = np.zeros((n + k, tri.shape[1]), tri.dtype)
        out["tri_cand_count"] = np.zeros(n + k, np.int32)
    if new_cs.count:
        L = ecs.angular_momentum() if ecs.count else np.zeros((0, 3))
        add_rows = {"clump_pos": ecs.position, "clump_vel": ecs.velocity, "clump_quat": ecs.orientation,
                    "clump_L": L, "clump_omega": ecs.angular_velocity}
        for name in _CLUMP_DYNAMIC:
            width = 4 if name == "clump_quat" else 3
            arr = np.asarray(snap[name], float)[: cs.count].reshape(-1, width)
            rows = np.asarray(add_rows.get(name, np.zeros((ecs.count, width))), float).reshape(-1, width)
            out[name] = np.concatenate([arr, rows])
    _static(new, out)
    return new, out, new_ball


def _renumber_peaks(peak: np.ndarray, new_ball: np.ndarray) -> None:
    """Partners of the health check's peaks (resolved: scene ball ≥ 0, wall −1 − w) in the
    new numbering; a peak whose partner is gone is dropped."""
    partner = np.rint(peak[:, 2]).astype(np.int64)
    ball = partner >= 0
    to = new_ball[np.clip(partner, 0, len(new_ball) - 1)] if len(new_ball) else np.zeros_like(partner)
    peak[ball & (to < 0), 0] = 0.0
    peak[ball, 2] = np.maximum(to[ball], 0)


def overlaps(x_new, r_new, x, r, limit: float, where: str, clump_new=None) -> None:
    """ConfigError when a new ball (m) overlaps another (a ball already there or another
    new one, not of its own new clump ``clump_new``) by more than ``limit`` of its radius
    (the health check's rule)."""
    from scipy.spatial import cKDTree
    allx, allr = np.concatenate([x, x_new]), np.concatenate([r, r_new])
    if len(allx) < 2 or not len(x_new):
        return
    tree = cKDTree(allx)
    base = len(x)
    for a, (p, ra) in enumerate(zip(x_new, r_new)):
        for b in tree.query_ball_point(p, ra + float(allr.max())):
            if b == base + a or (b >= base and clump_new is not None and clump_new[a] >= 0
                                 and clump_new[b - base] == clump_new[a]):
                continue
            delta = ra + allr[b] - float(np.linalg.norm(allx[b] - p))
            ratio = delta / min(ra, allr[b])
            if ratio > limit:
                other = f"ball {b}" if b < base else f"new ball {b - base}"
                raise ConfigError(where, p.tolist(), f"new ball {a} would overlap {other} by {ratio:.2f} of its "
                                  f"radius (limit: simulation.max_overlap_ratio = {limit:g})")


def ids(value, count: int, what: str) -> np.ndarray:
    """Scene indices ``value`` (one or many) checked against ``count``."""
    arr = np.unique(np.atleast_1d(np.asarray(value)).astype(np.int64)) if np.size(value) else np.zeros(0, np.int64)
    bad = arr[(arr < 0) | (arr >= count)]
    if len(bad):
        raise ConfigError(f"remove_{what}", int(bad[0]), f"{what[:-1]} index must be 0 … {count - 1}" if count
                          else f"the scene has no {what}")
    return arr
