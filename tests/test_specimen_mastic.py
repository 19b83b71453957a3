"""Mastic in virtual specimens (protocols/mastic.py, protocols/specimen.py [mastic]): film
thickness, film-enlarged compaction, links, and their way into the triaxial test.

Facts checked: the film thickness is the mastic volume (1 − coarse − VV/100 of the
specimen, volumetrics.md) over the stones' surface, to round-off, on equal spheres whose
surface is 4πr²N; the coat of the compaction makes the coated spheres fill the asked
fraction; links join exactly the pairs a brute-force all-pairs search finds within the link
gap; each link's Burgers elements and parallel-bond stiffness are the mastic bridge's
E·A/L (A = π(λ min R)², L = R1 + R2); a small linked specimen (AC-13 above 4.75 mm,
Ø50 × 30 mm, soft stones as in tests/test_specimen.py) keeps its volumetrics, records its
links in specimen.npz, and a triaxial scene loaded from the file installs the same links;
bad input is a one-line error naming the key. Slow: without links the envelope passes
through the origin (c below 2 % of the largest peak), and the links give the specimen an
unconfined strength that rises with theirs.
"""
import json
import math

import numpy as np
import pytest

from dem.errors import ConfigError
from protocols.mastic import MASTIC_KEYS, coat_thickness, film_thickness, link_pairs, link_rules

SMALL = """
seed = 1
[mould]
diameter = 0.050
height = 0.030
[gradation]
name = "AC-13"
cut_size = 0.00475
[particles]
youngs_modulus = 5.0e8
[mastic]
model = "parallel"
[compaction]
max_steps = 200000
"""


def _params(**over):
    return {**{k: v.default for k, v in MASTIC_KEYS.items()}, **over}


def test_film_thickness_is_the_mastic_volume_over_the_stones_surface():
    from protocols.specimen import mastic_plan, validate_config
    cfg, _, mix = validate_config({"mastic": {"model": "burgers"}})
    r = np.full(50, 0.004)                               # 50 equal stones, r = 4 mm
    coarse, volume = 0.40, 50 * 4.0 / 3.0 * math.pi * 0.004 ** 3 / 0.40
    m = mastic_plan(cfg, None, r, volume, coarse, mix)
    vm = (1.0 - coarse - mix.air_voids_percent / 100.0) * volume
    # by hand: V_m / (N 4π r²) = (1 − φ − VV)/φ · r/3 for equal spheres
    by_hand = (1.0 - coarse - 0.04) / coarse * 0.004 / 3.0
    assert m["mastic_volume"] == pytest.approx(vm, rel=1e-12)
    assert m["film_thickness"] == pytest.approx(by_hand, rel=1e-9)
    assert film_thickness(vm, r) == pytest.approx(by_hand, rel=1e-9)
    # the coat of the compaction: the coated stones fill coated_fraction exactly, and the
    # link gap is two such films
    t_c = coat_thickness(r, volume, cfg["mastic"]["coated_fraction"])
    assert 50 * 4.0 / 3.0 * math.pi * (0.004 + t_c) ** 3 / volume == pytest.approx(cfg["mastic"]["coated_fraction"],
                                                                                 rel=1e-12)
    assert m["compaction_film"] == pytest.approx(min(by_hand, t_c), rel=1e-12)
    assert m["link_gap"] == pytest.approx(2.0 * m["compaction_film"], rel=1e-12)
    # a given film thinner than the coat is the compaction film itself
    cfg2, _, _ = validate_config({"mastic": {"model": "burgers", "film_thickness": 1e-5}})
    assert mastic_plan(cfg2, None, r, volume, coarse, mix)["compaction_film"] == 1e-5
    assert coat_thickness(r, volume, 0.3) == 0.0        # bare stones fill more than that already


def test_links_are_exactly_the_pairs_within_the_gap():
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 0.03, (300, 3))
    r = rng.uniform(0.001, 0.003, 300)
    for gap in (0.0, 2e-4, 1e-3):
        got = {tuple(p) for p in link_pairs(x, r, gap).tolist()}
        d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2) - r[:, None] - r[None, :]
        i, j = np.nonzero(np.triu(d <= gap, k=1))
        assert got == set(zip(i.tolist(), j.tolist()))
        assert len(got) > 0
    assert link_pairs(x[:1], r[:1], 1.0).shape == (0, 2)


