"""What the simulation thread hands to the viewer: numpy copies, never Taichi fields.

``scene_info(sim)`` describes what does not change (radii, materials, wall meshes, regions,
clump templates, recorder columns); ``capture(sim, ...)`` copies what does (positions,
velocities, contacts, wall displacements, clumps, bonds, new history rows). Both must be
called on the thread that runs Taichi; the result is plain numpy and may cross threads.

Everything moving is read through ``Simulation.snapshot`` (the engine's one read API: balls,
contacts, clumps, walls, bonds); clumps are drawn from ``sim.model.clump_templates`` (objects
with ``vertices`` (V,3) and ``faces`` (F,3) of the true shape in the clump's body frame).

A protocol may supply the same through ``Protocol.extras(sim)``.
"""
from __future__ import annotations

import time as _time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import geometry  # noqa: F401  (the wall kinds draw through it)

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
    redraw: object = None            # (radius m, length m or None) → (vertices, faces) at time zero, radial walls
    length: float | None = None      # a finite cylinder's length the vertices are drawn at (m)

    def at_radius(self, radius: float, length: float | None = None) -> "WallInfo":
        """This wall drawn at ``radius`` (m) and, for a finite cylinder, ``length`` (m): a
        servo or a radial velocity moves a cylinder's radius, a length rate its far end (a
        triaxial test's rings), which the viewer shows (the drawing is cached until they
        change)."""
        if self.redraw is None or radius is None or not np.isfinite(radius):
            return self
        if length is not None and not np.isfinite(length):
            length = None
        if radius == self.radius and (length is None or length == self.length):
            return self
        length = self.length if length is None else length
        v, f = self.redraw(radius, length)
        return WallInfo(self.name, self.kind, self.local, np.asarray(v, float), np.asarray(f, np.uint32), radius,
                        self.redraw, length)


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
    curve_x: dict[str, str] = field(default_factory=dict)   # plot title → its x column (default: time)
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

    ``contacts`` (i, j, force, point, normal as ``Simulation.snapshot`` reads them) is a
    dict or a ``dem.readout.LazyContacts`` holding the engine's tables, which the viewer
    thread turns into contacts on first use, so the simulation thread only copies arrays."""
    step: int
    time: float
    dt: float
    position: np.ndarray
    velocity: np.ndarray
    contacts: Mapping
    wall_offset: np.ndarray
    wall_radius: np.ndarray | None = None    # per wall, a radial wall's radius now (m; nan: none)
    wall_length: np.ndarray | None = None    # per wall, a finite radial wall's length now (m; nan: none)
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


def _wall_radii(sim) -> np.ndarray:
    """Radius of every radial wall now (m), nan for the others."""
    return np.array([h.radius if h._kind.radial else np.nan for h in sim.walls], float)


def _wall_lengths(sim) -> np.ndarray:
    """Length of every finite radial wall now (m; a ring that follows the platens), nan for
    the others."""
    out = np.full(len(sim.walls), np.nan)
    for g, h in enumerate(sim.walls):
        if h._kind.radial:
            length = h.length
            out[g] = length if np.isfinite(length) and length < 1e30 else np.nan
    return out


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
        radius = redraw = length = None
        if wk.radial:
            radius = float(table[wk.radius_key][k])
            if "cyl_length" in table and np.isfinite(table["cyl_length"][k]):
                length = float(table["cyl_length"][k])

            def redraw(r, L=None, wk=wk, table=table, k=k):
                return wk.surface(table, k, lo, hi, radius=r, **({} if L is None else {"length": L}))
        out.append(WallInfo(w.names[g], kind, int(k), np.asarray(v, float), np.asarray(f, np.uint32), radius, redraw,
                            length))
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
               extras: dict | None = None, curve_x: dict | None = None) -> SceneInfo:
    """Static description of ``sim`` (call on the Taichi thread)."""
    m = sim.model
    b = sim.snapshot(("balls",))["balls"]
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
                     curves=curves if curves is not None else default_curves(cols), curve_x=dict(curve_x or {}),
                     title=title,
                     total_steps=total_steps)


def read_extras(sim) -> dict:
    """Clump templates, clump state and bonds of ``sim``."""
    out: dict = {}
    templates = getattr(sim.model, "clump_templates", None)
    parts = ("clumps", "bonds") if templates else ("bonds",)
    got = sim.snapshot(parts)
    if templates:
        out["clump_templates"] = list(templates)
        d = got["clumps"]
        out["clumps"] = ClumpState(template=np.asarray(d["template"], int).copy(),
                                   position=np.asarray(d["position"], float).copy(),
                                   orientation=np.asarray(d["orientation"], float).copy(),
                                   velocity=np.asarray(d["velocity"], float).copy(),
                                   material=np.asarray(d["material"], int).copy(),
                                   ball_clump=np.asarray(d["ball_clump"], int).copy(),
                                   scale=np.asarray(d["scale"], float).copy())
    d = got["bonds"]
    out["bonds"] = BondState(np.asarray(d["i"], int).copy(), np.asarray(d["j"], int).copy(),
                             np.asarray(d["state"], int).copy())
    return out


class Capturer:
    """Takes snapshots of one simulation (keeps the wall reference points of time zero and
    the number of history rows already handed out).

    ``raw`` (default): the simulation thread only copies the engine's tables and the viewer
    thread derives the contacts from them on first use (``Simulation.snapshot(lazy=True)``);
    otherwise they are computed at capture."""

    def __init__(self, sim, extras_fn=None, raw: bool = True):
        self.sim = sim
        self.raw = raw
        self.refs0 = _wall_refs0(sim.model)
        self.radial = any(registry_kind.radial for registry_kind in _kinds(sim.model))
        self.rows_sent = 0
        self.extras_fn = extras_fn or read_extras
        self.seconds = 0.0   # time spent capturing (on the simulation thread)
        self.durations: list[float] = []   # of the last 1000 snapshots (s)
        self.count = 0

    def __call__(self, state: str = "running", message: str = "", done: int = 0, total: int | None = None,
                 rate: float = float("nan")) -> Snapshot:
        t0 = _time.perf_counter()
        sim = self.sim
        got = sim.snapshot(("balls", "contacts", "walls"), lazy=self.raw)
        b, contacts = got["balls"], got["contacts"]
        if not self.raw:
            contacts = {k: np.array(v) for k, v in contacts.items()}
        extras = self.extras_fn(sim)
        rows = sim.history.rows
        n = len(rows)
        new = [list(r) for r in rows[self.rows_sent:n]]
        self.rows_sent = n
        snap = Snapshot(step=int(sim.step_count), time=float(sim.time), dt=float(sim.dt),
                        position=np.array(b["position"], float), velocity=np.array(b["velocity"], float),
                        contacts=contacts, wall_offset=got["walls"]["position"] - self.refs0,
                        wall_radius=self._radii(sim), wall_length=_wall_lengths(sim) if self.radial else None,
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
