"""Walls: cylinders (inside, outside, spinning), triangle meshes and moving planes."""
import math

import numpy as np
import pytest
import trimesh

from dem import SceneBuilder, Settings, Simulation
from helpers import hertz, run_until_separated

R, RHO = 0.005, 2500.0
MASS = RHO * 4 / 3 * math.pi * R ** 3


def _scene(walls, balls, mu=0.0, e=1.0, gravity=(0, 0, 0), record=(), every=1, dt="auto"):
    b = SceneBuilder()
    b.add_material(hertz("m", 1e9, 0.3, RHO, mu=mu, e=e))
    for pos, vel in balls:
        b.add_ball(R, pos, vel, material="m")
    for kind, kw in walls:
        getattr(b, f"add_{kind}")(material="m", **kw)
    return Simulation(b.finalize(), Settings(gravity=gravity, safety=0.1, dt=dt), record=list(record), every=every)


@pytest.mark.parametrize("inside", [True, False])
def test_cylinder_rebound_and_impulse(inside):
    """An elastic ball bounces off a cylinder radially; the wall takes the impulse 2 m v."""
    Rc, v = 0.05, 1.0
    x0 = Rc - R - 1e-6 if inside else Rc + R + 1e-6
    vx = v if inside else -v
    sim = _scene([("cylinder", dict(point=[0, 0, -1], axis=[0, 0, 1], radius=Rc, inside=inside, name="c"))],
                 [([x0, 0, 0], [vx, 0, 0])], record=["wall:c:force"])
    run_until_separated(sim)
    assert sim.ball_vector(0, "velocity")[0] == pytest.approx(-vx, rel=1e-3)
    impulse = sim.history.column("wall:c:force:x").sum() * sim.dt
    assert impulse == pytest.approx(2 * MASS * vx, rel=1e-3)


def test_finite_cylinder_has_no_contact_beyond_its_length():
    sim = _scene([("cylinder", dict(point=[0, 0, 0], axis=[0, 0, 1], radius=0.05, length=0.02))],
                 [([0.05 - R + 1e-4, 0, 0.03], [0, 0, 0])])        # overlapping the extension only
    sim.run(steps=100)
    assert sim.contact_figures()["count"] == 0


def test_spinning_cylinder_drags_a_resting_ball():
    """A ball on top of a spinning horizontal cylinder slides: a = μ g, dω/dt = 5/2 μ g / r."""
    mu, g, Rc, spin = 0.3, 9.81, 0.05, 20.0
    es = 1 / (2 * (1 - 0.3 ** 2) / 1e9)
    delta = (MASS * g / (4 / 3 * es * math.sqrt(R))) ** (2 / 3)
    sim = _scene([("cylinder", dict(point=[0, -1, 0], axis=[0, 1, 0], radius=Rc, inside=False,
                                    angular_velocity=spin))],
                 [([0, 0, Rc + R - delta], [0, 0, 0])], mu=mu, e=0.3, gravity=(0, 0, -g))
    sim.run(duration=2e-3)
    t, v, w = sim.time, sim.ball_vector(0, "velocity"), sim.ball_vector(0, "angular_velocity")
    # surface at the top moves along −x for a spin +20 rad/s about +y: (ω ŷ) × (R ẑ) = ω R x̂
    direction = np.sign(np.cross([0, spin, 0], [0, 0, Rc])[0])
    assert v[0] / t == pytest.approx(direction * mu * g, rel=0.02)
    assert abs(w[1]) / t == pytest.approx(2.5 * mu * g / R, rel=0.02)


def _square(z, half):
    a, b, c, d = [-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]
    return np.array([[a, b, c], [a, c, d]], float)


@pytest.mark.slow   # 31 s; default run: the mesh edge, STL file and tube rims
def test_mesh_floor_matches_plane():
    """A ball bouncing on a two-triangle mesh floor feels exactly what a plane gives."""
    rec = ["contacts:max_normal_force", "ball:0:velocity"]
    ball = [([0.001, 0.002, R + 1e-6], [0.3, 0, -1.0])]
    plane = _scene([("plane", dict(point=[0, 0, 0], normal=[0, 0, 1]))], ball, mu=0.3, e=0.7, record=rec)
    mesh = _scene([("mesh", dict(mesh=_square(0.0, 0.05)))], ball, mu=0.3, e=0.7, record=rec)
    for s in (plane, mesh):
        s.run(steps=3000)
    np.testing.assert_allclose(mesh.history.array(), plane.history.array(), rtol=1e-9, atol=1e-12)


def test_mesh_edge_and_stl_file(tmp_path):
    """A box mesh from an STL file: a ball dropped onto its edge bounces off along the
    edge normal (the closest point is on the edge), and momentum goes into the wall."""
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    path = tmp_path / "box.stl"
    box.export(path)
    # ball centre above the edge x = 0.02, z = 0.02, approaching along −(1, 0, 1)/√2
    u = np.array([1.0, 0.0, 1.0]) / math.sqrt(2)
    start = np.array([0.02, 0.0, 0.02]) + u * (R + 1e-6)
    sim = _scene([("mesh", dict(mesh=str(path), name="box"))], [(start, -u * 0.5)], record=["wall:box:force"])
    run_until_separated(sim)
    v = sim.ball_vector(0, "velocity")
    np.testing.assert_allclose(v, u * 0.5, rtol=1e-3, atol=1e-6)
    impulse = sim.history.array()[:, 2:5].sum(axis=0) * sim.dt
    np.testing.assert_allclose(impulse, -2 * MASS * 0.5 * u, rtol=1e-3, atol=1e-9)


