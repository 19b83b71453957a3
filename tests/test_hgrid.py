"""The hierarchical (multi-level) broad-phase grid of polydisperse scenes: the same
neighbour pairs as a brute-force search, the same forces as the single-level grid, and
contact history carried across rebuilds."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from dem import Material, SceneBuilder, Settings, Simulation, pairtable
from dem.engine import grid_levels, level_bounds

SKIN = 0.05


def _scene(n=3000, seed=1, clumps=False):
    """Radii 0.1–1 (factor 10, most balls small) at random positions in a 12³ box: many
    overlaps, between all sizes; random velocities and spins so tangential springs load."""
    rng = np.random.default_rng(seed)
    r = 0.1 + 0.9 * rng.random(n) ** 3
    x = rng.random((n, 3)) * 12.0
    b = SceneBuilder()
    b.add_material(Material("g", model="hertz", youngs_modulus=5e7, poisson_ratio=0.25, density=2700, friction=0.5,
                            restitution=0.5, rolling_friction=0.1))
    b.add_balls(r, x, rng.normal(0, 1.0, (n, 3)), material="g")
    b.add_plane([0, 0, 0], [0, 0, 1], "g", name="floor")
    return b.finalize()


def _sim(model, levels):
    # the scene overlaps on purpose (it tests the broad phase, not the physics): the health
    # limits, the starting-overlap check included, are lifted
    return Simulation(model, Settings(gravity=(0, 0, -9.81), dt=1e-7, skin=SKIN, grid_levels=levels,
                                      check_every=10 ** 9, max_overlap_ratio=1e9))


def _pairs(engine):
    """Listed pairs as (smaller scene id, larger scene id), checking the row-of-min rule."""
    n = engine.n_balls
    ids = engine.ball_id.to_numpy()[:n]
    rows = engine.row_start.to_numpy()[: n + 1]
    j = engine.nbr.to_numpy()[: int(engine.n_pairs[None])]
    i = np.repeat(np.arange(n), np.diff(rows))
    assert np.all(j > i), "every pair lives in the row of its smaller slot"
    return np.sort(np.stack([ids[i], ids[j]], axis=1), axis=1), i, j


def test_levels_follow_the_radius_range():
    assert level_bounds(np.full(10, 0.3)) == [0.3]
    assert len(level_bounds(np.array([1.0, 1.9]))) == 1
    b = level_bounds(np.array([0.1, 1.0]))
    assert len(b) == 4 and b[-1] == 1.0 and np.all(np.diff(b) > 0)
    m = _scene(200)
    g = grid_levels(m, SKIN)
    assert all(gl["h"] >= 2 * gl["rmax"] + SKIN for gl in g)
    assert [gl["off"] for gl in g] == list(np.cumsum([0] + [gl["cells"] for gl in g[:-1]]))


@pytest.mark.slow   # 38 s; default run: the levels and the history across rebuilds
def test_polydisperse_pairs_match_brute_force_and_forces_match_single_level():
    m = _scene()
    x, r = m.position, m.radius
    cand = cKDTree(x).query_pairs(2 * r.max() + SKIN, output_type="ndarray")
    d = np.linalg.norm(x[cand[:, 0]] - x[cand[:, 1]], axis=1)
    ref = np.sort(cand[d < r[cand[:, 0]] + r[cand[:, 1]] + SKIN], axis=1)
    ref = ref[np.lexsort(ref.T[::-1])]
    forces = {}
    for levels in (None, 1):
        sim = _sim(m, levels)
        e = sim.engine
        assert e.n_levels == (4 if levels is None else 1)
        got, _, _ = _pairs(e)
        got = got[np.lexsort(got.T[::-1])]
        assert len(got) == len(ref) and np.array_equal(got, ref)
        for _ in range(20):
            e.step(1e-8, 0.0)
        sim.rebuild()
        e.step(1e-8, 0.0)
        forces[levels] = sim.engine.ball_arrays()["force"]
    scale = np.abs(forces[1]).max()
    assert scale > 0
    assert np.abs(forces[None] - forces[1]).max() <= 1e-11 * scale


def _history(engine):
    """Per listed pair (scene ids, smaller first): its tangential spring and rolling moment,
    as seen from the smaller scene id."""
    ids_pair, i, j = _pairs(engine)
    ids = engine.ball_id.to_numpy()[: engine.n_balls]
    sign = np.where(ids[i] < ids[j], 1.0, -1.0)[:, None]
    k = int(engine.n_pairs[None])
    xi = pairtable.to_numpy(engine.pair_xi, k) * sign
    mr = pairtable.to_numpy(engine.pair_mr, k) * sign
    return {tuple(p): (a, b) for p, a, b in zip(ids_pair.tolist(), xi, mr)}


def test_history_survives_rebuilds_in_the_multi_level_grid():
    """Tangential springs and rolling moments of every pair (many of them between balls of
    different levels) are carried exactly through rebuilds that re-sort the balls."""
    m = _scene(2000, seed=3)
    sim = _sim(m, None)
    e = sim.engine
    assert e.n_levels > 1
    for _ in range(30):
        e.step(1e-8, 0.0)
    before = _history(e)
    loaded = [p for p, (xi, mr) in before.items() if np.any(xi != 0)]
    lev = np.searchsorted(np.array([g["rmax"] for g in e.grid[:-1]]), m.radius, side="left")
    cross = [p for p in loaded if lev[p[0]] != lev[p[1]]]
    assert len(loaded) > 500 and len(cross) > 100
    # move the balls enough to change their cells, then rebuild twice (re-sorting them)
    pos = e.pos.to_numpy()
    e.pos.from_numpy(pos + 0.2 * SKIN * np.random.default_rng(0).standard_normal(pos.shape).clip(-2, 2) / 2)
    sim.rebuild()
    sim.rebuild()
    after = _history(sim.engine)
    for p in loaded:
        if p in after:
            assert np.array_equal(after[p][0], before[p][0]) and np.array_equal(after[p][1], before[p][1])
    assert sum(p in after for p in cross) > 0.9 * len(cross)


@pytest.mark.slow     # the level grid's pairs and forces stay in the default run
def test_resting_on_an_incline_of_large_balls_does_not_creep():
    """A small ball resting (friction and rolling resistance) on a bed of large balls glued
    as one clump (another grid level), under gravity tilted 10° from the bed normal: with
    its springs carried through the rebuilds forced every 50 steps it stays put."""
    from dem.clumps import Template
    b = SceneBuilder()
    b.add_material(Material("g", model="hertz", youngs_modulus=5e7, poisson_ratio=0.25, density=2700, friction=0.5,
                            restitution=0.2, rolling_friction=0.5))
    R, r = 1e-2, 1e-3
    # the incline: nine large balls in a 3×3 square, one rigid clump lying on the floor
    g = np.array([[x, y, 0.0] for x in (-2 * R, 0, 2 * R) for y in (-2 * R, 0, 2 * R)])
    v1 = 4.0 / 3.0 * np.pi * R ** 3
    d2 = (g ** 2).sum(axis=1)
    ixx = sum(0.4 * v1 * R ** 2 + v1 * (gy ** 2) for gy in g[:, 1])
    moments = np.array([ixx, ixx, sum(0.4 * v1 * R ** 2 + v1 * d2)])   # per unit density; x, y principal by symmetry
    plate = Template(g, np.full(9, R), 9 * v1, moments, np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    b.add_clump(plate, [0, 0, R], orientation=(1.0, 0.0, 0.0, 0.0), material="g")
    b.add_plane([0, 0, 0], [0, 0, 1], "g", name="floor")
    b.add_ball(r, [0, 0, 2 * R + r - 1e-7], material="g")
    tilt = np.radians(10.0)
    sim = Simulation(b.finalize(), Settings(gravity=(9.81 * np.sin(tilt), 0, -9.81 * np.cos(tilt)), local_damping=0.7))
    assert sim.engine.n_levels > 1
    radii = sim.engine.ball_arrays()["radius"]
    small = int(np.argmin(radii))
    sim.run(steps=3000)          # settle: the springs load to the tilted weight
    x0 = sim.engine.ball_arrays()["position"][small].copy()
    for _ in range(20):
        sim.run(steps=50)
        sim.rebuild()
    drift = np.linalg.norm(sim.engine.ball_arrays()["position"][small] - x0)
    # measured: 0.9e-4 r with the history carried, 9e-4 r when rebuilds reset the springs
    assert drift < 3e-4 * r
