"""The segregation pile test (protocols/segregation.py, pile_feed.py, pile_measure.py).

Measurement functions on synthetic piles (pure numpy, fast): a cone of known angle, Lacey's
index of a fully segregated and of a random mixture, zones, the release schedule. The
protocol: a tiny hopper pile end to end with mass conservation (fast); the angle of repose
against friction and rolling resistance, no segregation of a one-size mix, coarse at the toe
and fines at the top of a bimodal mix and binder lowering its segregation (slow).
"""
import functools
import math

import numpy as np
import pytest

from protocols import pile_feed, pile_measure as pm


# ---------------------------------------------------------------------------------------
# Measurement functions (synthetic piles)
# ---------------------------------------------------------------------------------------

def synthetic_cone(angle_deg: float, base_radius: float, r: float, n: int, seed: int = 0):
    """Centres of ``n`` spheres of radius ``r`` drawn uniformly in a cone of base radius
    ``base_radius`` (m) and the given angle whose top surface (z + r) is the cone's."""
    rng = np.random.default_rng(seed)
    t = math.tan(math.radians(angle_deg))
    height = base_radius * t
    pts = []
    while len(pts) < n:
        p = rng.uniform([-base_radius, -base_radius, 0.0], [base_radius, base_radius, height], (4 * n, 3))
        surface = (base_radius - np.hypot(p[:, 0], p[:, 1])) * t
        pts.extend(p[p[:, 2] <= surface])
    c = np.array(pts[:n])
    c[:, 2] -= r            # the spheres' tops fill the cone
    return c


@pytest.mark.parametrize("angle", [25.0, 35.0])
def test_profile_fit_recovers_the_angle_of_a_synthetic_cone(angle):
    # 40 000 points in a 0.2 m cone: the highest in each 1 cm bin and 8 sectors lies within
    # a few mm of the surface; the fit over 0.2–0.8 R recovers the angle within 0.5°
    R, r = 0.2, 0.003
    c = synthetic_cone(angle, R, r, 40_000)
    rc, h = pm.surface_profile(c, np.full(len(c), r), (0.0, 0.0), 1.2 * R, 24, 8)
    assert np.all(np.isnan(h[:, rc > 1.05 * R]))       # nothing beyond the base
    fit = pm.repose_fit(rc, h, 0.2 * R, 0.8 * R)
    assert abs(fit["angle_deg"] - angle) < 0.5
    # the standard error is that of the fit: positive, and small beside the error bound
    assert 0.0 < fit["stderr_deg"] < 0.5
    assert fit["points"] == 8 * np.count_nonzero((rc >= 0.2 * R) & (rc <= 0.8 * R))
    # the cone's foot from a first guess 30 % out: within a bin (1 cm) of the base radius
    foot, fit2 = pm.cone_foot(rc, h, 1.3 * R, 0.2, 0.8)
    assert abs(foot - R) < 0.01 and abs(fit2["angle_deg"] - angle) < 0.5


def test_repose_fit_standard_error_matches_the_scatter_of_repeated_fits():
    # a line with Gaussian noise: the reported standard error is the spread of the fitted
    # angle over independent noise draws (within 15 % for 400 draws)
    rng = np.random.default_rng(3)
    r = np.linspace(0.02, 0.15, 30)
    slope = -math.tan(math.radians(30.0))
    angles, errs = [], []
    for _ in range(400):
        h = 0.1 + slope * r + rng.normal(0.0, 0.003, r.size)
        f = pm.repose_fit(r, h, 0.0, 1.0)
        angles.append(f["angle_deg"])
        errs.append(f["stderr_deg"])
    assert abs(np.mean(angles) - 30.0) < 0.2
    assert np.std(angles) == pytest.approx(np.mean(errs), rel=0.15)


