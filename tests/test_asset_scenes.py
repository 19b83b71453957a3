"""The example scene files shipped in assets/scenes load, run and do what they say."""
import glob
import math
import os
import re

import numpy as np
import pytest

from dem import Simulation, scenefile
from protocols.verification import burgers as bg
from protocols.verification import chung_ooi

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


CLUMP_POUR = os.path.join(ROOT, "assets", "scenes", "clump_pour.toml")


def test_clump_pour_scene_places_its_clumps_of_two_templates_in_the_mould():
    scene, _ = _load(CLUMP_POUR, steps=1)
    cs = scene.model.clumps
    assert cs.count == 24 and set(cs.template) == {0, 1}
    assert np.all(np.hypot(cs.position[:, 0], cs.position[:, 1]) < 0.03)


@pytest.mark.slow     # the whole pour (~15 000 steps); the default run keeps its 300 steps above
def test_clump_pour_scene_settles_into_a_bed_inside_the_mould():
    """What the comment says, at its 0.1 s: every clump sphere inside the mould (R 35 mm)
    and on the floor (overlaps under 5 % of the smallest radius), the bed inside the 20 mm
    "bed" region, the kinetic energy under 1 % of its peak, the floor carrying 75–105 % of
    the clumps' weight (mould friction carries the rest), and the energy books closed
    within 10 % of the energy put in (measured: spheres 1.75 mm clear of the mould, floor
    overlap 0.2 % of a radius, bed top 15.4 mm, kinetic energy 0.3 % of its peak, floor
    85 % of the weight, books 3.5 %; 15 357 steps)."""
    scene, sim = _load(CLUMP_POUR, duration=scenefile.load_toml(CLUMP_POUR)["simulation"]["duration"])
    sim.run(duration=scene.duration)
    b = sim.engine.ball_arrays()
    p, r = b["position"], b["radius"]
    slack = 0.05 * r.min()
    assert np.max(np.hypot(p[:, 0], p[:, 1]) + r) < 0.035 + slack
    assert np.min(p[:, 2] - r) > -slack and np.max(p[:, 2] + r) < 0.02
    ke = sim.history.column("energy:kinetic")
    assert ke[-1] < 0.01 * ke.max()
    weight = float(scene.model.clumps.mass.sum()) * 9.81
    assert 0.75 * weight < -sim.history.column("wall:floor:force:z")[-1] < 1.05 * weight
    en = sim.energies()
    put_in = en["body"] + 0.5 * float(scene.model.clumps.mass.sum()) * 1.0 ** 2
    assert abs(en["total"]) < 0.1 * put_in


def _scene_path(name):
    return os.path.join(ROOT, "assets", "scenes", name)


def _comment(path):
    with open(path, encoding="utf-8") as fh:
        return " ".join(line.lstrip("# ").strip() for line in fh if line.startswith("#"))


def test_chung_ooi_scene_matches_the_hertz_figures_of_its_comment():
    """The comment's peak force, overlap and duration are Hertz theory's (to the digits
    printed) and the run reproduces them within 0.1 % (at 0.05 of the critical step, sampled
    every step; measured 5e-6, 3e-6 and 2.5e-5)."""
    path = _scene_path("chung_ooi_1_glass.toml")
    said = re.search(r"peak force ([\d.]+) kN, peak overlap ([\d.]+) mm, contact duration ([\d.]+) µs",
                     _comment(path))
    theory = chung_ooi.theory_test1("glass")
    assert float(said[1]) == pytest.approx(theory["peak_force"] / 1e3, abs=0.005)
    assert float(said[2]) == pytest.approx(theory["peak_overlap"] * 1e3, abs=0.0005)
    assert float(said[3]) == pytest.approx(theory["duration"] * 1e6, abs=0.05)
    scene, sim = _load(path, duration=6.0e-5)
    sim.run(duration=scene.duration)
    h = sim.history
    got = chung_ooi.contact_metrics(h.column("time"), h.column("contacts:max_overlap"),
                                    h.column("contacts:max_normal_force"))
    for key in ("peak_force", "peak_overlap", "duration"):
        assert got[key] == pytest.approx(theory[key], rel=0.001), key


def test_burgers_creep_scene_follows_the_burgers_creep_law():
    """The mastic gap closes as F [1/Km + t/Cm + (1 − exp(−Kk t/Ck))/Kk] within 2 % at every
    recorded time from 1 ms (0.05 retardation times) to 0.1 s, and the floor carries the
    1 N within 2 % (measured 1.1 % and 0.7 %, both at 1 ms, and under 0.1 % from 20 ms);
    undamped, the balls rang and the gap was off by 30 % at 10 ms."""
    scene, sim = _load(_scene_path("burgers_creep.toml"), duration=0.1)
    sim.run(duration=scene.duration)
    h = sim.history
    t = h.column("time")
    gap = h.column("ball:1:position:z") - h.column("ball:0:position:z")
    u = gap[0] - gap                                # the first row is the state at t = 0
    assert t[0] == 0.0
    ref = bg.creep(t, 1.0, 1.0e6, 2.0e5, 5.0e5, 1.0e4)
    late = t >= 1.0e-3
    assert np.max(np.abs(u[late] / ref[late] - 1)) < 0.02
    assert np.max(np.abs(-h.column("wall:floor:force:z")[late] - 1.0)) < 0.02
    assert t[-1] == pytest.approx(0.1, rel=0.01)
