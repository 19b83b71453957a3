"""Bonds in scenes: contact bonds (strength, break mode, hand-over to the frictional
contact), energy balance of bonded packings, checkpoints, scene files, bad input, and the
compile-time specialisation of bond-free scenes."""
import math

import numpy as np
import pytest

from dem import ConfigError, Material, SceneBuilder, Settings, Simulation, scenefile

R = 0.01
KN, KS, MU = 1.0e6, 1.0e6, 0.5


def _driven_pair(velocity, overlap, **law):
    """Two very heavy balls (their motion is prescribed by their initial velocity) joined by
    a contact bond; ball 1 moves at ``velocity`` (m/s) from an initial ``overlap`` (m)."""
    b = SceneBuilder()
    b.add_material(Material("heavy", model="linear", density=2.6e15, normal_stiffness=2 * KN,
                            shear_stiffness=2 * KS, friction=MU))     # in series: KN, KS per pair
    b.add_ball(R, [0, 0, 0])
    b.add_ball(R, [2 * R - overlap, 0, 0], velocity=velocity)
    b.add_bonds("contact", gap=0.0, **law)
    return Simulation(b.finalize(), Settings(gravity=(0, 0, 0), dt=2e-6), record=["ball:1:force", "bonds:intact"])


def test_contact_bond_breaks_in_tension_at_its_normal_strength():
    """Pulled apart at constant speed the bond carries tension kn·δ until the tensile force
    reaches normal_strength (within 1 %), then breaks in tension and the force vanishes."""
    strength = 2.0
    sim = _driven_pair((1e-3, 0, 0), 1e-6, normal_strength=strength, shear_strength=100.0)
    sim.run(steps=3000)
    fx = sim.history.column("ball:1:force:x")
    assert abs(-fx.min() / strength - 1) < 0.01            # tension on ball 1 points to −x
    assert sim.bond_figures()["broken_tension"] == 1
    assert fx[-1] == 0.0


def test_contact_bond_breaks_in_shear_and_the_contact_slides():
    """Sheared at constant speed under a compression Fn = kn δ0, the bond's shear force
    ks·us grows to shear_strength (within 1 %), it breaks in shear, and the ordinary contact
    takes over at once, sliding at the Coulomb limit μ Fn (within 1 %)."""
    strength, delta0 = 2.0, 1e-6
    sim = _driven_pair((0, 1e-3, 0), delta0, normal_strength=100.0, shear_strength=strength)
    sim.run(steps=2000)
    fy = -sim.history.column("ball:1:force:y")
    intact = sim.history.column("bonds:intact")
    assert abs(fy.max() / strength - 1) < 0.01
    assert sim.bond_figures() == {"count": 1, "intact": 0, "broken": 1, "broken_tension": 0, "broken_shear": 1}
    after = fy[np.flatnonzero(intact == 0)[5:]]
    assert len(after) > 100 and np.all(np.abs(after / (MU * KN * delta0) - 1) < 0.01)


def _bonded_lattice(n=3, laws=("parallel",), mu=0.0, seed=1, speed=0.05, record=(), deterministic=False,
                    strength=math.inf, gap=0.0, safety=0.1):
    """n³ balls on a cubic lattice with surface gaps ``gap`` (m, ±1e-6 m noise), bonded by
    ``laws`` in turn: the first law takes the bonds whose centre lies below z = R/2 (the
    bottom layer), the next the rest."""
    from dem import Region
    rng = np.random.default_rng(seed)
    b = SceneBuilder()
    b.add_material(Material("m", model="linear", density=2600.0, normal_stiffness=2e6, shear_stiffness=2e6,
                            friction=mu))
    idx = np.arange(n)
    pts = np.stack(np.meshgrid(idx, idx, idx, indexing="ij"), -1).reshape(-1, 3) * (2 * R + gap)
    b.add_balls(R, pts + rng.normal(0, 1e-6, pts.shape), rng.normal(0, speed, pts.shape), material="m")
    bottom = Region.box([-1, -1, -1], [1, 1, 0.5 * R])
    for k, law in enumerate(laws):
        where = dict(gap=gap + 1e-5, region=bottom if (k == 0 and len(laws) > 1) else None)
        if law == "parallel":
            b.add_bonds("parallel", **where, bond_normal_stiffness=1e10, bond_shear_stiffness=5e9,
                        radius_multiplier=0.5, tensile_strength=strength, cohesion=strength)
        elif law == "contact":
            b.add_bonds("contact", **where, normal_strength=1.0, shear_strength=1.0)
        else:
            b.add_bonds("burgers", **where, normal_kelvin_stiffness=1e6, normal_kelvin_viscosity=50.0,
                        normal_maxwell_stiffness=2e6, normal_maxwell_viscosity=500.0, shear_kelvin_stiffness=1e6,
                        shear_kelvin_viscosity=50.0, shear_maxwell_stiffness=2e6, shear_maxwell_viscosity=500.0,
                        friction=0.5)
    return Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=safety, energy=True,
                                             deterministic=deterministic), record=list(record), every=100)


