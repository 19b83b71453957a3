"""The force pass evaluates several ball pairs side by side (``Settings.lanes``: 4 on the
CPU, 1 on a GPU). Each lane does the same arithmetic as a single pair, so a run must not
depend on the lane count beyond round-off, whatever the scene holds: two materials (a law
per lane), linear and Hertz laws in one scene, friction with sliding, rolling resistance,
dashpots, energy books, plane and cylinder walls, and a pair count that leaves the last
group of four lanes partly empty."""
import numpy as np
import pytest

from dem import Material, SceneBuilder, Settings, Simulation
from dem.errors import ConfigError


def _pour(lanes, steps=1500):
    rng = np.random.default_rng(7)
    b = SceneBuilder()
    b.add_material(Material("stone", model="hertz", youngs_modulus=5e7, poisson_ratio=0.25, density=2650.0,
                            friction=0.4, restitution=0.5, rolling_friction=0.05))
    b.add_material(Material("soft", model="linear", normal_stiffness=2e3, shear_stiffness=1.5e3, density=1500.0,
                            friction=0.6, restitution=0.3, rolling_friction=0.1))
    b.add_material(Material("steel", model="hertz", youngs_modulus=2e8, poisson_ratio=0.3, density=7800.0,
                            friction=0.3, restitution=0.6))
    # the soft balls meet the others through a linear law of their own
    b.set_pair("stone", "soft", model="linear", normal_stiffness=2e3, shear_stiffness=1.5e3)
    b.set_pair("soft", "steel", model="linear", normal_stiffness=4e3, shear_stiffness=3e3)
    n = 401                                  # an odd count of balls and of pairs
    g = np.stack(np.meshgrid(np.arange(8), np.arange(8), np.arange(7), indexing="ij"), -1).reshape(-1, 3)[:n]
    # 2.1 mm lattice, ±0.2 mm jitter: neighbours start in contact (overlaps up to 0.22 of a
    # radius), and a few corner balls just touch the mould (11.4 mm; up to 0.09 of a radius)
    pos = (g - [3.5, 3.5, 0]) * 2.1e-3 + [0, 0, 1.5e-3] + rng.uniform(-2e-4, 2e-4, (n, 3))
    for k in range(n):
        b.add_ball(float(rng.uniform(0.8e-3, 1.0e-3)), pos[k], rng.normal(0, 0.05, 3), rng.normal(0, 20, 3),
                   material="stone" if k % 3 else "soft")
    b.add_plane([0, 0, 0], [0, 0, 1], material="steel", name="floor")
    b.add_cylinder([0, 0, 0], [0, 0, 1], 1.14e-2, material="steel", name="mould")
    sim = Simulation(b.finalize(energy=True),
                     Settings(dt=2e-6, energy=True, local_damping=0.1, lanes=lanes, deterministic=True))
    sim.run(steps=steps)
    return sim


@pytest.mark.slow     # four lanes (the default) run in every other test
def test_lane_count_changes_nothing_beyond_round_off():
    one = _pour(1)
    a1 = one.engine.ball_arrays()
    e1 = one.energies()
    f1 = one.wall_vector(0, "force")
    stats1 = one.contact_figures()
    for lanes in (3, 4):
        sim = _pour(lanes)
        if lanes == 4:
            # the last group repeats the last pair in its spare lanes
            assert sim.engine.n_pairs[None] % 4 != 0
        a = sim.engine.ball_arrays()
        # 1 500 steps of a settling pour amplify round-off; 1e-9 of a radius is far below
        # any physical difference and far above f64 round-off
        assert np.abs(a["position"] - a1["position"]).max() < 1e-12
        assert np.abs(a["velocity"] - a1["velocity"]).max() < 1e-9
        assert np.abs(a["angular_velocity"] - a1["angular_velocity"]).max() < 1e-5
        assert sim.contact_figures()["count"] == stats1["count"]
        assert sim.wall_vector(0, "force") == pytest.approx(f1, rel=1e-9, abs=1e-12)
        e = sim.energies()
        for term in ("kinetic", "strain", "body", "boundary", "damping", "local_damping", "friction"):
            assert e[term] == pytest.approx(e1[term], rel=1e-8, abs=1e-15), term
    # the scene exercises what it claims: sliding and rolling resistance did work
    assert e1["friction"] > 0 and e1["damping"] > 0


@pytest.mark.parametrize("bad", [0, 9, 2.5, True, "4"])
def test_lanes_setting_is_checked(bad):
    with pytest.raises(ConfigError, match="simulation.lanes"):
        Settings(lanes=bad).validate()


@pytest.mark.parametrize("lanes", [1, 3, 4])
def test_pair_table_groups_round_trip(lanes):
    """Pair records grouped by lanes (pair k in column k % lanes of group k // lanes): the
    host's flat view, the kernels' one-pair access and the layout agree exactly."""
    import taichi as ti
    from dem import pairtable, runtime
    runtime.ensure(runtime.RuntimeConfig(arch="cpu", precision="f64", deterministic=True))
    count = 11
    f = pairtable.field(3, lanes, ti.f64, count)
    rec = np.arange(count * 3, dtype=float).reshape(count, 3) * 0.5
    pairtable.load(f, rec)
    assert np.array_equal(pairtable.to_numpy(f, count), rec)
    raw = f.to_numpy()
    groups = -(-count // lanes)
    assert raw.size == groups * 3 * lanes           # (a one-column group comes back as a vector)
    raw = raw.reshape(groups, 3, lanes)
    assert np.array_equal(raw[7 // lanes, :, 7 % lanes], rec[7])
    out = ti.Vector.field(3, ti.f64, count)

    @ti.kernel
    def through_kernels():
        for k in range(count):
            out[k] = pairtable.get(f, k)
            pairtable.put(f, k, 2.0 * pairtable.get(f, k))

    through_kernels()
    assert np.array_equal(out.to_numpy(), rec)
    assert np.array_equal(pairtable.to_numpy(f, count), 2.0 * rec)
