"""Checkpoints: a resumed run is bit-identical to an uninterrupted one (deterministic mode)."""
import numpy as np
import pytest

from dem import ConfigError, Simulation, scenefile


def _scene(deterministic=True):
    cfg = {
        "simulation": {"steps": 3000, "deterministic": deterministic, "safety": 0.3, "local_damping": 0.2},
        "materials": [{"name": "m", "model": "hertz", "youngs_modulus": 5e7, "poisson_ratio": 0.25,
                       "density": 2650.0, "friction": 0.5, "restitution": 0.4, "rolling_friction": 0.1}],
        "ball_clouds": [{"count": 150, "radius_min": 0.002, "radius_max": 0.003, "shape": "box",
                         "lo": [0, 0, 0], "hi": [0.03, 0.03, 0.06], "velocity": [0.1, 0.0, -0.5], "seed": 7}],
        "walls": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
                  {"type": "cylinder", "point": [0.015, 0.015, 0], "axis": [0, 0, 1], "radius": 0.03}],
        "history": {"every": 50, "record": ["energy:kinetic", "contacts:count", "wall:0:force"]},
    }
    return scenefile.build(scenefile.resolve(cfg))


def _sim(scene):
    return Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)


@pytest.mark.slow     # bit-identical resume stays in the default run (test_checkpoint_of_a_scene_without_pairs_resumes)
def test_resume_is_bit_identical(tmp_path):
    scene = _scene()
    ref = _sim(scene)
    ref.run(steps=1500)
    ref.save_checkpoint(str(tmp_path / "half.npz"))
    ref.run(steps=1500)
    assert ref.engine.rebuilds > 2 and ref.contact_figures()["count"] > 20

    resumed = _sim(scene)
    resumed.load_checkpoint(str(tmp_path / "half.npz"))
    assert resumed.step_count == 1500
    resumed.run(steps=1500)
    a, b = ref.engine.snapshot(), resumed.engine.snapshot()
    for key in ("pos", "vel", "omega", "force", "torque", "pair_xi", "pair_mr", "went_xi", "energy_acc"):
        assert np.array_equal(a[key], b[key]), key
    assert ref.time == resumed.time
    np.testing.assert_array_equal(ref.history.array(), resumed.history.array())


@pytest.mark.slow   # 27 s; default run: files that are not checkpoints are refused
def test_checkpoint_of_another_scene_is_refused(tmp_path):
    scene = _scene()
    sim = _sim(scene)
    sim.save_checkpoint(str(tmp_path / "a.npz"))
    other = scenefile.resolve({"simulation": {"steps": 1},
                               "materials": [{"name": "m"}],
                               "balls": [{"radius": 0.01, "position": [0, 0, 0]}]})
    s2 = scenefile.build(other)
    with pytest.raises(ConfigError, match="different scene"):
        _sim(s2).load_checkpoint(str(tmp_path / "a.npz"))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="checkpoint"):
        sim.load_checkpoint(str(tmp_path / "junk.npz"))


class _Mkdir:
    """Unpickling this makes a folder: proof that a file was (or was not) unpickled."""
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        import os
        return (os.mkdir, (self.path,))


def test_files_that_are_not_checkpoints_are_refused_without_unpickling(tmp_path):
    """A pickle, a bare .npy, a broken zip, an .npz of other arrays, one holding an object
    array, a folder and a missing file: each a ConfigError naming the file and saying what
    was expected; nothing is ever unpickled."""
    import pickle
    marker = str(tmp_path / "unpickled")
    files = {"pickle.npz": pickle.dumps(_Mkdir(marker)), "broken.npz": b"PK\x03\x04 not a zip",
             "text.npz": b"hello"}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    np.save(tmp_path / "bare.npy", np.arange(3))
    np.savez(tmp_path / "other.npz", x=np.arange(3))
    np.savez(tmp_path / "object.npz", meta_version=np.array([_Mkdir(marker)], dtype=object))
    (tmp_path / "folder.npz").mkdir()
    sim = _sim(_scene())
    cases = {"pickle.npz": "not a Mastic checkpoint", "broken.npz": "not a Mastic checkpoint",
             "text.npz": "not a Mastic checkpoint", "bare.npy": "not a Mastic checkpoint",
             "other.npz": "not a Mastic checkpoint (no meta_version)", "object.npz": "not a Mastic checkpoint",
             "folder.npz": "is a folder", "missing.npz": "no such file"}
    for name, what in cases.items():
        path = str(tmp_path / name)
        with pytest.raises(ConfigError) as exc:
            sim.load_checkpoint(path)
        msg = str(exc.value)
        assert msg.startswith(f"checkpoint = {path!r}: {what}"), msg
        assert "expected a checkpoint.npz written by `mastic run`" in msg and "\n" not in msg
        assert "pickle" not in msg[len(f"checkpoint = {path!r}"):].lower(), msg     # numpy's words
    assert not (tmp_path / "unpickled").exists()
    assert sim.step_count == 0


