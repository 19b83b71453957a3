"""Self-tests of the Chung & Ooi (2011) reference module (theory only, no engine).

The theory is checked against laws and limits that an error would break: numerical
integration of the Hertz equation, conservation of momentum and angular momentum, energy
never increasing, continuity at the sliding/sticking transition, closed forms written
out independently here, frame invariance, and a few points of the paper's curves in the
regimes where the rigid-body theory is exact (as digitised in Kratos DEMApplication's
tests/DEM3D_chung_ooi_tests/.../paper_data).
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from protocols.verification import chung_ooi as co

RNG_SEED = 20110643


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _random_two_sphere_case(rng, size):
    n = rng.normal(size=(size, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R1, R2 = rng.uniform(0.01, 1.0, size), rng.uniform(0.01, 5.0, size)
    m1, m2 = rng.uniform(0.1, 10.0, size), rng.uniform(0.1, 1000.0, size)
    v1, v2 = rng.normal(size=(size, 3)), rng.normal(size=(size, 3))
    w1, w2 = rng.normal(scale=5.0, size=(size, 3)), rng.normal(scale=5.0, size=(size, 3))
    # make every pair approach: add a normal velocity so that (v1 - v2).n < 0
    gap = np.sum((v1 - v2) * n, axis=1)
    v1 -= (np.abs(gap) + rng.uniform(0.05, 2.0, size))[:, None] * n
    mu, e = rng.uniform(0.0, 1.0, size), rng.uniform(0.0, 1.0, size)
    return dict(n=n, v1=v1, w1=w1, v2=v2, w2=w2, R1=R1, R2=R2, m1=m1, m2=m2, mu=mu, e=e)


# ---------------------------------------------------------------------------------------
# Hertz
# ---------------------------------------------------------------------------------------


def _integrate_hertz(E_star, R_star, m_star, v):
    """Independent integration of m* d'' = -4/3 E* sqrt(R*) d^1.5 from d = 0, d' = v."""
    k = 4.0 / 3.0 * E_star * math.sqrt(R_star)

    def rhs(_t, y):
        return [y[1], -k * max(y[0], 0.0) ** 1.5 / m_star]

    def back_to_zero(_t, y):
        return y[0]

    back_to_zero.terminal, back_to_zero.direction = True, -1

    def turning(_t, y):
        return y[1]

    t_guess = 10.0 * (m_star ** 2 / (R_star * E_star ** 2 * v)) ** 0.2
    sol = solve_ivp(rhs, (0.0, t_guess), [0.0, v], method="RK45", rtol=1e-10, atol=1e-20,
                    events=[back_to_zero, turning])
    t_end = sol.t_events[0][0]
    d_max = sol.y_events[1][0][0]
    return t_end, d_max, k * d_max ** 1.5


HERTZ_CASES = {
    "test1_glass": ("glass", "glass", 0.010, 0.010, 20.0),
    "test1_limestone": ("limestone", "limestone", 0.010, 0.010, 20.0),
    "test2_al_alloy_rigid_plane": ("al_alloy_test2", None, 0.10, math.inf, 0.2),
    "test3_cast_iron_rigid_plane": ("cast_iron", None, 0.0025, math.inf, 3.9),
    "test5_polyethylene_elastic_plane": ("polyethylene", "polyethylene", 1e-5, math.inf, 5.0),
    "unequal_spheres": ("steel", "nylon", 0.02, 0.07, 1.3),
}


@pytest.mark.parametrize("case", list(HERTZ_CASES), ids=list(HERTZ_CASES))
def test_hertz_matches_numerical_integration(case):
    a, b, R1, R2, v = HERTZ_CASES[case]
    m_a = co.MATERIALS[a]
    m_b = co.wall_material(m_a) if b is None else co.MATERIALS[b]
    mass1 = float(co.sphere_mass(R1, m_a.density))
    mass2 = math.inf if math.isinf(R2) else float(co.sphere_mass(R2, m_b.density))
    h = co.hertz_normal(m_a.youngs_modulus, m_a.poisson_ratio, m_b.youngs_modulus, m_b.poisson_ratio,
                        R1, R2, mass1, mass2, v)
    t_end, d_max, f_max = _integrate_hertz(float(h["E_star"]), float(h["R_star"]), float(h["m_star"]), v)
    assert h["duration"] == pytest.approx(t_end, rel=1e-3)  # the brief's 0.1 %
    assert h["duration"] == pytest.approx(t_end, rel=1e-6)  # and in fact exact
    assert h["peak_overlap"] == pytest.approx(d_max, rel=1e-6)
    assert h["peak_force"] == pytest.approx(f_max, rel=1e-6)
    # the rounded 2.87 form is within 0.1 % (and is the high side)
    assert 0.0 < h["duration_rounded"] / h["duration"] - 1.0 < 1e-3


