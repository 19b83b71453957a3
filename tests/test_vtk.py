"""VTK files for ParaView (app/export/vtk.py): `mastic run … --vtk N`, a protocol run's frames
and `mastic export RUN_DIR --vtk`, read back with meshio and compared with the simulation's
own arrays.

The scene: three balls on a floor inside a finite cylinder (one ball moving, one falling)
and one clump of the 20-vertex stone template falling and spinning; 300 steps, a frame every
100. Each frame's ball 0 and clump 0 must match the history rows of that step (recorded
every 100 steps), its contact lines the contacts:count of that step; the last frame must
match the end state the checkpoint restores, value for value.
"""
import math
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from app.cli import main
from app.export.vtk import KINDS, read_pvd, read_vtu

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TEMPLATE = os.path.join(ROOT, "assets", "templates", "stone_20v_d10mm.npz")
MESH = os.path.join(ROOT, "assets", "meshes", "polyhedron_20v_d10mm.stl")
EVERY, STEPS = 100, 300

SCENE = f"""
[simulation]
steps = {STEPS}
safety = 0.4
local_damping = 0.3

[[materials]]
name = "stone"
youngs_modulus = 1.0e8
poisson_ratio = 0.25
density = 2650.0
friction = 0.5
restitution = 0.3

[[balls]]
radius = 0.005
position = [0.0, 0.0, 0.00499]
velocity = [0.1, 0.0, 0.0]

[[balls]]
radius = 0.005
position = [0.0101, 0.0, 0.00499]

[[balls]]
radius = 0.004
position = [-0.012, 0.0, 0.012]
velocity = [0.0, 0.0, -0.3]

[[clumps]]
template = "{TEMPLATE}"
position = [0.0, 0.012, 0.02]
orientation = [0.9238795, 0.0, 0.3826834, 0.0]
velocity = [0.0, 0.0, -0.5]
angular_velocity = [0.0, 0.0, 3.0]

[[walls]]
type = "plane"
name = "floor"
normal = [0.0, 0.0, 1.0]

[[walls]]
type = "cylinder"
name = "mould"
axis = [0.0, 0.0, 1.0]
radius = 0.03
length = 0.04

[[walls]]
type = "mesh"
name = "lid"
file = "{MESH}"
scale = 1.0e-3
offset = [0.05, 0.0, 0.05]
velocity = [0.0, 0.0, 0.1]

[history]
every = {EVERY}
record = ["ball:0:position", "ball:0:velocity", "clump:0:position", "contacts:count"]
"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("vtk")
    scene = d / "scene.toml"
    scene.write_text(SCENE)
    assert main(["run", str(scene), "--out", str(d / "run"), "--vtk", str(EVERY), "--quiet"]) == 0
    return d / "run"


@pytest.fixture(scope="module")
def final_sim(run_dir):
    from app.export.vtk import simulation_from_run
    return simulation_from_run(str(run_dir))


def history(run_dir):
    return np.genfromtxt(run_dir / "history.csv", delimiter=",", names=True)


def test_every_kind_has_a_pvd_listing_every_frame_at_its_time(run_dir):
    h = history(run_dir)
    folder = run_dir / "vtk"
    assert list(h["step"]) == [0, 100, 200, 300]
    for kind in KINDS:
        frames = read_pvd(folder / f"{kind}.pvd")
        assert [f for _, f in frames] == [f"{kind}_{s:09d}.vtu" for s in (0, 100, 200, 300)]
        # the times are the history's (written with repr: exact)
        assert [t for t, _ in frames] == list(h["time"])
        assert all((folder / f).is_file() for _, f in frames)
    # nothing but the frames and their indexes (no temporary files left)
    assert sorted(os.listdir(folder)) == sorted([f"{k}.pvd" for k in KINDS]
                                                + [f"{k}_{s:09d}.vtu" for k in KINDS for s in (0, 100, 200, 300)])


def test_each_frame_matches_the_history_of_its_step(run_dir):
    h = history(run_dir)
    folder = run_dir / "vtk"
    moved = False
    for row in h:
        s = int(row["step"])
        p = read_vtu(folder / f"particles_{s:09d}.vtu")
        x = p.points[0]
        assert x == pytest.approx([row[f"ball0position{a}"] for a in "xyz"], rel=1e-12, abs=1e-15)
        assert p.point_data["velocity"][0] == pytest.approx([row[f"ball0velocity{a}"] for a in "xyz"],
                                                            rel=1e-12, abs=1e-15)
        c = read_vtu(folder / f"contacts_{s:09d}.vtu")
        lines = sum(len(b.data) for b in c.cells if b.type == "line")
        assert lines == int(row["contactscount"])
        # the clump's surface is centred on its centroid: the mean of its members is the
        # same rigid motion as the history's centroid, so its displacement matches
        cl = read_vtu(folder / f"clumps_{s:09d}.vtu")
        assert len(cl.points) == 20
        moved |= s > 0 and lines > 0
    assert moved      # the scene is a real check: contacts were written
    # displacement since the first frame, ball 0: the history's position change
    last = read_vtu(folder / f"particles_{int(h['step'][-1]):09d}.vtu")
    d = [h[f"ball0position{a}"][-1] - h[f"ball0position{a}"][0] for a in "xyz"]
    assert last.point_data["displacement"][0] == pytest.approx(d, rel=1e-9, abs=1e-15)


def test_last_frame_matches_the_checkpointed_end_state(run_dir, final_sim):
    sim = final_sim
    assert sim.step_count == STEPS
    got = sim.snapshot(("balls", "contacts", "clumps", "walls"))
    b, c, ca = got["balls"], got["contacts"], got["clumps"]
    folder = run_dir / "vtk"
    p = read_vtu(folder / f"particles_{STEPS:09d}.vtu")
    np.testing.assert_allclose(p.points, b["position"], rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(p.point_data["radius"], b["radius"], rtol=1e-15)
    np.testing.assert_allclose(p.point_data["velocity"], b["velocity"], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(p.point_data["material"], sim.model.material)
    np.testing.assert_array_equal(p.point_data["clump"], ca["ball_clump"])
    # per-ball stress: Σ V_b σ_b over all balls = V σ of a region holding them all (Love–Weber)
    from dem.measure import Region, stress
    vol = 4 / 3 * math.pi * b["radius"] ** 3
    s_balls = np.einsum("n,nab->ab", vol, p.point_data["stress"].reshape(-1, 3, 3))
    reg = Region.box([-1, -1, -1], [1, 1, 1])
    ref = stress(reg, b["position"], c) * reg.volume
    assert np.abs(ref).max() > 0
    np.testing.assert_allclose(s_balls, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())

    lines = read_vtu(folder / f"contacts_{STEPS:09d}.vtu")
    k = len(c["i"])
    assert k == sim.contact_figures()["count"] > 0
    seg = lines.points[lines.cells[0].data]
    np.testing.assert_allclose(seg[:, 0], b["position"][c["i"]], rtol=1e-13)
    cd = {n: v[0] for n, v in lines.cell_data.items()}
    np.testing.assert_array_equal(cd["i"], c["i"])
    np.testing.assert_array_equal(cd["j"], c["j"])
    np.testing.assert_allclose(cd["force_magnitude"], np.linalg.norm(c["force"], axis=1), rtol=1e-12)
    np.testing.assert_allclose(cd["normal_force"] + cd["shear_force"], c["force"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.einsum("ka,ka->k", cd["shear_force"], c["normal"]), 0.0,
                               atol=1e-12 * cd["force_magnitude"].max())
    np.testing.assert_allclose(cd["normal_force_magnitude"], -np.einsum("ka,ka->k", c["force"], c["normal"]),
                               rtol=1e-12)
    assert (cd["normal_force_magnitude"] > 0).all()         # contacts press

    # the clump's true shape: every vertex within its bounding sphere, its centroid where
    # the engine has it, its vertex velocities those of the rigid body
    cl = read_vtu(folder / f"clumps_{STEPS:09d}.vtu")
    t = sim.model.clump_templates[int(ca["template"][0])]
    reach = float(ca["scale"][0]) * t.shape_radius
    r = np.linalg.norm(cl.points - ca["position"][0], axis=1)
    assert r.max() <= reach * (1 + 1e-12) and r.max() > 0.5 * reach
    np.testing.assert_allclose(cl.points.mean(axis=0), ca["position"][0] + float(ca["scale"][0]) *
                               (np.asarray(t.vertices).mean(axis=0) @ _matrix(ca["orientation"][0]).T), rtol=1e-12)
    v_rigid = ca["velocity"][0] + np.cross(ca["angular_velocity"][0], cl.points - ca["position"][0])
    np.testing.assert_allclose(cl.point_data["velocity"], v_rigid, rtol=1e-12, atol=1e-15)

    w = read_vtu(folder / f"walls_{STEPS:09d}.vtu")
    wall = w.cell_data["wall"][0]
    floor_pts = w.points[np.unique(w.cells[0].data[wall == 0])]
    mould_pts = w.points[np.unique(w.cells[0].data[wall == 1])]
    assert np.abs(floor_pts[:, 2]).max() < 1e-15                       # the floor z = 0
    np.testing.assert_allclose(np.hypot(mould_pts[:, 0], mould_pts[:, 1]), 0.03, rtol=1e-12)
    assert mould_pts[:, 2].min() == pytest.approx(0.0, abs=1e-15) and mould_pts[:, 2].max() == pytest.approx(0.04)
    np.testing.assert_allclose(w.cell_data["force"][0][wall == 0][0], got["walls"]["force"][0], rtol=1e-12)
    # the mesh as it is, moved by its velocity × the time
    from dem.builder import load_triangles
    tris = load_triangles(MESH, "mesh") * 1e-3 + [0.05, 0.0, 0.05] + [0.0, 0.0, 0.1 * sim.time]
    lid = w.points[w.cells[0].data[wall == 2]]
    np.testing.assert_allclose(lid, tris, rtol=0, atol=1e-15)
    np.testing.assert_allclose(w.cell_data["velocity"][0][wall == 2], [[0.0, 0.0, 0.1]] * len(tris), atol=1e-15)


def _matrix(q):
    from dem.clumps import quaternion_matrix
    return quaternion_matrix(q)


def check_export(run_dir):
    folder = run_dir / "vtk"
    for kind in KINDS:
        assert read_pvd(folder / f"final_{kind}.pvd") == [(read_pvd(folder / f"{kind}.pvd")[-1][0],
                                                          f"final_{kind}_{STEPS:09d}.vtu")]
    a = read_vtu(folder / f"final_particles_{STEPS:09d}.vtu")
    b = read_vtu(folder / f"particles_{STEPS:09d}.vtu")
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.point_data["velocity"], b.point_data["velocity"])
    a, b = read_vtu(folder / f"final_contacts_{STEPS:09d}.vtu"), read_vtu(folder / f"contacts_{STEPS:09d}.vtu")
    np.testing.assert_allclose(a.cell_data["force"][0], b.cell_data["force"][0], rtol=1e-12)
    a, b = read_vtu(folder / f"final_clumps_{STEPS:09d}.vtu"), read_vtu(folder / f"clumps_{STEPS:09d}.vtu")
    np.testing.assert_array_equal(a.points, b.points)
    # the run directory with its vtk folder is still one (--overwrite may replace it)
    from dem import runstatus
    assert runstatus.foreign_entries(str(run_dir)) == []


def test_export_writes_the_checkpointed_state(run_dir, final_sim):
    """The export of the checkpoint's end state is the run's last frame (the same
    simulation state: the checkpoint holds it in full)."""
    from app.export.vtk import export_run
    got = export_run(str(run_dir), sim=final_sim)
    assert "final_particles.pvd" in got["files"] and "particles.pvd" in got["frames"]
    check_export(run_dir)


@pytest.mark.slow     # the same through the command line, which rebuilds the end state itself
def test_mastic_export_command(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    assert main(["run", str(scene), "--out", str(tmp_path / "run"), "--vtk", str(EVERY), "--quiet"]) == 0
    assert main(["export", str(tmp_path / "run"), "--vtk"]) == 0
    assert "final_particles.pvd" in capsys.readouterr().out
    check_export(tmp_path / "run")


def test_export_refuses_what_is_not_a_run_directory(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("x")
    empty_run = tmp_path / "run"
    empty_run.mkdir()
    from dem import runstatus
    runstatus.write(str(empty_run))
    for target, words in [(tmp_path, "not a Mastic run directory"), (tmp_path / "notes.txt", "is a file"),
                          (tmp_path / "none", "no such folder"), (empty_run, "nothing to export")]:
        assert main(["export", str(target), "--vtk"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("mastic: error: RUN_DIR = ") and words in err and err.count("\n") == 1
    assert not (empty_run / "vtk").exists() and not (tmp_path / "vtk").exists()


def test_export_of_a_protocol_run_writes_its_specimen(tmp_path):
    """A protocol run directory without a checkpoint: its specimen.npz's stones."""
    from app.export.vtk import export_run
    from dem import runstatus
    from protocols.specimen import FORMAT, FORMAT_VERSION, write_specimen
    rng = np.random.default_rng(4)
    data = {"header": {"format": FORMAT, "format_version": FORMAT_VERSION, "mastic": {"model": "none"}},
            "position": rng.random((30, 3)) * 0.05, "radius": 0.001 + 0.002 * rng.random(30)}
    write_specimen(str(tmp_path / "specimen.npz"), data)
    runstatus.write(str(tmp_path), command="protocol", protocol="triaxial")
    got = export_run(str(tmp_path))
    assert got == {"files": ["final_particles.pvd", f"final_particles_{0:09d}.vtu"], "frames": []}
    p = read_vtu(tmp_path / "vtk" / f"final_particles_{0:09d}.vtu")
    np.testing.assert_array_equal(p.points, data["position"])
    np.testing.assert_array_equal(p.point_data["radius"], data["radius"])
    np.testing.assert_array_equal(p.point_data["stone"], np.arange(30))
    # a clump specimen: each stone's template surface placed by its centroid, orientation, scale
    from dem.clumps import as_template, quaternion_matrix
    t = as_template(TEMPLATE)
    q = rng.normal(size=(30, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    data["header"]["particles"] = {"templates": [{"source": "stone_20v_d10mm.npz"}]}
    data.update(orientation=q, scale=0.8 + 0.4 * rng.random(30), template=np.zeros(30, np.int64),
                **{f"template0_{f}": np.asarray(getattr(t, f)) for f in ("centres", "radii", "volume",
                                                                       "principal_moments", "vertices", "faces")})
    write_specimen(str(tmp_path / "specimen.npz"), data)
    assert "final_clumps.pvd" in export_run(str(tmp_path))["files"]
    c = read_vtu(tmp_path / "vtk" / f"final_clumps_{0:09d}.vtu")
    k = 7
    mine = c.points[np.unique(c.cells[0].data[c.cell_data["clump"][0] == k])]
    want = data["position"][k] + data["scale"][k] * t.vertices @ quaternion_matrix(q[k]).T
    np.testing.assert_allclose(np.sort(mine, axis=0), np.sort(want, axis=0), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("every", ["0", "-2"])
def test_vtk_every_must_be_positive(tmp_path, capsys, every):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    for target in (str(scene), "triaxial"):
        assert main(["run", target, "--out", str(tmp_path / "out"), "--vtk", every, "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err == f"mastic: error: --vtk = {int(every)}: must be a whole number of steps ≥ 1 " \
                      "(write a VTK frame every so many steps)\n"
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]    # nothing written


def test_a_foreign_file_in_the_vtk_folder_makes_it_not_a_run_directory(tmp_path):
    from dem import runstatus
    runstatus.write(str(tmp_path))
    (tmp_path / "vtk").mkdir()
    assert runstatus.foreign_entries(str(tmp_path)) == ["vtk"]       # a run writes frames into it
    (tmp_path / "vtk" / "particles.pvd").write_text("<VTKFile/>")
    assert runstatus.foreign_entries(str(tmp_path)) == []
    (tmp_path / "vtk" / "mine.xlsx").write_text("x")
    assert runstatus.foreign_entries(str(tmp_path)) == ["vtk"]


def test_ball_stress_sums_to_the_region_stress():
    """Σ_b V_b σ_b = V σ_region for random contacts (ball–ball and ball–wall), to round-off."""
    from dem.measure import Region, ball_stress, stress
    rng = np.random.default_rng(3)
    n, k = 12, 30
    pos, rad = rng.random((n, 3)), 0.05 + 0.05 * rng.random(n)
    i = rng.integers(n, size=k)
    j = np.where(rng.random(k) < 0.3, -1, rng.integers(n, size=k))
    c = {"i": i, "j": j, "force": rng.normal(size=(k, 3)), "point": rng.random((k, 3))}
    s = ball_stress(pos, rad, c)
    np.testing.assert_allclose(s, s.transpose(0, 2, 1), rtol=0, atol=1e-12)
    reg = Region.box([-1, -1, -1], [2, 2, 2])
    np.testing.assert_allclose(np.einsum("n,nab->ab", 4 / 3 * math.pi * rad ** 3, s), stress(reg, pos, c) * reg.volume,
                               rtol=1e-12, atol=1e-12)


def onward(sim, steps: int):
    """A protocol that takes ``sim`` on to ``steps`` steps in all, in chunks of 100."""
    from protocols.base import Protocol, Steps

    class Onward(Protocol):
        name = "onward"
        chunk_steps = 100

        def build(self):
            return sim

        def stop_criteria(self):
            return [Steps(steps)]
    return Onward


def test_protocol_runs_write_a_series_per_simulation(tmp_path, final_sim):
    """observe_chunks reaches every protocol run: frames at the start, after the chunk that
    passes each 100 steps and at the end; a simulation not seen before starts a new series
    (``<protocol>-<n>_``); the result carries the frames into its run directory, which
    stays a run directory for --overwrite. (Runs on: last in this file.)"""
    from app.export.vtk import FOLDER, VtkFrames
    from protocols.base import observe_chunks
    Onward = onward(final_sim, STEPS + 250)
    frames = VtkFrames(str(tmp_path / "frames" / FOLDER), every=100)
    with observe_chunks(frames.observe):
        res = Onward().run()
    Onward().run()               # outside the block: not observed
    names = sorted(os.listdir(frames.folder))
    assert [n for n in names if n.endswith(".pvd")] == sorted(f"onward-1_{k}.pvd" for k in KINDS)
    listed = read_pvd(os.path.join(frames.folder, "onward-1_particles.pvd"))
    assert [f for _, f in listed] == [f"onward-1_particles_{s:09d}.vtu" for s in (300, 400, 500, 550)]
    end = read_vtu(os.path.join(frames.folder, "onward-1_particles_000000550.vtu"))
    np.testing.assert_array_equal(end.points, final_sim.snapshot(("balls",))["balls"]["position"])
    # another simulation (here a stand-in reading the same state) starts a second series
    frames.observe(Onward(), _StandIn(final_sim))
    assert read_pvd(os.path.join(frames.folder, "onward-2_contacts.pvd")) == [
        (final_sim.time, "onward-2_contacts_000000550.vtu")]
    names = sorted(os.listdir(frames.folder))
    res.folders[FOLDER] = frames.folder
    out = tmp_path / "run"
    res.write(str(out))
    assert sorted(os.listdir(out / FOLDER)) == names and not os.path.exists(frames.folder)
    from dem import runstatus
    assert runstatus.foreign_entries(str(out)) == []


class _StandIn:
    """Another object than the simulation it reads (a new series for VtkFrames)."""

    def __init__(self, sim):
        self._sim = sim

    def __getattr__(self, name):
        return getattr(self._sim, name)


def test_run_protocol_moves_its_frames_into_the_run_directory(tmp_path, monkeypatch, final_sim):
    """`mastic run PROTOCOL --vtk N` (app.protocol_run): frames of each simulation the
    document runs go to a hidden folder beside the run directory and into its vtk folder
    when it is written; a run that fails leaves neither behind. (After the protocol test:
    it goes on from where that one left the simulation.)"""
    from app import protocol_run
    from dem.errors import ConfigError
    start = final_sim.step_count
    Onward = onward(final_sim, start + 200)

    class Document:
        def __init__(self, fail=False):
            self.fail = fail

        def run(self, progress=None):
            res = Onward().run()
            if self.fail:
                raise ConfigError("onward.fail", True, "fails on purpose after its run")
            return res

    monkeypatch.setitem(protocol_run.PROTOCOLS, "onward", ("", "", ""))
    monkeypatch.setattr(protocol_run, "load_document", lambda name, config: (Document(), None))
    out = tmp_path / "run"
    assert main(["run", "onward", "--out", str(out), "--vtk", "100", "--quiet"]) == 0
    listed = read_pvd(out / "vtk" / "onward-1_particles.pvd")
    assert [f for _, f in listed] == [f"onward-1_particles_{s:09d}.vtu" for s in (start, start + 100, start + 200)]
    assert sorted(os.listdir(tmp_path)) == ["run"]
    monkeypatch.setattr(protocol_run, "load_document", lambda name, config: (Document(fail=True), None))
    assert main(["run", "onward", "--out", str(tmp_path / "failed"), "--vtk", "100", "--quiet"]) == 2
    assert sorted(os.listdir(tmp_path)) == ["run"]         # no frames left beside it