def test_lacey_index_is_zero_fully_segregated_and_one_randomly_mixed():
    rng = np.random.default_rng(5)
    n_cells, per = 200, 40
    cells = np.repeat(np.arange(n_cells), per)
    masses = np.where(np.arange(n_cells * per) % 3 == 0, 2.0, 0.5)     # two particle masses
    # fully segregated: every cell holds one kind only → exactly 0
    coarse = cells < 70
    assert pm.lacey_index(coarse, np.where(coarse, 2.0, 0.5), cells) == pytest.approx(0.0, abs=1e-12)
    # a random mixture of coarse (mass 2) and fine (mass 0.5) particles: 1 on average; the
    # mean of 100 mixtures lies within 0.002 of it; one mixture's spread is that of a variance
    # estimated from K cells, √(2/K) σR², over σ0² − σR² (within 30 %)
    vals = []
    for _ in range(100):
        c = rng.random(n_cells * per) < 0.3
        vals.append(pm.lacey_index(c, np.where(c, 2.0, 0.5), cells))
    assert abs(np.mean(vals) - 1.0) < 0.002
    p = 0.3 * 2.0 / (0.3 * 2.0 + 0.7 * 0.5)                       # coarse share by mass
    w = p * 0.5 + (1 - p) * 2.0
    s0, sr = p * (1 - p), p * (1 - p) * w / (per * (0.3 * 2.0 + 0.7 * 0.5))
    assert np.std(vals) == pytest.approx(math.sqrt(2.0 / n_cells) * sr / (s0 - sr), rel=0.3)
    # cells of a third kind do not matter: shuffled cell numbers give the same index
    c = rng.random(n_cells * per) < 0.3
    perm = rng.permutation(n_cells)
    assert pm.lacey_index(c, masses, perm[cells]) == pytest.approx(pm.lacey_index(c, masses, cells), rel=1e-12)


def test_coarse_ratio_passing_and_deviation_of_a_known_sample():
    sizes = np.array([0.012, 0.012, 0.006, 0.006, 0.006])
    masses = np.array([2.0, 2.0, 1.0, 1.0, 2.0])
    assert pm.coarse_ratio(sizes, masses, 0.00475) == 1.0
    assert pm.coarse_ratio(sizes, masses, 0.0095) == pytest.approx(0.5)
    # a particle on the opening passes it (shapes.sieve's rule)
    assert pm.coarse_ratio(sizes, masses, 0.012) == 0.0
    sieves = np.array([0.016, 0.0095, 0.00475, 0.00236])
    p = pm.zone_passing(sizes, masses, sieves, 0.00475)
    np.testing.assert_allclose(p[:3], [100.0, 50.0, 0.0])
    assert np.isnan(p[3])                          # below the cut: not sieved
    assert pm.deviation_sum(p, [100.0, 40.0, 5.0, 1.0]) == pytest.approx(15.0)


def test_zones_are_bands_of_the_pile_radius_and_the_surface_layer():
    pos = np.array([[0.01, 0, 0.05], [0.05, 0, 0.03], [0.09, 0, 0.01], [0.11, 0, 0.0], [0.05, 0, 0.0]])
    rad = np.full(5, 0.002)
    z = pm.zone_of(pos, rad, (0, 0), 0.1, [0.0, 0.33, 0.67, 1.0])
    assert z.tolist() == [0, 1, 2, -1, 1]
    # only the surface layer: the deep particle at r = 0.05 m drops out
    prof = pm.surface_profile(pos, rad, (0, 0), 0.12, 12, 1)
    z = pm.zone_of(pos, rad, (0, 0), 0.1, [0.0, 0.33, 0.67, 1.0], depth=0.01, profile=(prof[0], prof[1][0]))
    assert z.tolist() == [0, 1, 2, -1, -1]


def test_pile_radius_holds_the_given_share_of_the_mass():
    pos = np.stack([np.linspace(0.01, 0.10, 10), np.zeros(10), np.zeros(10)], axis=1)
    m = np.ones(10)
    assert pm.pile_radius(pos, m, (0, 0), 0.9) == pytest.approx(0.09)
    assert pm.pile_radius(pos, m, (0, 0), 1.0) == pytest.approx(0.10)