def test_elastic_bonded_packing_conserves_energy():
    """Parallel-bonded 3×3×3 lattice, random velocities, no damping or friction: total energy
    (kinetic + bond strain) stays within 0.1 % of the energy in motion. The balls are 2 µm
    apart, more than they vibrate, so no contact opens or closes: a contact switching on
    mid-step costs velocity Verlet an O(dt) error each time (0.4 % here when they touch).
    At 0.05 of the critical step the bounded O(dt²) Verlet oscillation is about 0.03 %."""
    sim = _bonded_lattice(record=["energy:kinetic", "energy:bond_strain", "energy:total"], gap=2e-5,
                          safety=0.05)
    assert sim.bond_figures()["count"] == 54
    sim.run(steps=20000)
    h = sim.history
    moved = h.column("energy:kinetic")[0]
    assert np.max(h.column("energy:bond_strain")) > 0.1 * moved       # the bonds worked
    assert np.max(np.abs(h.column("energy:total"))) < 1e-3 * moved
    assert sim.bond_figures()["intact"] == 54


@pytest.mark.slow   # 26 s; default run: the elastic bonded packing's energy
def test_breaking_viscous_bonded_packing_balances_its_books():
    """Contact bonds that break, Burgers links with sliders and friction: what is lost is
    booked as Burgers dissipation, friction and released bond strain (within 1 %)."""
    sim = _bonded_lattice(laws=("burgers", "contact"), mu=0.3, speed=0.5, seed=2)
    assert sim.model.features.contact_bonds and sim.model.features.burgers
    sim.run(steps=20000)
    en = sim.energies()
    assert en["burgers"] > 0 and en["bond_break"] >= 0
    assert sim.bond_figures()["broken"] > 0
    lost = en["burgers"] + en["bond_break"] + en["friction"] + en["damping"]
    assert abs(en["total"]) < 0.01 * lost


@pytest.mark.slow      # the checkpoint mechanism is in the default run (test_checkpoint)
def test_resume_with_bonds_is_bit_identical(tmp_path):
    """Bond state (forces, moments, Burgers variables, break status) survives a checkpoint."""
    def make():
        return _bonded_lattice(laws=("burgers", "parallel"), speed=1.0, deterministic=True, strength=3e6,
                               record=["bonds:intact", "energy:total"])
    ref = make()
    ref.run(steps=1500)
    ref.save_checkpoint(str(tmp_path / "half.npz"))
    ref.run(steps=1500)
    assert 0 < ref.bond_figures()["broken"] < ref.bond_figures()["count"]
    resumed = make()
    resumed.load_checkpoint(str(tmp_path / "half.npz"))
    resumed.run(steps=1500)
    a, b = ref.engine.snapshot(), resumed.engine.snapshot()
    for key in ("pos", "vel", "omega", "bond_status", "pb_fs", "pb_ms", "bu_fn", "bu_uks", "bond_energy_acc"):
        assert np.array_equal(a[key], b[key]), key
    np.testing.assert_array_equal(ref.history.array(), resumed.history.array())


def _scene(bonds, measurements=()):
    return {"simulation": {"steps": 10, "gravity": [0, 0, 0]},
            "materials": [{"name": "a", "model": "linear"}, {"name": "b", "model": "linear"}],
            "balls": [{"radius": R, "position": [2 * R * k, 0, 0], "material": "a" if k < 2 else "b"}
                      for k in range(4)],
            "measurements": list(measurements), "bonds": bonds,
            "history": {"record": ["bonds:intact", "bonds:broken_shear", "energy:bond_strain"]}}


