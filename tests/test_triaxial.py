"""The virtual triaxial test on a small dense packing of frictional spheres.

Facts checked: the lateral servo holds σ3 within 2 % through the test; the stress the walls
report equals the Love–Weber average over the specimen (static equilibrium) within 1 % when
consolidated and 5 % at the peak; a cohesionless packing's Mohr–Coulomb intercept is
≈ 0 and its friction angle rises with the interparticle friction; the test is quasi-static
(inertial number at its target).
"""
import dataclasses
import math

import numpy as np
import pytest

from dem.errors import ConfigError
from dem.materials import Material
from protocols.base import ProtocolResult
from protocols.triaxial import Packing, TriaxialSeries, TriaxialTest

STONE = Material(name="stone", model="linear", density=2700.0, normal_stiffness=1e6, shear_stiffness=1e6,
                 friction=0.5, restitution=0.5)
FAST = {"inertial_number": 5e-4, "max_axial_strain": 0.03, "consolidation_tolerance": 0.02}


@pytest.fixture(scope="module")
def dense():
    """250 spheres (Ø4–6 mm) compressed frictionless to 0.1 MPa in a Ø36 mm mould: the
    densest packing of their sizes (porosity ≈ 0.36 before shearing with friction)."""
    loose = Packing.cloud(250, 0.002, 0.003, 0.018, 0.07, STONE, seed=1)
    return loose.compacted(1e5, friction=0.0, servo_max_speed=0.5, safety=0.5, consolidation_tolerance=0.02)


def test_compaction_gives_a_dense_packing(dense):
    solid = np.sum(4.0 / 3.0 * np.pi * dense.radius ** 3) / (np.pi * dense.mould_radius ** 2 * dense.height)
    # frictionless random packings of spheres jam near random close packing (0.64), less the
    # wall effect of a mould only six diameters wide
    assert 0.55 < solid < 0.66
    assert np.all(dense.position[:, 2] > 0) and np.all(dense.position[:, 2] < dense.height)


def test_one_triaxial_test(dense, tmp_path):
    test = TriaxialTest({"confining_pressure": 1e5, **FAST}, packing=dense)
    test.consolidate()
    s1, s3 = test.wall_stresses()
    lw1, lw3, _ = test.internal_stresses(test.sim)
    assert s1 == pytest.approx(1e5, rel=0.02) and s3 == pytest.approx(1e5, rel=0.02)
    assert lw1 == pytest.approx(s1, rel=0.01) and lw3 == pytest.approx(s3, rel=0.01)
    res = test.run()
    f = res.summary
    # the servo holds the confining pressure through shearing
    assert f["confining_error_max"] <= 0.02
    # wall stresses against the specimen's own average at the peak
    assert f["love_weber_deviator_at_peak"] == pytest.approx(f["peak_deviator_stress"], rel=0.05)
    assert f["quasi_static"] and f["inertial_number_max"] <= 1.1 * FAST["inertial_number"]
    # mobilised friction angle at the peak: dense packings of frictional spheres (μ = 0.5, no
    # rolling resistance) reach 20–30° in DEM triaxial tests (e.g. Thornton 2000,
    # Géotechnique 50(1)); wide bounds for a specimen six particles across
    ratio = f["sigma1_at_peak"] / f["sigma3_at_peak"]
    phi = math.degrees(math.asin((ratio - 1) / (ratio + 1)))
    assert 18.0 < phi < 32.0
    # the test ran to its stop rule: the strain limit or 20 % below the peak
    t = res.tables["test"]
    ea, q = t.column("axial_strain"), t.column("deviator")
    assert ea[-1] >= FAST["max_axial_strain"] - 1e-9 or q[-1] - q[0] < 0.8 * (q.max() - q[0])
    assert f["e50"] > 0 and 0.0 < f["poisson_ratio"] < 0.5
    # the run directory: the test's table read back exactly, and its two plots
    out = res.write(str(tmp_path / "run"))
    back = ProtocolResult.read(out)
    assert back.summary["peak_deviator_stress"] == f["peak_deviator_stress"]
    assert back.tables["test"].rows == t.rows
    for png in ("stress_strain.png", "volumetric.png"):
        assert (tmp_path / "run" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow   # six tests, about 6 min on two cores; test_one_triaxial_test covers one by default
def test_cohesionless_series_has_no_cohesion_and_friction_raises_phi(dense):
    out = {}
    for mu in (0.2, 0.6):
        pk = dataclasses.replace(dense, material=dataclasses.replace(STONE, friction=mu))
        series = TriaxialSeries({"confining_pressures": [0.5e5, 1e5, 2e5], **FAST}, packing=pk)
        res = series.run()
        q_max = max(t["peak_deviator_stress"] for t in res.summary["tests"])
        assert abs(res.summary["cohesion"]) < 0.02 * q_max
        assert res.summary["r2"] > 0.95
        out[mu] = res.summary["friction_angle_deg"]
    assert out[0.6] > out[0.2] + 3.0


@pytest.mark.parametrize("cfg, key", [
    ({"confining_pressure": -1.0}, "triaxial.confining_pressure"),
    ({"post_peak_drop": 0.0}, "triaxial.post_peak_drop"),
    ({"servo_gain": 2.5}, "triaxial.servo_gain"),
    ({"strain": 0.1}, "triaxial.strain"),
])
def test_bad_test_keys_are_named(cfg, key):
    with pytest.raises(ConfigError) as err:
        TriaxialTest(cfg, packing=Packing(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, STONE))
    assert err.value.key == key


def test_a_series_needs_two_confinements():
    with pytest.raises(ConfigError) as err:
        TriaxialSeries({"confining_pressures": [1e5]}, packing=Packing(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, STONE))
    assert err.value.key == "triaxial.confining_pressures"