def test_label_noise_of_the_coarse_ratio_is_the_binomial_spread():
    # a zone of n particles drawn at random from a mix with coarse share p by number (equal
    # masses): its coarse ratio spreads as √(p (1 − p) / n) (binomial), here within 15 %
    rng = np.random.default_rng(2)
    sizes = np.where(rng.random(2000) < 0.4, 0.012, 0.006)
    masses = np.ones(2000)
    zone = np.arange(2000) < 100
    noise = pm.label_noise(lambda d, m: pm.coarse_ratio(d[zone], m[zone], 0.0095), sizes, masses, draws=400)
    p = np.mean(sizes > 0.0095)
    # without replacement from 2000: the finite-population factor √((N − n)/(N − 1))
    expected = math.sqrt(p * (1 - p) / 100 * (1900 / 1999))
    assert noise == pytest.approx(expected, rel=0.15)


def test_release_schedule_follows_the_mass_rate():
    masses = np.full(100, 0.01)                  # 1 kg in all
    t = pile_feed.release_schedule(masses, 0.5, 0.02)      # 0.5 kg/s, a batch every 20 ms
    assert np.all(np.diff(t) >= 0)
    fed = np.array([masses[t <= tt].sum() for tt in np.arange(0, 2.2, 0.02)])
    line = 0.5 * np.arange(0, 2.2, 0.02)
    # the feed leads the line m = rate · t by less than one batch (0.01 kg) plus a particle
    assert np.all(fed - np.minimum(line, 1.0) < 0.01 + 0.01 + 1e-12)
    assert np.all(fed >= np.minimum(line, 1.0) - 1e-12)
    assert t[-1] == pytest.approx(2.0 - 0.02, abs=0.021)


def test_hopper_mesh_has_the_generated_outlet_angle_and_capacity():
    feed = {"outlet_width": 0.06, "hopper_diameter": 0.16, "wall_angle": 30.0, "fill_fraction": 0.3,
            "capacity": None}
    h = pile_feed.hopper_geometry(feed, 0.3, 1.0e-3, 0.016)
    tris = pile_feed.hopper_mesh(h, sections=64)
    v = tris.reshape(-1, 3)
    rho = np.hypot(v[:, 0], v[:, 1])
    scale = math.sqrt(2 * math.pi / (64 * math.sin(2 * math.pi / 64)))
    assert rho[np.isclose(v[:, 2], 0.3)].max() == pytest.approx(0.03 * scale)
    # the cone's wall: radius grows by tan 30° per unit of height
    cone = (v[:, 2] > 0.3 + 1e-9) & (v[:, 2] < h.z_cone - 1e-9)
    assert not cone.any()                        # only the rings at outlet, cone top, bin top
    assert (h.z_cone - 0.3) == pytest.approx((0.08 - 0.03) / math.tan(math.radians(30)))
    # the capacity holds the fill at the fill fraction in the bin
    assert math.pi * 0.08 ** 2 * h.bin_height == pytest.approx(1.0e-3 / 0.3)
    assert h.inside([[0, 0, 0.31], [0.07, 0, 0.31], [0, 0, 0.29]]).tolist() == [True, False, False]


# ---------------------------------------------------------------------------------------
# Config (no Taichi)
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("doc, key", [
    ({"feed": {"kind": "belt"}}, "feed.kind"),
    ({"feed": {"mass": -1.0}}, "feed.mass"),
    ({"feed": {"outlet_width": 0.01}}, "feed.outlet_width"),          # narrower than 3 × the largest stone
    ({"binder": {"binder_content_percent": "5"}}, "binder.binder_content_percent"),
    ({"measure": {"zone_edges": [0.0, 0.5, 0.4, 1.0]}}, "measure.zone_edges"),
    ({"measure": {"coarse_size": 0.02}}, "measure.coarse_size"),       # above the largest stone
    ({"gradation": {"name": "SMA-13", "cut_size": 0.00475}, "measure": {"coarse_size": 0.004}}, "measure.coarse_size"),
    ({"floor": {"size": 0.05}}, "floor.size"),
    ({"pile": {"seed": 1}}, "pile"),
    ({"materials": {"binder": {}}}, "materials"),
    ({"feed": {"capacity": 1e-6}}, "feed.capacity"),
])
def test_config_errors_are_one_line_naming_the_key(doc, key):
    from dem.errors import ConfigError
    from protocols.segregation import PileDocument
    with pytest.raises(ConfigError) as err:
        PileDocument(doc)
    msg = str(err.value)
    assert msg.startswith(key) and "\n" not in msg


