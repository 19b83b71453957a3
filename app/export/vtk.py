"""VTK files for ParaView: a simulation's particles, clumps, walls and contacts, each kind a
time series of ``.vtu`` files (VTK XML unstructured grids, written by meshio) indexed by a
``.pvd`` collection (a small XML list of the frames and their times, which meshio does not
write). All values in SI units.

* ``<series>particles.pvd``: one vertex per ball (clump members included) at its centre;
  point data radius (m), velocity (m/s), angular_velocity (rad/s), material (index in the
  scene's materials), clump (its clump, −1 for a free ball), displacement (m, since the
  series' first frame) and stress (Pa, 9 components, tension positive: the ball's own
  Love–Weber stress, ``dem.measure.ball_stress``).
* ``<series>clumps.pvd``: each clump's template surface (its true shape, or its member
  spheres when it has none) placed by the clump's position, orientation and scale; cell
  data clump, template, material; point data velocity (m/s, the rigid body's at the vertex).
* ``<series>walls.pvd``: the walls as triangles (planes as square patches over the scene,
  cylinders as tubes at their current radius and length, meshes as they are), moved by
  each wall's displacement; cell data wall (index), velocity (m/s), force (N, on the wall).
* ``<series>contacts.pvd``: one line per contact (and intact bond) from ball i's centre
  to ball j's centre, or to the contact point for a wall; cell data i, j (j = −1 − wall
  index for a wall), force (N, on ball i), normal_force and shear_force (N, its parts
  along and across the normal), force_magnitude (N) and normal_force_magnitude (N,
  compression positive).

Every file is written atomically (``dem.atomic``) and each ``.pvd`` is rewritten after
each frame, so a run stopped at any moment leaves an index of complete frames.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np

from dem import atomic
from dem.errors import ConfigError

KINDS = ("particles", "clumps", "walls", "contacts")
FOLDER = "vtk"          # the sub-folder of a run directory that holds the files


def check_every(every, key: str = "--vtk") -> int:
    """``every`` as a positive whole number of steps, or a one-line ConfigError."""
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ConfigError(key, every, "must be a whole number of steps ≥ 1 (write a VTK frame every so many steps)")
    return int(every)


# ---- meshes (numpy in, meshio out) --------------------------------------------------------

def _mesh(points, cell_type: str, cells, point_data=None, cell_data=None):
    import meshio
    cells = np.asarray(cells, np.int64).reshape(-1, {"vertex": 1, "line": 2, "triangle": 3}[cell_type])
    return meshio.Mesh(np.asarray(points, float).reshape(-1, 3), [(cell_type, cells)],
                       point_data={k: np.asarray(v) for k, v in (point_data or {}).items()},
                       cell_data={k: [np.asarray(v)] for k, v in (cell_data or {}).items()})


def particles_mesh(position, radius, **point_data):
    """Balls as vertices: position (N,3) m, radius (N,) m and further per-ball arrays
    (a (N,3,3) tensor is written as 9 components, as ParaView reads a tensor)."""
    n = len(radius)
    data = {"radius": np.asarray(radius, float)}
    for k, v in point_data.items():
        v = np.asarray(v)
        data[k] = v.reshape(n, 9) if v.ndim == 3 else v
    return _mesh(position, "vertex", np.arange(n), data)


def clumps_mesh(templates, template, position, orientation, scale, velocity=None, angular_velocity=None,
                material=None):
    """Clumps as triangle surfaces: each clump k's template ``templates[template[k]]``
    (``vertices`` (V,3) m in the body frame, ``faces`` (F,3)) scaled by ``scale[k]``, turned
    by ``orientation[k]`` (w, x, y, z) and moved to ``position[k]`` (m, the centroid)."""
    from dem.clumps import quaternion_matrix
    pts, tris, vel, cell = [], [], [], {"clump": [], "template": [], "material": []}
    base = 0
    for k in range(len(template)):
        t = templates[int(template[k])]
        v = np.asarray(t.vertices, float).reshape(-1, 3)
        f = np.asarray(t.faces, np.int64).reshape(-1, 3)
        x = np.asarray(position[k], float)
        world = x + float(scale[k]) * v @ quaternion_matrix(orientation[k]).T
        pts.append(world)
        tris.append(f + base)
        base += len(v)
        if velocity is not None:
            w = np.zeros(3) if angular_velocity is None else np.asarray(angular_velocity[k], float)
            vel.append(np.asarray(velocity[k], float) + np.cross(w, world - x))
        cell["clump"].append(np.full(len(f), k, np.int32))
        cell["template"].append(np.full(len(f), int(template[k]), np.int32))
        cell["material"].append(np.full(len(f), -1 if material is None else int(material[k]), np.int32))
    cat = (lambda a, shape: np.concatenate(a) if a else np.zeros(shape))
    point_data = {"velocity": cat(vel, (0, 3))} if velocity is not None else {}
    return _mesh(cat(pts, (0, 3)), "triangle", cat(tris, (0, 3)).astype(np.int64), point_data,
                 {k: cat(v, (0,)).astype(np.int32) for k, v in cell.items()})


def contacts_mesh(ball_position, contacts):
    """Contacts as lines (see the module doc); ``contacts`` as ``Simulation.snapshot`` reads
    them (i, j, force on i (N), point (m), normal (unit, i → j))."""
    i, j = np.asarray(contacts["i"], np.int64), np.asarray(contacts["j"], np.int64)
    f = np.asarray(contacts["force"], float).reshape(-1, 3)
    n = np.asarray(contacts["normal"], float).reshape(-1, 3)
    pos = np.asarray(ball_position, float).reshape(-1, 3)
    far = np.where((j >= 0)[:, None], pos[np.maximum(j, 0)] if len(pos) else np.zeros((len(j), 3)),
                   np.asarray(contacts["point"], float).reshape(-1, 3))
    pts = np.stack([pos[i] if len(i) else np.zeros((0, 3)), far], axis=1).reshape(-1, 3)
    fn = np.einsum("ka,ka->k", f, n)
    normal = fn[:, None] * n
    return _mesh(pts, "line", np.arange(2 * len(i)), cell_data={
        "i": i.astype(np.int32), "j": j.astype(np.int32), "force": f, "normal_force": normal,
        "shear_force": f - normal, "force_magnitude": np.linalg.norm(f, axis=1), "normal_force_magnitude": -fn})


def walls_mesh(surfaces, velocity, force):
    """Walls as triangles: ``surfaces`` a list of (vertices (V,3) m, faces (F,3)) per wall
    in its current place; velocity (W,3) m/s and force (W,3) N per wall."""
    pts, tris, wall = [], [], []
    base = 0
    for g, (v, f) in enumerate(surfaces):
        pts.append(np.asarray(v, float).reshape(-1, 3))
        tris.append(np.asarray(f, np.int64).reshape(-1, 3) + base)
        base += len(pts[-1])
        wall.append(np.full(len(tris[-1]), g, np.int32))
    cat = (lambda a, shape: np.concatenate(a) if a else np.zeros(shape))
    wall = cat(wall, (0,)).astype(np.int32)
    return _mesh(cat(pts, (0, 3)), "triangle", cat(tris, (0, 3)), cell_data={
        "wall": wall, "velocity": np.asarray(velocity, float).reshape(-1, 3)[wall],
        "force": np.asarray(force, float).reshape(-1, 3)[wall]})


# ---- files ---------------------------------------------------------------------------------

def write_vtu(path: str, mesh) -> str:
    """Write ``mesh`` (a meshio.Mesh) to ``path`` (.vtu) atomically."""
    import meshio
    with atomic.replacing_by_name(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu")
    return path


def write_pvd(path: str, frames: list[tuple[float, str]]) -> str:
    """Write the ParaView collection ``path`` (.pvd) listing ``frames`` (time s, file name
    relative to the .pvd's folder) atomically."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    col = ET.SubElement(root, "Collection")
    for t, name in frames:
        ET.SubElement(col, "DataSet", timestep=repr(float(t)), group="", part="0", file=name)
    ET.indent(root)
    return atomic.write_text(path, '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")


def read_pvd(path: str) -> list[tuple[float, str]]:
    """The frames (time s, file name) a .pvd lists."""
    return [(float(d.get("timestep")), d.get("file")) for d in ET.parse(path).getroot().iter("DataSet")]


def read_vtu(path: str):
    """A .vtu file read back with meshio (an empty one, which meshio cannot read, as an
    empty meshio.Mesh)."""
    import meshio
    for _, el in ET.iterparse(path, events=("start",)):
        if el.tag == "Piece":
            if int(el.get("NumberOfPoints", "0")) == 0 or int(el.get("NumberOfCells", "0")) == 0:
                return meshio.Mesh(np.zeros((0, 3)), [])
            break
    return meshio.read(path, file_format="vtu")


# ---- frames of a simulation ----------------------------------------------------------------

class _Series:
    """One simulation's frames: file prefix, reference positions, frames per kind."""

    def __init__(self, sim, prefix: str):
        from app.viewer.snapshot import wall_meshes
        from dem.walls import registry
        self.sim, self.prefix = sim, prefix
        self.origin = None
        self.frames: dict[str, list[tuple[float, str]]] = {k: [] for k in KINDS}
        self.last_step = None
        w = sim.model.walls
        self.walls0 = wall_meshes(sim.model)        # each wall's surface at time zero
        self.refs0 = np.array([registry.get(kind).reference(w.tables[kind], k)
                               for kind, k in zip(w.kinds, w.local_index)], float).reshape(-1, 3)


class VtkFrames:
    """Writes frames of simulations into ``folder``: ``write(sim)`` one frame now;
    ``callback`` for ``Simulation.run(callback=…, callback_every=every)``; ``observe`` for
    ``protocols.base.observe_chunks`` (a frame at a chunk's end once ``every`` steps have
    passed since the last, and at each run's start and end). A simulation not seen before
    starts a new series: files ``<prefix><kind>_<step>.vtu`` and ``<prefix><kind>.pvd``,
    the prefix empty for a scene run and ``<protocol>-<n>_`` for the n-th simulation of a
    protocol run (a specimen, each test)."""

    def __init__(self, folder: str, every: int = 1):
        self.folder = folder
        self.every = check_every(every)
        os.makedirs(folder, exist_ok=True)
        self.series: _Series | None = None
        self.count: dict[str, int] = {}
        self.written = 0

    def start(self, sim, name: str = "") -> None:
        """Begin a new series for ``sim`` (files prefixed ``name``)."""
        self.series = _Series(sim, name)

    def callback(self, sim) -> None:
        self.write(sim)

    def observe(self, protocol, sim, final: bool = False) -> None:
        s = self.series
        if s is None or s.sim is not sim:
            n = self.count[protocol.name] = self.count.get(protocol.name, 0) + 1
            self.start(sim, f"{protocol.name}-{n}_")
            s = self.series
        if s.last_step is None or final or sim.step_count // self.every > s.last_step // self.every:
            self.write(sim)

    def write(self, sim) -> None:
        """Write the frame of ``sim`` now (nothing when this step is written already)."""
        if self.series is None or self.series.sim is not sim:
            self.start(sim, "")
        s = self.series
        if s.last_step == sim.step_count:
            return
        meshes = self.frame(sim, s)
        for kind, mesh in meshes.items():
            name = f"{s.prefix}{kind}_{sim.step_count:09d}.vtu"
            write_vtu(os.path.join(self.folder, name), mesh)
            s.frames[kind].append((float(sim.time), name))
            write_pvd(os.path.join(self.folder, f"{s.prefix}{kind}.pvd"), s.frames[kind])
        s.last_step = sim.step_count
        self.written += 1

    @staticmethod
    def frame(sim, s: _Series) -> dict:
        """The meshes of ``sim`` now (kinds the scene has: clumps and walls only when present)."""
        from dem.measure import ball_stress
        got = sim.snapshot(("balls", "contacts", "clumps", "walls"))
        b, c = got["balls"], got["contacts"]
        pos = np.asarray(b["position"], float)
        if s.origin is None or len(s.origin) != len(pos):   # balls added or removed: displacement from now
            s.origin = pos.copy()
        model = sim.model
        owner = np.asarray(got["clumps"]["ball_clump"], np.int32) if model.n_clumps else np.full(len(pos), -1, np.int32)
        out = {"particles": particles_mesh(pos, b["radius"], velocity=b["velocity"],
                                           angular_velocity=b["angular_velocity"],
                                           material=np.asarray(model.material, np.int32), clump=owner,
                                           displacement=pos - s.origin, stress=ball_stress(pos, b["radius"], c))}
        if model.n_clumps:
            ca = got["clumps"]
            out["clumps"] = clumps_mesh(model.clump_templates, ca["template"], ca["position"], ca["orientation"],
                                        ca["scale"], ca["velocity"], ca["angular_velocity"], ca["material"])
        if model.walls.count:
            w = got["walls"]
            surfaces = []
            for g, info in enumerate(s.walls0):
                if info.radius is not None:        # a cylinder's radius and length move
                    h = sim.walls[g]
                    info = info.at_radius(h.radius, h.length)
                surfaces.append((info.vertices + (w["position"][g] - s.refs0[g]), info.faces))
            out["walls"] = walls_mesh(surfaces, w["velocity"], w["force"])
        out["contacts"] = contacts_mesh(pos, c)
        return out


# ---- a finished run directory --------------------------------------------------------------

def export_run(run_dir: str, sim=None) -> dict:
    """Write the state a finished run directory holds into its ``vtk`` folder, as the
    series ``final_``: the end state of a scene run from its checkpoint.npz (rebuilt from
    its config.toml), or the specimen of a protocol run from its specimen.npz (stones and
    clumps). Returns {"files": names written, "frames": frames already there}. Anything
    but a Mastic run directory holding one of them is a one-line ConfigError. ``sim``: the
    scene run's end state when the caller holds it already (else rebuilt from the files)."""
    from dem import runstatus
    where = "RUN_DIR"
    if not os.path.isdir(run_dir):
        raise ConfigError(where, run_dir, ("is a file" if os.path.exists(run_dir) else "no such folder")
                          + "; expected a run directory written by `mastic run`")
    status = runstatus.read(run_dir)
    if status is None:
        raise ConfigError(where, run_dir, f"is not a Mastic run directory (no readable {runstatus.NAME}); "
                          "expected a folder written by `mastic run`")
    folder = os.path.join(run_dir, FOLDER)
    before = sorted(os.listdir(folder)) if os.path.isdir(folder) else []
    checkpoint, specimen = (os.path.join(run_dir, n) for n in ("checkpoint.npz", "specimen.npz"))
    if os.path.isfile(checkpoint) and os.path.isfile(os.path.join(run_dir, "config.toml")):
        sim = simulation_from_run(run_dir) if sim is None else sim
        frames = VtkFrames(folder)
        frames.start(sim, "final_")
        frames.write(sim)
    elif os.path.isfile(specimen):
        os.makedirs(folder, exist_ok=True)
        _export_specimen(specimen, folder)
    else:
        raise ConfigError(where, run_dir, "holds neither checkpoint.npz (a scene run with output.checkpoint = true) "
                          "nor specimen.npz (a protocol run that made its specimen): nothing to export")
    written = sorted(n for n in os.listdir(folder) if n.startswith("final_"))
    return {"files": written, "frames": [n for n in before if n.endswith(".pvd") and not n.startswith("final_")]}


def simulation_from_run(run_dir: str):
    """The end state of a scene run: its config.toml rebuilt, its checkpoint.npz loaded."""
    from dem import runstatus, scenefile
    from dem.simulation import Simulation
    status = runstatus.read(run_dir) or {}
    cfg = scenefile.resolve(scenefile.load_toml(os.path.join(run_dir, "config.toml")))
    # template and mesh files are named relative to the scene file's folder (kept in status.json)
    base = status.get("scene_dir") if isinstance(status.get("scene_dir"), str) else run_dir
    scene = scenefile.build(cfg, base)
    sim = Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)
    sim.load_checkpoint(os.path.join(run_dir, "checkpoint.npz"))
    return sim


def _export_specimen(path: str, folder: str) -> None:
    """The stones of a specimen file as particles (and clumps, when it holds them): position,
    radius (m; a clump's sieve radius) and its index; written as one frame at time 0."""
    from protocols.specimen import load_specimen
    data = load_specimen(path)
    meshes = {"particles": particles_mesh(data["position"], data["radius"],
                                          stone=np.arange(len(data["radius"]), dtype=np.int32))}
    if "templates" in data:
        meshes["clumps"] = clumps_mesh(data["templates"], data["template"], data["position"], data["orientation"],
                                       data["scale"])
    for kind, mesh in meshes.items():
        name = f"final_{kind}_{0:09d}.vtu"
        write_vtu(os.path.join(folder, name), mesh)
        write_pvd(os.path.join(folder, f"final_{kind}.pvd"), [(0.0, name)])
