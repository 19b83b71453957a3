"""Mix volumetrics (protocols/volumetrics.py) against the worked example of the reference
(../shared/reference/volumetrics.md) and against closed-form identities.

Worked example: AC-13 design midpoint (37 % passing 2.36 mm, so Pc = 0.63), Gsb = Gse = 2.70,
Gb = 1.03, Pb = 4.8 %, VV = 4 %: Gmm = 2.505, Gmb = 2.405, VMA = 15.2 %, VFA = 74 %; coarse
particles 53.4 % of the volume, mastic 42.6 %, air 4 %; a Ø100 × 150 mm specimen holds about
1.7 kg of coarse aggregate. The reference rounds to the digits it prints, so each figure is
checked to half a unit of its last digit.
"""
import math

import pytest

from dem.errors import ConfigError
from protocols.gradation import load_gradation
from protocols.volumetrics import (Mix, air_voids, gmb, gmm, mix_from_config, mould_volume, specimen_volumetrics, vfa,
                                  vma)

AC13_PASSING_236 = 37.0


@pytest.fixture
def example():
    return Mix(binder_content_percent=4.8, aggregate_density=2700.0, binder_density=1030.0, air_voids_percent=4.0)


def test_worked_example(example):
    m = example
    assert m.gmm == pytest.approx(2.505, abs=5e-4)
    assert m.gmb == pytest.approx(2.405, abs=5e-4)
    assert m.vma_percent == pytest.approx(15.2, abs=0.05)
    assert m.vfa_percent == pytest.approx(74.0, abs=0.5)
    f = m.volume_fractions(AC13_PASSING_236)
    assert f.coarse == pytest.approx(0.534, abs=5e-4)
    assert f.mastic == pytest.approx(0.426, abs=5e-4)
    assert f.air == pytest.approx(0.04, abs=1e-12)
    volume, _ = mould_volume({"diameter": 0.100, "height": 0.150})
    assert volume == pytest.approx(math.pi * 0.05 ** 2 * 0.15, rel=1e-12)
    assert m.coarse_aggregate_mass(volume, AC13_PASSING_236) == pytest.approx(1.7, abs=0.05)


def test_worked_example_from_the_shipped_table(example):
    """The passing at the cut comes from the AC-13 table's midpoint: 37 % at 2.36 mm."""
    assert load_gradation("AC-13").passing_at(0.00236) == pytest.approx(AC13_PASSING_236, abs=1e-12)


def test_volume_fractions_close_and_invert(example):
    """coarse + mastic + air = 1, fine + binder = mastic, and VV and VMA recovered from Gmb."""
    for p in (0.0, 25.0, 37.0, 90.0):
        f = example.volume_fractions(p)
        assert f.coarse + f.mastic + f.air == pytest.approx(1.0, abs=1e-14)
        assert f.fine + f.binder == pytest.approx(f.mastic, abs=1e-14)
        assert f.coarse + f.fine == pytest.approx(f.aggregate, abs=1e-14)
    assert air_voids(example.gmb, example.gmm) == pytest.approx(4.0, abs=1e-12)
    # with no absorption the binder fills VMA − VV: its volume fraction is Gmb·Pb/(100·Gb)
    assert example.volume_fractions(37.0).binder == pytest.approx(example.gmb * 4.8 / (100 * 1.03), rel=1e-12)
    assert vfa(vma(gmb(gmm(4.8, 2.7, 1.03), 4.0), 4.8, 2.7), 4.0) == pytest.approx(example.vfa_percent, rel=1e-14)


def test_absorbed_binder_reduces_the_effective_binder():
    """With Gse > Gsb the binder absorbed is Pba = 100 Gb (Gse − Gsb)/(Gsb Gse) of the aggregate
    mass, and VMA − VV is the effective binder Gmb·Pbe/(100 Gb), Pbe = Pb − Pba·Ps/100."""
    m = Mix(binder_content_percent=5.0, aggregate_density=2650.0, effective_aggregate_density=2700.0,
            binder_density=1030.0, air_voids_percent=4.0)
    pba = 100 * 1.03 * (2.70 - 2.65) / (2.65 * 2.70)
    pbe = 5.0 - pba * 95.0 / 100.0
    assert m.absorbed_binder_percent == pytest.approx(pba, rel=1e-12)
    assert (m.vma_percent - 4.0) / 100.0 == pytest.approx(m.gmb * pbe / (100.0 * 1.03), rel=1e-9)


