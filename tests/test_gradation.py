"""Gradations (protocols/gradation.py): the shipped tables, the curve between sieves, sampling
particles by mass and sieving them back.

References: ../shared/reference/gradations.md (JTG F40-2004 tables, Superpave control points)
and volumetrics.md (a Ø100 × 150 mm AC-13 specimen holds about 1.7 kg of coarse aggregate,
roughly 9 000–10 000 particles above 2.36 mm and about 1 700 above 4.75 mm).
"""
import math

import numpy as np
import pytest

from dem.errors import ConfigError
from protocols.gradation import (SIZE_LAWS, Gradation, gradation_from_config, load_gradation, sample_by_mass,
                                 scaled_volume, shipped_gradations, sieve_analysis, sphere_volume)
from protocols.volumetrics import Mix, mould_volume

MOULD, _ = mould_volume({"diameter": 0.100, "height": 0.150})
DENSITY = 2700.0

# gradations.md, the AC-13 and SMA-13 columns (sieve mm: min, max)
AC13 = {16: (100, 100), 13.2: (90, 100), 9.5: (68, 85), 4.75: (38, 68), 2.36: (24, 50), 1.18: (15, 38),
        0.6: (10, 28), 0.3: (7, 20), 0.15: (5, 15), 0.075: (4, 8)}
SMA13 = {16: (100, 100), 13.2: (90, 100), 9.5: (50, 75), 4.75: (20, 34), 2.36: (15, 26), 1.18: (14, 24),
         0.6: (12, 20), 0.3: (10, 16), 0.15: (9, 15), 0.075: (8, 12)}


def coarse_mass(g, cut):
    """The coarse aggregate of the worked example's mix (Pb 4.8 %, VV 4 %) in the mould (kg)."""
    return Mix().coarse_aggregate_mass(MOULD, g.passing_at(cut))


def test_every_standard_gradation_ships_with_its_source():
    assert set(shipped_gradations()) == {"AC-13", "AC-16", "AC-20", "AC-25", "SMA-13", "SMA-16", "OGFC-13",
                                         "Superpave-12.5"}
    for name in shipped_gradations():
        g = load_gradation(name)
        assert g.name == name and g.source and g.has_limits
        # the design curve is the midpoint of the limits, and the largest sieve passes everything
        np.testing.assert_allclose(g.passing, 0.5 * (g.min_passing + g.max_passing), rtol=0, atol=1e-12)
        assert g.passing[0] == 100.0


@pytest.mark.parametrize("name, table", [("AC-13", AC13), ("SMA-13", SMA13)])
def test_tables_match_the_reference(name, table):
    g = load_gradation(name)
    np.testing.assert_allclose(g.sieves_mm, list(table), rtol=1e-12)
    np.testing.assert_array_equal(g.min_passing, [v[0] for v in table.values()])
    np.testing.assert_array_equal(g.max_passing, [v[1] for v in table.values()])


def test_superpave_control_points():
    g = load_gradation("superpave-12.5")       # names are case-blind
    np.testing.assert_allclose(g.sieves_mm, [19, 12.5, 9.5, 2.36, 0.075], rtol=1e-12)
    assert g.max_passing[2] == 90.0 and (g.min_passing[3], g.max_passing[3]) == (28.0, 58.0)
    assert (g.min_passing[-1], g.max_passing[-1]) == (2.0, 10.0)


def test_passing_between_sieves_is_linear_in_log_size():
    """At the geometric mean of two sieves the passing is the mean of theirs (log axis), and a
    cut between sieves splits the fraction above it in that proportion."""
    g = load_gradation("AC-13")
    mid = math.sqrt(0.00475 * 0.00236)
    assert g.passing_at(mid) == pytest.approx(0.5 * (53.0 + 37.0), abs=1e-12)
    assert g.passing_at(0.00475) == pytest.approx(53.0, abs=1e-12) and g.passing_at(0.02) == 100.0
    fr = g.fractions(mid)
    assert (fr[-1].lower, fr[-1].upper) == (pytest.approx(mid), 0.00475)
    assert fr[-1].mass_percent == pytest.approx(8.0, abs=1e-12)
    assert sum(f.mass_percent for f in fr) == pytest.approx(100.0 - 45.0, abs=1e-12)