def test_each_link_is_a_mastic_bridge_of_its_size():
    r = np.array([0.002, 0.005, 0.003])
    pairs = [[0, 1], [1, 2]]
    p = _params()
    burgers = link_rules("burgers", p, pairs, r)
    parallel = link_rules("parallel", p, pairs, r)
    g = 1.0 / (2.0 * (1.0 + p["poisson_ratio"]))
    for rule, pb, (a, b) in zip(burgers, parallel, pairs):
        area = math.pi * (p["radius_multiplier"] * min(r[a], r[b])) ** 2
        length = r[a] + r[b]
        assert rule["pairs"] == [[a, b]] and pb["pairs"] == [[a, b]]
        assert rule["normal_maxwell_stiffness"] == pytest.approx(p["modulus"] * area / length, rel=1e-12)
        assert rule["normal_kelvin_viscosity"] == pytest.approx(p["kelvin_viscosity"] * area / length, rel=1e-12)
        assert rule["shear_maxwell_stiffness"] == pytest.approx(g * p["modulus"] * area / length, rel=1e-12)
        assert rule["normal_strength"] == pytest.approx(p["tensile_strength"] * area, rel=1e-12)
        assert pb["bond_normal_stiffness"] == pytest.approx(p["modulus"] / length, rel=1e-12)
        assert pb["tensile_strength"] == p["tensile_strength"] and pb["cohesion"] == p["shear_strength"]
    assert link_rules("none", p, pairs, r) == [] and link_rules("parallel", p, [], r) == []
    # every rule is a valid SceneBuilder.add_bonds call
    from dem.builder import SceneBuilder
    b = SceneBuilder()
    for rule in burgers + parallel:
        b.add_bonds(**rule)


@pytest.mark.parametrize("mastic, key", [
    ({"model": "mortar"}, "mastic.model"),
    ({"model": "burgers", "film_thickness": -1e-4}, "mastic.film_thickness"),
    ({"model": "burgers", "film_thickness": 0.0}, "mastic.film_thickness"),
    ({"model": "parallel", "link_gap_factor": 0.0}, "mastic.link_gap_factor"),
    ({"model": "parallel", "coated_fraction": 0.7}, "mastic.coated_fraction"),
    ({"model": "parallel", "tensile_strength": -1.0}, "mastic.tensile_strength"),
    ({"model": "parallel", "glue": 1.0}, "mastic.glue"),
])
def test_bad_mastic_input_is_one_line_naming_the_key(mastic, key):
    from protocols.specimen import Specimen
    with pytest.raises(ConfigError) as err:
        Specimen({"mould": {"diameter": 0.05, "height": 0.03}, "mastic": mastic})
    assert err.value.key == key and "\n" not in str(err.value)


def test_mastic_links_need_spheres_and_room_for_mastic():
    from protocols.specimen import Specimen, mastic_plan, validate_config
    cfg, _, mix = validate_config({"mastic": {"model": "parallel"}})
    with pytest.raises(ConfigError) as err:      # clump stones (a template table in the plan)
        mastic_plan(cfg, {"templates": []}, np.full(3, 0.004), 1e-5, 0.4, mix)
    assert err.value.key == "mastic.model" and "sphere" in str(err.value)
    with pytest.raises(ConfigError) as err:
        Specimen({"mould": {"diameter": 0.05, "height": 0.03}, "mix": {"air_voids_percent": 61.0},
                  "mastic": {"model": "parallel"}, "compaction": {"target_coarse_fraction": 0.40}})
    assert err.value.key == "mastic.model" and "no room" in str(err.value)


@pytest.fixture(scope="module")
def linked(tmp_path_factory):
    """The small linked specimen made once by `mastic specimen make`."""
    root = tmp_path_factory.mktemp("mastic")
    cfg = root / "small.toml"
    cfg.write_text(SMALL)
    from app.cli import main
    assert main(["specimen", "make", str(cfg), "--out", str(root / "run"), "--quiet"]) == 0
    with open(root / "run" / "result.json", encoding="utf-8") as fh:
        return root / "run", json.load(fh)["summary"]