def one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_binder_content_all_absorbed_is_refused_with_the_nearest_feasible_value():
    with pytest.raises(ConfigError) as e:
        Mix(binder_content_percent=0.5, aggregate_density=2600.0, effective_aggregate_density=2700.0)
    msg = one_line(e)
    assert msg.startswith("mix.binder_content_percent = 0.5") and "nearest feasible" in msg
    # the value named is feasible, and just below it is not
    pb = float(msg.rsplit(" ", 1)[1])
    Mix(binder_content_percent=pb * 1.001, aggregate_density=2600.0, effective_aggregate_density=2700.0)


def test_coarse_fraction_above_packing_limit_names_the_air_voids_that_fit(example):
    with pytest.raises(ConfigError) as e:
        example.volume_fractions(20.0, max_coarse_fraction=0.64)     # coarse 0.678
    msg = one_line(e)
    assert msg.startswith("mix.air_voids_percent = 4.0") and "0.64" in msg
    vv = float(msg.rsplit(" ", 1)[1])
    fixed = Mix(binder_content_percent=4.8, air_voids_percent=vv)
    assert fixed.volume_fractions(20.0).coarse <= 0.64 < Mix(air_voids_percent=vv - 0.05).volume_fractions(20.0).coarse


@pytest.mark.parametrize("table, key", [
    ({"air_voids_percent": 100.0}, "mix.air_voids_percent"),
    ({"air_voids_percent": -1.0}, "mix.air_voids_percent"),
    ({"binder_content_percent": 100.0}, "mix.binder_content_percent"),
    ({"aggregate_density": 0.0}, "mix.aggregate_density"),
    ({"effective_aggregate_density": 2600.0}, "mix.effective_aggregate_density"),
    ({"binder_contnet_percent": 5.0}, "mix.binder_contnet_percent"),
])
def test_bad_mix_tables_name_the_key(table, key):
    with pytest.raises(ConfigError) as e:
        mix_from_config(table)
    assert one_line(e).startswith(key)


def test_prism_mould_and_wrong_keys():
    v, cfg = mould_volume({"shape": "prism", "length": 0.3, "width": 0.1, "height": 0.05})
    assert v == pytest.approx(1.5e-3, rel=1e-12) and "diameter" not in cfg
    with pytest.raises(ConfigError, match=r"^mould.width is missing"):
        mould_volume({"shape": "prism", "length": 0.3, "height": 0.05})
    with pytest.raises(ConfigError, match=r"^mould.length = 0.3"):
        mould_volume({"shape": "cylinder", "length": 0.3})


def test_specimen_volumetrics_from_the_particles(example):
    """A specimen whose particles fill the mix's coarse fraction has the mix's VV, VMA, VFA;
    compacted 2 % less high (same particles), its VV drops to 1 − 0.96/0.98 of the volume."""
    volume, _ = mould_volume({})
    coarse = example.volume_fractions(37.0).coarse * volume
    v = specimen_volumetrics(coarse, volume, example, 37.0)
    assert v["air_voids_percent"] == pytest.approx(4.0, abs=1e-10)
    assert v["vma_percent"] == pytest.approx(example.vma_percent, rel=1e-12)
    assert v["vfa_percent"] == pytest.approx(example.vfa_percent, rel=1e-12)
    assert v["gmb"] == pytest.approx(example.gmb, rel=1e-12)
    assert v["porosity"] == pytest.approx(1.0 - 0.534, abs=5e-4)
    lower = specimen_volumetrics(coarse, 0.98 * volume, example, 37.0)
    assert lower["air_voids_percent"] == pytest.approx(100.0 * (1.0 - 0.96 / 0.98), rel=1e-9)
    assert lower["coarse_volume_fraction"] == pytest.approx(v["coarse_volume_fraction"] / 0.98, rel=1e-12)