def test_scene_file_bond_rules():
    """[[bonds]] by gap, by material pair, by region and by explicit pairs; the viewer's
    bond_arrays names the scene balls."""
    cfg = scenefile.resolve(_scene([
        {"kind": "parallel", "gap": 1e-6, "materials": ["a", "a"], "bond_normal_stiffness": 1e9,
         "bond_shear_stiffness": 1e9},
        {"kind": "contact", "gap": 1e-6, "region": "right", "normal_strength": 5.0},
        {"kind": "burgers", "pairs": [[0, 3]], "normal_kelvin_stiffness": 1e5, "normal_kelvin_viscosity": 1e3,
         "normal_maxwell_stiffness": 1e5, "normal_maxwell_viscosity": math.inf, "shear_kelvin_stiffness": math.inf,
         "shear_kelvin_viscosity": math.inf, "shear_maxwell_stiffness": 1e5, "shear_maxwell_viscosity": 1e4}],
        [{"name": "right", "shape": "box", "lo": [4 * R, -R, -R], "hi": [6 * R, R, R]}]))
    scene = scenefile.build(cfg)
    sim = Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)
    bd = sim.engine.bond_arrays()
    assert bd["i"].tolist() == [0, 2, 0] and bd["j"].tolist() == [1, 3, 3]
    assert bd["kind"].tolist() == [1, 0, 2] and bd["state"].tolist() == [0, 0, 0]
    np.testing.assert_allclose(bd["position"][0], [R, 0, 0], atol=1e-12)
    sim.run(steps=10)
    assert sim.history.final()["bonds:intact"] == 3
    assert "bond_normal_stiffness" in scenefile.reference() and "bonds:count|intact" in scenefile.reference()


@pytest.mark.parametrize("bond, key", [
    ({"kind": "parallel", "gap": 0.0, "bond_normal_stiffness": 0.0, "bond_shear_stiffness": 1e9},
     "bonds[0].bond_normal_stiffness"),
    ({"kind": "parallel", "gap": 0.0, "bond_normal_stiffness": 1e9, "bond_shear_stiffness": -1.0},
     "bonds[0].bond_shear_stiffness"),
    ({"kind": "parallel", "gap": 0.0, "bond_normal_stiffness": 1e9, "bond_shear_stiffness": 1e9,
      "radius_multiplier": 0.0}, "bonds[0].radius_multiplier"),
    ({"kind": "parallel", "gap": 0.0, "bond_normal_stiffness": 1e9, "bond_shear_stiffness": 1e9,
      "tensile_strength": 0.0}, "bonds[0].tensile_strength"),
    ({"kind": "contact", "gap": 0.0, "normal_strength": -1.0}, "bonds[0].normal_strength"),
    ({"kind": "contact", "gap": 0.0, "cohesion": 1.0}, "bonds[0].cohesion"),
    ({"kind": "contact", "gap": 0.0, "strength": 1.0}, "bonds[0].strength"),
    ({"kind": "contact"}, "bonds[0].gap"),
    ({"kind": "contact", "gap": 0.0, "region": "nowhere"}, "bonds[0].region"),
    ({"kind": "contact", "pairs": [[0, 9]]}, "bonds[0].pairs"),
    ({"kind": "burgers", "gap": 0.0, "normal_kelvin_stiffness": 1e5, "normal_kelvin_viscosity": 0.0,
      "normal_maxwell_stiffness": 1e5, "normal_maxwell_viscosity": 1e3, "shear_kelvin_stiffness": 1e5,
      "shear_kelvin_viscosity": 1e3, "shear_maxwell_stiffness": 1e5, "shear_maxwell_viscosity": 1e3},
     "bonds[0].normal_kelvin_viscosity"),
    ({"kind": "burgers", "gap": 0.0}, "bonds[0].normal_kelvin_stiffness"),
])
def test_bad_bond_input_names_the_key(bond, key):
    with pytest.raises(ConfigError) as err:
        scenefile.build(scenefile.resolve(_scene([bond])))
    assert err.value.key == key and "\n" not in str(err.value)


def test_contact_bonds_need_a_linear_pair_law():
    b = SceneBuilder()
    b.add_material(Material("h", model="hertz"))
    b.add_ball(R, [0, 0, 0])
    b.add_ball(R, [2 * R, 0, 0])
    b.add_bonds("contact", gap=1e-6)
    with pytest.raises(ConfigError, match=r"bonds\[0\]\.kind"):
        b.finalize()


def test_bond_free_scene_compiles_no_bond_code():
    """Without bonds the features are off, so ``ti.static`` removes the bond pass and the
    pair-link test; the bond tables are placeholders of size one."""
    b = SceneBuilder()
    b.add_material(Material("m", model="linear"))
    b.add_ball(R, [0, 0, 0])
    b.add_ball(R, [2 * R, 0, 0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0)))
    f = sim.model.features
    assert not (f.bonds or f.contact_bonds or f.parallel_bonds or f.burgers or f.bond_links)
    e = sim.engine
    assert e.n_bonds == 0 and e.pair_link.shape == (1,) and e.pb_fs.shape == (1,) and e.bu_fn.shape == (1,)
    sim.run(steps=5)
    assert len(e.bond_arrays()["i"]) == 0 and sim.energies()["bond_strain"] == 0.0