def test_cli_refuses_a_bad_pile_config_with_one_line_and_no_output(tmp_path, capsys):
    from app.cli import main
    cfg = tmp_path / "pile.toml"
    cfg.write_text('[feed]\nkind = "conveyor"\n')
    out = tmp_path / "run"
    assert main(["run", "pile", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "feed.kind" in err[0] and '"rate"' in err[0]
    assert not out.exists()


def test_binder_law_gives_the_stated_bond_number():
    # k_coh from the law gives a Hertz pull-off force (dem.contact.cohesion) of Bo × the d50
    # stone's weight between two d50 stones
    from dem.contact.cohesion import pull_off_force
    from protocols.segregation import cohesion_for_binder
    d50, rho, E, nu = 0.01, 2700.0, 1e8, 0.25
    binder = {"binder_content_percent": 5.0, "bond_number_per_percent": 0.4, "cohesion_energy_density": None}
    k = cohesion_for_binder(binder, d50, rho, E, nu)
    weight = rho * math.pi / 6 * d50 ** 3 * 9.81
    assert pull_off_force(k, d50 / 4, E / (2 * (1 - nu ** 2))) == pytest.approx(2.0 * weight, rel=1e-12)
    assert cohesion_for_binder({**binder, "binder_content_percent": 0.0}, d50, rho, E, nu) == 0.0


# ---------------------------------------------------------------------------------------
# The protocol end to end
# ---------------------------------------------------------------------------------------

#: one size: 9.5–10 mm spheres (a user curve: all of the mass in one narrow fraction)
ONE_SIZE = {"sieves_mm": [10.0, 9.5], "passing_percent": [100.0, 0.0], "cut_size": 0.0095}
#: bimodal: 70 % of the mass 11–13.2 mm, 30 % 4.75–5.5 mm
BIMODAL = {"sieves_mm": [13.2, 11.0, 5.5, 4.75], "passing_percent": [100.0, 30.0, 30.0, 0.0], "cut_size": 0.00475}


def tiny(kind: str, **more) -> dict:
    """A pile of ~60 spheres of 9.5–10 mm dropped 0.1 m: seconds, not a real pile."""
    doc = {"seed": 3, "gradation": dict(ONE_SIZE), "feed": {"kind": kind, "mass": 0.08, "drop_height": 0.1,
                                                             "gate_open_time": 0.05, "mass_rate": 0.4},
           "floor": {"size": 0.3, "rolling_friction": 0.5},
           "measure": {"coarse_size": 0.00975, "history_interval": 0.05, "noise_draws": 20},
           "run": {"max_time": 0.6}}
    for k, v in more.items():
        doc.setdefault(k, {}).update(v)
    return doc


def check_accounting(test, res):
    """Every particle in exactly one place; the masses add up to the sample's, and the zones'
    sieve masses to each zone's and to the pile's."""
    st = test.state(test.sim)
    m = test.measure(st)
    acc = m["accounting"]
    on = st["floor"]
    classes = [st["feed"], st["flight"], st["off"], on & ~m["pile_mask"], m["pile_mask"]]
    assert np.array_equal(np.sum(classes, axis=0), np.ones(len(st["mass"]), int))
    total = float(test.sample.masses.sum())
    assert acc["total"] == total
    # the engine's masses are the sampled ones (kg)
    np.testing.assert_allclose(test.sim.snapshot(("balls",))["balls"]["mass"], test.sample.masses, rtol=1e-12)
    parts = acc["feed"] + acc["in_flight"] + acc["off_floor"] + acc["floor_outside_pile"] + acc["pile"]
    assert parts == pytest.approx(total, rel=1e-12)
    assert sum(acc["zones"].values()) + acc["pile_outside_zones"] == pytest.approx(acc["pile"], rel=1e-12)
    # the zones' sieve analyses: the mass retained between sieves, summed over the zones and
    # the rest, is the sample's
    sieves = test.gradation.sieves
    for name, z in res.summary["zones"].items():
        if z["mass"] > 0:
            p = np.asarray(z["passing_percent"], float)
            assert p[0] == pytest.approx(100.0) and np.all(np.diff(p[np.isfinite(p)]) <= 1e-9)
    assert res.summary["mass_fed"] == pytest.approx(total - acc["feed"], rel=1e-12)
    return acc, sieves


@pytest.mark.parametrize("kind", ["hopper", "rate"])
def test_tiny_pile_end_to_end_conserves_mass_and_writes_the_contract(kind, tmp_path):
    import json
    from protocols.segregation import PileDocument
    doc = PileDocument(tiny(kind))
    res = doc.run()
    acc, _ = check_accounting(doc.test, res)
    s = res.summary
    for k in ("angle_of_repose_deg", "angle_of_repose_stderr_deg", "mass_in_pile", "mass_fed", "lacey_index"):
        assert k in s
    assert set(s["zones"]) == {"top", "middle", "toe"}
    for z in s["zones"].values():
        assert {"coarse_ratio", "passing_percent", "mass"} <= set(z)
        assert len(z["passing_percent"]) == 2
    # the feed emptied: everything was fed
    assert s["feed_empty"] and s["mass_fed"] == pytest.approx(s["mass_total"], rel=1e-12)
    hist = res.history
    fed = hist.column("mass_fed")
    assert np.all(np.diff(fed) >= -1e-15) and fed[-1] == pytest.approx(s["mass_total"], rel=1e-12)
    if kind == "rate":
        # the stream follows its mass rate (0.4 kg/s) to within a batch (10 ms) and a particle
        t = hist.column("time")
        m1 = float(doc.test.sample.masses.max())
        due = np.minimum(0.4 * t, s["mass_total"])
        assert np.all(np.abs(fed - due) <= 0.4 * 0.01 + m1 + 1e-12)
        # Simulation.move_balls refuses a ball that touches something, or a place where it
        # would overlap another ball; nothing moves
        from dem.errors import ConfigError
        sim = doc.test.sim
        before = sim.snapshot(("balls",))["balls"]["position"].copy()
        c = sim.snapshot(("contacts",))["contacts"]
        with pytest.raises(ConfigError, match="move_balls.*touches"):
            sim.move_balls([int(c["i"][0])], [[0.0, 0.0, 0.5]])
        np.testing.assert_array_equal(sim.snapshot(("balls",))["balls"]["position"], before)
        # a fresh scene: every ball parked, none touching; one onto another's place is refused
        fresh = PileDocument(tiny(kind)).test
        sim2 = fresh.build()
        parked = sim2.snapshot(("balls",))["balls"]["position"].copy()
        with pytest.raises(ConfigError, match="move_balls.position.*overlap"):
            sim2.move_balls([0], [parked[1]])
        np.testing.assert_array_equal(sim2.snapshot(("balls",))["balls"]["position"], parked)
        sim2.move_balls([0], [[0.0, 0.0, 0.2]], [[0.0, 0.0, -1.0]])
        np.testing.assert_allclose(sim2.snapshot(("balls",))["balls"]["velocity"][0], [0, 0, -1.0])
    out = res.write(str(tmp_path / "run"))
    with open(f"{out}/result.json") as fh:
        r = json.load(fh)
    assert r["protocol"] == "pile" and r["summary"]["mass_fed"] == s["mass_fed"]
    import os
    for f in ("history.csv", "profile.png", "zone_gradations.png", "segregation_history.png", "config.toml"):
        assert os.path.isfile(os.path.join(out, f))
    # the written config reruns: the same document back
    import tomllib
    with open(f"{out}/config.toml", "rb") as fh:
        again = PileDocument(tomllib.load(fh))
    assert again.config["feed"] == doc.config["feed"]


# ---------------------------------------------------------------------------------------
# Verification (slow): piles of a few hundred spheres from a gentle stream
# ---------------------------------------------------------------------------------------

def pile(gradation: dict, mass: float, coarse_size: float, friction=0.5, rolling=0.3, binder=0.0, seed=1,
         depth=0.0, drop=0.15):
    """A pile fed at 0.5 kg/s from ``drop`` m (the rate feed: a cone even at a few hundred
    spheres; the hopper's burst flattens so small a pile), measured at the end of the feed
    and 2 s more (a pile of low-friction spheres creeps on for long: each pile is measured
    at the same time)."""
    from protocols.segregation import PileDocument
    doc = PileDocument({"seed": seed, "gradation": dict(gradation),
                        "feed": {"kind": "rate", "mass": mass, "drop_height": drop, "mass_rate": 0.5},
                        "binder": {"binder_content_percent": binder},
                        "materials": {"aggregate": {"friction": friction, "rolling_friction": rolling}},
                        "measure": {"coarse_size": coarse_size, "zone_depth": depth},
                        "run": {"max_time": mass / 0.5 + 2.0}})
    res = doc.run()
    assert res.summary["feed_empty"], res.summary["accounting"]
    check_accounting(doc.test, res)
    return res.summary


#: nearly monodisperse: 8–10 mm spheres (strictly equal spheres stack in ordered layers on
#: the rough floor, whose facets set a small pile's slope: 9.5–10 mm spheres gave 23.4° at
#: μ = 0.2 and 15.6° at μ = 0.6, both with μr = 0.05)
NARROW = {"sieves_mm": [10.0, 8.0], "passing_percent": [100.0, 0.0], "cut_size": 0.008}


@pytest.mark.slow   # three piles of ~400 spheres: 2 min 53 s on the loaded 2-core machine
def test_angle_of_repose_rises_with_friction_and_rolling_resistance():
    a = {}
    for f, r in ((0.1, 0.1), (0.6, 0.1), (0.6, 0.4)):
        s = pile(NARROW, 0.4, 0.009, friction=f, rolling=r)
        a[(f, r)] = (s["angle_of_repose_deg"], s["angle_of_repose_stderr_deg"])
    for k, (angle, se) in a.items():
        assert math.isfinite(angle) and 0.0 < se < 5.0, (k, angle, se)
    # each rise is more than twice the combined standard error of the two fits
    for lo, hi in (((0.1, 0.1), (0.6, 0.1)), ((0.6, 0.1), (0.6, 0.4))):
        d = a[hi][0] - a[lo][0]
        assert d > 2.0 * math.hypot(a[hi][1], a[lo][1]), (lo, hi, a)
    print("angles of repose (μ, μr): (deg, stderr)", a)


@pytest.mark.slow   # a pile of ~300 spheres: 65 s on the loaded 2-core machine
def test_one_size_mix_shows_no_segregation_within_its_sampling_noise():
    # "coarse" is the upper half of one narrow fraction (9.75–10 mm against 9.5–9.75 mm):
    # each zone's coarse ratio lies within 3 standard deviations of the permutation noise
    # (the particles shuffled among their places) of the mix's
    s = pile(ONE_SIZE, 0.4, 0.00975, friction=0.6, rolling=0.3)
    for name, z in s["zones"].items():
        noise = s["noise"][f"{name}_coarse_ratio"]
        assert abs(z["coarse_ratio"] - s["mix_coarse_ratio"]) < 3.0 * noise, (name, z["coarse_ratio"], noise)
    assert abs(s["lacey_index"] - 1.0) < 3.0 * s["noise"]["lacey_index"] + 0.02


@functools.lru_cache(maxsize=None)      # the two tests share the dry pile in one session
def bimodal(binder: float) -> dict:
    """The bimodal mix (70 % 11–13.2 mm, 30 % 4.75–5.5 mm by mass), 1 kg (about 1 900
    spheres) from 0.2 m, with ``binder`` % binder (5 %: Bond number 5). Half a kilogram from
    0.15 m segregated too little to tell from the noise (toe +0.08 against σ = 0.06)."""
    return pile(BIMODAL, 1.0, 0.0095, binder=binder, drop=0.2)


@pytest.mark.slow   # a pile of ~1 900 spheres: this and the binder test 13 min 40 s on the loaded machine
def test_bimodal_mix_segregates_coarse_to_the_toe():
    dry = bimodal(0.0)
    z, mix = dry["zones"], dry["mix_coarse_ratio"]
    print("bimodal dry:", {k: z[k]["coarse_ratio"] for k in z}, "mix", mix, "noise", dry["noise"],
          "segregation index", dry["segregation_index"])
    # coarse enrichment at the toe, fines at the top, each beyond 2 standard deviations of
    # the permutation noise of that zone's coarse ratio
    assert z["toe"]["coarse_ratio"] - mix > 2.0 * dry["noise"]["toe_coarse_ratio"], (z, dry["noise"])
    assert mix - z["top"]["coarse_ratio"] > 2.0 * dry["noise"]["top_coarse_ratio"], (z, dry["noise"])


@pytest.mark.slow   # two piles of ~1 900 spheres (see above)
def test_binder_lowers_the_segregation_of_the_bimodal_mix():
    dry, wet = bimodal(0.0), bimodal(5.0)
    mix = dry["mix_coarse_ratio"]
    # the binder (cohesion) lowers the segregation index (toe − top contrast over the mix)
    assert wet["cohesion_energy_density"] > 0.0
    assert wet["segregation_index"] < dry["segregation_index"] - 2.0 * math.hypot(
        dry["noise"]["toe_coarse_ratio"], dry["noise"]["top_coarse_ratio"]) / mix, (dry["segregation_index"],
                                                                                    wet["segregation_index"])


def test_pile_runs_live_in_the_viewer_and_plots_its_history(tmp_path):
    """`mastic view pile CONFIG` (null backend): the tiny hopper pile to its end; the plot
    panel's history holds the test's own rows; the command line colours it by size."""
    import tomli_w
    from app.viewer.cli import _protocol, configure_parser
    from helpers import serve_to_end
    from app.viewer.pile import COLUMNS, PLOT, PileProtocol
    cfg = tmp_path / "pile.toml"
    cfg.write_text(tomli_w.dumps(tiny("hopper")))
    args = configure_parser(__import__("argparse").ArgumentParser()).parse_args(["pile", str(cfg)])
    proto, name = _protocol(args)
    assert isinstance(proto, PileProtocol) and name == "pile"
    test, sim, v, _ = serve_to_end(proto)
    assert v.info.curves[PLOT] == list(COLUMNS[:4])
    rows = np.array(test.rows, float)
    assert len(rows) >= 3
    for c in COLUMNS[:4]:
        np.testing.assert_array_equal(v.history.column(c), rows[:, test.HISTORY.index(c)])
    assert test.feed_empty(sim)


def test_spout_places_what_fits_and_leaves_the_rest_waiting():
    # a disc of radius 15 mm for spheres of 5 mm: a few per layer, four layers of tries; a
    # batch of 40 cannot all fit, the first ones placed do not overlap each other or others
    rng = np.random.default_rng(1)
    radii = np.full(40, 0.005)
    others = (np.array([[0.0, 0.0, 0.105]]), np.array([0.005]))
    x = pile_feed.spout_positions(radii, 0.015, 0.1, rng, others)
    assert 1 <= len(x) < 40
    d = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(len(x))
    assert d.min() >= 0.01 - 1e-12
    assert np.all(np.linalg.norm(x - others[0][0], axis=1) >= 0.01 - 1e-12)
    assert np.all(np.hypot(x[:, 0], x[:, 1]) <= 0.01 + 1e-12)
