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


RINGS = {"confining_pressure": 1e5, "inertial_number": 1e-3, "max_inertial_number": 2e-3, "max_axial_strain": 0.01,
         "consolidation_tolerance": 0.02}


def _ring_columns(table, n):
    cols = table.columns
    return (np.array([table.column(f"ring{i}_radius") for i in range(n)]).T,
            np.array([table.column(f"ring{i}_sigma3") for i in range(n)]).T) if f"ring{n - 1}_radius" in cols else None


@pytest.mark.slow   # 30 s and 19 s; default run: two rings live in tests/test_viewer_triaxial.py
def test_rings_hold_sigma3_each_follow_the_platens_and_bulge(dense):
    """Four rings, rough platens: each ring's servo holds σ3 on its own lateral area within
    2 %; the stack spans the platens (ring i over [z_b + i h/4, z_b + (i + 1) h/4]), so the
    volumetric strain is 1 − Σ r_i² h / Σ r_i0² h0; no ball leaves the stack; the platens'
    friction restrains the ends, so the middle rings widen more than the end rings."""
    # the protocol's default inertial number: a servo's lag grows with the rate the middle
    # rings must widen at (2.9 % at I = 5e-4 on 120 spheres)
    test = TriaxialTest({**RINGS, "inertial_number": 2e-4, "max_axial_strain": 0.008, "boundary": "rings",
                         "rings": 4, "platen_friction": 0.5}, packing=dense)
    res = test.run()
    t = res.tables["test"]
    r, s3 = _ring_columns(t, 4)
    assert np.abs(s3 / 1e5 - 1.0).max() <= 0.02
    assert res.summary["confining_error_max"] <= 0.02
    # the stack spans the specimen, end to end
    zb, zt = float(test.bottom.position[2]), float(test.top.position[2])
    for i, ring in enumerate(test.rings):
        assert ring.position[2] == pytest.approx(zb + i * (zt - zb) / 4, abs=1e-9)
        assert ring.length == pytest.approx((zt - zb) / 4, abs=1e-9)
    h = t.column("height")
    ev = 1.0 - np.sum(r ** 2, axis=1) * h / (np.sum(r[0] ** 2) * h[0])
    np.testing.assert_allclose(t.column("volumetric_strain"), ev, atol=1e-9)
    # every ball inside its ring and between the platens
    pos = test.sim.snapshot(("balls",))["balls"]["position"]
    # (a ball across a junction may reach the wider ring's radius; the soft linear springs
    # let the wall overlaps reach 25 µm, an escape would be a radius or more)
    def ring(z):
        return np.clip(((z - zb) / ((zt - zb) / 4)).astype(int), 0, 3)
    reach = np.maximum(r[-1][ring(pos[:, 2] - dense.radius)], r[-1][ring(pos[:, 2] + dense.radius)])
    rho = np.hypot(pos[:, 0], pos[:, 1])
    assert np.all(rho + dense.radius <= reach + 0.05 * dense.radius.min())
    assert np.all((pos[:, 2] > zb) & (pos[:, 2] < zt))
    grow = r[-1] - r[0]
    assert grow[1:3].mean() > 1.5 * max(grow[[0, 3]].mean(), 0.0)
    # the summary's per-ring figures are the table's at the peak row
    k = int(np.argmax(t.column("deviator")))
    rings = res.summary["rings"]
    assert [g["ring"] for g in rings] == [0, 1, 2, 3]
    for i, g in enumerate(rings):
        assert g["radius_at_peak"] == pytest.approx(r[k, i], rel=1e-12)
        assert g["radial_strain_at_peak"] == pytest.approx(r[k, i] / test.ring_r0[i] - 1.0, rel=1e-9, abs=1e-15)
        assert g["sigma3_at_peak"] == pytest.approx(s3[k, i], rel=1e-12)
        assert g["sigma3_error_max"] == pytest.approx(np.abs(s3[:, i] / 1e5 - 1.0).max(), rel=1e-9)


