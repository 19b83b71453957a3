"""Chung & Ooi (2011) tests 4–8: oblique impacts against rigid-body theory.

Rigid-body theory (Coulomb friction, no tangential compliance) is exact where the contact
slides throughout the impact. Where it sticks, a Hertz–Mindlin contact stores and returns
tangential elastic energy, so the post-impact spin and tangential velocity differ from
the rigid values by up to about 35 % — as the paper's own DEM curves show (e.g. test 4's
tangential restitution 0.62 … 0.95 against the rigid 5/7). There the tests assert what
holds for any contact compliance: angular momentum about the contact point is conserved
in a sphere–plane impact, momentum in a two-sphere impact, and zero slip stays zero slip.
"""
import numpy as np
import pytest

from protocols.verification import chung_ooi as co
from protocols.verification.chung_ooi_cases import case


def _run(number, **config):
    """Run Chung & Ooi case ``number`` as a protocol; its result and outcome (pre, post,
    measured, theory, balls)."""
    proto = case(number, **config)
    res = proto.run()
    assert res.stopped_by == "all contacts ended"
    return res, proto.outcome()


@pytest.mark.parametrize("material", ["al_oxide", pytest.param("al_alloy", marks=pytest.mark.slow)])
def test_4_oblique_impact_constant_speed(material):
    spec = co.TESTS[4]
    res, o = _run(4, material=material)
    pre, post, theory, measured = o["pre"], o["post"], o["theory"], o["measured"]
    assert np.array_equal(theory["sliding"], co.theory_test4(material=material)["sliding"])
    assert theory["sliding"].sum() >= 6 and (~theory["sliding"]).sum() >= 6   # both regimes swept
    co.compare(measured, theory, keys=["e_t", "rebound_angle_deg", "omega_paper"], rtol=0.02, sliding_only=True)
    assert max(res.summary["max_relative_error"].values()) < 0.02
    np.testing.assert_allclose(post["v"][:, 2], -spec.e * pre["v"][:, 2], rtol=0.01)
    assert res.summary["contact_point_momentum_change"] < 0.02


@pytest.mark.parametrize("material", ["steel", pytest.param("polyethylene", marks=pytest.mark.slow)])
def test_5_oblique_impact_constant_normal_speed(material):
    v_t = np.geomspace(0.1, 70.0, 16)          # the range 0.1 … 70 m/s
    res, o = _run(5, material=material, sweep=v_t.tolist())
    theory, measured = o["theory"], o["measured"]
    sl = theory["sliding"]
    assert sl.sum() >= 4
    co.compare(measured, theory, keys=["spin_norm_paper"], rtol=0.02, sliding_only=True)
    # the recoil angle Ψ − 7 passes through zero at the transition: compare it within 2 % of
    # the incident angle Ψ it is measured against
    err = np.abs(measured["psi_recoil"] - theory["psi_recoil"])[sl]
    assert np.all(err <= 0.02 * theory["psi_in"][sl]), err / theory["psi_in"][sl]
    assert res.summary["contact_point_momentum_change"] < 0.02


@pytest.mark.parametrize("material", ["al_alloy", pytest.param("nylon", marks=pytest.mark.slow)])
def test_6_impact_with_initial_spin(material):
    res, o = _run(6, material=material)
    theory, measured = o["theory"], o["measured"]
    assert theory["sliding"].sum() >= 4
    co.compare(measured, theory, keys=["beta", "v_t_post", "omega_b_post"], rtol=0.02, sliding_only=True)
    assert res.summary["contact_point_momentum_change"] < 0.02


@pytest.mark.parametrize("material", ["al_alloy", pytest.param("copper", marks=pytest.mark.slow)])
def test_7_two_spheres_opposite_spins(material):
    """Opposite spin vectors: the contact points move together, so nothing slips and the
    spins and tangential velocities come out unchanged, over the whole range."""
    R = co.TESTS[7].radius
    res, o = _run(7, material=material)
    theory, measured = o["theory"], o["measured"]
    w = np.abs(theory["omega_pre"])
    np.testing.assert_allclose(measured["omega1_post"], theory["omega1_post"], rtol=0.02)
    assert np.max(np.abs(measured["v_t1_post"]) / (w * R)) < 0.02
    assert res.summary["max_tangential_speed_ratio"] < 0.02
    np.testing.assert_allclose(measured["v_n1_post"], theory["v_n1_post"], rtol=0.01)


@pytest.mark.parametrize("material", ["al_alloy", pytest.param("nylon", marks=pytest.mark.slow)])
def test_8_small_sphere_on_large_dense_sphere(material):
    res, o = _run(8, material=material)
    pre, post, b, theory, measured = o["pre"], o["post"], o["balls"], o["theory"], o["measured"]
    assert b["mass"][1] / b["mass"][0] == pytest.approx(125 * co.TESTS[8].density_ratio2, rel=1e-12)
    assert theory["sliding"].sum() >= 4
    co.compare(measured, theory, keys=["beta", "v_t_post", "omega_b_post"], rtol=0.02, sliding_only=True)
    # momentum of each pair is conserved (tangential and normal)
    m1, m2 = b["mass"][0], b["mass"][1]
    p0 = m1 * pre["v1"] + m2 * pre["v2"]
    p1 = m1 * post["v1"] + m2 * post["v2"]
    assert np.max(np.abs(p1 - p0)) < 1e-9 * m1 * 0.2


@pytest.mark.slow     # a sweep of impacts; tests 4-8 stay in the default run (one material each; the second is slow)
def test_shear_dashpot_moves_the_sticking_regime_towards_rigid_theory():
    """A stiffer shear dashpot (ζt) dissipates the tangential elastic rebound of a sticking
    contact, so test 4's small-angle results approach the rigid-body (perfectly sticking)
    values monotonically: error(ζt = 0.02) > error(1) > error(3)."""
    theta = [5.0, 10.0, 20.0, 30.0]
    theory = co.theory_test4(np.array(theta), material="al_oxide")
    assert not theory["sliding"].any()
    errors = []
    for zt in (0.02, 1.0, 3.0):
        _, o = _run(4, material="al_oxide", sweep=theta, shear_damping_ratio=zt)
        measured = o["measured"]
        errors.append(np.max(np.abs(measured["omega_paper"] / theory["omega_paper"] - 1)))
    assert errors[0] > errors[1] > errors[2]
    assert errors[0] > 0.2 and errors[2] < 0.07