@pytest.mark.parametrize("name", ["AC-13", "AC-20", "SMA-13"])
@pytest.mark.parametrize("cut", [0.00236, 0.00475])
def test_sampled_sieve_analysis_within_one_point_of_the_target(name, cut):
    """The issue's criterion: at every sieve above the cut, within 1 percentage point."""
    g = load_gradation(name)
    s = sample_by_mass(g, cut, coarse_mass(g, cut), DENSITY, seed=7)
    measured = s.passing_percent()
    above = g.sieves >= cut * (1 - 1e-9)      # 2.36 mm / 1000 is not 0.00236 to the last bit
    assert np.all(np.isfinite(measured[above])) and np.all(np.isnan(measured[~above]))
    assert np.max(np.abs(measured[above] - g.passing[above])) < 1.0
    # and in fact each fraction's mass is met to round-off (the last particle is sized to it)
    np.testing.assert_allclose(s.fraction_masses(), s.target_masses, rtol=1e-9)
    assert s.coarse_mass == pytest.approx(coarse_mass(g, cut), rel=1e-12)


@pytest.mark.parametrize("law", SIZE_LAWS)
def test_every_particle_lies_in_its_fraction(law):
    g = load_gradation("AC-13")
    s = sample_by_mass(g, 0.003, coarse_mass(g, 0.003), DENSITY, law=law, seed=3)
    lower = np.array([f.lower for f in s.fractions])[s.fraction]
    upper = np.array([f.upper for f in s.fractions])[s.fraction]
    assert np.all(s.sizes > lower) and np.all(s.sizes <= upper)
    np.testing.assert_allclose(s.masses, DENSITY * sphere_volume(s.sizes), rtol=1e-15)
    assert np.max(np.abs(s.passing_percent()[g.sieves >= 0.003] - g.passing[g.sieves >= 0.003])) < 1e-9


def expected_count(lo, hi, mass, law):
    """Particles of a fraction by renewal theory: mass / E[particle mass] (spheres, kg)."""
    c = DENSITY * math.pi / 6.0
    if law == "uniform":
        mean_d3 = (hi ** 4 - lo ** 4) / (4.0 * (hi - lo))
    elif law == "log-uniform":
        mean_d3 = (hi ** 3 - lo ** 3) / (3.0 * math.log(hi / lo))
    else:   # curve: count density ∝ d⁻⁴, so E[d³] = ln(hi/lo) / ∫ d⁻⁴ = 3 ln(hi/lo) / (lo⁻³ − hi⁻³)
        mean_d3 = 3.0 * math.log(hi / lo) / (lo ** -3 - hi ** -3)
    return mass / (c * mean_d3)


@pytest.mark.parametrize("law", SIZE_LAWS)
def test_particle_counts_follow_the_size_law(law):
    """The count in each fraction is the fraction's mass over the law's mean particle mass
    (to 3 % where a fraction holds more than 200 particles; the spread of a renewal count is
    about √N·CV, under 1 % of N here)."""
    g = load_gradation("AC-13")
    s = sample_by_mass(g, 0.00236, coarse_mass(g, 0.00236), DENSITY, law=law, seed=11)
    counts = np.bincount(s.fraction, minlength=len(s.fractions))
    for f, mass, n in zip(s.fractions, s.target_masses, counts):
        want = expected_count(f.lower, f.upper, mass, law)
        if want > 200:
            assert n == pytest.approx(want, rel=0.03), (f, law)