def test_hertz_duration_coefficient_is_the_integral():
    val, _ = quad(lambda x: 1.0 / math.sqrt(1.0 - x ** 2.5), 0.0, 1.0, limit=200)
    assert co.HERTZ_DURATION_COEFF == pytest.approx(2.0 * val, rel=1e-8)
    assert co.HERTZ_DURATION_COEFF == pytest.approx(2.9432751843, rel=1e-9)
    assert co.HERTZ_DURATION_COEFF_MRE == pytest.approx(2.87, rel=1e-3)


def test_hertz_effective_quantities_and_limits():
    g = co.MATERIALS["glass"]
    m = float(co.sphere_mass(0.01, g.density))
    two = co.hertz_normal(g.youngs_modulus, g.poisson_ratio, g.youngs_modulus, g.poisson_ratio, 0.01, 0.01, m, m, 20.0)
    assert two["E_star"] == pytest.approx(g.youngs_modulus / (2 * (1 - g.poisson_ratio ** 2)), rel=1e-14)
    assert two["R_star"] == pytest.approx(0.005, rel=1e-14)
    assert two["m_star"] == pytest.approx(m / 2, rel=1e-14)
    plane = co.hertz_normal(g.youngs_modulus, g.poisson_ratio, math.inf, 0.3, 0.01, math.inf, m, math.inf, 1.0)
    assert plane["E_star"] == pytest.approx(g.youngs_modulus / (1 - g.poisson_ratio ** 2), rel=1e-14)
    assert plane["R_star"] == pytest.approx(0.01, rel=1e-14)
    assert plane["m_star"] == pytest.approx(m, rel=1e-14)
    # a very large, stiff, heavy sphere tends to the rigid plane
    big = co.hertz_normal(g.youngs_modulus, g.poisson_ratio, 1e20, 0.3, 0.01, 1e6, m, 1e12, 1.0)
    for key in ("peak_overlap", "peak_force", "duration"):
        assert big[key] == pytest.approx(plane[key], rel=1e-6)
    # symmetric in the two bodies
    e_nylon = co.MATERIALS["nylon"].youngs_modulus
    swapped = co.hertz_normal(e_nylon, 0.4, g.youngs_modulus, g.poisson_ratio, 0.05, 0.01, 3.0, m, 2.0)
    direct = co.hertz_normal(g.youngs_modulus, g.poisson_ratio, e_nylon, 0.4, 0.01, 0.05, m, 3.0, 2.0)
    for key in ("peak_overlap", "peak_force", "duration"):
        assert swapped[key] == pytest.approx(direct[key], rel=1e-14)
    # speed scaling: overlap ~ v^(4/5), force ~ v^(6/5), duration ~ v^(-1/5)
    fast = co.hertz_normal(g.youngs_modulus, g.poisson_ratio, g.youngs_modulus, g.poisson_ratio, 0.01, 0.01, m, m, 40.0)
    assert fast["peak_overlap"] / two["peak_overlap"] == pytest.approx(2 ** 0.8, rel=1e-12)
    assert fast["peak_force"] / two["peak_force"] == pytest.approx(2 ** 1.2, rel=1e-12)
    assert fast["duration"] / two["duration"] == pytest.approx(2 ** -0.2, rel=1e-12)


