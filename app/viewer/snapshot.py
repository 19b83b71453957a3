"""What the simulation thread hands to the viewer: numpy copies, never Taichi fields.

``scene_info(sim)`` describes what does not change (radii, materials, wall meshes, regions,
clump templates, recorder columns); ``capture(sim, ...)`` copies what does (positions,
velocities, contacts, wall displacements, clumps, bonds, new history rows). Both must be
called on the thread that runs Taichi; the result is plain numpy and may cross threads.

Clumps and bonds are read when the engine provides them (the 'Aggregate shapes and rigid
clumps' and 'Mastic contact laws' work). The viewer expects:

* ``sim.model.clump_templates``: a list of objects with ``vertices`` (V,3) and ``faces``
  (F,3) of the true shape in the clump's body frame (``shapes.ClumpTemplate`` has them);
* ``sim.engine.clump_arrays()`` → dict with ``template`` (M,) int, ``position`` (M,3) m,
  ``orientation`` (M,4) quaternion wxyz, and optionally ``velocity`` (M,3) m/s,
  ``material`` (M,) int, ``scale`` (M,) (factor on the template's lengths) and
  ``ball_clump`` (N,) int (clump of each ball, −1 for free balls);
* ``sim.engine.bond_arrays()`` → dict with ``i``, ``j`` (B,) ball indices and ``state``
  (B,) int: 0 intact, 1 broken in tension, 2 broken in shear.

A protocol may supply the same through ``Protocol.extras(sim)``.
"""
from __future__ import annotations

import threading
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import geometry

BOND_INTACT, BOND_TENSION, BOND_SHEAR = 0, 1, 2
BOND_STATES = {BOND_INTACT: "intact", BOND_TENSION: "broken in tension", BOND_SHEAR: "broken in shear"}


@dataclass
class WallInfo:
    """A wall's surface at time zero (world coordinates) and what moves it."""
    name: str
    kind: str            # plane | cylinder | mesh | a registered kind
    local: int           # index within its kind
    vertices: np.ndarray
    faces: np.ndarray
    radius: float | None = None      # a radial wall's radius the vertices are drawn at (m)
    redraw: object = None            # radius (m) → (vertices, faces) at time zero, radial walls

    def at_radius(self, radius: float) -> "WallInfo":
        """This wall drawn at ``radius`` (m): a servo or a radial velocity moves a cylinder's
        radius, which the viewer shows (the drawing is cached until the radius changes)."""
        if self.redraw is None or radius is None or not np.isfinite(radius) or radius == self.radius:
            return self
        v, f = self.redraw(radius)
        return WallInfo(self.name, self.kind, self.local, np.asarray(v, float), np.asarray(f, np.uint32), radius,
                        self.redraw)


@dataclass
class ClumpTemplateInfo:
    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""


@dataclass
class SceneInfo:
    """The static part of a scene, sent to the viewer once per build."""
    n_balls: int
    radius: np.ndarray
    material: np.ndarray
    material_names: list[str]
    position0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    walls: list[WallInfo] = field(default_factory=list)
    regions: dict = field(default_factory=dict)
    clump_templates: list[ClumpTemplateInfo] = field(default_factory=list)
    history_columns: list[str] = field(default_factory=list)
    curves: dict[str, list[str]] = field(default_factory=dict)
    title: str = ""
    total_steps: int | None = None

    @property
    def extent(self) -> float:
        return float(np.linalg.norm(self.hi - self.lo))


@dataclass
class ClumpState:
    template: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    velocity: np.ndarray | None = None
    material: np.ndarray | None = None
    ball_clump: np.ndarray | None = None
    scale: np.ndarray | None = None      # (M,) factor on the template's lengths


@dataclass
class BondState:
    i: np.ndarray
    j: np.ndarray
    state: np.ndarray


@dataclass
class Snapshot:
    """The moving part of a scene at one step (SI units), plus the run's status.

    ``contacts`` (i, j, force, point, normal as from ``Engine.contacts()``) is a dict or a
    ``LazyContacts`` holding the engine's raw tables, which the viewer thread turns into
    contacts on first use, so the simulation thread only copies arrays."""
    step: int
    time: float
    dt: float
    position: np.ndarray
    velocity: np.ndarray
    contacts: Mapping
    wall_offset: np.ndarray
    wall_radius: np.ndarray | None = None    # per wall, a radial wall's radius now (m; nan: none)
    clumps: ClumpState | None = None
    bonds: BondState | None = None
    history_rows: list = field(default_factory=list)
    state: str = "running"
    message: str = ""
    done: int = 0
    total: int | None = None
    rate: float = float("nan")      # particle-steps per second of the run so far
    taken_at: float = field(default_factory=_time.perf_counter)

    @property
    def n_balls(self) -> int:
        return int(self.position.shape[0])


