"""The uniaxial penetration test.

Facts checked: the indenter mesh is a closed cylinder whose flat face has the nominal area
πD²/4 (exactly, to round-off); Rτ = fτ·P/A with P the largest load of the recorded curve
(round-off); the broken bonds' books add up (tension + shear = broken, the bins and the zones
hold every bond); bad input is a one-line error naming its key. The slow verification: the
initial stiffness of an elastic (unbreakable-bond) specimen against the rigid flat punch
solution K = 2aE/(1 − ν²) (Boussinesq; Sneddon 1965) with E and ν measured on the same packing
in a small-strain unconfined compression, and the leading-order stiffening of a rigid base at
depth h (``protocols.penetration.layer_factor``).
"""
import dataclasses
import json
import math

import numpy as np
import pytest

from dem.errors import ConfigError
from dem.materials import Material
from protocols.base import ProtocolResult
from protocols.penetration import (PenetrationDocument, PenetrationSeries, PenetrationTest, elastic_constants,
                                   flat_punch_stiffness, indenter_mesh, layer_factor, penetration_strength)
from protocols.triaxial import Packing

R_BALL = 0.002                                    # m
STONE = Material(name="stone", model="linear", density=2700.0, normal_stiffness=1e6, shear_stiffness=5e5,
                 friction=0.5, restitution=0.5)
A_BOND = math.pi * R_BALL ** 2
WEAK = {"kind": "parallel", "gap": 1e-6, "bond_normal_stiffness": 1e6 / A_BOND,
        "bond_shear_stiffness": 0.5e6 / A_BOND, "tensile_strength": 1.0e5, "cohesion": 1.0e5}


def fcc_cylinder(radius: float, height: float, r: float = R_BALL) -> Packing:
    """Balls of radius r on a face-centred cubic lattice (touching neighbours 2r apart) inside a
    cylinder of ``radius`` and ``height`` (m), base at z = 0: a flat top face."""
    s = math.sqrt(2.0) * r                        # half the cube edge
    n = int(radius / s) + 1
    pts = [(i * s, j * s, r + k * s) for i in range(-n, n + 1) for j in range(-n, n + 1)
           for k in range(int((height - 2 * r) / s) + 1) if (i + j + k) % 2 == 0]
    p = np.array(pts)
    p = p[np.hypot(p[:, 0], p[:, 1]) + r <= radius]
    return Packing(p, np.full(len(p), r), radius, float(p[:, 2].max() + r), STONE)


@pytest.fixture(scope="module")
def lattice():
    return dataclasses.replace(fcc_cylinder(0.014, 0.016), bonds=dict(WEAK))


@pytest.fixture(scope="module")
def weak_run(lattice):
    test = PenetrationTest({"indenter_diameter": 0.01, "penetration_speed": 0.05, "max_penetration": 4e-4,
                            "record_penetration": 5e-6, "post_peak_travel": 5e-5}, packing=lattice)
    return test, test.run()


def test_indenter_mesh_is_closed_with_the_nominal_face_area():
    import trimesh
    d, length = 0.0285, 0.02
    tris = indenter_mesh(d, length, sections=24)
    m = trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=np.arange(len(tris) * 3).reshape(-1, 3))
    m.merge_vertices()
    assert m.is_watertight
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    face = np.all(np.abs(tris[:, :, 2]) < 1e-12, axis=1)
    assert 0.5 * np.linalg.norm(n[face], axis=1).sum() == pytest.approx(math.pi * d * d / 4, rel=1e-12)
    assert tris[:, :, 2].min() == 0.0 and tris[:, :, 2].max() == pytest.approx(length, rel=1e-12)


