"""Mohr–Coulomb fit of a triaxial series: exact recovery, tangency, and error propagation."""
import math

import numpy as np
import pytest

from dem.errors import ConfigError
from protocols import mohr_coulomb as mc

SIGMA3 = np.array([0.0, 0.1e6, 0.2e6, 0.4e6])   # Pa, the default series of the triaxial test


def test_exact_series_gives_back_c_and_phi():
    s1 = mc.failure_stress(SIGMA3, cohesion=0.3e6, friction_angle=40.0)
    f = mc.fit(SIGMA3, s1)
    assert f.cohesion == pytest.approx(0.3e6, rel=1e-9)
    assert f.friction_angle == pytest.approx(40.0, abs=1e-9)
    assert f.r_squared == pytest.approx(1.0, abs=1e-12)
    assert f.cohesion_se == pytest.approx(0.0, abs=1e-3)      # Pa: no residual, no error
    # unconfined strength q_u = 2 c √Kp = 2 c cos φ / (1 − sin φ)
    phi = math.radians(40.0)
    assert s1[0] == pytest.approx(2 * 0.3e6 * math.cos(phi) / (1 - math.sin(phi)), rel=1e-12)


def test_envelope_touches_every_circle():
    s1 = mc.failure_stress(SIGMA3, cohesion=0.15e6, friction_angle=35.0)
    f = mc.fit(SIGMA3, s1)
    phi = math.radians(f.friction_angle)
    for lo, hi in zip(SIGMA3, s1):
        centre, radius = 0.5 * (lo + hi), 0.5 * (hi - lo)
        # distance from the circle's centre (centre, 0) to the line τ = c + σ tan φ
        distance = (f.cohesion + centre * math.tan(phi)) * math.cos(phi)
        assert distance == pytest.approx(radius, rel=1e-9)


def test_standard_errors_match_the_scatter_of_repeated_series():
    """The delta-method standard errors of c and φ against the spread of 4000 fits of the
    same series with Gaussian scatter of 20 kPa on σ1: within 10 % (sampling error ≈ 2 %)."""
    rng = np.random.default_rng(7)
    clean = mc.failure_stress(SIGMA3, cohesion=0.25e6, friction_angle=42.0)
    fits = [mc.fit(SIGMA3, clean + rng.normal(0.0, 20e3, clean.size)) for _ in range(4000)]
    c = np.array([f.cohesion for f in fits])
    phi = np.array([f.friction_angle for f in fits])
    c_se = math.sqrt(np.mean([f.cohesion_se ** 2 for f in fits]))
    phi_se = math.sqrt(np.mean([f.friction_angle_se ** 2 for f in fits]))
    assert c.std() == pytest.approx(c_se, rel=0.10)
    assert phi.std() == pytest.approx(phi_se, rel=0.10)
    assert c.mean() == pytest.approx(0.25e6, abs=3 * c.std() / math.sqrt(c.size) + 0.002e6)
    assert phi.mean() == pytest.approx(42.0, abs=3 * phi.std() / math.sqrt(phi.size) + 0.05)


def test_two_tests_fit_exactly_without_standard_errors():
    f = mc.fit([0.0, 0.2e6], [1.2e6, 2.0e6])
    assert f.cohesion_se is None and f.friction_angle_se is None
    assert f.slope == pytest.approx(4.0, rel=1e-12)                 # Kp = 4 → φ = 36.87°
    assert f.friction_angle == pytest.approx(math.degrees(math.asin(0.6)), abs=1e-9)
    assert f.cohesion == pytest.approx(1.2e6 / 4.0, rel=1e-12)      # b / (2 √Kp)


@pytest.mark.parametrize("s3, s1, key", [
    ([0.1e6], [1e6], "mohr_coulomb.sigma3"),
    ([0.1e6, 0.1e6], [1e6, 1.1e6], "mohr_coulomb.sigma3"),
    ([0.0, 0.1e6], [1e6, 0.05e6], "mohr_coulomb.sigma1"),
    ([0.0, 0.2e6], [1e6, 0.9e6], "mohr_coulomb.sigma1"),
    ([0.0, 0.2e6, 0.4e6], [1e6, 2e6], "mohr_coulomb.sigma1"),
    ([0.0, 0.2e6], [1e6, float("nan")], "mohr_coulomb.sigma1"),
])
def test_series_that_define_no_envelope_are_named(s3, s1, key):
    with pytest.raises(ConfigError) as err:
        mc.fit(s3, s1)
    assert err.value.key == key and "\n" not in str(err.value)


def test_mohr_circle_figure_draws_one_circle_per_test():
    s1 = mc.failure_stress(SIGMA3, cohesion=0.3e6, friction_angle=40.0)
    fig = mc.mohr_circles_figure(SIGMA3, s1, mc.fit(SIGMA3, s1))()
    lines = fig.axes[0].get_lines()
    assert len(lines) == SIGMA3.size + 1
    # the largest circle reaches σ1 of the highest confinement (MPa on the axis)
    assert lines[SIGMA3.size - 1].get_xdata().max() == pytest.approx(s1[-1] / 1e6, rel=1e-9)
