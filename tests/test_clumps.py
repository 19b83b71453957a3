"""Rigid clumps: torque-free motion, friction on an incline, coming to rest, collisions,
no contacts inside a clump, checkpoints, random orientations and mass properties."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import shapes
from dem import Material, SceneBuilder, Settings, Simulation
from dem.clumps import quaternion_matrix, random_quaternions, template_from_spheres


def rock(mu=0.5, e=0.5, model="hertz"):
    return Material("rock", model=model, youngs_modulus=1e8, poisson_ratio=0.25, normal_stiffness=2e4,
                    shear_stiffness=1.5e4, density=2700.0, friction=mu, restitution=e)


ASYMMETRIC = template_from_spheres([[0, 0, 0], [0.02, 0, 0], [0, 0.01, 0]], [0.01, 0.008, 0.006])


@pytest.fixture(scope="module")
def polyhedron():
    mesh = shapes.random_polyhedron(n_vertices=14, elongation=0.7, flatness=0.6, size=0.01, rng=3)
    return shapes.fill_spheres(mesh, 12, seed=1)


def _free_spin(omega_body, steps, every):
    b = SceneBuilder()
    b.add_material(rock())
    b.add_clump(ASYMMETRIC, [0, 0, 0], orientation=[1, 0, 0, 0], angular_velocity=omega_body)
    sim = Simulation(b.finalize(), Settings(dt=2e-5, gravity=(0, 0, 0), energy=True))
    e0 = sim.energies()["kinetic"]
    L0 = sim.engine.clump_arrays()["angular_momentum"][0].copy()
    t, wb = [0.0], [np.array(omega_body, float)]
    for _ in range(steps // every):
        sim.run(steps=every)
        ca = sim.engine.clump_arrays()
        t.append(sim.time)
        wb.append(quaternion_matrix(ca["orientation"][0]).T @ ca["angular_velocity"][0])
    L1 = sim.engine.clump_arrays()["angular_momentum"][0]
    return sim, e0, L0, L1, np.array(t), np.array(wb)


@pytest.mark.slow   # 32–33 s; default run: clump collisions, bonds and porosity
def test_torque_free_asymmetric_body_conserves_energy_and_momentum_and_flips():
    """10⁵ steps of free rotation near the intermediate principal axis: kinetic energy and
    the world angular momentum hold within 0.1 % (measured: 1e-9 and round-off); the spin
    about the intermediate axis reverses (the intermediate-axis instability), and the
    body-frame angular velocity follows Euler's equations (solved to 1e-11) within 1 % of |ω|."""
    w0 = [0.5, 20.0, 0.5]
    sim, e0, L0, L1, t, wb = _free_spin(w0, 100_000, 500)
    e1 = sim.energies()["kinetic"]
    assert abs(e1 - e0) / e0 < 1e-3
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) < 1e-3
    assert wb[:, 1].min() < -0.9 * w0[1]          # the spin about y turned over
    inertia = ASYMMETRIC.principal_moments
    assert inertia[0] < inertia[1] < inertia[2]

    def euler(_, w):
        i1, i2, i3 = inertia
        return [(i2 - i3) / i1 * w[1] * w[2], (i3 - i1) / i2 * w[2] * w[0], (i1 - i2) / i3 * w[0] * w[1]]

    ref = solve_ivp(euler, (0, t[-1]), w0, t_eval=t, rtol=1e-11, atol=1e-11, method="DOP853").y.T
    err = np.abs(wb - ref).max() / np.linalg.norm(w0)
    assert err < 0.01, err


def test_spin_about_the_smallest_axis_is_stable():
    """The same perturbation about the axis of least inertia stays small (stable axis)."""
    w0 = [20.0, 0.5, 0.5]
    _, _, _, _, _, wb = _free_spin(w0, 50_000, 1000)
    assert np.abs(wb[:, 0] - w0[0]).max() < 0.02 * w0[0]