def test_hertz_history_and_contact_metrics():
    ref = co.theory_test2("mg_alloy")
    hist = co.hertz_history(float(ref["E_star"]), float(ref["R_star"]), float(ref["m_star"]), 0.2, n=2001)
    assert hist["duration"] == pytest.approx(ref["duration"], rel=1e-6)
    assert hist["overlap"].max() == pytest.approx(ref["peak_overlap"], rel=1e-5)
    assert hist["force"].max() == pytest.approx(ref["peak_force"], rel=1e-5)
    # sampled like a simulation (coarse rows, contact starting between rows)
    dt = ref["duration"] / 137.3
    t = np.arange(-3.4, 150.0) * dt
    d = np.interp(t, hist["t"], hist["overlap"], left=0.0, right=0.0)
    f = np.interp(t, hist["t"], hist["force"], left=0.0, right=0.0)
    got = co.measure_test2(t, d, f)
    assert got["duration"] == pytest.approx(ref["duration"], rel=1e-3)
    assert got["peak_overlap"] == pytest.approx(ref["peak_overlap"], rel=1e-3)
    assert got["peak_force"] == pytest.approx(ref["peak_force"], rel=2e-3)
    # a signed overlap (negative = gap: the sphere approaches and leaves at 0.2 m/s)
    t_c = hist["duration"]
    signed = np.where(t < 0, 0.2 * t, np.where(t > t_c, -0.2 * (t - t_c), d))
    assert co.measure_test2(t, signed)["duration"] == pytest.approx(ref["duration"], rel=1e-3)
    # the naive count of in-contact rows is off by up to a sampling interval
    assert abs(np.count_nonzero(d > 0) * dt / ref["duration"] - 1.0) > 1e-3


# points (overlap um, force kN) on the paper's force-overlap curves, digitised by Kratos
PAPER_TEST1_GLASS = [(109.048, 2.70169), (148.095, 4.23265), (186.190, 5.96623),
                     (231.905, 8.28518), (265.238, 10.17636)]
PAPER_TEST2 = [(21.025, 3.10112), (32.038, 5.86517), (40.977, 8.35955), (49.988, 11.32584)]


def test_hertz_force_overlap_matches_paper_curves():
    t1 = co.theory_test1("glass")
    k1 = 4 / 3 * t1["E_star"] * np.sqrt(t1["R_star"])
    for d_um, f_kn in PAPER_TEST1_GLASS:
        assert k1 * (d_um * 1e-6) ** 1.5 == pytest.approx(f_kn * 1e3, rel=0.03)
    t2 = co.theory_test2("al_alloy_test2")
    k2 = 4 / 3 * t2["E_star"] * np.sqrt(t2["R_star"])
    for d_um, f_kn in PAPER_TEST2:
        assert k2 * (d_um * 1e-6) ** 1.5 == pytest.approx(f_kn * 1e3, rel=0.03)
    # the curve ends at the peak: rigid-plane Hertz peak within 3 %
    assert t2["peak_overlap"] == pytest.approx(49.988e-6, rel=0.03)
    assert t2["peak_force"] == pytest.approx(11.326e3, rel=0.03)
    # an elastic plane of the same material (pysph's choice) would be off by ~50 %
    m = co.MATERIALS["al_alloy_test2"]
    elastic = co.hertz_normal(m.youngs_modulus, m.poisson_ratio, m.youngs_modulus, m.poisson_ratio, 0.1, math.inf,
                              t2["m_star"], math.inf, 0.2)
    k_el = 4 / 3 * elastic["E_star"] * np.sqrt(elastic["R_star"])
    assert abs(k_el * (49.988e-6) ** 1.5 / 11.326e3 - 1.0) > 0.4


# ---------------------------------------------------------------------------------------
# Rigid-body impact theory: conservation laws
# ---------------------------------------------------------------------------------------


def _kinetic_energy(m, R, v, w, k=0.4):
    return 0.5 * m * np.sum(v * v, axis=-1) + 0.5 * k * m * R ** 2 * np.sum(w * w, axis=-1)


