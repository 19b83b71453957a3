"""precision = "mixed": positions of balls, clumps and walls in f64, the rest in f32.

f32 positions lose a step's displacement once it falls below the round-off of the position
(about 6e-8 of it); mixed keeps f64 positions, so a slow creep far from the origin is
integrated exactly while contacts run at f32 speed."""
import math
import os

import numpy as np
import pytest

from dem import Material, Settings, Simulation, SceneBuilder, scenefile
from helpers import hertz, hertz_reference, run_until_separated

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _impact(precision):
    b = SceneBuilder()
    b.add_material(hertz("glass", 4.8e10, 0.2, 2800.0))
    b.add_ball(0.01, [0, 0, 0], [10, 0, 0])
    b.add_ball(0.01, [0.020001, 0, 0], [-10, 0, 0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=0.05, precision=precision),
                     record=["contacts:max_normal_force"])
    run_until_separated(sim)
    return sim.history.column("contacts:max_normal_force").max()


def test_mixed_impact_matches_hertz_and_f64():
    mass = 2800 * 4 / 3 * math.pi * 0.01 ** 3
    _, force, _ = hertz_reference(4.8e10, 0.2, 4.8e10, 0.2, 0.005, mass / 2, 20.0)
    mixed, f64 = _impact("mixed"), _impact("f64")
    assert mixed == pytest.approx(force, rel=0.01)
    # f32 contact arithmetic on f64 positions: 1e-5 (pure f32 agrees only to ~1e-3)
    assert mixed == pytest.approx(f64, rel=1e-5)


def _creep(precision, steps=20000):
    """A free ball 2 m from the origin drifting at 1e-4 m/s, dt = 1e-6 s: 1e-10 m a step,
    below the f32 round-off of its position (1.2e-7 m)."""
    b = SceneBuilder()
    b.add_material(Material("m", model="linear", normal_stiffness=1e4, shear_stiffness=1e4, density=2650.0))
    b.add_ball(0.001, [2.0, 0, 0], [1e-4, 0, 0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), dt=1e-6, precision=precision))
    sim.run(steps=steps)
    return sim.ball_vector(0, "position")[0] - 2.0, 1e-4 * sim.time


def test_mixed_integrates_a_creep_that_f32_loses():
    moved, exact = _creep("mixed")
    assert moved == pytest.approx(exact, rel=1e-4)      # 2e-6 m, exact to f32 of the velocity
    moved32, _ = _creep("f32")
    assert abs(moved32 - exact) > 0.5 * exact           # f32: the ball does not move at all


def _scene_run(name, precision, steps):
    path = os.path.join(ROOT, "assets", "scenes", name)
    cfg = scenefile.load_toml(path)
    cfg["simulation"] = {k: v for k, v in cfg.get("simulation", {}).items() if k not in ("duration", "steps")}
    cfg["simulation"].update(precision=precision, deterministic=True, steps=steps)
    scene = scenefile.build(scenefile.resolve(cfg), base_dir=os.path.dirname(path))
    sim = Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)
    sim.run(steps=steps)
    return sim


@pytest.mark.slow     # mixed precision stays in the default run (impact, creep)
def test_mixed_clump_pour_follows_f64_with_walls_and_clumps(capfd):
    """Clumps (f64 centroids) poured onto a floor inside a cylinder (f64 wall points):
    after 1 500 steps the clump centroids agree with the f64 run within 1e-7 m, and no
    kernel warns of a silent narrowing (on a cold kernel cache, as in CI)."""
    capfd.readouterr()
    a = _scene_run("clump_pour.toml", "mixed", 1500)
    # read each run before the next: another precision re-initialises Taichi
    assert a.engine.clump_pos.dtype != a.engine.vel.dtype          # f64 positions, f32 velocities
    ca = a.engine.clump_arrays()["position"]
    cb = _scene_run("clump_pour.toml", "f64", 1500).engine.clump_arrays()["position"]
    assert np.abs(cb - ca).max() <= 1e-7
    assert "may lose precision" not in capfd.readouterr().err


@pytest.mark.slow     # mixed precision stays in the default run (impact, creep)
def test_mixed_burgers_link_follows_f64():
    """The Burgers link's state (Kelvin and Maxwell displacements) is f32 in mixed: after
    1 000 steps of the loading transient the link force is within 2e-4 of the f64 run
    (measured 6e-5; pure f32: 1e-2)."""
    fa = _scene_run("burgers_creep.toml", "mixed", 1000).engine.bond_arrays()["force"]
    fb = _scene_run("burgers_creep.toml", "f64", 1000).engine.bond_arrays()["force"]
    assert np.abs(fb).max() > 0.5
    assert np.abs(fa - fb).max() <= 2e-4 * np.abs(fb).max()


@pytest.mark.slow     # mixed precision stays in the default run (impact, creep)
def test_mixed_mesh_floor_matches_plane(capfd):
    """A ball bouncing on a two-triangle mesh floor (f64 vertices) feels what a plane gives,
    in mixed precision as in f64, without silent narrowing in the mesh kernels (Taichi
    warns when it compiles, so the last check bites on a cold kernel cache, as in CI)."""
    from test_walls import R, RHO, _square
    capfd.readouterr()
    rec = ["contacts:max_normal_force", "ball:0:velocity"]
    runs = []
    for kind, kw in (("plane", dict(point=[0, 0, 0], normal=[0, 0, 1])), ("mesh", dict(mesh=_square(0.0, 0.05)))):
        b = SceneBuilder()
        b.add_material(hertz("m", 1e9, 0.3, RHO, mu=0.3, e=0.7))
        b.add_ball(R, [0.001, 0.002, R + 1e-6], [0.3, 0, -1.0], material="m")
        getattr(b, f"add_{kind}")(material="m", **kw)
        sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=0.1, precision="mixed"), record=rec)
        sim.run(steps=3000)
        runs.append(sim.history.array())
    peak = runs[0][:, 2].max()
    assert peak > 0
    # the overlap is r − distance in f32 either way: 1e-4 of the peak (measured 1.4e-5)
    np.testing.assert_allclose(runs[1][:, 2], runs[0][:, 2], rtol=0, atol=1e-4 * peak)
    np.testing.assert_allclose(runs[1][:, 3:], runs[0][:, 3:], rtol=0, atol=1e-4)   # m/s, of ~1 m/s
    assert "may lose precision" not in capfd.readouterr().err
