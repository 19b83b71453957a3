"""Figures of one triaxial curve against a curve built with known E50, ν and ψ."""
import math

import numpy as np
import pytest

from dem.errors import ConfigError
from protocols import stress_strain as ss

Q_MAX, EPS_PEAK, NU, PSI = 1.6e6, 0.02, 0.3, 12.0   # Pa, −, −, degrees


def synthetic_curve(n=4001, offset=(0.0, 0.0, 0.0)):
    """q rises as a quarter sine to Q_MAX at EPS_PEAK, then softens linearly; εv is elastic
    ((1 − 2ν) εa) up to half the peak strain, then dilates at the slope of angle PSI."""
    ea = np.linspace(0.0, 0.04, n)
    q = np.where(ea <= EPS_PEAK, Q_MAX * np.sin(0.5 * math.pi * ea / EPS_PEAK),
                 Q_MAX * (1.0 - 10.0 * (ea - EPS_PEAK)))
    s = 2 * math.sin(math.radians(PSI)) / (math.sin(math.radians(PSI)) - 1.0)
    ey = 0.5 * EPS_PEAK
    ev = np.where(ea <= ey, (1 - 2 * NU) * ea, (1 - 2 * NU) * ey + s * (ea - ey))
    return ea + offset[0], q + offset[1], ev + offset[2]


def test_figures_of_a_known_curve():
    f = ss.analyse(*synthetic_curve())
    assert f.peak_deviator == pytest.approx(Q_MAX, rel=1e-9)
    assert f.axial_strain_at_peak == pytest.approx(EPS_PEAK, abs=1e-5)
    # q = Q_MAX / 2 where sin(π εa / 2 εp) = 1/2: εa = εp / 3, E50 = 1.5 Q_MAX / εp
    assert f.e50 == pytest.approx(1.5 * Q_MAX / EPS_PEAK, rel=1e-4)
    assert f.poisson_ratio == pytest.approx(NU, abs=1e-9)
    assert f.dilatancy_angle == pytest.approx(PSI, abs=1e-6)


def test_figures_count_from_the_start_of_loading():
    """A curve recorded after isotropic consolidation (εa, q, εv offsets) gives the same figures."""
    a = ss.analyse(*synthetic_curve())
    b = ss.analyse(*synthetic_curve(offset=(0.003, 0.2e6, 0.001)))
    assert b.peak_deviator == pytest.approx(a.peak_deviator, rel=1e-9)
    assert b.e50 == pytest.approx(a.e50, rel=1e-9)
    assert b.poisson_ratio == pytest.approx(a.poisson_ratio, abs=1e-9)
    assert b.dilatancy_angle == pytest.approx(a.dilatancy_angle, abs=1e-9)


def test_a_contracting_specimen_has_a_negative_dilatancy_angle():
    ea, q, ev = synthetic_curve()
    f = ss.analyse(ea, q, (1 - 2 * NU) * ea)      # elastic contraction all the way
    s = 1 - 2 * NU
    assert f.dilatancy_angle == pytest.approx(math.degrees(math.asin(-s / (2 - s))), abs=1e-9)
    assert f.dilatancy_angle < 0


def test_inertial_number():
    # I = 0.01 s⁻¹ · 0.01 m · √(2700 kg/m³ / 1e5 Pa)
    assert ss.inertial_number(0.01, 0.01, 2700.0, 1e5) == pytest.approx(1e-4 * math.sqrt(0.027), rel=1e-12)
    with pytest.raises(ConfigError):
        ss.inertial_number(0.01, 0.01, 2700.0, 0.0)


@pytest.mark.parametrize("curve", [
    ([0, 1e-3], [0, 1e5], [0, 0]),                               # too short
    ([0, 2e-3, 1e-3], [0, 1e5, 2e5], [0, 0, 0]),                # strain going back
])
def test_bad_curves_are_named(curve):
    with pytest.raises(ConfigError) as err:
        ss.analyse(*curve)
    assert err.value.key.startswith("stress_strain.")


def test_a_curve_that_never_rises_has_no_strength():
    """A specimen that cannot stand (a dry skeleton unconfined): the deviator never rises
    above its start, so the peak is 0 at 0 strain and the modulus and angles are no figures
    (None, never NaN in a result file)."""
    f = ss.analyse([0, 1e-3, 2e-3, 3e-3], [50.0, 20.0, -10.0, 0.0], [0, 1e-4, 2e-4, 3e-4])
    assert f.peak_deviator == 0.0 and f.axial_strain_at_peak == 0.0
    assert f.e50 is None and f.poisson_ratio is None and f.dilatancy_angle is None
    assert f.as_dict()["e50_MPa"] is None
