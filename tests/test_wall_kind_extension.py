"""A new wall kind is one module: this file declares a spherical shell (balls inside or
outside a sphere) with ``dem.walls.registry`` alone, edits no other file, and checks that
the scene file, the engine (force pass, motion, list rebuild), the time step, the handles
and the viewer's drawing all take it: a ball's rebound off the shell and its rest at the
bottom of a bowl against the analytic Hertz results."""
import math

import numpy as np
import pytest
import taichi as ti

from dem import Material, SceneBuilder, Settings, Simulation, scenefile
from dem.builder import _positive, _vec3
from dem.keys import Key
from dem.walls import registry
from dem.walls.group import WallGroup


@ti.data_oriented
class ShellWalls(WallGroup):
    STATE = ("shell_center", "shell_velocity", "shell_center_ref")
    STATIC = ("shell_radius", "shell_inside", "shell_material")
    velocity_field = "shell_velocity"

    def allocate(self, n_balls, caps):
        n = self.count
        self.shell_center = ti.Vector.field(3, self.preal, n)
        self.shell_center_ref = ti.Vector.field(3, self.preal, n)
        self.shell_velocity = ti.Vector.field(3, self.real, n)
        self.shell_radius = ti.field(self.real, n)
        self.shell_inside = ti.field(ti.i32, n)
        self.shell_material = ti.field(ti.i32, n)

    def position(self, k):
        return np.array(self.shell_center[k], float)

    @ti.func
    def contact(self, w, i, x, r):
        rel = ti.cast(x - self.shell_center[w], self.real)
        rho = rel.norm()
        delta = -1e300
        n = ti.Vector([0.0, 0.0, 1.0], dt=self.real)
        if rho > 0.0:
            u = rel / rho
            if self.shell_inside[w] == 1:
                delta = r + rho - self.shell_radius[w]
                n = u
            else:
                delta = self.shell_radius[w] + r - rho
                n = -u
        return delta, n, self.shell_velocity[w], self.shell_material[w]

    @ti.func
    def reference(self, w):
        return self.shell_center[w]

    @ti.func
    def move(self, w, dt):
        self.shell_center[w] += dt * self.shell_velocity[w]

    @ti.func
    def travel(self, w):
        return ti.cast(self.shell_center[w] - self.shell_center_ref[w], self.real).norm()

    @ti.func
    def mark(self, w):
        self.shell_center_ref[w] = self.shell_center[w]


class Shell(registry.WallKind):
    name = "shell"
    doc = "sphere about a centre, balls inside or outside"
    keys = {"center": Key("vec3", None, "m", "centre of the sphere"),
            "shell_radius": Key("float", None, "m", "radius of the sphere"),
            "inside": Key("bool", True, "-", "balls inside (true) or outside (false)")}
    required = ("center", "shell_radius")

    def validate(self, where, center=None, shell_radius=None, inside=True):
        return {"center": _vec3(center, f"{where}.center", "m"),
                "shell_radius": _positive(shell_radius, f"{where}.shell_radius", "m"), "inside": bool(inside)}

    def table(self, walls):
        return {"shell_center": np.array([w["center"] for w in walls]),
                "shell_radius": np.array([w["shell_radius"] for w in walls]),
                "shell_inside": np.array([int(w["inside"]) for w in walls], np.int32),
                "shell_velocity": np.array([w["velocity"] for w in walls]),
                "shell_material": np.array([w["mat"] for w in walls], np.int32)}

    def points(self, table):
        return [np.concatenate([table["shell_center"] - table["shell_radius"][:, None],
                                table["shell_center"] + table["shell_radius"][:, None]])]

    def near(self, table, x, r, skin):
        return len(x) * len(table["shell_radius"])

    def reference(self, table, k):
        return np.asarray(table["shell_center"][k], float)

    def surface(self, table, k, lo, hi, radius=None):
        import trimesh
        m = trimesh.creation.icosphere(subdivisions=2)
        return np.asarray(m.vertices) * table["shell_radius"][k] + table["shell_center"][k], np.asarray(m.faces)