@pytest.mark.parametrize("ratio", [0.9, 1.1])
def test_clump_on_incline_slides_when_tan_theta_exceeds_mu(ratio):
    """A flat four-sphere clump on a plane with gravity tilted by θ: it stays put for
    tan θ = 0.9 μ and slides for tan θ = 1.1 μ with a = g (sin θ − μ cos θ) within 0.5 %."""
    mu, g, r = 0.4, 9.81, 0.005
    theta = math.atan(ratio * mu)
    tablet = template_from_spheres([[-r, -r, 0], [r, -r, 0], [-r, r, 0], [r, r, 0]], [r] * 4)
    b = SceneBuilder()
    b.add_material(rock(mu=mu, e=0.3))
    b.add_clump(tablet, [0, 0, 0.999 * r], orientation=[1, 0, 0, 0])
    b.add_plane([0, 0, 0], [0, 0, 1])
    sim = Simulation(b.finalize(), Settings(gravity=(g * math.sin(theta), 0, -g * math.cos(theta))))
    sim.run(duration=0.05)
    c0 = sim.engine.clump_arrays()
    t0 = sim.time
    sim.run(duration=0.05)
    c1 = sim.engine.clump_arrays()
    if ratio < 1:
        assert abs(c1["position"][0, 0] - c0["position"][0, 0]) < 1e-9
        assert np.linalg.norm(c1["velocity"][0]) < 1e-8
    else:
        a = (c1["velocity"][0, 0] - c0["velocity"][0, 0]) / (sim.time - t0)
        expected = g * (math.sin(theta) - mu * math.cos(theta))
        assert a == pytest.approx(expected, rel=5e-3)
    assert np.linalg.norm(c1["angular_velocity"][0]) < 1e-9


def test_symmetric_clump_dropped_flat_gets_no_spin():
    """Two equal spheres side by side dropped flat: the contacts are symmetric, so no spin
    may appear (|ω| at round-off) and the clump comes to rest level."""
    r = 0.005
    pair = template_from_spheres([[-r, 0, 0], [r, 0, 0]], [r, r])
    b = SceneBuilder()
    b.add_material(rock(mu=0.5, e=0.3))
    b.add_clump(pair, [0, 0, 0.02], orientation=[1, 0, 0, 0])
    b.add_plane([0, 0, 0], [0, 0, 1])
    sim = Simulation(b.finalize(), Settings())
    spin = 0.0
    for _ in range(10):
        sim.run(duration=0.03)
        spin = max(spin, float(np.linalg.norm(sim.engine.clump_arrays()["angular_velocity"][0])))
    c = sim.engine.clump_arrays()
    assert spin < 1e-9
    assert np.linalg.norm(c["velocity"][0]) < 1e-6
    assert c["position"][0, 2] == pytest.approx(r, rel=0.01)
    assert np.allclose(c["orientation"][0], [1, 0, 0, 0], atol=1e-12)


@pytest.mark.slow   # 32–33 s; default run: clump collisions, bonds and porosity
def test_polyhedral_clump_dropped_at_random_comes_to_rest(polyhedron):
    """A 12-sphere polyhedral clump dropped in a random orientation bounces, rocks and
    settles: within 2 s its kinetic energy falls below 1e-12 of the drop energy, it does
    not keep spinning (|ω| < 1e-6 rad/s), and the energy books balance within 2 % of
    the energy dissipated by damping and friction (measured 1.3 %; with linear springs
    0.12 %: Mindlin's shear stiffness follows the overlap, so ½ kt ξ² is not a potential)."""
    b = SceneBuilder()
    b.add_material(rock(mu=0.5, e=0.3))
    b.add_clump(polyhedron, [0, 0, 0.02], orientation="random", seed=2)
    b.add_plane([0, 0, 0], [0, 0, 1])
    sim = Simulation(b.finalize(), Settings(energy=True))
    while sim.time < 2.0:                       # it rocks for about a second
        sim.run(duration=0.1)
        en = sim.energies()
        c = sim.engine.clump_arrays()
        if en["kinetic"] < 1e-12 * en["body"] and np.linalg.norm(c["angular_velocity"][0]) < 1e-6:
            break
    assert en["kinetic"] < 1e-12 * en["body"]
    assert np.linalg.norm(c["angular_velocity"][0]) < 1e-6
    assert abs(en["total"]) < 0.02 * (en["damping"] + en["friction"])
    rest = c["position"][0].copy()
    sim.run(duration=0.05)
    assert np.linalg.norm(sim.engine.clump_arrays()["position"][0] - rest) < 1e-9