class LazyContacts(Mapping):
    """Contacts computed from raw engine tables on first access (thread-safe)."""

    def __init__(self, raw: dict):
        self._raw = raw
        self._data: dict | None = None
        self._lock = threading.Lock()

    def _get(self) -> dict:
        if self._data is None:
            with self._lock:
                if self._data is None:
                    self._data = contacts_from_raw(self._raw)
                    self._raw = None
        return self._data

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


_RAW_FIELDS = ("n_pairs", "row_start", "nbr", "pair_force", "pos", "vel", "radius")
# of the walls' container (``engine.walls``)
_RAW_WALL_FIELDS = ("n_wall_entries", "wrow_start", "went_force", "went_branch", "went_wall")


def raw_state(e, cache: dict | None = None) -> dict | None:
    """Positions, velocities and contact tables of engine ``e`` as plain numpy copies in the
    engine's storage order (a few memory copies; None if the engine has other tables).
    ``derive(raw)`` turns them into scene-order positions and ``Engine.contacts()``-style
    contacts; ``Capturer`` checks once per scene that both agree with the engine's API."""
    if not all(hasattr(e, k) for k in _RAW_FIELDS) or not all(hasattr(getattr(e, "walls", None), k)
                                                              for k in _RAW_WALL_FIELDS):
        return None
    if getattr(getattr(e, "features", None), "bonds", False):
        return None          # bonds add their own contacts and hide the pairs they replace
    from dem import pairtable   # imports Taichi: not at import, so `mastic view --help` starts without it
    n = e.n_balls
    npairs = int(e.n_pairs[None])
    # per-ball tables that only change when the engine reorders its balls (at a rebuild)
    key = (id(e), getattr(e, "rebuilds", None))
    static = cache.get("static") if cache is not None and cache.get("key") == key and key[1] is not None else None
    if static is None:
        static = {"radius": e.radius.to_numpy()[:n]}
        if hasattr(e, "ball_id") and hasattr(e, "slot_of"):      # balls kept in cell order
            static["ball_id"] = e.ball_id.to_numpy()[:n]
            static["slot_of"] = e.slot_of.to_numpy()[:n].astype(np.intp)
        if cache is not None:
            cache.update(key=key, static=static)
    raw = {"pos": e.pos.to_numpy()[:n], "vel": e.vel.to_numpy()[:n], **static,
           "row_start": e.row_start.to_numpy()[: n + 1], "nbr": e.nbr.to_numpy()[:npairs],
           "pair_force": pairtable.to_numpy(e.pair_force, npairs), "n_wall_entries": int(e.walls.n_wall_entries[None])}
    nw = raw["n_wall_entries"]
    if nw:
        raw.update(wrow_start=e.walls.wrow_start.to_numpy()[: n + 1], went_force=e.walls.went_force.to_numpy()[:nw],
                   went_branch=e.walls.went_branch.to_numpy()[:nw], went_wall=e.walls.went_wall.to_numpy()[:nw])
    return raw


def scene_order(raw: dict, a: np.ndarray) -> np.ndarray:
    """Per-ball array ``a`` (storage order) in scene order."""
    return np.take(a, raw["slot_of"], axis=0) if "slot_of" in raw else a


def contacts_from_raw(raw: dict) -> dict:
    """Active contacts from raw tables, as ``Engine.contacts()`` computes them (to round-off):
    i, j scene indices (j = −1 − wall index for ball–wall), force on ball i (N), contact
    point (m), unit normal from i towards j."""
    pos, rad = raw["pos"], raw["radius"]
    n = len(pos)
    ids = raw.get("ball_id")
    j = raw["nbr"].astype(np.intp)
    i = np.repeat(np.arange(n), np.diff(raw["row_start"]))
    d = np.take(pos, j, axis=0)
    d -= np.take(pos, i, axis=0)
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    delta = np.take(rad, i) + np.take(rad, j) - dist
    on = (delta > 0) & (dist > 0)
    force = raw["pair_force"]
    if not on.all():
        i, j, d, dist, delta, force = i[on], j[on], d[on], dist[on], delta[on], force[on]
    d /= dist[:, None]
    nrm = d
    point = (np.take(rad, i) - 0.5 * delta)[:, None] * nrm
    point += np.take(pos, i, axis=0)
    if ids is not None:
        i, j = np.take(ids, i), np.take(ids, j)
    out = {"i": i, "j": j, "force": force, "point": point, "normal": nrm}
    if raw["n_wall_entries"]:
        wi = np.repeat(np.arange(n), np.diff(raw["wrow_start"]))
        wf, wb, wg = raw["went_force"], raw["went_branch"], raw["went_wall"]
        act = np.any(wf != 0.0, axis=1)
        wb = wb[act]
        bl = np.sqrt(np.einsum("ij,ij->i", wb, wb))
        wia = wi[act]
        out = {"i": np.concatenate([i, ids[wia] if ids is not None else wia]), "j": np.concatenate([j, -1 - wg[act]]),
               "force": np.concatenate([force, wf[act]]),
               "point": np.concatenate([point, pos[wia] + wb]),
               "normal": np.concatenate([nrm, wb / np.maximum(bl, 1e-300)[:, None]])}
    return out