def test_two_sphere_momentum_angular_momentum_energy():
    rng = np.random.default_rng(RNG_SEED)
    c = _random_two_sphere_case(rng, 4000)
    r = co.rigid_impact(**c)
    m1, m2 = c["m1"][:, None], c["m2"][:, None]
    p_pre = m1 * c["v1"] + m2 * c["v2"]
    p_post = m1 * r["v1"] + m2 * r["v2"]
    np.testing.assert_allclose(p_post, p_pre, rtol=0, atol=1e-12 * np.abs(p_pre).max())
    # angular momentum about the contact point (origin): centres at +R1 n and -R2 n
    x1, x2 = c["R1"][:, None] * c["n"], -c["R2"][:, None] * c["n"]

    def L(v1, w1, v2, w2):
        return (m1 * np.cross(x1, v1) + 0.4 * m1 * c["R1"][:, None] ** 2 * w1
                + m2 * np.cross(x2, v2) + 0.4 * m2 * c["R2"][:, None] ** 2 * w2)

    L_pre, L_post = L(c["v1"], c["w1"], c["v2"], c["w2"]), L(r["v1"], r["w1"], r["v2"], r["w2"])
    np.testing.assert_allclose(L_post, L_pre, rtol=0, atol=1e-11 * np.abs(L_pre).max())
    # energy never increases
    E_pre = _kinetic_energy(c["m1"], c["R1"], c["v1"], c["w1"]) + _kinetic_energy(c["m2"], c["R2"], c["v2"], c["w2"])
    E_post = _kinetic_energy(c["m1"], c["R1"], r["v1"], r["w1"]) + _kinetic_energy(c["m2"], c["R2"], r["v2"], r["w2"])
    assert np.all(E_post <= E_pre * (1 + 1e-12))
    # normal restitution of the relative normal velocity
    g_pre = np.sum((c["v1"] - c["v2"]) * c["n"], axis=1)
    g_post = np.sum((r["v1"] - r["v2"]) * c["n"], axis=1)
    np.testing.assert_allclose(g_post, -c["e"] * g_pre, rtol=1e-10, atol=1e-13)
    # both regimes were exercised
    assert 0.1 < r["sliding"].mean() < 0.9


def test_energy_conserved_when_elastic_and_frictionless():
    rng = np.random.default_rng(RNG_SEED + 1)
    c = _random_two_sphere_case(rng, 500)
    c["mu"], c["e"] = 0.0, 1.0
    r = co.rigid_impact(**c)
    E_pre = _kinetic_energy(c["m1"], c["R1"], c["v1"], c["w1"]) + _kinetic_energy(c["m2"], c["R2"], c["v2"], c["w2"])
    E_post = _kinetic_energy(c["m1"], c["R1"], r["v1"], r["w1"]) + _kinetic_energy(c["m2"], c["R2"], r["v2"], r["w2"])
    np.testing.assert_allclose(E_post, E_pre, rtol=1e-12)
    np.testing.assert_allclose(r["w1"], c["w1"], rtol=0, atol=1e-13)  # no friction, no torque


def test_sphere_plane_angular_momentum_about_contact_point_and_energy():
    rng = np.random.default_rng(RNG_SEED + 2)
    N = 4000
    R = rng.uniform(1e-4, 1.0, N)
    v_n, v_t = rng.uniform(0.01, 5.0, N), rng.normal(scale=5.0, size=N)
    w = rng.normal(scale=10.0, size=N) / R
    mu, e = rng.uniform(0.0, 1.0, N), rng.uniform(0.0, 1.0, N)
    r = co.sphere_plane_impact(v_n, v_t, w, R, mu, e)
    I_over_m = 0.4 * R ** 2
    # about the contact point (the plane's surface): L_y/m = R v_x + (I/m) w_y
    np.testing.assert_allclose(R * r["v_t"] + I_over_m * r["omega"], R * v_t + I_over_m * w,
                               rtol=1e-12, atol=1e-12)
    E_pre = v_n ** 2 + v_t ** 2 + I_over_m * w ** 2
    E_post = r["v_n"] ** 2 + r["v_t"] ** 2 + I_over_m * r["omega"] ** 2
    assert np.all(E_post <= E_pre * (1 + 1e-12))
    np.testing.assert_allclose(r["v_n"], e * v_n, rtol=1e-12)
    # sticking ends at zero slip; sliding never reverses the slip
    stick = ~r["sliding"]
    np.testing.assert_allclose(r["slip_post"][stick], 0.0, atol=1e-12 * np.abs(v_t).max())
    assert np.all(r["slip_post"][~stick] * r["slip_pre"][~stick] >= 0.0)
    assert 0.1 < stick.mean() < 0.9