def test_the_reference_particle_counts():
    """volumetrics.md: about 1.7 kg of coarse aggregate, roughly 9 000–10 000 particles above
    2.36 mm and about 1 700 above 4.75 mm. Those figures are what the fraction masses give
    with every sphere at the geometric mean size of its fraction (9 895 and 1 761 here);
    sampled counts depend on the size law within the fractions: uniform in size gives the
    fewest (about 7 500 and 1 400), mass uniform in log size the most (about 11 800 and 2 070)."""
    g = load_gradation("AC-13")
    masses = g.fraction_masses(coarse_mass(g, 0.00236), 0.00236)
    per = [m / (DENSITY * sphere_volume(math.sqrt(f.lower * f.upper)))
           for f, m in zip(g.fractions(0.00236), masses)]
    assert 9000 <= sum(per) <= 10000
    assert sum(per[:-1]) == pytest.approx(1700, rel=0.05)
    counts = {law: sample_by_mass(g, 0.00236, masses.sum(), DENSITY, law=law, seed=1) for law in SIZE_LAWS}
    assert len(counts["uniform"]) < sum(per) < len(counts["curve"])


def test_curve_law_spreads_the_mass_evenly_over_log_size():
    """Drawn by the "curve" law, half a fraction's mass lies below the geometric mean of its
    sieves, as on the log-interpolated curve (within 2 points: a fraction of ~9 700 particles)."""
    g = load_gradation("AC-13")
    s = sample_by_mass(g, 0.00236, coarse_mass(g, 0.00236), DENSITY, law="curve", seed=5)
    last = len(s.fractions) - 1
    f = s.fractions[last]
    sizes, masses = s.sizes[s.fraction == last], s.masses[s.fraction == last]
    below = masses[sizes <= math.sqrt(f.lower * f.upper)].sum() / masses.sum()
    assert below == pytest.approx(0.5, abs=0.02)


def test_clump_volume_law():
    """Clumps of one shape: volume · (d / d_template)³; masses met the same way."""
    law = scaled_volume(volume=2.0e-7, sieve_size=0.008)
    assert law(np.array([0.016]))[0] == pytest.approx(1.6e-6, rel=1e-12)
    g = load_gradation("SMA-13")
    s = sample_by_mass(g, 0.00475, 1.0, DENSITY, volume=law, seed=2)
    np.testing.assert_allclose(s.volumes, law(s.sizes), rtol=1e-15)
    np.testing.assert_allclose(s.fraction_masses(), s.target_masses, rtol=1e-9)


def test_same_seed_same_sample_other_seed_differs():
    g = load_gradation("AC-20")
    m = coarse_mass(g, 0.00475)
    a, b = (sample_by_mass(g, 0.00475, m, DENSITY, seed=42) for _ in range(2))
    assert a.sizes.tobytes() == b.sizes.tobytes() and a.masses.tobytes() == b.masses.tobytes()
    c = sample_by_mass(g, 0.00475, m, DENSITY, seed=43)
    assert len(c) != len(a) or not np.array_equal(c.sizes, a.sizes)
    assert a.seed == 42


def test_sieve_analysis_by_hand():
    """Three spheres and fines: sizes 10, 5 and 3 mm of 4, 2 and 1 kg, 3 kg of fines below 2.36 mm.
    Passing 13.2: 100; 9.5: (2+1+3)/10 = 60; 4.75: 40; 2.36: 30; below the cut: not sieved.
    A particle exactly the size of an opening passes it."""
    p = sieve_analysis([0.010, 0.005, 0.003], [4.0, 2.0, 1.0], [0.0132, 0.0095, 0.00475, 0.00236, 0.00118],
                       fines_mass=3.0, cut_size=0.00236)
    np.testing.assert_allclose(p[:4], [100.0, 60.0, 40.0, 30.0], rtol=1e-14)
    assert math.isnan(p[4])
    assert sieve_analysis([0.005], [1.0], [0.005, 0.0049])[0] == 100.0


