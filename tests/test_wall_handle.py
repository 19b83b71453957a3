"""Wall handles (sim.walls[...]) and wall servos: readings against Hertz, motion, PFC's servo."""
import math

import numpy as np
import pytest

from dem import ConfigError, Material, SceneBuilder, Settings, Simulation, scenefile
from helpers import hertz, run_until_separated

R, RHO, E, NU = 0.005, 2500.0, 1e9, 0.3
MASS = RHO * 4 / 3 * math.pi * R ** 3
E_STAR = 1 / (2 * (1 - NU ** 2) / E)      # ball on ball, or ball on a wall of the same material


def hertz_overlap(force, r_eff):
    """Overlap (m) of a Hertz contact carrying ``force`` (N) at effective radius r_eff (m)."""
    return (force / (4 / 3 * E_STAR * math.sqrt(r_eff))) ** (2 / 3)


def _builder(material=None):
    b = SceneBuilder()
    b.add_material(material or hertz("m", E, NU, RHO))
    return b


def test_handle_reads_a_resting_ball_against_hertz():
    """A ball at rest on a plane, off the plane's reference point: one contact whose
    stiffness is Hertz's dF/dδ = 2 E* √(r δ) at δ(m g), force m g, moment x × F."""
    g, x0 = 9.81, 0.01
    b = _builder()
    b.add_ball(R, [x0, 0, R - hertz_overlap(MASS * g, R)])
    b.add_plane([0, 0, 0], [0, 0, 1], name="floor")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, -g), local_damping=0.7))
    sim.run(steps=2000)
    floor = sim.walls["floor"]
    assert sim.walls[0] is floor and len(sim.walls) == 1 and "floor" in sim.walls
    assert floor.kind == "plane" and floor.contact_count == 1
    delta = hertz_overlap(MASS * g, R)
    assert floor.contact_stiffness == pytest.approx(2 * E_STAR * math.sqrt(R * delta), rel=1e-6)
    np.testing.assert_allclose(floor.force, [0, 0, -MASS * g], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(floor.moment, [0, x0 * MASS * g, 0], rtol=1e-6, atol=1e-12)


def test_linear_contact_stiffness_is_the_pair_kn():
    """With the linear law the mean stiffness is the pair's kn for any overlap: ball and
    wall of one material, springs in series, kn/2."""
    kn = 2e4
    b = _builder(Material(name="lin", model="linear", normal_stiffness=kn, shear_stiffness=kn, density=RHO))
    b.add_ball(R, [0, 0, R - 1e-5])
    b.add_ball(R, [0.03, 0, R - 3e-5])
    b.add_plane([0, 0, 0], [0, 0, 1], name="floor")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0)))
    floor = sim.walls["floor"]
    assert floor.contact_count == 2
    assert floor.contact_stiffness == pytest.approx(kn / 2, rel=1e-12)
    assert -floor.force[2] == pytest.approx(kn / 2 * 4e-5, rel=1e-9)


def test_plane_set_through_the_handle_starts_far_and_kicks_the_ball():
    """A plane set moving through its handle from 5 skins away still meets the resting
    ball (its travel triggers a rebuild) and, rigid and elastic, sends it off at 2 u."""
    u, gap = 0.3, 5e-3
    b = _builder()
    b.add_ball(R, [0, 0, R + gap])
    b.add_plane([0, 0, 0], [0, 0, 1], name="piston")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), skin=1e-3))
    piston = sim.walls["piston"]
    piston.velocity = [0, 0, u]
    run_until_separated(sim)
    assert sim.ball_vector(0, "velocity")[2] == pytest.approx(2 * u, rel=1e-3)
    assert piston.position[2] == pytest.approx(u * sim.time, rel=1e-9)
    np.testing.assert_allclose(piston.velocity, [0, 0, u])


def test_expanding_cylinder_kicks_an_outside_ball():
    """An outside cylinder whose radius grows at w from 3 skins away meets a resting ball
    and sends it off radially at 2 w; the radius grows by w t."""
    w, Rc, gap = 0.2, 0.02, 3e-3
    b = _builder()
    b.add_ball(R, [Rc + R + gap, 0, 0])
    b.add_cylinder([0, 0, -0.05], [0, 0, 1], Rc, inside=False, length=0.1, name="post")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), skin=1e-3))
    post = sim.walls["post"]
    assert post.radius == pytest.approx(Rc)
    post.radial_velocity = w
    run_until_separated(sim)
    np.testing.assert_allclose(sim.ball_vector(0, "velocity"), [2 * w, 0, 0], rtol=1e-3, atol=1e-9)
    assert post.radius == pytest.approx(Rc + w * sim.time, rel=1e-9)
    assert post.radial_velocity == w