def _collision(polyhedron, mu):
    b = SceneBuilder()
    b.add_material(rock(mu=mu, e=1.0))
    b.add_clump(polyhedron, [0, 0, 0], orientation="random", seed=4, velocity=[0.5, 0, 0])
    b.add_clump(polyhedron, [0.02, 0.004, 0.001], orientation="random", seed=5, velocity=[-0.5, 0, 0],
                angular_velocity=[0, 0, 30.0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), energy=True, safety=0.1))

    def momenta():
        c = sim.engine.clump_arrays()
        m = sim.model.clumps.mass
        p = (m[:, None] * c["velocity"]).sum(axis=0)
        L = (np.cross(c["position"], m[:, None] * c["velocity"]) + c["angular_momentum"]).sum(axis=0)
        return p, L

    p0, L0 = momenta()
    e0 = sim.energies()["kinetic"]
    sim.run(duration=0.03)
    p1, L1 = momenta()
    return sim, e0, p0, L0, p1, L1


def test_clump_collision_conserves_momentum_and_energy(polyhedron):
    """Two polyhedral clumps collide off-centre (elastic, frictionless, no gravity): linear
    and angular momentum (about the origin) hold to 1e-9 of their scale, kinetic energy
    within 0.1 % once they are apart."""
    sim, e0, p0, L0, p1, L1 = _collision(polyhedron, 0.0)
    assert sim.engine.contact_stats()["ball_contacts"] == 0
    v = sim.engine.clump_arrays()["velocity"]
    assert v[0, 0] < 0.5                           # they did hit
    scale_p = np.abs(sim.model.clumps.mass * 0.5).sum()
    assert np.linalg.norm(p1 - p0) < 1e-9 * scale_p
    assert np.linalg.norm(L1 - L0) < 1e-9 * (np.linalg.norm(L0) + scale_p * 0.02)
    assert abs(sim.energies()["kinetic"] - e0) < 1e-3 * e0


@pytest.mark.slow   # the default-run budget; default run: the frictionless clump collision's momentum and energy
def test_frictional_clump_collision_conserves_momentum_and_books_friction(polyhedron):
    """The same with friction: momenta still hold (internal forces), and the energy books
    balance within 2 % of the kinetic energy (friction work booked)."""
    sim, e0, p0, L0, p1, L1 = _collision(polyhedron, 0.5)
    scale_p = np.abs(sim.model.clumps.mass * 0.5).sum()
    assert np.linalg.norm(p1 - p0) < 1e-9 * scale_p
    assert np.linalg.norm(L1 - L0) < 1e-9 * (np.linalg.norm(L0) + scale_p * 0.02)
    en = sim.energies()
    assert en["friction"] > 0
    assert abs(en["total"]) < 0.02 * e0


def test_members_of_one_clump_never_touch():
    """Heavily overlapping members exert no force on each other: at rest without gravity
    the clump stays exactly at rest and no ball contact exists."""
    blob = template_from_spheres([[0, 0, 0], [0.002, 0, 0], [0, 0.002, 0], [0, 0, 0.002]], [0.004] * 4)
    b = SceneBuilder()
    b.add_material(rock())
    b.add_clump(blob, [0, 0, 0], orientation="random", seed=1)
    sim = Simulation(b.finalize(), Settings(dt=1e-6, gravity=(0, 0, 0)))
    sim.run(steps=2000)
    c = sim.engine.clump_arrays()
    assert sim.engine.contact_stats()["ball_contacts"] == 0
    assert np.all(c["velocity"] == 0) and np.all(c["angular_velocity"] == 0)
    assert np.all(sim.engine.ball_arrays()["force"] == 0)


def test_body_force_on_a_clump_member_is_refused():
    """A body force on one member would be silently lost: it is a one-line error."""
    from dem import ConfigError
    b = SceneBuilder()
    b.add_material(rock())
    b.add_ball(0.002, [0.1, 0, 0])
    b.add_clump(ASYMMETRIC, [0, 0, 0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), body_forces=True))
    sim.set_body_force(0, [0, 0, 1.0])
    with pytest.raises(ConfigError, match="member of clump 0"):
        sim.set_body_force(1, [0, 0, 1.0])


