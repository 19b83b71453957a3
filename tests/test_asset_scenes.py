"""The example scene files shipped in assets/scenes load, run and do what they say."""
import glob
import math
import os

import numpy as np
import pytest

from dem import Simulation, scenefile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = sorted(glob.glob(os.path.join(ROOT, "assets", "scenes", "*.toml")))


def _load(path, **simulation):
    cfg = scenefile.load_toml(path)
    cfg["simulation"] = {k: v for k, v in cfg.get("simulation", {}).items() if k not in ("duration", "steps")}
    cfg["simulation"].update(simulation)
    scene = scenefile.build(scenefile.resolve(cfg), base_dir=os.path.dirname(path))
    return scene, Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)


# the Burgers creep scene's 300 steps run in the default run as part of its creep-law test
@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.endswith("burgers_creep.toml") else p
                                  for p in SCENES], ids=[os.path.basename(p) for p in SCENES])
def test_every_example_scene_runs(path):
    """Each example builds and runs 300 steps with a finite state and a balanced
    energy check (the run's health checks raise otherwise)."""
    scene, sim = _load(path, steps=300, check_every=100)
    sim.run(steps=300)
    b = sim.engine.ball_arrays()
    assert np.all(np.isfinite(b["position"])) and sim.step_count == 300


def test_clump_pour_scene_places_forty_clumps_of_two_templates():
    scene, _ = _load(os.path.join(ROOT, "assets", "scenes", "clump_pour.toml"), steps=1)
    cs = scene.model.clumps
    assert cs.count == 40 and set(cs.template) == {0, 1}
    assert np.all(np.hypot(cs.position[:, 0], cs.position[:, 1]) < 0.03)


def test_burgers_creep_scene_follows_the_burgers_creep_law():
    """The mastic gap closes as F [1/Km + t/Cm + (1 − exp(−Kk t/Ck))/Kk] (within 2 % at
    five retardation times; measured 0.6 %)."""
    scene, sim = _load(os.path.join(ROOT, "assets", "scenes", "burgers_creep.toml"), duration=0.1)
    gap0 = sim.ball_vector(1, "position")[2] - sim.ball_vector(0, "position")[2]
    sim.run(duration=scene.duration)
    u = gap0 - (sim.ball_vector(1, "position")[2] - sim.ball_vector(0, "position")[2])
    t, F, Km, Cm, Kk, Ck = sim.time, 1.0, 1.0e6, 2.0e5, 5.0e5, 1.0e4
    assert u == pytest.approx(F * (1 / Km + t / Cm + (1 - math.exp(-Kk * t / Ck)) / Kk), rel=0.02)