def test_moving_plane_kicks_ball_to_twice_its_speed():
    """A rigid wall moving at u hits a resting elastic ball: the ball leaves at 2u."""
    u = 0.2
    sim = _scene([("plane", dict(point=[0, 0, 0], normal=[0, 0, 1], velocity=[0, 0, u], name="piston"))],
                 [([0, 0, R + 1e-6], [0, 0, 0])], record=["wall:piston:position"])
    run_until_separated(sim)
    assert sim.ball_vector(0, "velocity")[2] == pytest.approx(2 * u, rel=1e-3)
    assert sim.wall_vector(0, "position")[2] == pytest.approx(u * sim.time, rel=1e-9)
    # the velocity can be changed while running
    sim.set_wall_velocity("piston", [0, 0, 0])
    z = sim.wall_vector(0, "position")[2]
    sim.run(steps=10)
    assert sim.wall_vector(0, "position")[2] == z


def _tube(radius, length, segments=64):
    """Open tube z = 0 … length as a triangle mesh (m), a vertex at angle 0."""
    phi = 2 * math.pi * np.arange(segments + 1) / segments
    ring = np.stack([radius * np.cos(phi), radius * np.sin(phi), np.zeros_like(phi)], axis=1)
    up = ring + [0.0, 0.0, length]
    tris = []
    for k in range(segments):
        tris += [[ring[k], ring[k + 1], up[k + 1]], [ring[k], up[k + 1], up[k]]]
    return np.array(tris, float)


# inside the tube in the slow step (the default-run budget); outside in the default run
@pytest.mark.parametrize("inside", [pytest.param(True, marks=pytest.mark.slow), False])
def test_cylinder_rim_rebound_matches_the_mesh_tube(inside):
    """A ball striking the top rim of a finite tube at 45° rebounds along the rim normal
    with its speed (elastic), the tube taking 2 m v, exactly as the same tube as a mesh
    wall does (in the plane of one of its vertices the mesh's closest point is that vertex,
    which lies on the rim circle). Inside or outside, the rim is the same circle."""
    Rc, L, v = 0.03, 0.02, 0.5
    u = np.array([1.0, 0.0, 1.0]) / math.sqrt(2)       # from the rim point (Rc, 0, L) outwards-up
    start = np.array([Rc, 0.0, L]) + u * (R + 1e-6)
    runs = {}
    for kind, kw in (("cylinder", dict(point=[0, 0, 0], axis=[0, 0, 1], radius=Rc, length=L, inside=inside)),
                     ("mesh", dict(mesh=_tube(Rc, L)))):
        sim = _scene([(kind, dict(name="tube", **kw))], [(start, -u * v)], record=["wall:tube:force"])
        run_until_separated(sim)
        runs[kind] = (sim.ball_vector(0, "velocity"), sim.history.array()[:, 2:5].sum(axis=0) * sim.dt)
    vel, impulse = runs["cylinder"]
    np.testing.assert_allclose(vel, u * v, rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(impulse, -2 * MASS * v * u, rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(vel, runs["mesh"][0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(impulse, runs["mesh"][1], rtol=1e-9, atol=1e-15)


def test_ball_dropped_on_a_post_rolls_off_its_rim():
    """A ball dropped onto the top rim of a finite post (an outside cylinder), a little
    outside its radius, is turned outwards by the rim instead of falling into the post's
    face: it leaves with its energy (elastic; m g h + ½ m v² kept to 1e-5, the Verlet
    error at this step) and the same
    velocity as off the post as a mesh wall (same fixed step: an automatic one differs
    with the walls' geometry, and gravity acts on the difference)."""
    Rc, L, g = 0.03, 0.02, 9.81
    start = [Rc + 0.3 * R, 0.0, L + R + 2e-3]
    out = {}
    for kind, kw in (("cylinder", dict(point=[0, 0, 0], axis=[0, 0, 1], radius=Rc, length=L, inside=False)),
                     ("mesh", dict(mesh=_tube(Rc, L)))):
        sim = _scene([(kind, kw)], [(start, [0, 0, 0])], gravity=(0, 0, -g), dt=3e-6)
        run_until_separated(sim)
        out[kind] = sim.ball_vector(0, "velocity"), sim.ball_vector(0, "position")
    v, x = out["cylinder"]
    assert v[0] > 0.2 * np.linalg.norm(v) and abs(v[1]) < 1e-9    # turned outwards, in its plane
    assert x[2] > L - R                                             # left above the face: never reached it
    energy = 0.5 * v @ v + g * x[2]
    assert energy == pytest.approx(g * start[2], rel=1e-5)
    np.testing.assert_allclose(v, out["mesh"][0], rtol=1e-9, atol=1e-12)