def test_lengthening_cylinder_kicks_a_ball_beyond_its_far_rim():
    """A finite tube whose length grows at w from 3 skins away meets a resting ball beyond
    its far end, on the rim circle's line, and sends it off along the axis at 2 w (the rim
    moves with the far end: its travel triggers a rebuild); the length grows by w t and
    the axis point stays put."""
    w, Rc, L0, gap = 0.2, 0.02, 0.05, 3e-3
    b = _builder()
    b.add_ball(R, [Rc, 0, L0 + R + gap])
    b.add_cylinder([0, 0, 0], [0, 0, 1], Rc, length=L0, name="ring")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), skin=1e-3))
    ring = sim.walls["ring"]
    assert ring.length == pytest.approx(L0) and ring.length_rate == 0.0
    ring.length_rate = w
    run_until_separated(sim)
    np.testing.assert_allclose(sim.ball_vector(0, "velocity"), [0, 0, 2 * w], rtol=1e-3, atol=1e-9)
    assert ring.length == pytest.approx(L0 + w * sim.time, rel=1e-9)
    np.testing.assert_allclose(ring.position, [0, 0, 0], atol=1e-15)
    assert ring.lateral_area == pytest.approx(2 * math.pi * Rc * ring.length, rel=1e-12)


def test_bad_handle_use_is_a_config_error():
    b = _builder()
    b.add_ball(R, [0, 0, R])
    b.add_plane([0, 0, 0], [0, 0, 1], name="floor")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0)))
    with pytest.raises(ConfigError, match="unknown wall; walls: floor"):
        sim.walls["roof"]
    with pytest.raises(ConfigError, match="walls.floor.radius"):
        sim.walls["floor"].radius
    with pytest.raises(ConfigError, match="exactly one of stress"):
        sim.walls["floor"].servo(stress=1e5, force=2.0, area=1e-4)
    with pytest.raises(ConfigError, match="needs the area"):
        sim.walls["floor"].servo(stress=1e5)
    with pytest.raises(ConfigError, match="only a cylinder"):
        sim.walls["floor"].servo(radial_stress=1e5)
    with pytest.raises(ConfigError, match="walls.floor.velocity"):
        sim.walls["floor"].velocity = [0, 0]
    b = _builder()
    b.add_ball(R, [0, 0, 0])
    b.add_cylinder([0, 0, 0], [0, 0, 1], 0.02, name="tube")
    with pytest.raises(ConfigError, match="walls.tube.length_rate"):
        Simulation(b.finalize(), Settings(gravity=(0, 0, 0))).walls["tube"].length_rate = 0.1


def _column(sigma, gap):
    """Three balls in a column on a floor under a top platen ``gap`` (m) above them, and
    the platen's servo holding ``sigma`` (Pa) on the column's square 2R × 2R."""
    b = _builder()
    for k in range(3):
        b.add_ball(R, [0, 0, R + 2 * R * k])
    b.add_plane([0, 0, 0], [0, 0, 1], name="floor")
    b.add_plane([0, 0, 6 * R + gap], [0, 0, -1], name="top")
    return b


def test_platen_servo_settles_on_a_column_at_the_target_stress():
    """A platen starting 3 skins above a column of three balls, servo-controlled to
    σ = 0.1 MPa on A = (2R)², settles within 1 % of σ; the floor carries the same force,
    and the platen stands where Hertz puts it: 6 R less two wall and two ball–ball
    overlaps at F = σ A (to 1e-3 of the overlaps)."""
    sigma, area = 1e5, (2 * R) ** 2
    sim = Simulation(_column(sigma, 3e-3).finalize(), Settings(gravity=(0, 0, 0), local_damping=0.7, skin=1e-3),
                     record=["wall:top:servo_error"], every=100)
    top = sim.walls["top"]
    servo = top.servo(stress=sigma, area=area, max_speed=0.5)
    assert top.servo_control is servo and servo.every == 10

    class Probe:
        """Reads the servo's error at each of its updates, after it (same step's readings)."""
        every, seen = 10, []

        def update(self, sim):
            self.seen.append(servo.error)
    sim.controllers.append(Probe())
    sim.run(steps=3000)
    assert abs(servo.error) < 0.01
    # the mean a consolidation judges is the mean of the errors seen at the last updates
    assert len(Probe.seen) == 300
    assert servo.mean_error(20) == pytest.approx(np.mean(Probe.seen[-20:]), rel=1e-12, abs=1e-15)
    assert abs(servo.mean_error(20)) < 0.01
    assert abs(sim.history.column("wall:top:servo_error")[-1]) < 0.01
    force = sigma * area
    assert -sim.walls["floor"].force[2] == pytest.approx(force, rel=0.01)
    overlaps = 2 * hertz_overlap(force, R) + 2 * hertz_overlap(force, R / 2)
    assert top.position[2] == pytest.approx(6 * R - overlaps, abs=1e-3 * overlaps)
    servo.stop()
    assert top.servo_control is None and np.all(top.velocity == 0)


