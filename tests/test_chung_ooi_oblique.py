"""Chung & Ooi (2011) tests 4–8: oblique impacts against rigid-body theory.

Rigid-body theory (Coulomb friction, no tangential compliance) is exact where the contact
slides throughout the impact. Where it sticks, a Hertz–Mindlin contact stores and returns
tangential elastic energy, so the post-impact spin and tangential velocity differ from
the rigid values by up to about 35 % — as the paper's own DEM curves show (e.g. test 4's
tangential restitution 0.62 … 0.95 against the rigid 5/7). There the tests assert what
holds for any contact compliance: angular momentum about the contact point is conserved
in a sphere–plane impact, momentum in a two-sphere impact, and zero slip stays zero slip.
"""
import math

import numpy as np
import pytest

from helpers import hertz, impacts_on_plane, pair_impacts, run_until_separated
from protocols.verification import chung_ooi as co

INF = math.inf


def _plane_sweep(material, pre, R, mu, e):
    m = co.MATERIALS[material]
    return _plane_sweep_material(hertz("ball", m.E, m.nu, m.rho, mu=mu, e=e), pre, R)


def _plane_sweep_material(ball, pre, R):
    """Each pre-impact state on its own ball against a rigid plane; post-impact states."""
    wall = hertz("rigid", INF, ball.poisson_ratio, ball.density, mu=ball.friction, e=ball.restitution)
    wall.shear_damping_ratio = ball.shear_damping_ratio
    sim = impacts_on_plane(ball, R, pre["v"], pre["omega"], wall=wall, gap=1e-9 * R)
    run_until_separated(sim, every=2)
    b = sim.engine.ball_arrays()
    return {"v": b["velocity"], "omega": b["angular_velocity"]}


def _pair_post(sim):
    """Run the pairs to separation; ball arrays and the post-impact state of each pair."""
    run_until_separated(sim, every=2)
    b = sim.engine.ball_arrays()
    return b, {"v1": b["velocity"][0::2], "omega1": b["angular_velocity"][0::2],
               "v2": b["velocity"][1::2], "omega2": b["angular_velocity"][1::2]}


def _contact_point_momentum(pre, post, R):
    """Change of I ω_y + m R v_x per unit m R (solid sphere): (2/5) R Δω_y + Δv_x (m/s)."""
    d = 0.4 * R * (post["omega"][:, 1] - pre["omega"][:, 1]) + (post["v"][:, 0] - pre["v"][:, 0])
    scale = np.linalg.norm(pre["v"], axis=1) + R * np.linalg.norm(pre["omega"], axis=1)
    return d / scale


@pytest.mark.parametrize("material", ["al_oxide", "al_alloy"])
def test_4_oblique_impact_constant_speed(material):
    spec = co.TESTS[4]
    pre = co.pre_state_test4()
    post = _plane_sweep(material, pre, spec.radius, spec.mu, spec.e)
    theory = co.theory_test4(material=material)
    measured = co.measure_test4(pre, post)
    assert theory["sliding"].sum() >= 6 and (~theory["sliding"]).sum() >= 6   # both regimes swept
    co.compare(measured, theory, keys=["e_t", "rebound_angle_deg", "omega_paper"], rtol=0.02, sliding_only=True)
    np.testing.assert_allclose(post["v"][:, 2], -spec.e * pre["v"][:, 2], rtol=0.01)
    assert np.max(np.abs(_contact_point_momentum(pre, post, spec.radius))) < 0.02


@pytest.mark.parametrize("material", ["steel", "polyethylene"])
def test_5_oblique_impact_constant_normal_speed(material):
    spec = co.TESTS[5]
    v_t = np.geomspace(0.1, 70.0, 16)          # the range 0.1 … 70 m/s
    pre = co.pre_state_test5(v_t)
    post = _plane_sweep(material, pre, spec.radius, spec.mu, spec.e)
    theory = co.theory_test5(v_t, material=material)
    measured = co.measure_test5(pre, post)
    sl = theory["sliding"]
    assert sl.sum() >= 4
    co.compare(measured, theory, keys=["spin_norm_paper"], rtol=0.02, sliding_only=True)
    # the recoil angle Ψ − 7 passes through zero at the transition: compare it within 2 % of
    # the incident angle Ψ it is measured against
    err = np.abs(measured["psi_recoil"] - theory["psi_recoil"])[sl]
    assert np.all(err <= 0.02 * theory["psi_in"][sl]), err / theory["psi_in"][sl]
    assert np.max(np.abs(_contact_point_momentum(pre, post, spec.radius))) < 0.02


