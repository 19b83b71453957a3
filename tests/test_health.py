"""Health checks: a scene that starts overlapped is refused, and a check sees the largest
overlap and displacement of every step since the last check, not only the state at it."""
import math
import os

import numpy as np
import pytest

from app.cli import main
from dem import Material, NumericalError, SceneBuilder, Settings, Simulation
from dem.clumps import template_from_spheres

R = 0.01   # m


def soft(name="soft"):
    """A linear material whose pair stiffness (two in series) is 226 N/m: a 10 mm glass-
    density ball hitting it at 1 m/s overlaps by δ = v √(m/k) = 0.70 r."""
    return Material(name, model="linear", normal_stiffness=452.0, shear_stiffness=452.0, density=2650.0,
                    friction=0.0, restitution=1.0)


SCENES = {
    # two balls of 10 mm radius whose centres are 2 mm apart: 18 mm of overlap
    "two balls": ("""
[[balls]]
radius = 0.01
position = [0.0, 0.0, 0.0]
[[balls]]
radius = 0.01
position = [0.002, 0.0, 0.0]
""", "overlap of ball 0 with ball 1 is 1.80 of its radius before the first step"),
    # a ball 91 % inside the floor: its centre 0.09 r above it
    "ball in the floor": ("""
[[balls]]
radius = 0.01
position = [0.0, 0.0, 0.0009]
[[walls]]
type = "plane"
name = "floor"
normal = [0.0, 0.0, 1.0]
""", "overlap of ball 0 with wall floor is 0.91 of its radius before the first step"),
}


@pytest.mark.parametrize("case", list(SCENES))
def test_a_scene_that_starts_overlapped_is_refused(case, tmp_path, capsys):
    """Before, both flew apart (at 60 m/s with this material, 1 236 and 1 869 m/s with a
    stiffer one) and the run exited 0: the first check came at step 200, after the balls
    had separated. Now: exit 2, one line naming both bodies and the overlap over the
    radius (to 0.01), no run directory."""
    body, message = SCENES[case]
    scene = tmp_path / "scene.toml"
    scene.write_text('[simulation]\nsteps = 400\n[[materials]]\nname = "glass"\nyoungs_modulus = 5e7\n' + body)
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "simulation.max_overlap_ratio = 0.5" in err[0], err
    assert not out.exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".run")]


def test_a_clump_member_inside_the_floor_is_refused():
    """Members count as balls: one sphere of a clump starts 0.8 r inside the floor (the
    other, 1.5 √2 r farther along the floor's normal, is clear of it); it and the floor are
    named."""
    b = SceneBuilder()
    b.add_material(soft())
    b.add_clump(template_from_spheres([[0, 0, 0], [0.015, 0, -0.015]], [R, R]), [0.0, 0.0, 0.0],
                orientation=[1, 0, 0, 0])
    x = b.finalize().position
    n = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
    b.add_plane(x[0] - 0.2 * R * n, n, name="floor")
    with pytest.raises(NumericalError, match=r"overlap of ball 0 with wall floor is 0\.80 of its radius"):
        Simulation(b.finalize(), Settings(gravity=(0, 0, 0)))


def _bounce_scene():
    """A 10 mm ball at 1 m/s onto a soft floor: peak overlap 0.70 r, contact 22 ms."""
    b = SceneBuilder()
    b.add_material(soft())
    b.add_ball(R, [0.0, 0.0, R + 1e-4], [0.0, 0.0, -1.0])
    b.add_plane([0, 0, 0], [0, 0, 1], name="floor")
    return b.finalize()


def _bounce(limit, check_every=10 ** 6):
    """The bounce and back out, in 0.04 s (142 steps); health checks every ``check_every``
    steps and at the end."""
    sim = Simulation(_bounce_scene(), Settings(gravity=(0, 0, 0), safety=0.05, check_every=check_every,
                                               max_overlap_ratio=limit))
    sim.run(duration=0.04)
    return sim


def test_an_overlap_that_heals_between_two_checks_is_caught():
    """The only check comes at the end of the run, when the ball has left the floor again
    (rebound at +1 m/s within 0.1 %, nothing touching, as the run with a limit of 0.8
    shows): it still fails, naming the contact and the peak overlap v √(m/k) / r = 0.70
    (within 1 %: the peak is sampled at the steps)."""
    healed = _bounce(0.8)
    assert healed.contact_figures()["count"] == 0
    assert healed.ball_vector(0, "velocity")[2] == pytest.approx(1.0, rel=1e-3)
    m = 2650.0 * 4 / 3 * math.pi * R ** 3
    peak = math.sqrt(m / 226.0) / R
    with pytest.raises(NumericalError) as err:
        _bounce(0.5)
    msg = str(err.value)
    assert "overlap of ball 0 with wall floor reached" in msg and "in steps 0–" in msg, msg
    ratio = float(msg.split("reached ")[1].split(" of")[0])
    assert ratio == pytest.approx(peak, rel=0.01)