def _same(a: dict, b) -> bool:
    """Same contacts: equal indices, floats equal to round-off."""
    if set(a) != set(b):
        return False
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        if x.shape != y.shape:
            return False
        if np.issubdtype(x.dtype, np.integer):
            if not np.array_equal(x, y):
                return False
        elif not np.allclose(x, y, rtol=1e-9, atol=0.0):
            return False
    return True


def _wall_refs(sim) -> np.ndarray:
    """Reference point of every wall (global index) now, through the wall handles."""
    return np.array([h.position for h in sim.walls], float).reshape(-1, 3)


def _wall_radii(sim) -> np.ndarray:
    """Radius of every radial wall now (m), nan for the others."""
    return np.array([h.radius if h._kind.radial else np.nan for h in sim.walls], float)


def _kinds(model) -> list:
    from dem.walls import registry
    return [registry.get(k) for k in model.walls.kinds]


def _wall_refs0(model) -> np.ndarray:
    from dem.walls import registry
    w = model.walls
    out = np.zeros((w.count, 3))
    for g, (kind, k) in enumerate(zip(w.kinds, w.local_index)):
        out[g] = registry.get(kind).reference(w.tables[kind], k)
    return out


def wall_meshes(model) -> list[WallInfo]:
    """Surface meshes of the model's walls at time zero, as each wall kind draws itself
    (``WallKind.surface``: planes as patches over the domain, unbounded cylinders over the
    domain's extent along their axis)."""
    from dem.walls import registry
    w = model.walls
    lo, hi = model.domain(pad=0.0)
    out = []
    for g, (kind, k) in enumerate(zip(w.kinds, w.local_index)):
        wk, table = registry.get(kind), w.tables[kind]
        v, f = wk.surface(table, k, lo, hi)
        radius = redraw = None
        if wk.radial:
            radius = float(table[wk.radius_key][k])
            redraw = (lambda r, wk=wk, table=table, k=k: wk.surface(table, k, lo, hi, radius=r))
        out.append(WallInfo(w.names[g], kind, int(k), np.asarray(v, float), np.asarray(f, np.uint32), radius, redraw))
    return out


def default_curves(columns: list[str]) -> dict[str, list[str]]:
    """Group history columns into plots: energies, wall forces, contact counts, the rest
    by recorder (``ball:0:velocity``), each plot of a few columns."""
    groups: dict[str, list[str]] = {}
    for c in columns:
        if c in ("step", "time"):
            continue
        parts = c.split(":")
        if parts[0] == "energy":
            key = "energies (J)"
        elif parts[0] == "wall" and len(parts) >= 3:
            key = f"wall {parts[1]} {parts[2]}"
        elif c in ("contacts:count", "contacts:ball_count", "contacts:wall_count"):
            key = "contact counts"
        elif parts[0] == "contacts":
            key = c
        else:
            key = ":".join(parts[:3]) if len(parts) > 3 else c
        groups.setdefault(key, []).append(c)
    return groups


def scene_info(sim, title: str = "", curves: dict | None = None, total_steps: int | None = None,
               extras: dict | None = None) -> SceneInfo:
    """Static description of ``sim`` (call on the Taichi thread)."""
    m = sim.model
    b = sim.engine.ball_arrays()
    lo, hi = m.domain(pad=0.0)
    templates = []
    extras = extras if extras is not None else read_extras(sim)
    for t in extras.get("clump_templates") or []:
        templates.append(ClumpTemplateInfo(np.asarray(t.vertices, float), np.asarray(t.faces, np.uint32),
                                           str(getattr(t, "source", "") or getattr(t, "name", "") or "")))
    cols = list(sim.history.columns)
    return SceneInfo(n_balls=m.n_balls, radius=np.asarray(m.radius, float).copy(),
                     material=np.asarray(m.material, int).copy(),
                     material_names=[mat.name for mat in m.materials.materials],
                     position0=np.asarray(b["position"], float).copy(), lo=np.asarray(lo, float),
                     hi=np.asarray(hi, float), walls=wall_meshes(m), regions=dict(sim.regions),
                     clump_templates=templates, history_columns=cols,
                     curves=curves if curves is not None else default_curves(cols), title=title,
                     total_steps=total_steps)