@pytest.mark.slow   # 30 s and 19 s; default run: two rings live in tests/test_viewer_triaxial.py
def test_one_ring_equals_the_cylinder(dense):
    """A single ring that follows the platens is the rigid cylinder: the deviator curves
    agree within 2 % of the peak and σ3, εv within rounding of the chaotic packing
    (the two runs list their wall contacts at different steps, so they are not bitwise
    equal)."""
    out = {}
    for boundary in ("cylinder", "rings"):
        test = TriaxialTest({**RINGS, "max_axial_strain": 0.005, "boundary": boundary, "rings": 1}, packing=dense)
        test.run()
        out[boundary] = test.table()
    a, b = out["cylinder"], out["rings"]
    n = min(len(a.rows), len(b.rows))
    q_peak = a.column("deviator").max()
    assert len(a.rows) == len(b.rows)
    np.testing.assert_allclose(b.column("axial_strain")[:n], a.column("axial_strain")[:n], atol=2e-4)
    np.testing.assert_allclose(b.column("deviator")[:n], a.column("deviator")[:n], atol=0.02 * q_peak)
    np.testing.assert_allclose(b.column("sigma3")[:n], a.column("sigma3")[:n], rtol=0.01)
    np.testing.assert_allclose(b.column("volumetric_strain")[:n], a.column("volumetric_strain")[:n], atol=2e-4)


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
    ({"boundary": "membrane"}, "triaxial.boundary"),
    ({"rings": 0}, "triaxial.rings"),
])
def test_bad_test_keys_are_named(cfg, key):
    with pytest.raises(ConfigError) as err:
        TriaxialTest(cfg, packing=Packing(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, STONE))
    assert err.value.key == key


def test_a_series_needs_two_confinements():
    with pytest.raises(ConfigError) as err:
        TriaxialSeries({"confining_pressures": [1e5]}, packing=Packing(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, STONE))
    assert err.value.key == "triaxial.confining_pressures"


def test_the_top_platen_is_seated_on_the_highest_stone():
    """A specimen's mould height is the whole mix's; the test's top platen starts on its
    highest stone (top of the highest sphere, to the nanometre), or at the mould's height
    when a stone reaches it."""
    from protocols.triaxial import packing_from_specimen
    radius = np.array([0.003, 0.004, 0.0025])
    position = np.array([[0.0, 0.0, 0.003], [0.01, 0.0, 0.012], [-0.01, 0.0, 0.02]])
    spec = {"header": {"mould": {"shape": "cylinder", "diameter": 0.05, "height": 0.04}, "mastic": {"model": "none"}},
            "position": position, "radius": radius}
    assert packing_from_specimen(spec, STONE).height == pytest.approx(0.0225, abs=1e-9)
    spec["header"]["mould"]["height"] = 0.02
    assert packing_from_specimen(spec, STONE).height == pytest.approx(0.02, abs=1e-12)


def test_a_first_peak_does_not_end_the_test_before_the_minimum_strain():
    """The demo's loose skeleton peaked at εa = 0.26 % (61 kPa), fell 20 % by 0.76 % and then
    hardened: the post-peak stop waits for min_axial_strain (2 %), then for 0.5 % past the
    peak and the 20 % drop of the rise since the start."""
    from protocols.triaxial import passed_peak
    # (strain, q0, q, q_peak, strain at peak, drop, min strain)
    assert not passed_peak(0.0076, 1e3, 0.45e5, 0.61e5, 0.0026, 0.2, 0.02)
    assert passed_peak(0.0076, 1e3, 0.45e5, 0.61e5, 0.0026, 0.2, 0.0)
    assert passed_peak(0.021, 1e3, 0.45e5, 0.61e5, 0.0026, 0.2, 0.02)
    assert not passed_peak(0.021, 1e3, 0.5e5, 0.61e5, 0.0026, 0.2, 0.02)     # fell only 18 %
    assert not passed_peak(0.03, 1e3, 0.3e5, 0.61e5, 0.027, 0.2, 0.02)       # 0.3 % past the peak