def test_the_partner_of_a_healed_pair_overlap_is_named_across_rebuilds():
    """A 5 mm ball (scene ball 2) hits a resting 10 mm ball (ball 1) at 1.5 m/s and
    bounces off; the list is rebuilt many times meanwhile and the balls are stored in the
    reverse of scene order. The only check, at the end, names ball 2 and ball 1 and the
    peak overlap over the smaller radius, v √(m*/k) / r = 0.70 (within 1 %)."""
    b = SceneBuilder()
    b.add_material(soft())
    b.add_ball(0.005, [0.5, 0.0, 0.0])
    b.add_ball(R, [0.0, 0.0, 0.0])
    b.add_ball(0.005, [-0.016, 0.0, 0.0], [1.5, 0.0, 0.0])
    b.add_ball(0.005, [-0.5, 0.0, 0.0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=0.05, check_every=10 ** 6))
    m = 2650.0 * 4 / 3 * math.pi * np.array([R, 0.005]) ** 3
    peak = 1.5 * math.sqrt(m[0] * m[1] / m.sum() / 226.0) / 0.005
    with pytest.raises(NumericalError) as err:
        sim.run(duration=0.012)
    msg = str(err.value)
    assert sim.engine.rebuilds > 10 and sim.engine.slot(0) == 3
    assert "overlap of ball 2 with ball 1 reached" in msg, msg
    assert float(msg.split("reached ")[1].split(" of")[0]) == pytest.approx(peak, rel=0.01)


def test_a_ball_that_moves_more_than_the_limit_in_one_step_is_caught():
    """Nothing touches it, but a ball at 10 m/s moves |v| dt = 0.99 r a step with this
    soft material (dt = 0.2 √(m*/k), m* = m/2 for two balls): if it met the other ball
    they would overlap by v √(m*/k) = 5 r. The check names it and its travel a step (to
    0.01)."""
    b = SceneBuilder()
    b.add_material(soft())
    b.add_ball(R, [0.0, 0.0, 0.0], [10.0, 0.0, 0.0])
    b.add_ball(R, [0.0, 0.1, 0.0], [0.1, 0.0, 0.0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0)))
    travel = 10.0 * sim.dt / R
    assert travel == pytest.approx(0.99, abs=0.01)
    with pytest.raises(NumericalError, match=rf"ball 0 moved {travel:.2f} of its radius in one step in steps 0–5"):
        sim.run(steps=5)


def test_fused_steps_keep_the_peaks():
    """142 steps fused into one pass each (one step's final kick running on into the next
    step's first half) record the same peak overlap of the bounce as 142 plain steps, to
    round-off, and it is the bounce's 0.70 r (within 1 %)."""
    peaks = []
    for fused in (True, False):
        sim = Simulation(_bounce_scene(), Settings(gravity=(0, 0, 0), safety=0.05))
        e, dt = sim.engine, sim.dt
        assert e.can_fuse
        for k in range(142):
            if k == 0 or not fused:
                e.kick_drift(dt)
            if e.advance(dt, 0.0, int(fused and k < 141), dt):
                sim.rebuild()
        peaks.append(e.peaks()["overlap_ratio"][0])
        del sim, e       # gone before the next is built: it loads the same kernels from the cache
    assert peaks[0] == pytest.approx(peaks[1], rel=1e-12)
    assert peaks[0] == pytest.approx(math.sqrt(2650.0 * 4 / 3 * math.pi * R ** 3 / 226.0) / R, rel=0.01)


def test_a_settled_pour_is_not_flagged():
    """The demo pour of 300 balls, 0.3 s, until it rests in the mould (kinetic energy
    below 10 µJ: an rms speed under 2 cm/s): every check passes; the largest overlap any
    check saw stays below 0.1 r and the largest travel a step below 0.01 r (measured:
    0.037 r and 0.006 r), far under the limit of 0.5."""
    from app.demo import demo_config
    from dem import scenefile
    sc = scenefile.build(scenefile.resolve(demo_config(300, 0.3)))
    sim = Simulation(sc.model, sc.settings, sc.regions, sc.record, sc.every)
    seen = {"overlap": 0.0, "travel": 0.0, "checks": 0}
    check = sim._check_peaks

    def watched():
        pk = sim.engine.peaks()
        seen["overlap"] = max(seen["overlap"], float(pk["overlap_ratio"].max()))
        seen["travel"] = max(seen["travel"], float(pk["step_travel"].max()))
        seen["checks"] += 1
        check()
    sim._check_peaks = watched
    sim.run(duration=sc.duration)
    assert seen["checks"] == math.ceil(sim.step_count / sim.settings.check_every)
    assert 0.0 < seen["overlap"] < 0.1
    assert 0.0 < seen["travel"] < 0.01
    assert sim.energies()["kinetic"] < 1e-5