def test_cylinder_servo_holds_a_radial_stress():
    """Eight balls in a ring between a fixed core (an outside cylinder) and a finite mould
    (an inside cylinder, 2 mm away) whose radius is servo-controlled to σr = 20 kPa on
    2πRL: the stress settles within 1 %, core and mould carry the same radial force,
    and the mould's radius is Hertz's: core + 2 R less two overlaps at F = σr 2πRL / 8."""
    Rc, n, L, sigma = 0.02, 8, 2 * R, 2e4
    b = _builder()
    for k in range(n):
        a = 2 * math.pi * k / n
        b.add_ball(R, [(Rc + R) * math.cos(a), (Rc + R) * math.sin(a), 0])
    b.add_cylinder([0, 0, -1], [0, 0, 1], Rc, inside=False, name="core")
    b.add_cylinder([0, 0, -R], [0, 0, 1], Rc + 2 * R + 2e-3, length=L, name="mould")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), local_damping=0.7, skin=1e-3))
    mould = sim.walls["mould"]
    servo = mould.servo(radial_stress=sigma, max_speed=0.5)
    sim.run(steps=2000)
    assert abs(servo.error) < 0.01
    assert mould.radial_stress == pytest.approx(sigma, rel=0.01)
    assert mould.contact_count == n
    assert sim.walls["core"].radial_force == pytest.approx(mould.radial_force, rel=1e-6)
    force = sigma * 2 * math.pi * mould.radius * L / n
    delta = hertz_overlap(force, R)
    assert mould.radius == pytest.approx(Rc + 2 * R - 2 * delta, abs=1e-3 * delta)


SCENE = """
[simulation]
steps = 3000
gravity = [0, 0, 0]
local_damping = 0.7
skin = 1e-3
[[materials]]
name = "m"
model = "hertz"
youngs_modulus = 1e9
poisson_ratio = 0.3
density = 2500
[[balls]]
radius = 0.005
position = [0, 0, 0.005]
[[balls]]
radius = 0.005
position = [0, 0, 0.015]
[[walls]]
type = "plane"
name = "floor"
normal = [0, 0, 1]
[[walls]]
type = "plane"
name = "top"
point = [0, 0, 0.022]
normal = [0, 0, -1]
servo = { force = 5.0, max_speed = 0.5 %s }
[history]
every = 100
record = ["wall:top:servo_error", "wall:floor:force"]
"""


def test_servo_from_a_scene_file(tmp_path):
    """A force servo given in the scene file runs from the start and settles within 1 %
    of its 5 N (the floor's reading, recorded, agrees); an unknown servo key is an error
    naming it."""
    path = tmp_path / "scene.toml"
    path.write_text(SCENE % "")
    sc = scenefile.load(str(path))
    sim = Simulation(sc.model, sc.settings, sc.regions, sc.record, sc.every)
    sim.run(steps=sc.steps)
    assert abs(sim.history.column("wall:top:servo_error")[-1]) < 0.01
    assert -sim.history.column("wall:floor:force:z")[-1] == pytest.approx(5.0, rel=0.01)
    path.write_text(SCENE % ", stifness = 2")
    with pytest.raises(ConfigError, match=r"walls\[1\]\.servo\.stifness"):
        scenefile.load(str(path))


def test_every_way_of_setting_a_wall_speed_fits_the_automatic_step():
    """``Simulation.set_wall_velocity`` and the handle share one rule: an automatic step
    shrinks to safety × the critical step of an impact at the reference speed plus the
    wall's new speed (the Hertz step falls as speed^(-1/5)); a slower wall keeps it."""
    from dem.timestep import critical_step, reference_speed
    u = 20.0
    steps = []
    for how in ("simulation", "handle"):
        b = _builder()
        b.add_ball(R, [0, 0, R + 1e-3])
        b.add_plane([0, 0, 0], [0, 0, 1], name="piston")
        model = b.finalize()
        sim = Simulation(model, Settings(gravity=(0, 0, -9.81)))
        dt0 = sim.dt
        if how == "simulation":
            sim.set_wall_velocity("piston", [0, 0, u])
        else:
            sim.walls["piston"].velocity = [0, 0, u]
        want = sim.settings.safety * critical_step(model, sim.gravity, reference_speed(model, sim.gravity) + u)
        assert want < 0.6 * dt0
        assert sim.dt == pytest.approx(want, rel=1e-12)
        sim.set_wall_velocity("piston", [0, 0, 1.0])
        assert sim.dt == pytest.approx(want, rel=1e-12)
        steps.append(sim.dt)
    assert steps[0] == steps[1]