def test_clump_mass_properties_come_from_the_true_shape(polyhedron):
    """Mass = ρ V and principal moments = ρ I of the true polyhedron, not of the spheres
    (whose union here has ~30 % less volume); members lie where the template puts them."""
    rho = 2700.0
    b = SceneBuilder()
    b.add_material(rock())
    q = random_quaternions(1, np.random.default_rng(9))[0]
    b.add_clump(polyhedron, [0.1, 0.2, 0.3], orientation=q, scale=2.0)
    model = b.finalize()
    cs = model.clumps
    assert cs.mass[0] == pytest.approx(rho * polyhedron.volume * 8.0, rel=1e-12)
    assert np.allclose(cs.moments[0], rho * np.asarray(polyhedron.principal_moments) * 32.0, rtol=1e-12)
    assert polyhedron.report.volume_error > 0.1
    expect = np.array([0.1, 0.2, 0.3]) + 2.0 * np.asarray(polyhedron.centres) @ quaternion_matrix(q).T
    assert np.allclose(model.position[cs.ball_clump >= 0], expect, atol=1e-15)
    assert np.allclose(model.radius[cs.ball_clump >= 0], 2.0 * np.asarray(polyhedron.radii))


def test_random_orientations_are_uniform():
    """Uniform random rotations: a body axis turned by N = 20 000 of them has mean ≈ 0
    (within 4/√N) and each squared component's mean is 1/3 (within 4·0.3/√N)."""
    n = 20_000
    q = random_quaternions(n, np.random.default_rng(0))
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    axis = quaternion_matrix(q)[:, :, 0]
    tol = 4.0 / math.sqrt(n)
    assert np.all(np.abs(axis.mean(axis=0)) < tol)
    assert np.all(np.abs((axis ** 2).mean(axis=0) - 1 / 3) < 0.3 * tol)


@pytest.mark.slow      # the checkpoint mechanism is in the default run (test_checkpoint)
def test_clumps_resume_bit_identical_from_a_checkpoint(tmp_path, polyhedron):
    """Clump positions, orientations and momenta resume exactly from a checkpoint."""
    def scene():
        b = SceneBuilder()
        b.add_material(rock(mu=0.5, e=0.3))
        for k in range(4):
            b.add_clump(polyhedron, [0.013 * k, 0, 0.01 + 0.004 * k], orientation="random", seed=k)
        b.add_plane([0, 0, 0], [0, 0, 1])
        return Simulation(b.finalize(), Settings(dt=5e-6, local_damping=0.1))

    ref = scene()
    ref.run(steps=4000)
    half = scene()
    half.run(steps=2000)
    half.save_checkpoint(str(tmp_path / "c.npz"))
    again = scene()
    again.load_checkpoint(str(tmp_path / "c.npz"))
    again.run(steps=2000)
    a, b_ = ref.engine.clump_arrays(), again.engine.clump_arrays()
    for key in ("position", "orientation", "velocity", "angular_momentum"):
        assert np.array_equal(a[key], b_[key]), key


@pytest.mark.slow   # the default-run budget; default run: the viewer's snapshot and scene-tree tests
def test_viewer_draws_each_clump_as_its_true_shape(polyhedron, tmp_path):
    """The viewer gets one instanced true-shape mesh per template, placed at each clump's
    centroid with its orientation, and hides the member spheres."""
    from app.viewer.frame import DisplayOptions, compose
    from app.viewer.snapshot import Capturer, scene_info
    b = SceneBuilder()
    b.add_material(rock())
    b.add_ball(0.002, [0.05, 0, 0.01])
    ell = shapes.fill_spheres(shapes.ellipsoid_mesh(0.006, 0.004, 0.003), 6, seed=0)
    b.add_clumps(polyhedron, [[0, 0, 0.01], [0.02, 0, 0.01]], seed=3)
    b.add_clump(ell, [0, 0.02, 0.01], orientation="random", seed=8)
    b.add_plane([0, 0, 0], [0, 0, 1])
    sim = Simulation(b.finalize(), Settings())
    sim.run(steps=50)
    info = scene_info(sim)
    snap = Capturer(sim, raw=False)()
    frame = compose(info, snap, DisplayOptions(color_by="material"))
    assert len(info.clump_templates) == 2
    assert np.allclose(info.clump_templates[1].vertices, ell.vertices)
    assert [len(c) for c in frame.clumps] == [2, 1]
    assert np.all(frame.clumps[0].scales == 1.0)
    c = sim.engine.clump_arrays()
    assert np.allclose(frame.clumps[0].positions, c["position"][:2])
    assert np.allclose(frame.clumps[1].wxyz, c["orientation"][2:])
    assert frame.balls.index.tolist() == [0]          # only the free ball is drawn as a sphere
    # the real viser scene: one instanced node per template
    from app import notebook
    from app.viewer import recording
    path = str(tmp_path / "clumps.viser")
    notebook.snapshot(sim).save(path)
    assert {"/mastic/clumps/t0", "/mastic/clumps/t1", "/mastic/balls"} <= recording.load(path).node_names