def read_extras(sim) -> dict:
    """Clump templates, clump state and bonds, where the engine provides them."""
    out: dict = {}
    templates = getattr(sim.model, "clump_templates", None)
    if templates:
        out["clump_templates"] = list(templates)
    fn = getattr(sim.engine, "clump_arrays", None)
    if callable(fn) and templates:
        d = fn()
        out["clumps"] = ClumpState(template=np.asarray(d["template"], int).copy(),
                                   position=np.asarray(d["position"], float).copy(),
                                   orientation=np.asarray(d["orientation"], float).copy(),
                                   velocity=None if d.get("velocity") is None else np.asarray(d["velocity"], float).copy(),
                                   material=None if d.get("material") is None else np.asarray(d["material"], int).copy(),
                                   ball_clump=None if d.get("ball_clump") is None else np.asarray(d["ball_clump"], int).copy(),
                                   scale=None if d.get("scale") is None else np.asarray(d["scale"], float).copy())
    fn = getattr(sim.engine, "bond_arrays", None)
    if callable(fn):
        d = fn()
        out["bonds"] = BondState(np.asarray(d["i"], int).copy(), np.asarray(d["j"], int).copy(),
                                 np.asarray(d["state"], int).copy())
    return out


class Capturer:
    """Takes snapshots of one simulation (keeps the wall reference points of time zero and
    the number of history rows already handed out).

    By default the simulation thread only copies the engine's arrays (``raw_state``) and the
    viewer thread derives the contacts; that fast path is used only after checking, on the
    first snapshot, that it reproduces ``Engine.contacts()`` and ``ball_arrays()`` exactly
    (otherwise, e.g. after an engine change, snapshots use those public calls)."""

    def __init__(self, sim, extras_fn=None, raw: bool = True):
        self.sim = sim
        self.raw = raw
        self.checked = False
        self._cache: dict = {}
        self.refs0 = _wall_refs0(sim.model)
        self.radial = any(registry_kind.radial for registry_kind in _kinds(sim.model))
        self.rows_sent = 0
        self.extras_fn = extras_fn or read_extras
        self.seconds = 0.0   # time spent capturing (on the simulation thread)
        self.durations: list[float] = []   # of the last 1000 snapshots (s)
        self.count = 0

    def _check(self, raw) -> bool:
        e = self.sim.engine
        b = e.ball_arrays()
        ok = (_same(contacts_from_raw(dict(raw)), e.contacts())
              and np.array_equal(scene_order(raw, raw["pos"]), b["position"])
              and np.array_equal(scene_order(raw, raw["vel"]), b["velocity"]))
        if not ok:
            import warnings
            warnings.warn("the engine's tables changed: the viewer falls back to Engine.contacts() "
                          "(slower; update app/viewer/snapshot.raw_state)", RuntimeWarning, stacklevel=3)
        return ok

    def __call__(self, state: str = "running", message: str = "", done: int = 0, total: int | None = None,
                 rate: float = float("nan")) -> Snapshot:
        t0 = _time.perf_counter()
        sim = self.sim
        e = sim.engine
        raw = raw_state(e, self._cache) if self.raw else None
        if raw is not None and not self.checked:
            self.raw = self._check(raw)
            self.checked = True
            raw = raw if self.raw else None
        if raw is not None:
            pos, vel = scene_order(raw, raw["pos"]), scene_order(raw, raw["vel"])
            contacts = LazyContacts(raw)
        else:
            b = e.ball_arrays()
            pos, vel = b["position"], b["velocity"]
            contacts = {k: np.array(v) for k, v in e.contacts().items()}
        extras = self.extras_fn(sim)
        rows = sim.history.rows
        n = len(rows)
        new = [list(r) for r in rows[self.rows_sent:n]]
        self.rows_sent = n
        snap = Snapshot(step=int(sim.step_count), time=float(sim.time), dt=float(sim.dt),
                        position=np.asarray(pos, float), velocity=np.asarray(vel, float), contacts=contacts,
                        wall_offset=_wall_refs(sim) - self.refs0, wall_radius=self._radii(sim),
                        clumps=extras.get("clumps"), bonds=extras.get("bonds"), history_rows=new, state=state,
                        message=message, done=done, total=total, rate=rate)
        took = _time.perf_counter() - t0
        self.seconds += took
        self.durations.append(took)
        del self.durations[:-1000]
        self.count += 1
        return snap

    def _radii(self, sim):
        return _wall_radii(sim) if self.radial else None

    def reset_history(self) -> None:
        self.rows_sent = 0