def test_sphere_plane_closed_forms():
    # independent closed forms for a solid sphere on a fixed plane (see module docstring)
    R, mu, e, v_n = 0.05, 0.3, 0.7, 2.0
    limit = 3.5 * mu * (1 + e) * v_n
    for s_pre in (-3.0 * limit, -0.4 * limit, 0.3 * limit, 1.7 * limit):
        w0 = 4.0  # initial spin; v_t chosen to give slip s_pre = v_t - R w0
        v_t = s_pre + R * w0
        r = co.sphere_plane_impact(v_n, v_t, w0, R, mu, e)
        if abs(s_pre) >= limit:
            sign = math.copysign(1.0, s_pre)
            assert r["regime"] == "sliding"
            assert r["v_t"] == pytest.approx(v_t - sign * mu * (1 + e) * v_n, rel=1e-12)
            assert R * r["omega"] == pytest.approx(R * w0 + sign * 2.5 * mu * (1 + e) * v_n, rel=1e-12)
        else:
            assert r["regime"] == "sticking"
            assert r["v_t"] == pytest.approx(v_t - 2 / 7 * s_pre, rel=1e-12)
            assert R * r["omega"] == pytest.approx(R * w0 + 5 / 7 * s_pre, rel=1e-12)
            assert r["v_t"] == pytest.approx(R * r["omega"], rel=1e-12)  # rolls