def _template_file(tmp_path, template, name):
    path = tmp_path / name
    template.save(path)
    return path.name


@pytest.mark.slow   # the default-run budget; default run: test_asset_scenes places the clump_pour scene's clump cloud
def test_scene_file_places_clumps_and_clump_clouds(tmp_path, polyhedron):
    """[[clumps]] and [[clump_clouds]] in a scene file: templates from `mastic shape fill`
    files, clouds without overlap of the bounding spheres, random orientations, several
    templates; the run settles under gravity with the weight on the walls (floor plus
    mould wall friction, averaged over the last 0.1 s, = total clump weight within 1.5 %)."""
    from dem import scenefile
    ell = shapes.fill_spheres(shapes.ellipsoid_mesh(0.006, 0.004, 0.003), 6, seed=0)
    poly_file, ell_file = _template_file(tmp_path, polyhedron, "poly.npz"), _template_file(tmp_path, ell, "ell.npz")
    cfg = {
        "simulation": {"duration": 0.45, "local_damping": 0.5},
        "materials": [{"name": "rock", "youngs_modulus": 1e8, "density": 2700.0, "friction": 0.5, "restitution": 0.3}],
        "clumps": [{"template": poly_file, "position": [0.0, 0.0, 0.008], "orientation": [1, 0, 0, 0]}],
        "clump_clouds": [{"templates": [poly_file, ell_file], "count": 12, "lo": [-0.03, -0.03, 0.016],
                          "hi": [0.03, 0.03, 0.045], "scale_min": 0.8, "scale_max": 1.2, "seed": 3}],
        "walls": [{"type": "plane", "name": "floor", "normal": [0, 0, 1]},
                  {"type": "cylinder", "name": "mould", "axis": [0, 0, 1], "radius": 0.045}],
        "history": {"every": 200, "record": ["wall:floor:force", "wall:mould:force", "clump:0:position",
                                             "clump:3:orientation"]},
    }
    scene = scenefile.build(scenefile.resolve(cfg), base_dir=str(tmp_path))
    cs = scene.model.clumps
    assert cs.count == 13 and len(cs.templates) == 2 and set(cs.template) == {0, 1}
    assert 0.8 <= cs.scale[1:].min() < cs.scale[1:].max() <= 1.2
    reach = np.array([t.bounding_radius for t in cs.templates])[cs.template] * cs.scale
    d = np.linalg.norm(cs.position[:, None] - cs.position[None], axis=2) + np.eye(13)
    assert np.all(d >= reach[:, None] + reach[None] - 1e-12)
    assert len({tuple(np.round(q, 6)) for q in cs.orientation[1:]}) == 12
    sim = Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)
    sim.run(duration=scene.duration)
    weight = cs.mass.sum() * 9.81
    h = sim.history
    late = h.column("time") > 0.35        # settled; the packing still rocks a little, so average
    carried = (h.column("wall:floor:force:z") + h.column("wall:mould:force:z"))[late].mean()
    assert carried == pytest.approx(-weight, rel=0.015)     # the walls are pushed down by the weight
    assert "clump:3:orientation:w" in sim.history.columns