def one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize("table, start, words", [
    ({"sieves_mm": [16, 13.2, 9.5], "passing_percent": [100, 90, 95]}, "gradation.passing_percent",
     "must not increase"),
    ({"sieves_mm": [16, 9.5, 13.2], "passing_percent": [100, 90, 80]}, "gradation.sieves_mm", "decrease strictly"),
    ({"sieves_mm": [16, 13.2], "passing_percent": [100, 101]}, "gradation.passing_percent", "≤ 100"),
    ({"sieves_mm": [16, 13.2], "passing_percent": [95, 90]}, "gradation.passing_percent", "largest sieve"),
    ({"sieves_mm": [16, 13.2, 9.5], "passing_percent": [100, 90]}, "gradation.passing_percent", "one value per"),
    ({"name": "AC-13", "cut_size": 0.00005}, "gradation.cut_size", "nearest feasible sieve: 7.5e-05"),
    ({"name": "AC-13", "cut_size": 0.016}, "gradation.cut_size", "nearest feasible sieve: 0.0132"),
    ({"sieves_mm": [26.5, 19, 16, 9.5], "passing_percent": [100, 100, 90, 50], "cut_size": 0.02},
     "gradation.cut_size", "below 0.019 m"),
    ({"sieves_mm": [16, 9.5], "passing_percent": [100, 100], "cut_size": 0.0095}, "gradation.cut_size",
     "nothing is retained"),
    ({"name": "AC-14"}, "gradation.name", "unknown gradation; shipped: AC-13"),
    ({"name": "AC-13", "sieves_mm": [16, 13.2]}, "gradation.sieves_mm", "not both"),
    ({}, "gradation.name is missing", "shipped gradation"),
    ({"name": "AC-13", "size_law": "normal"}, "gradation.size_law", '"uniform"'),
])
def test_bad_gradation_config_is_one_line_naming_the_key(table, start, words):
    with pytest.raises(ConfigError) as e:
        gradation_from_config(table)
    msg = one_line(e)
    assert msg.startswith(start) and words in msg, msg


def test_user_curve_with_limits_and_a_cut_between_sieves():
    g, cfg = gradation_from_config({"sieves_mm": [19.0, 9.5, 4.75, 2.36], "passing_percent": [100, 70, 40, 25],
                                    "min_passing_percent": [100, 60, 30, 20], "max_passing_percent": [100, 80, 50, 30],
                                    "cut_size": 0.003})
    assert cfg["cut_size"] == 0.003 and cfg["size_law"] == "uniform"
    assert g.coarse_share(0.003) == pytest.approx(1 - (25 + 15 * math.log(3 / 2.36) / math.log(4.75 / 2.36)) / 100)
    with pytest.raises(ConfigError, match="must lie within the limits"):
        Gradation.create("x", [19.0, 9.5], [100, 50], [100, 60], [100, 80])


def test_the_tables_are_package_data():
    """`pip install .` ships assets/gradations: the package finder of pyproject.toml lists it
    and its package-data patterns take every table (a wheel built from a clean copy held all
    eight, read back by load_gradation from the installed tree)."""
    import fnmatch
    import os
    import tomllib

    from setuptools import find_namespace_packages

    from protocols.gradation import ASSET_DIR
    root = os.path.dirname(os.path.dirname(ASSET_DIR))
    with open(os.path.join(root, "pyproject.toml"), "rb") as fh:
        st = tomllib.load(fh)["tool"]["setuptools"]
    found = find_namespace_packages(root, include=st["packages"]["find"]["include"])
    assert "assets.gradations" in found
    patterns = st["package-data"]["*"]
    files = [f for f in os.listdir(ASSET_DIR)]
    assert len(files) == 8 and all(any(fnmatch.fnmatch(f, p) for p in patterns) for f in files)


def test_a_sample_too_large_to_draw_is_refused_before_drawing():
    g = load_gradation("AC-13")
    with pytest.raises(ConfigError, match=r"^coarse_mass = 10000000.0: would make more than"):
        sample_by_mass(g, 0.00236, 1e7, DENSITY, seed=1)