@pytest.mark.parametrize("material", ["al_alloy", "nylon"])
def test_6_impact_with_initial_spin(material):
    spec = co.TESTS[6]
    pre = co.pre_state_test6()
    post = _plane_sweep(material, pre, spec.radius, spec.mu, spec.e)
    theory = co.theory_test6(material=material)
    measured = co.measure_test6(pre, post)
    assert theory["sliding"].sum() >= 4
    co.compare(measured, theory, keys=["beta", "v_t_post", "omega_b_post"], rtol=0.02, sliding_only=True)
    assert np.max(np.abs(_contact_point_momentum(pre, post, spec.radius))) < 0.02


@pytest.mark.parametrize("material", ["al_alloy", "copper"])
def test_7_two_spheres_opposite_spins(material):
    """Opposite spin vectors: the contact points move together, so nothing slips and the
    spins and tangential velocities come out unchanged, over the whole range."""
    spec = co.TESTS[7]
    R = spec.radius
    m = co.MATERIALS[material]
    mat = hertz("m", m.E, m.nu, m.rho, mu=spec.mu, e=spec.e)
    pre = co.pre_state_test7()
    sim = pair_impacts(mat, mat, R, R, pre)
    b, post = _pair_post(sim)
    measured = co.measure_test7(pre, post)
    theory = co.theory_test7(material=material)
    w = np.abs(theory["omega_pre"])
    np.testing.assert_allclose(measured["omega1_post"], theory["omega1_post"], rtol=0.02)
    assert np.max(np.abs(measured["v_t1_post"]) / (w * R)) < 0.02
    np.testing.assert_allclose(measured["v_n1_post"], theory["v_n1_post"], rtol=0.01)


@pytest.mark.parametrize("material", ["al_alloy", "nylon"])
def test_8_small_sphere_on_large_dense_sphere(material):
    spec = co.TESTS[8]
    R1, R2 = spec.radius, spec.radius2
    m = co.MATERIALS[material]
    small = hertz("small", m.E, m.nu, m.rho, mu=spec.mu, e=spec.e)
    large = hertz("large", m.E, m.nu, m.rho * spec.density_ratio2, mu=spec.mu, e=spec.e)
    pre = co.pre_state_test8()
    sim = pair_impacts(small, large, R1, R2, pre)
    b, post = _pair_post(sim)
    measured = co.measure_test8(pre, post)
    theory = co.theory_test8(material=material)
    assert theory["sliding"].sum() >= 4
    co.compare(measured, theory, keys=["beta", "v_t_post", "omega_b_post"], rtol=0.02, sliding_only=True)
    # momentum of each pair is conserved (tangential and normal)
    m1, m2 = b["mass"][0], b["mass"][1]
    p0 = m1 * pre["v1"] + m2 * pre["v2"]
    p1 = m1 * post["v1"] + m2 * post["v2"]
    assert np.max(np.abs(p1 - p0)) < 1e-9 * m1 * 0.2


@pytest.mark.slow     # a sweep of impacts; tests 4-8 stay in the default run
def test_shear_dashpot_moves_the_sticking_regime_towards_rigid_theory():
    """A stiffer shear dashpot (ζt) dissipates the tangential elastic rebound of a sticking
    contact, so test 4's small-angle results approach the rigid-body (perfectly sticking)
    values monotonically: error(ζt = 0.02) > error(1) > error(3)."""
    spec = co.TESTS[4]
    m = co.MATERIALS["al_oxide"]
    theta = np.array([5.0, 10.0, 20.0, 30.0])
    pre = co.pre_state_test4(theta)
    theory = co.theory_test4(theta, material="al_oxide")
    assert not theory["sliding"].any()
    errors = []
    for zt in (0.02, 1.0, 3.0):
        ball = hertz("ball", m.E, m.nu, m.rho, mu=spec.mu, e=spec.e)
        ball.shear_damping_ratio = zt
        post = _plane_sweep_material(ball, pre, spec.radius)
        measured = co.measure_test4(pre, post)
        errors.append(np.max(np.abs(measured["omega_paper"] / theory["omega_paper"] - 1)))
    assert errors[0] > errors[1] > errors[2]
    assert errors[0] > 0.2 and errors[2] < 0.07