@pytest.mark.slow     # serial loops run in the default run (every deterministic test)
def test_parallel_loops_agree_with_serial_ones():
    """The same settling run with every loop on two threads and on one: the same state up
    to round-off (summation order differs), so the parallel path is exercised by CI."""
    import dataclasses
    scene = _scene(deterministic=False)
    runs, books, walls = [], [], []
    for parallel in (False, True):
        settings = dataclasses.replace(scene.settings, parallel=parallel)
        sim = Simulation(scene.model, settings, scene.regions, scene.record, scene.every)
        assert sim.engine.serial is (not parallel)
        sim.run(steps=600)
        runs.append(sim.engine.ball_arrays())
        books.append(sim.energies())
        walls.append((sim.wall_vector(0, "force"), sim.wall_vector(1, "force"), sim.wall_vector(0, "moment")))
    assert runs[0]["position"].shape == runs[1]["position"].shape
    np.testing.assert_allclose(runs[1]["position"], runs[0]["position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs[1]["velocity"], runs[0]["velocity"], rtol=0, atol=1e-6)
    # the energy books (kept per ball) and the wall totals (summed from the ball-wall
    # entries when read) agree too: relative 1e-6 of the largest term
    scale = max(abs(v) for v in books[0].values())
    assert scale > 0 and books[0]["local_damping"] > 0 and books[0]["friction"] > 0
    for k in ("body", "boundary", "damping", "local_damping", "friction", "total"):
        assert abs(books[1][k] - books[0][k]) <= 1e-6 * scale, k
    weight = float(np.sum(scene.model.mass)) * 9.81
    assert np.linalg.norm(walls[0][0]) > 0.1 * weight
    for a, b in zip(walls[0], walls[1]):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-6 * weight)


@pytest.mark.slow   # the default-run budget; default run: the bit-identical resume
def test_checkpoint_with_energy_totals_of_the_earlier_format_resumes_its_books(tmp_path):
    """Checkpoints written before the energy books were kept per ball hold one total per
    term; loading one puts the totals back, so the books read the same (round-off)."""
    scene = _scene()
    sim = _sim(scene)
    sim.run(steps=800)
    before = sim.energies()
    sim.save_checkpoint(str(tmp_path / "new.npz"))
    with np.load(tmp_path / "new.npz", allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    assert data["energy_acc"].ndim == 2 and data["energy_acc"].shape[1] == 5
    data["energy_acc"] = data["energy_acc"].sum(axis=0)            # the earlier layout
    np.savez(tmp_path / "old.npz", **data)
    resumed = _sim(scene)
    resumed.load_checkpoint(str(tmp_path / "old.npz"))
    after = resumed.energies()
    scale = max(abs(v) for v in before.values())
    for k in ("body", "boundary", "damping", "local_damping", "friction", "total"):
        assert abs(after[k] - before[k]) <= 1e-12 * scale, k


def test_checkpoint_of_a_scene_without_pairs_resumes(tmp_path):
    """Empty pair tables (two balls apart, no rolling resistance) round-trip: the
    grouped pair records come back as empty flat arrays and load as such."""
    from dem import Material, SceneBuilder, Settings
    b = SceneBuilder()
    b.add_material(Material("m", model="hertz", youngs_modulus=5e7, poisson_ratio=0.25, density=2650.0,
                            friction=0.5, restitution=0.5))
    b.add_ball(0.001, [0, 0, 0], [0.1, 0, 0])
    b.add_ball(0.001, [0.01, 0, 0], [-0.1, 0, 0])
    sim = Simulation(b.finalize(), Settings(dt=1e-6, gravity=(0, 0, 0), deterministic=True))
    assert sim.engine.n_pairs[None] == 0
    path = str(tmp_path / "c.npz")
    sim.save_checkpoint(path)
    resumed = Simulation(b.finalize(), Settings(dt=1e-6, gravity=(0, 0, 0), deterministic=True))
    resumed.load_checkpoint(path)
    sim.run(steps=100)
    resumed.run(steps=100)
    # 100 steps at 0.1 m/s: each ball moved 10 µm, exactly as in the uninterrupted run
    x = resumed.engine.ball_arrays()["position"]
    assert np.array_equal(x, sim.engine.ball_arrays()["position"])
    assert x[0, 0] == pytest.approx(1e-5, rel=1e-9)