R_SHELL = 0.05      # m
R_BALL = 0.005      # m
GLASS = dict(name="glass", model="hertz", youngs_modulus=4.8e10, poisson_ratio=0.2, density=2800.0,
             friction=0.3)


@pytest.fixture(scope="module")
def shell():
    kind = registry.register(Shell(lambda: ShellWalls))
    yield kind
    registry.unregister("shell")


SCENE = """
[simulation]
steps = 1
gravity = [0.0, 0.0, 0.0]
[[materials]]
name = "glass"
youngs_modulus = 4.8e10
poisson_ratio = 0.2
density = 2800.0
restitution = {e}
[[balls]]
radius = {r}
position = [0.0, 0.0, {z}]
velocity = [0.0, 0.0, {v}]
[[walls]]
type = "shell"
name = "bowl"
center = [0.0, 0.0, 0.0]
shell_radius = {R}
"""


def test_the_scene_file_and_its_help_take_the_registered_kind(shell):
    assert "shell" in scenefile.WALL["type"].choices
    assert "shell_radius" in scenefile.WALL and "shell: radius of the sphere" in scenefile.reference()
    with pytest.raises(scenefile.ConfigError, match=r"walls\[0\]\.shell_radius is missing: is required for a shell wall"):
        cfg = scenefile.resolve(scenefile.tomllib.loads(SCENE.format(e=1.0, r=R_BALL, z=0.0, v=0.0, R=R_SHELL)
                                                        .replace(f"shell_radius = {R_SHELL}\n", "")))
        scenefile.build(cfg)


def test_ball_rebounds_off_the_shell_with_its_restitution(shell):
    """Normal impact from inside (no gravity): the ball leaves along the radius with
    −e times its approach speed (the Hertz dashpot is fitted to e), nothing sideways."""
    e, v = 0.8, 1.0
    z0 = -(R_SHELL - R_BALL - 1e-4)             # 0.1 mm from the bottom, moving down
    scene = scenefile.build(scenefile.resolve(scenefile.tomllib.loads(
        SCENE.format(e=e, r=R_BALL, z=z0, v=-v, R=R_SHELL))))
    assert scene.model.walls.kinds == ["shell"] and scene.model.features.wall_kinds == ("shell",)
    sim = Simulation(scene.model, scene.settings)
    sim.run(duration=6e-4)                       # 0.1 ms to reach it, the contact, and away
    vel = sim.ball_vector(0, "velocity")
    assert sim.walls["bowl"].contact_count == 0
    assert vel[2] == pytest.approx(e * v, rel=0.01)
    assert abs(vel[0]) + abs(vel[1]) < 1e-9 * v


def test_ball_rests_at_the_bottom_of_the_bowl_at_the_hertz_overlap(shell):
    """Under gravity with damping the ball settles where (4/3) E* √r δ^1.5 = m g (the wall
    law takes the ball's radius, as for every wall); the shell carries its weight."""
    b = SceneBuilder()
    b.add_material(Material(restitution=0.3, **GLASS))
    b.add_ball(R_BALL, [0.0, 0.0, -(R_SHELL - R_BALL)], material="glass")
    b.add_wall("shell", name="bowl", center=[0.0, 0.0, 0.0], shell_radius=R_SHELL)
    model = b.finalize()
    sim = Simulation(model, Settings(gravity=(0.0, 0.0, -9.81), local_damping=0.7))
    sim.run(duration=0.01)
    m = float(model.mass[0])
    e_star = model.materials.laws[0][0].e_star
    delta = (3.0 * m * 9.81 / (4.0 * e_star * math.sqrt(R_BALL))) ** (2.0 / 3.0)
    z = sim.ball_vector(0, "position")[2]
    assert -(R_SHELL - R_BALL) - z == pytest.approx(delta, rel=0.01)
    assert sim.walls["bowl"].force[2] == pytest.approx(-m * 9.81, rel=1e-3)
    assert np.allclose(sim.walls["bowl"].position, 0.0)

    from app.viewer.snapshot import wall_meshes
    (info,) = wall_meshes(model)
    assert info.kind == "shell"
    assert np.allclose(np.linalg.norm(info.vertices, axis=1), R_SHELL)