def test_linked_specimen_records_its_links_and_volumetrics(linked, capsys):
    from protocols.specimen import load_specimen
    from app.cli import main
    run, s = linked
    m = s["mastic"]
    data = load_specimen(str(run / "specimen.npz"))
    x, r, links = data["position"], data["radius"], data["link_pairs"]
    # volumetrics as the mix design asks, from the true (uncoated) stones
    assert s["coarse_volume_fraction"] == pytest.approx(s["target_coarse_volume_fraction"], abs=0.005)
    assert s["air_voids_percent"] == pytest.approx(4.0, abs=0.5)
    # the links are the pairs within the gap of the true spheres (all-pairs search), the
    # gap two compaction films, the true spheres held apart (no overlap)
    d = np.linalg.norm(x[:, None] - x[None], axis=2) - r[:, None] - r[None]
    i, j = np.nonzero(np.triu(d <= m["link_gap"], k=1))
    assert {tuple(p) for p in links.tolist()} == set(zip(i.tolist(), j.tolist()))
    assert m["links"] == len(links) > len(r)
    assert m["link_gap"] == pytest.approx(2.0 * m["compaction_film"], rel=1e-12)
    assert np.min(d[np.triu_indices(len(r), 1)]) > 0.0
    h = data["header"]["mastic"]
    assert h["model"] == "parallel" and h["params"]["tensile_strength"] == MASTIC_KEYS["tensile_strength"].default
    assert main(["specimen", "report", str(run / "specimen.npz"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["mastic"]["links"] == len(links) and rep["mastic"]["film_thickness"] == pytest.approx(m["film_thickness"])


def test_linked_specimen_loads_into_a_triaxial_scene_with_its_links(linked):
    from protocols.specimen import load_specimen
    from protocols.triaxial import TriaxialTest, packing_from_specimen, stone_material
    run, _ = linked
    data = load_specimen(str(run / "specimen.npz"))
    pk = packing_from_specimen(data, stone_material({"youngs_modulus": 5e8}, 2700.0))
    assert len(pk.bond_rules()) == len(data["link_pairs"])
    sim = TriaxialTest({"confining_pressure": 1e5}, packing=pk).build()
    bonds = sim.model.bonds
    assert {tuple(sorted(p)) for p in zip(bonds.a.tolist(), bonds.b.tolist())} == \
        {tuple(p) for p in data["link_pairs"].tolist()}
    assert sim.bond_figures()["intact"] == len(data["link_pairs"])


def test_a_specimen_file_with_bad_links_is_refused(linked, tmp_path):
    from protocols.specimen import load_specimen
    run, _ = linked
    with np.load(run / "specimen.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["link_pairs"] = np.array([[0, len(arrays["radius"])]])
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ConfigError) as err:
        load_specimen(str(tmp_path / "bad.npz"))
    assert "link_pairs" in str(err.value) and "\n" not in str(err.value)


def _linked_packing(linked, scale):
    """The linked specimen as a Packing with its links' strengths × ``scale`` (0: the same
    skeleton without links)."""
    import dataclasses
    from protocols.specimen import load_specimen
    from protocols.triaxial import packing_from_specimen, stone_material
    run, _ = linked
    data = load_specimen(str(run / "specimen.npz"))
    pk = packing_from_specimen(data, stone_material({"youngs_modulus": 5e8}, 2700.0))
    # bridges as wide as the smaller stone (PFC's λ = 1), strengths 0.25 MPa × scale: at
    # ×4 the links still break within the strain limit (a bridge's stress is about Em εa)
    p = dict(data["header"]["mastic"]["params"], radius_multiplier=1.0, tensile_strength=2.5e5 * scale,
             shear_strength=2.5e5 * scale)
    return dataclasses.replace(pk, bonds=link_rules("parallel", p, data["link_pairs"], data["radius"]) if scale else None)


# a bonded skeleton softens when its first links break and hardens again on friction: a
# larger post-peak drop ends the test at its real peak
SHEAR = {"inertial_number": 8e-4, "max_axial_strain": 0.06, "post_peak_drop": 0.5}


@pytest.mark.slow   # a series of three tests and two unconfined tests on the Ø50 × 30 mm specimen, ~8 min loaded
def test_links_give_an_unconfined_strength_that_rises_with_their_strength(linked):
    from protocols.triaxial import TriaxialSeries, TriaxialTest
    dry = TriaxialSeries({"confining_pressures": [0.0, 1e5, 2e5], **SHEAR}, packing=_linked_packing(linked, 0))
    s = dry.run().summary
    q_dry = max(t["peak_deviator_stress"] for t in s["tests"])
    print(f"no links: c = {s['cohesion']:.4g} ± {s['cohesion_se']:.3g} Pa, φ = {s['friction_angle_deg']:.3g}°, "
          f"q = {[round(t['peak_deviator_stress']) for t in s['tests']]}", flush=True)
    # a skeleton without links has no tensile strength: its envelope passes through the origin
    assert abs(s["cohesion"]) < 0.02 * q_dry
    q_u = {0: s["tests"][0]["peak_deviator_stress"]}
    for k in (1, 4):
        res = TriaxialTest({"confining_pressure": 0.0, **SHEAR}, packing=_linked_packing(linked, k)).run()
        f = res.summary
        # the table's broken-link count never falls and ends at the summary's
        broken = res.tables["test"].column("broken_links")
        assert np.all(np.diff(broken) >= 0) and broken[-1] <= f["broken_links"]
        print(f"links x{k}: unconfined peak {f['peak_deviator_stress']:.4g} Pa, links broken {f['broken_links']} "
              f"({f['broken_links_tension']} tension, {f['broken_links_shear']} shear) of {f['links']}", flush=True)
        assert f["broken_links"] == f["broken_links_tension"] + f["broken_links_shear"] > 0
        q_u[k] = f["peak_deviator_stress"]
    # the unconfined strength q_u = 2c tan(45° + φ/2) measures the cohesion at a given φ; a
    # bonded packing's grows with its bond strength (Potyondy & Cundall 2004): the links
    # give strength the dry skeleton lacks, and four times their strength at least twice q_u
    assert q_u[1] > 1.5 * q_u[0]
    assert q_u[4] > 2.0 * q_u[1]
