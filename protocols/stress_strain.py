"""Figures a laboratory reads off one triaxial stress–strain curve.

Sign convention: compression positive. ``axial_strain`` εa and ``volumetric_strain`` εv are
engineering strains (−; εv > 0 is contraction), ``deviator`` q = σ1 − σ3 (Pa).

- peak deviator stress q_peak and the axial strain at the peak;
- secant modulus at half the peak, E50 = (q_peak / 2) / εa(q = q_peak / 2), on the rising
  branch, with εa and q counted from the start of axial loading;
- Poisson's ratio from the elastic part of the volumetric curve: with the radial strain
  εr = (εv − εa) / 2, ν = −εr / εa = (1 − dεv/dεa) / 2, the slope fitted through the origin
  up to half the peak;
- dilatancy angle ψ from the slope s = dεv/dεa at the peak (least squares over a window of
  axial strain around it): sin ψ = −s / (2 − s) (Vermeer & de Borst 1984, triaxial
  compression), ψ > 0 for a dilating specimen;
- the inertial number I = ε̇ d √(ρ / p) that says whether the test was quasi-static.

Pure numpy: no Taichi.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from dem.errors import ConfigError

__all__ = ["CurveFigures", "analyse", "inertial_number"]


@dataclass(frozen=True)
class CurveFigures:
    """What one test reports: ``peak_deviator`` (Pa), ``axial_strain_at_peak`` (−),
    ``e50`` (Pa), ``poisson_ratio`` (−), ``dilatancy_angle`` (degrees). A curve that never
    rises above its start (no strength) has a zero peak at zero strain, and None for the
    modulus and the angles."""
    peak_deviator: float
    axial_strain_at_peak: float
    e50: float | None
    poisson_ratio: float | None
    dilatancy_angle: float | None

    def as_dict(self) -> dict:
        """JSON-ready figures, with the laboratory's units (MPa) alongside SI."""
        out = asdict(self)
        out["peak_deviator_MPa"] = self.peak_deviator / 1e6
        out["e50_MPa"] = None if self.e50 is None else self.e50 / 1e6
        return out


def _curve(axial_strain, deviator, volumetric_strain):
    ea = np.asarray(axial_strain, dtype=float).ravel()
    q = np.asarray(deviator, dtype=float).ravel()
    ev = np.asarray(volumetric_strain, dtype=float).ravel()
    if not (ea.size == q.size == ev.size) or ea.size < 3:
        raise ConfigError("stress_strain.curve", f"{ea.size}/{q.size}/{ev.size} points",
                          "needs at least three points, the same number of each of εa, q, εv")
    if not (np.all(np.isfinite(ea)) and np.all(np.isfinite(q)) and np.all(np.isfinite(ev))):
        raise ConfigError("stress_strain.curve", "non-finite value", "every point must be finite")
    if np.any(np.diff(ea) < 0):
        raise ConfigError("stress_strain.axial_strain", "decreasing", "axial strain must not decrease (loading)")
    # count from the start of axial loading
    return ea - ea[0], q - q[0], ev - ev[0]


def analyse(axial_strain, deviator, volumetric_strain, dilatancy_window: float = 0.005) -> CurveFigures:
    """The figures of one triaxial curve (see the module doc).

    ``dilatancy_window``: width (−, axial strain) of the window centred on the peak over which
    the dilatancy slope is fitted; it shrinks to the recorded range near the curve's ends."""
    ea, q, ev = _curve(axial_strain, deviator, volumetric_strain)
    k = int(np.argmax(q))
    q_peak = float(q[k])
    if q_peak <= 0.0:
        # no strength: a specimen that cannot stand (a dry skeleton unconfined); a
        # laboratory reports a zero peak, and a modulus or angle of nothing is no figure
        return CurveFigures(peak_deviator=0.0, axial_strain_at_peak=0.0, e50=None, poisson_ratio=None,
                            dilatancy_angle=None)
    half = 0.5 * q_peak
    j = int(np.argmax(q[: k + 1] >= half))      # first point at or above half the peak
    if j == 0:
        ea_half = ea[0]
    else:   # linear interpolation between the points that bracket half the peak
        f = (half - q[j - 1]) / (q[j] - q[j - 1])
        ea_half = ea[j - 1] + f * (ea[j] - ea[j - 1])
    e50 = half / ea_half if ea_half > 0 else math.inf
    # elastic slope dεv/dεa through the origin, up to half the peak
    upto = max(j, 1) + 1
    x, y = ea[:upto], ev[:upto]
    slope_el = float(x @ y / (x @ x)) if x @ x > 0 else 0.0
    nu = 0.5 * (1.0 - slope_el)
    # dilatancy slope around the peak
    lo, hi = ea[k] - 0.5 * dilatancy_window, ea[k] + 0.5 * dilatancy_window
    win = (ea >= lo) & (ea <= hi)
    if win.sum() < 2:
        win = np.zeros_like(win)
        win[max(k - 1, 0): k + 2] = True
    xs, ys = ea[win], ev[win]
    s = float(np.polyfit(xs, ys, 1)[0]) if np.ptp(xs) > 0 else 0.0
    psi = math.degrees(math.asin(max(-1.0, min(1.0, -s / (2.0 - s)))))
    return CurveFigures(peak_deviator=q_peak, axial_strain_at_peak=float(ea[k]), e50=float(e50),
                        poisson_ratio=float(nu), dilatancy_angle=float(psi))


def inertial_number(strain_rate: float, diameter: float, density: float, pressure: float) -> float:
    """Inertial number I = ε̇ d √(ρ / p) (−): strain rate ``strain_rate`` (1/s), mean particle
    diameter ``diameter`` (m), particle density ``density`` (kg/m³) and mean stress
    ``pressure`` (Pa, > 0). Below about 1e-3 a granular test is quasi-static."""
    if pressure <= 0:
        raise ConfigError("inertial_number.pressure", pressure, "must be > 0 (Pa)")
    return abs(strain_rate) * diameter * math.sqrt(density / pressure)