def test_scene_file_clump_errors_name_the_key(tmp_path):
    from dem import ConfigError, scenefile
    base = {"simulation": {"steps": 1}, "materials": [{"name": "rock"}]}
    with pytest.raises(ConfigError, match=r"clumps\[0\]\.template.*not found"):
        scenefile.build(scenefile.resolve(dict(base, clumps=[{"template": "nope.npz", "position": [0, 0, 0]}])),
                        base_dir=str(tmp_path))
    with pytest.raises(ConfigError, match=r"clumps\[0\]\.orientation"):
        scenefile.resolve(dict(base, clumps=[{"template": "x.npz", "position": [0, 0, 0], "orientation": [0, 0, 0, 0]}]))
    (tmp_path / "bad.npz").write_bytes(b"not a template")
    with pytest.raises(ConfigError, match=r"clumps\[0\]\.template"):
        scenefile.build(scenefile.resolve(dict(base, clumps=[{"template": "bad.npz", "position": [0, 0, 0]}])),
                        base_dir=str(tmp_path))


def test_parallel_bond_joins_two_clumps_and_stretches_as_analysed():
    """Bonds between clumps: two dumbbell clumps end to end get one parallel bond (the
    touching members; members of one clump are never bonded). Pulled apart at relative
    speed v, the bond stretches to v √(μ / (k̄n A)) (μ = M/2, A = πR̄²) within 1 % and
    linear momentum holds to round-off."""
    r, v, kn_bar = 0.005, 0.01, 1e10
    dumbbell = template_from_spheres([[-r, 0, 0], [r, 0, 0]], [r, r])
    b = SceneBuilder()
    b.add_material(rock(model="linear"))
    b.add_clump(dumbbell, [0, 0, 0], orientation=[1, 0, 0, 0], velocity=[-v, 0, 0])
    b.add_clump(dumbbell, [4 * r, 0, 0], orientation=[1, 0, 0, 0], velocity=[v, 0, 0])
    b.add_bonds("parallel", gap=1e-9, radius_multiplier=1.0, bond_normal_stiffness=kn_bar,
                bond_shear_stiffness=0.4 * kn_bar, tensile_strength=1e9, cohesion=1e9)
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=0.05))
    bonds = sim.engine.bond_arrays()
    owner = sim.model.clumps.ball_clump
    assert len(bonds["i"]) == 1 and owner[bonds["i"][0]] != owner[bonds["j"][0]]
    mass = sim.model.clumps.mass[0]
    k = kn_bar * math.pi * r ** 2
    period = 2 * math.pi * math.sqrt(0.5 * mass / k)
    stretch = 0.0
    while sim.time < 0.5 * period:
        sim.run(steps=5)
        c = sim.engine.clump_arrays()
        stretch = max(stretch, c["position"][1, 0] - c["position"][0, 0] - 4 * r)
    assert stretch == pytest.approx(2 * v * math.sqrt(0.5 * mass / k), rel=0.01)
    c = sim.engine.clump_arrays()
    assert abs(c["velocity"][:, 0].sum()) < 1e-12 * v
    assert sim.bond_figures()["intact"] == 1


def test_porosity_counts_clumps_by_their_true_shape(polyhedron):
    """A rotated, scaled polyhedral clump and a sphere-made clump in a box: the solid
    fraction measured is ρ_true = (s³ V_true + V_spheres) / V_box within 1 % (1.6 M sample
    points), where counting the polyhedron's member spheres instead would miss ~30 %."""
    from dem import Region
    pair = template_from_spheres([[-0.002, 0, 0], [0.002, 0, 0]], [0.003, 0.003])
    b = SceneBuilder()
    b.add_material(rock())
    b.add_clump(polyhedron, [0.0, 0.0, 0.0], orientation="random", seed=5, scale=1.3)
    b.add_clump(pair, [0.02, 0.0, 0.0], orientation="random", seed=6)
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), dt=1e-6))
    box = Region.box([-0.012, -0.012, -0.012], [0.03, 0.012, 0.012])
    solid = 1.0 - sim.measure(box, samples=1_600_000)["porosity"]
    v_box = 0.042 * 0.024 * 0.024
    expected = (1.3 ** 3 * polyhedron.volume + pair.volume) / v_box
    assert solid == pytest.approx(expected, rel=0.01)
    members = polyhedron.report.union_volume * 1.3 ** 3 + pair.volume
    assert members / v_box < 0.9 * expected