@pytest.mark.slow   # a bonded specimen penetrated, 40 s; default run: the indenter, the keys and documents
def test_strength_is_f_p_over_a_of_the_recorded_curve(weak_run, tmp_path):
    test, res = weak_run
    f, t = res.summary, res.tables["test"]
    load = t.column("load")
    # the curve rose to a peak and the test stopped after it (a set drop) or at the set penetration
    assert f["peak_load"] == load.max() and f["peak_load"] > 0
    pen = t.column("penetration")
    assert load[-1] < 0.7 * f["peak_load"] and pen[-1] >= f["penetration_at_peak"] + 5e-5 - 1e-12
    area = math.pi * 0.01 ** 2 / 4
    assert f["penetration_strength"] == pytest.approx(0.339 * load.max() / area, rel=1e-14)
    assert f["penetration_strength"] == penetration_strength(load.max(), 0.01, 0.339)
    assert f["quasi_static"] and f["rate_scaling"] == pytest.approx(0.05 / (1e-3 / 60), rel=1e-12)
    # the run directory: result.json's keys, the curve read back exactly, the plot
    out = res.write(str(tmp_path / "run"))
    back = ProtocolResult.read(out)
    assert back.tables["test"].rows == t.rows
    summary = json.loads((tmp_path / "run" / "result.json").read_text())["summary"]
    for k in ("peak_load", "penetration_strength", "indenter_diameter"):
        assert summary[k] == f[k]
    assert (tmp_path / "run" / "load_penetration.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow   # a bonded specimen penetrated, 40 s; default run: the indenter, the keys and documents
def test_broken_bonds_books_add_up(weak_run):
    test, res = weak_run
    f = res.summary
    assert f["bonds_broken"] > 0
    assert f["broken_tension"] + f["broken_shear"] == f["bonds_broken"]
    assert f["shear_share"] + f["tension_share"] == pytest.approx(1.0, abs=1e-12)
    fail = res.tables["failure"]
    assert fail.column("bonds").sum() == f["bonds"]
    assert fail.column("broken_tension").sum() == f["broken_tension"]
    assert fail.column("broken_shear").sum() == f["broken_shear"]
    zones = f["zones"]
    assert sum(z["bonds"] for z in zones.values()) == f["bonds"]
    assert sum(z["broken_share"] for z in zones.values()) == pytest.approx(1.0, abs=1e-12)
    # the last row of the curve counts the bonds that broke, as the snapshot does
    assert res.tables["test"].column("bonds_broken")[-1] == f["bonds_broken"] - f["bonds_broken_settling"]


@pytest.mark.parametrize("cfg, key", [
    ({"indenter_diameter": 0.03}, "penetration.indenter_diameter"),          # wider than the Ø28 mm specimen
    ({"indenter_diameter": -0.01}, "penetration.indenter_diameter"),
    ({"coefficient": 0.0}, "penetration.coefficient"),
    ({"post_peak_drop": 1.5}, "penetration.post_peak_drop"),
    ({"speed": 1.0}, "penetration.speed"),
])
def test_bad_test_keys_are_named(lattice, cfg, key):
    with pytest.raises(ConfigError) as err:
        PenetrationTest(cfg, packing=lattice)
    assert err.value.key == key
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("cfg, key", [
    ({"indenter_diameters": [0.01, 0.01]}, "penetration.indenter_diameters"),
    ({"indenter_diameters": [0.01, 0.05]}, "penetration.indenter_diameters"),
])
def test_bad_series_keys_are_named(lattice, cfg, key):
    with pytest.raises(ConfigError) as err:
        PenetrationSeries(cfg, packing=lattice)
    assert err.value.key == key


SPEC = {"seed": 1, "mould": {"diameter": 0.06, "height": 0.04}, "gradation": {"name": "AC-13", "cut_size": 0.00475}}


@pytest.mark.parametrize("doc, key", [
    ({"specimen": SPEC, "penetration": {"indenter_diameter": 0.07}, "bonds": WEAK}, "penetration.indenter_diameter"),
    ({"specimen": SPEC, "penetration": {"indenter_diameters": [0.02, 0.06]}, "bonds": WEAK},
     "penetration.indenter_diameters"),
    ({"specimen": SPEC, "bonds": {**WEAK, "kind": "glue"}}, "bonds.kind"),
    ({"specimen": SPEC, "bonds": {"kind": "parallel", "bond_normal_stiffness": 1e10}}, "bonds.gap"),
    ({"specimen": SPEC, "bonds": {**WEAK, "strength": 1.0}}, "bonds.strength"),
    ({"specimen": SPEC, "triaxial": {}}, "triaxial"),
    ({"penetration": {}}, "specimen"),
])
def test_bad_documents_are_named(doc, key):
    with pytest.raises(ConfigError) as err:
        PenetrationDocument(doc)
    assert err.value.key == key
    assert "\n" not in str(err.value)


def test_an_unbonded_specimen_is_refused_and_a_bonded_one_kept():
    doc = PenetrationDocument({"specimen": SPEC})
    data = {"header": {"mould": {"shape": "cylinder", "diameter": 0.06, "height": 0.04}},
            "position": np.zeros((2, 3)), "radius": np.ones(2)}
    with pytest.raises(ConfigError) as err:
        doc.packing(data, STONE)
    assert err.value.key == "bonds"
    bonded = PenetrationDocument({"specimen": SPEC, "bonds": WEAK}).packing(data, STONE)
    assert bonded.bonds["kind"] == "parallel" and bonded.bonds["gap"] == WEAK["gap"]


def test_one_indenter_is_a_series_of_one(lattice):
    doc = PenetrationDocument({"specimen": SPEC, "bonds": WEAK, "penetration": {"indenter_diameter": 0.02}})
    assert PenetrationSeries(doc.series_config, packing=lattice).diameters == [0.02]


def test_the_embedded_default_is_valid_and_registered():
    import tomllib
    from app.protocol_run import PROTOCOLS, load_document
    assert "penetration" in PROTOCOLS
    doc, _ = load_document("penetration", None)
    c = doc.config["penetration"]
    assert len(c["indenter_diameters"]) >= 2 and doc.bonds is not None
    from protocols.penetration import DEFAULT_CONFIG
    assert tomllib.loads(DEFAULT_CONFIG)["penetration"]["indenter_diameter"] in c["indenter_diameters"]


@pytest.mark.slow   # 495 spheres: about 4 min on two loaded cores
def test_elastic_punch_stiffness_is_bounded_by_the_flat_punch():
    """Unbreakable bonds: the initial stiffness of the load–penetration curve against the
    rigid flat punch on an elastic layer, K = 2aE/(1 − ν²) · layer_factor, E and ν measured on
    the same packing in unconfined compression (protocols.verification.flat_punch), with the
    punch's n contact springs kn in series (the DEM's interface). A rigid punch in full contact
    over πa² is the stiffest way to load that area, so the measurement lies below this estimate;
    it lies within 45 % of it (−38 % measured, README "The uniaxial penetration test": the
    punch touches only the highest spheres, 7 here, as point loads). The plain continuum
    answer is not met within 10 % at any affordable size (README's refinement table)."""
    from protocols.verification.flat_punch import punch_check
    r = punch_check(500)
    assert r["inertial_number_max"] < 1e-3
    # a bonded random packing of spheres with ks/kn = 1/2: 0 < ν < 0.25 (isotropic packings:
    # ν = (1 − ks/kn)/(4 + ks/kn) = 0.11 in the uniform-strain estimate, a little above it relaxed)
    assert 0.0 < r["poisson_ratio"] < 0.25
    assert r["stiffness"] < r["stiffness_with_contact_springs"] < r["stiffness_layer"]
    assert r["error_with_contact_springs"] > -0.45
