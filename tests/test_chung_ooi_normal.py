"""Chung & Ooi (2011) tests 1–3: normal impacts against Hertz theory and the input restitution,
run as protocols (protocols/verification/chung_ooi_cases.py)."""
import numpy as np
import pytest

from dem.errors import ConfigError
from protocols.base import ProtocolResult
from protocols.verification import chung_ooi as co
from protocols.verification.chung_ooi_cases import case


@pytest.mark.parametrize("material", ["glass", "limestone"])
def test_1_two_sphere_normal_impact(material):
    res = case(1, material=material).run()
    assert res.stopped_by == "all contacts ended"
    got, ref = res.summary["measured"], co.theory_test1(material)
    assert got["peak_force"] == pytest.approx(ref["peak_force"], rel=0.01)
    assert got["peak_overlap"] == pytest.approx(ref["peak_overlap"], rel=0.01)
    assert got["duration"] == pytest.approx(ref["duration"], rel=0.01)
    # elastic: the balls leave with the speed they came with
    assert res.summary["rebound_velocity"][0] == pytest.approx(-co.TESTS[1].v1, rel=1e-3)


@pytest.mark.parametrize("material", ["al_alloy_test2", "mg_alloy"])
def test_2_sphere_plane_normal_impact(material, tmp_path):
    res = case(2, material=material).run()
    got, ref = res.summary["measured"], co.theory_test2(material)
    assert got["peak_force"] == pytest.approx(ref["peak_force"], rel=0.01)
    assert got["peak_overlap"] == pytest.approx(ref["peak_overlap"], rel=0.01)
    assert got["duration"] == pytest.approx(ref["duration"], rel=0.01)
    assert max(res.summary["relative_error"].values()) < 0.01
    # the case's run directory: the resolved config and the comparison with Hertz theory
    back = ProtocolResult.read(res.write(str(tmp_path / "run")))
    assert back.config == {"material": material, "safety": 0.05, "max_steps": 400_000}
    assert back.summary["theory"]["peak_force"] == pytest.approx(ref["peak_force"], rel=1e-15)
    assert max(back.summary["relative_error"].values()) < 0.01


def test_a_bad_case_config_names_the_case_and_key():
    with pytest.raises(ConfigError) as e:
        case(4, material="granite")
    assert str(e.value) == 'chung_ooi_4.material = \'granite\': allowed: "al_oxide", "al_alloy"'
    with pytest.raises(ConfigError, match=r"^chung_ooi_3.restitution = \[0.5, 0.0\]: must be > 0 and ≤ 1$"):
        case(3, restitution=[0.5, 0.0])


@pytest.mark.parametrize("material", ["al_oxide", "cast_iron"])
def test_3_restitution(material):
    es = np.linspace(0.1, 1.0, 10)
    # one ball per restitution value, side by side on one plane; each pair law has its own e
    res = case(3, material=material, restitution=es.tolist()).run()
    np.testing.assert_allclose(res.summary["measured"], es, rtol=0.01)
    assert res.tables["restitution"].column("measured") == pytest.approx(res.summary["measured"], rel=1e-15)