def test_forward_spin_convention():
    # a sphere rolling forward on the plane (v_x = R w_y > 0) has no slip and is untouched
    r = co.sphere_plane_impact(1.0, 2.0, 2.0 / 0.1, 0.1, 0.5, 0.6)
    assert r["slip_pre"] == pytest.approx(0.0, abs=1e-15)
    assert r["v_t"] == pytest.approx(2.0) and r["omega"] == pytest.approx(20.0)
    # friction on a non-spinning sphere moving in +x creates positive (forward) w_y
    r = co.sphere_plane_impact(1.0, 2.0, 0.0, 0.1, 0.5, 0.6)
    assert r["omega"] > 0.0 and r["v_t"] < 2.0
    # the general function agrees with the right-hand rule: w = +y, contact at -R z,
    # w x r = -R (y x z) = -R x, so the contact point moves in -x
    out = co.rigid_impact([0, 0, 1], [0.0, 0, -1.0], [0, 10.0, 0], [0, 0, 0], [0, 0, 0],
                          0.1, math.inf, 1.0, math.inf, 0.0, 1.0)
    np.testing.assert_allclose(out["slip_pre"], [-1.0, 0.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("masses", [(1.0, math.inf), (2.0, 7.0), (5.0, 0.3)])
def test_transition_continuity(masses):
    m1, m2 = masses
    R1, R2 = 0.1, (math.inf if math.isinf(m2) else 0.37)
    mu, e, v_n = 0.4, 0.5, 0.2
    threshold = 3.5 * mu * (1 + e) * v_n  # independent of masses and radii for solid spheres
    res = []
    for f in (1 - 1e-9, 1 + 1e-9):
        v1t = f * threshold  # all slip from sphere 1's translation; body 2 approaches at rest
        res.append(co.sphere_sphere_impact(v1t, -v_n, 0.0, 0.0, 0.0, 0.0, R1, R2, m1, m2, mu, e))
    assert res[0]["regime"] == "sticking" and res[1]["regime"] == "sliding"
    for key in ("v1_t", "w1", "v2_t", "w2", "v1_n", "v2_n"):
        assert res[0][key] == pytest.approx(res[1][key], rel=1e-6, abs=1e-9)


def test_rotation_invariance_and_planar_wrapper():
    rng = np.random.default_rng(RNG_SEED + 3)
    c = _random_two_sphere_case(rng, 200)
    Q = _rotation(rng)
    rot = dict(c)
    for key in ("n", "v1", "w1", "v2", "w2"):
        rot[key] = c[key] @ Q.T
    a, b = co.rigid_impact(**c), co.rigid_impact(**rot)
    for key in ("v1", "w1", "v2", "w2", "impulse"):
        np.testing.assert_allclose(b[key], a[key] @ Q.T, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(a["sliding"], b["sliding"])
    # the planar wrapper is the same physics: spheres in the x-z plane, spins about y
    p = co.sphere_sphere_impact(0.3, -0.5, 2.0, -0.1, 0.4, -1.0, 0.1, 0.2, 1.0, 3.0, 0.25, 0.8)
    g = co.rigid_impact([0, 0, 1], [0.3, 0, -0.5], [0, 2.0, 0], [-0.1, 0, 0.4], [0, -1.0, 0],
                        0.1, 0.2, 1.0, 3.0, 0.25, 0.8)
    assert p["v1_t"] == pytest.approx(g["v1"][0]) and p["v1_n"] == pytest.approx(g["v1"][2])
    assert p["w1"] == pytest.approx(g["w1"][1]) and p["w2"] == pytest.approx(g["w2"][1])
    assert p["v2_t"] == pytest.approx(g["v2"][0]) and p["v2_n"] == pytest.approx(g["v2"][2])


def test_huge_sphere_tends_to_plane():
    pl = co.sphere_plane_impact(1.0, 0.8, -3.0, 0.05, 0.3, 0.6)
    ss = co.sphere_sphere_impact(0.8, -1.0, -3.0, 0.0, 0.0, 0.0, 0.05, 1e6, 1.0, 1e15, 0.3, 0.6)
    assert ss["v1_t"] == pytest.approx(pl["v_t"], rel=1e-9)
    assert ss["v1_n"] == pytest.approx(pl["v_n"], rel=1e-9)
    assert ss["w1"] == pytest.approx(pl["omega"], rel=1e-9)


def test_not_approaching_is_rejected():
    with pytest.raises(ValueError):
        co.sphere_plane_impact(-1.0, 0.0, 0.0, 0.1, 0.3, 0.5)


# ---------------------------------------------------------------------------------------
# The eight tests' normalised quantities
# ---------------------------------------------------------------------------------------


def test_specs_are_complete():
    assert sorted(co.TESTS) == list(range(1, 9))
    for spec in co.TESTS.values():
        for name in spec.materials:
            m = co.MATERIALS[name]
            assert m.youngs_modulus > 0 and 0 < m.poisson_ratio < 0.5 and m.density > 0
        if spec.sweep is not None:
            assert 6 <= spec.sweep.size <= 17 and np.all(np.diff(spec.sweep) > 0)
    assert math.isinf(co.wall_material("al_oxide").youngs_modulus)
    assert co.TESTS[5].e == 1.0 and co.TESTS[5].mu == 0.3
    assert co.TESTS[8].radius2 == pytest.approx(5 * co.TESTS[8].radius)


def test_test3_restitution_roundtrip():
    th = co.theory_test3()
    pre = co.pre_state_test3(count=th["restitution"].size)
    post = {"v": pre["v"] * -th["restitution"][:, None], "omega": pre["omega"]}
    np.testing.assert_allclose(co.measure_test3(pre, post)["restitution"], th["restitution"])


def test_test4_closed_forms_and_paper_sliding_points():
    spec = co.TESTS[4]
    th = co.theory_test4()
    theta = np.radians(spec.sweep)
    tan_lim = 3.5 * spec.mu * (1 + spec.e)
    sliding = np.tan(theta) >= tan_lim
    assert math.degrees(math.atan(tan_lim)) == pytest.approx(32.52, abs=0.01)
    np.testing.assert_array_equal(th["sliding"], sliding)
    e_t = np.where(sliding, 1 - spec.mu * (1 + spec.e) / np.tan(theta), 5 / 7)
    np.testing.assert_allclose(th["e_t"], e_t, rtol=1e-12)
    V, R = 3.9, spec.radius
    w = np.where(sliding, 2.5 * spec.mu * (1 + spec.e) * V * np.cos(theta), 5 / 7 * V * np.sin(theta)) / R
    np.testing.assert_allclose(th["omega_paper"], -w, rtol=1e-12)  # paper sign: negative
    reb = np.where(sliding, np.degrees(np.arctan((np.tan(theta) - tan_lim) / spec.e)), 0.0)
    np.testing.assert_allclose(th["rebound_angle_deg"], reb, rtol=1e-10, atol=1e-10)
    # the paper's Al-oxide curves in the sliding range (theta >= 40 deg), digitised by Kratos
    e_t_paper = [(40.0198, 0.78089), (50.0, 0.84514), (59.9802, 0.89292), (69.9604, 0.93163),
                 (80.0198, 0.96623), (85.0099, 0.98270)]
    w_paper = [(39.9803, -544.80), (50.0, -457.03), (60.0197, -357.49), (69.9606, -246.18),
               (80.0592, -126.30), (85.0296, -63.15)]
    reb_paper = [(39.9197, 11.571), (49.8336, 29.350), (59.9871, 47.795), (69.7422, 64.577),
                 (79.8218, 78.701), (84.7833, 84.517)]
    for pts, key, tol in ((e_t_paper, "e_t", 0.005), (w_paper, "omega_paper", 5.0),
                          (reb_paper, "rebound_angle_deg", 1.0)):
        x, y = np.array(pts).T
        got = co.theory_test4(x)
        assert np.all(got["sliding"])
        np.testing.assert_allclose(got[key], y, atol=tol)


def test_test5_closed_forms_and_paper_saturation():
    th = co.theory_test5()
    psi = th["psi_in"]
    sliding = psi >= 7.0  # e = 1: 2/(mu(1+e)) * 3.5 mu (1+e) = 7
    np.testing.assert_array_equal(th["sliding"], sliding)
    np.testing.assert_allclose(th["psi_recoil"], np.where(sliding, psi - 7.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(th["spin_norm_paper"], np.where(sliding, -5.0, -5 / 7 * psi), rtol=1e-12)
    np.testing.assert_allclose(th["psi1"], psi, rtol=1e-14)  # e = 1: Thornton's = Chung & Ooi's
    np.testing.assert_allclose(th["psi2"], th["psi_recoil"], rtol=1e-12, atol=1e-12)
    # paper (digitised by Kratos): steel and polyethylene saturate at -5.0 for psi = 10, 20
    for psi_p, value in ((10.0116, -5.0041), (20.0, -4.9905), (9.9942, -4.9635), (20.0, -4.9418)):
        got = co.theory_test5(np.array([psi_p * 0.3 * 5.0]))
        assert got["spin_norm_paper"][0] == pytest.approx(value, rel=0.015)
    # with e < 1 Thornton's psi2 and the recoil-angle form differ by (1+e)/(2e)
    e = 0.6
    g = co.theory_test5(e=e)
    np.testing.assert_allclose(g["psi2"], g["psi_recoil"] * 2 * e / (1 + e), rtol=1e-12, atol=1e-12)


def test_test6_closed_forms_and_paper_sliding_points():
    spec = co.TESTS[6]
    th = co.theory_test6()
    chi = th["chi"]
    np.testing.assert_allclose(chi, 3.5 * 0.4 * 1.5 / np.tan(np.radians(spec.sweep)), rtol=1e-12)
    np.testing.assert_array_equal(th["sliding"], chi <= 1.0)
    np.testing.assert_allclose(th["beta"], np.where(chi <= 1.0, chi - 1.0, 0.0), atol=1e-12)
    tan_in = th["tan_incident"]
    np.testing.assert_allclose(th["tan_recoil"], np.where(chi <= 1, (tan_in - 2.1) / 0.5, 0.0), atol=1e-12)
    # sliding: centre gets -mu (1+e) v_n; spin from -v_s/R moves by +2.5 mu (1+e) v_n / R
    s = th["sliding"]
    np.testing.assert_allclose(th["v_t_post"][s], -0.4 * 1.5 * 0.2, rtol=1e-12)
    w0 = -0.2 * np.tan(np.radians(spec.sweep)) / spec.radius
    np.testing.assert_allclose(th["omega_b_post"][s], w0[s] + 2.5 * 0.4 * 1.5 * 0.2 / spec.radius, rtol=1e-12)
    # paper beta curve for a sphere on a rigid surface, sliding part (chi < 1), digitised
    pts = np.array([(0.187166, -0.815223), (0.358289, -0.626247), (0.550802, -0.439370),
                    (0.764706, -0.237795), (0.978610, -0.017323)])
    theta = np.degrees(np.arctan(2.1 / pts[:, 0]))
    got = co.theory_test6(theta)
    np.testing.assert_allclose(got["chi"], pts[:, 0], rtol=1e-9)
    np.testing.assert_allclose(got["beta"], pts[:, 1], atol=0.02)


def test_test7_opposite_spins_do_not_slip():
    spec = co.TESTS[7]
    th = co.theory_test7()
    np.testing.assert_allclose(th["omega_pre"], 2.0 * np.tan(np.radians(spec.sweep)), rtol=1e-12)
    assert th["omega_pre"][0] == pytest.approx(0.175, abs=5e-4) and th["omega_pre"][-1] > 22
    np.testing.assert_allclose(th["v_t1_post"], 0.0, atol=1e-15)
    np.testing.assert_allclose(th["omega1_post"], th["omega_pre"], rtol=1e-13)
    np.testing.assert_allclose(th["omega2_post"], -th["omega_pre"], rtol=1e-13)
    np.testing.assert_allclose(th["v_n1_post"], 0.5 * 0.2, rtol=1e-12)  # sphere 1 rebounds up
    np.testing.assert_allclose(th["v_n2_post"], -0.5 * 0.2, rtol=1e-12)
    # the same-sense variant slips by 2 w R and conserves momentum (identical spheres)
    same = co.theory_test7(spin_sense="same")
    np.testing.assert_allclose(same["v_t1_post"] + same["v_t2_post"], 0.0, atol=1e-15)
    slip = 2 * th["omega_pre"] * spec.radius
    np.testing.assert_array_equal(same["sliding"], slip >= 3.5 * 0.4 * 1.5 * 0.4)
    # sliding: each centre gets mu * P_n / m = mu (1+e) v_rel / 2 against its slip
    s = same["sliding"]
    np.testing.assert_allclose(same["v_t1_post"][s], 0.4 * 1.5 * 0.4 / 2, rtol=1e-12)


def test_test8_equals_test6_for_a_heavy_partner():
    t6 = co.theory_test6()
    t8 = co.theory_test8()
    for key in ("chi", "beta", "tan_recoil", "v_t_post", "omega_b_post"):
        np.testing.assert_allclose(t8[key], t6[key], rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(t8["sliding"], t6["sliding"])
    # an infinitely heavy partner gives test 6 exactly: the curvature 5R does not enter
    t8_inf = co.theory_test8(density_ratio=math.inf)
    for key in ("beta", "tan_recoil", "v_t_post", "omega_b_post"):
        np.testing.assert_allclose(t8_inf[key], t6[key], rtol=1e-12, atol=1e-14)
    # a light partner changes the sphere's own velocities but not the relative beta
    light = co.theory_test8(density_ratio=1.0 / 125.0)  # equal masses
    np.testing.assert_allclose(light["beta"], t6["beta"], atol=1e-12)
    assert not np.allclose(light["v_t_post"], t6["v_t_post"])


@pytest.mark.parametrize("number", [4, 5, 6, 7, 8])
def test_measure_is_frame_independent(number):
    """A simulation along other axes gives the same numbers when it passes its frame."""
    rng = np.random.default_rng(RNG_SEED + number)
    Q = _rotation(rng)
    theory = getattr(co, f"theory_test{number}")()
    pre = getattr(co, f"pre_state_test{number}")()
    spec = co.TESTS[number]
    if spec.radius2 is None:
        post, _ = co._rigid_post_plane(pre, spec.radius, spec.mu, spec.e)
    else:
        m1 = float(co.sphere_mass(spec.radius, co.MATERIALS[spec.materials[0]].density))
        m2 = float(co.sphere_mass(spec.radius2, spec.density_ratio2 * co.MATERIALS[spec.materials[0]].density))
        post, _ = co._rigid_post_two(pre, spec.radius, spec.radius2, m1, m2, spec.mu, spec.e)
    rot = lambda state: {k: v @ Q.T for k, v in state.items()}  # noqa: E731
    frame = (Q @ co.DEFAULT_FRAME[0], Q @ co.DEFAULT_FRAME[1])
    measured = getattr(co, f"measure_test{number}")(rot(pre), rot(post), frame=frame)
    errors = co.compare(measured, theory, rtol=1e-9, atol=1e-12)
    assert set(errors) == set(k for k in theory if k != "sliding")


def test_compare_reports_mismatch_and_masks_sliding():
    th = co.theory_test6()
    fake = dict(th)
    fake["beta"] = np.where(th["sliding"], th["beta"], th["beta"] + 0.2)  # 'compliance' while sticking
    co.compare(fake, th, keys=["beta"], rtol=0.02, sliding_only=True)
    with pytest.raises(AssertionError):
        co.compare(fake, th, keys=["beta"], rtol=0.02, atol=1e-3)
