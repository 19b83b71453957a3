"""Mohr–Coulomb strength of a mixture from a series of triaxial tests: c and φ.

The failure criterion, with compression positive and principal stresses in Pa, is

    σ1 = σ3 · Kp + 2 c √Kp,        Kp = tan²(45° + φ/2) = (1 + sin φ) / (1 − sin φ),

linear in σ3. A least-squares line σ1 = a σ3 + b through the peak stresses of the series gives
Kp = a, so φ = 2 atan(√a) − 90° and c = b / (2 √a) (asphalt_tests.md; the form laboratories
fit). The standard errors of c and φ are propagated from the line's covariance to first order
(the delta method); with two tests the line has no residual and they are not defined.

Mohr's circles of the series have centre (σ1 + σ3)/2 and radius (σ1 − σ3)/2; the envelope
τ = c + σ tan φ touches every circle whose test lies on the fitted line.

Pure numpy: no Taichi, so a command line can refit results without starting the engine.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import numpy as np

from dem.errors import ConfigError

__all__ = ["MohrCoulombFit", "fit", "failure_stress", "mohr_circles_figure"]


@dataclass(frozen=True)
class MohrCoulombFit:
    """A fitted Mohr–Coulomb envelope.

    ``cohesion`` c (Pa) and ``friction_angle`` φ (degrees), with their standard errors
    (None with two tests), ``r_squared`` of the line σ1 = ``slope`` σ3 + ``intercept``
    (slope −, intercept Pa), and ``tests`` the number of confinements fitted."""
    cohesion: float
    friction_angle: float
    r_squared: float
    cohesion_se: float | None
    friction_angle_se: float | None
    slope: float
    intercept: float
    tests: int

    def as_dict(self) -> dict:
        """The fit as JSON-ready figures, with the laboratory's units alongside SI."""
        out = asdict(self)
        out["cohesion_MPa"] = self.cohesion / 1e6
        out["cohesion_se_MPa"] = None if self.cohesion_se is None else self.cohesion_se / 1e6
        return out

    def envelope(self, sigma: np.ndarray) -> np.ndarray:
        """Shear stress τ (Pa) of the envelope at normal stress ``sigma`` (Pa)."""
        return self.cohesion + np.asarray(sigma, dtype=float) * math.tan(math.radians(self.friction_angle))


def failure_stress(sigma3: np.ndarray, cohesion: float, friction_angle: float) -> np.ndarray:
    """Major principal stress σ1 (Pa) at failure under confinement ``sigma3`` (Pa) for cohesion
    ``cohesion`` (Pa) and friction angle ``friction_angle`` (degrees)."""
    kp = math.tan(math.radians(45.0 + friction_angle / 2.0)) ** 2
    return np.asarray(sigma3, dtype=float) * kp + 2.0 * cohesion * math.sqrt(kp)


def fit(sigma3: Sequence[float], sigma1: Sequence[float]) -> MohrCoulombFit:
    """Least-squares Mohr–Coulomb envelope through the peak stresses of a triaxial series.

    ``sigma3``: confining pressures (Pa, ≥ 0, at least two different ones); ``sigma1``: the
    major principal stress at the peak of each test (Pa; σ3 plus the peak deviator stress).
    Raises ``ConfigError`` naming the input when the series cannot define an envelope."""
    s3 = np.asarray(sigma3, dtype=float).ravel()
    s1 = np.asarray(sigma1, dtype=float).ravel()
    if s3.size != s1.size:
        raise ConfigError("mohr_coulomb.sigma1", f"{s1.size} values",
                          f"needs one peak stress per confining pressure ({s3.size})")
    if not (np.all(np.isfinite(s3)) and np.all(np.isfinite(s1))):
        raise ConfigError("mohr_coulomb.sigma1", "non-finite stress", "every stress must be a finite number (Pa)")
    if s3.size < 2 or np.ptp(s3) <= 0.0:
        raise ConfigError("mohr_coulomb.sigma3", sorted(set(s3.tolist())),
                          "needs at least two different confining pressures (Pa)")
    if np.any(s1 < s3):
        i = int(np.argmax(s3 - s1))
        raise ConfigError("mohr_coulomb.sigma1", float(s1[i]),
                          f"must be at least the confining pressure {s3[i]:g} Pa (compression positive)")
    n = s3.size
    design = np.column_stack([s3, np.ones(n)])
    (a, b), *_ = np.linalg.lstsq(design, s1, rcond=None)
    if a <= 0.0:
        raise ConfigError("mohr_coulomb.sigma1", f"slope {a:.4g}",
                          "the peak stress must rise with confinement for a Mohr–Coulomb envelope")
    residual = s1 - (a * s3 + b)
    ss_res = float(residual @ residual)
    ss_tot = float(((s1 - s1.mean()) ** 2).sum())
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    root = math.sqrt(a)
    phi = math.degrees(2.0 * math.atan(root)) - 90.0
    c = b / (2.0 * root)
    c_se = phi_se = None
    if n > 2:
        cov = (ss_res / (n - 2)) * np.linalg.inv(design.T @ design)
        # gradients of φ (degrees) and c with respect to (a, b)
        dphi = np.array([math.degrees(1.0 / ((1.0 + a) * root)), 0.0])
        dc = np.array([-b / (4.0 * a * root), 1.0 / (2.0 * root)])
        phi_se = float(math.sqrt(max(dphi @ cov @ dphi, 0.0)))
        c_se = float(math.sqrt(max(dc @ cov @ dc, 0.0)))
    return MohrCoulombFit(cohesion=float(c), friction_angle=float(phi), r_squared=float(r2),
                          cohesion_se=c_se, friction_angle_se=phi_se, slope=float(a),
                          intercept=float(b), tests=n)


def mohr_circles_figure(sigma3: Sequence[float], sigma1: Sequence[float],
                        envelope: MohrCoulombFit) -> Callable[[], object]:
    """A figure maker (for ``ProtocolResult.figures``): the Mohr circles of the series and the
    fitted envelope, in MPa as a laboratory report draws them."""
    s3 = np.asarray(sigma3, dtype=float) / 1e6
    s1 = np.asarray(sigma1, dtype=float) / 1e6

    def make():
        from matplotlib.figure import Figure    # no pyplot: no GUI backend, no global state
        fig = Figure(figsize=(6.5, 4.0))
        ax = fig.add_subplot()
        theta = np.linspace(0.0, math.pi, 181)
        for lo, hi in zip(s3, s1):
            centre, radius = 0.5 * (lo + hi), 0.5 * (hi - lo)
            ax.plot(centre + radius * np.cos(theta), radius * np.sin(theta), "-",
                    label=f"σ3 = {lo:.3g} MPa")
        sig = np.linspace(0.0, float(s1.max()) * 1.05, 50)
        ax.plot(sig, envelope.envelope(sig * 1e6) / 1e6, "k--",
                label=f"c = {envelope.cohesion / 1e6:.3g} MPa, φ = {envelope.friction_angle:.1f}°")
        ax.set_xlabel("normal stress σ (MPa)")
        ax.set_ylabel("shear stress τ (MPa)")
        ax.set_xlim(0.0, float(s1.max()) * 1.05)
        ax.set_ylim(0.0, 0.6 * float(s1.max()))
        ax.set_aspect("equal", adjustable="box")     # circles drawn round
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        return fig
    return make
