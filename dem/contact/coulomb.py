"""Viscous dashpots and the Coulomb slider, on every contact.

Normal dashpot η √(m* sn) and shear dashpot ηt √(m* st) times the relative velocity (N),
with η set from the coefficient of restitution e by integrating the dimensionless impact
equation with the spring model's exponent and its tension cut-off, so the simulated
restitution equals the input; ηt = η unless a shear critical damping ratio ζt is given
(ηt = 2 ζt). The shear spring is limited to μ times the normal force (N) and keeps only the
limited part when it slides. A pair takes the smaller friction, restitution and ζt of its
two materials. History: the shear spring displacement ξ (m).
"""
from __future__ import annotations

import math
from functools import lru_cache

from ..errors import ConfigError
from .law import Column, ContactLaw, Param, smaller


def _restitution_of(eta: float, p: float) -> float:
    """Restitution of X'' = -max(0, X^p + η√p X^((p-1)/2) X'), X(0)=0, X'(0)=1."""
    from scipy.integrate import solve_ivp

    if eta == 0.0:
        return 1.0
    sp = math.sqrt(p)

    def rhs(_t, y):
        x = max(y[0], 0.0)
        f = x ** p + eta * sp * x ** ((p - 1) / 2) * y[1]
        return [y[1], -max(f, 0.0)]

    def back(_t, y):
        return y[0]
    back.terminal, back.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 200.0), [0.0, 1.0], events=back, rtol=1e-11, atol=1e-13,
                    max_step=0.02, first_step=1e-6)
    if sol.t_events[0].size == 0:
        return 0.0
    # the first sample leaves X = 0 going up; the event is the return
    return float(-sol.y_events[0][0][1])


@lru_cache(maxsize=256)
def dashpot_coefficient(restitution: float, exponent: float) -> float:
    """Dimensionless dashpot coefficient η giving restitution ``e`` for a spring F = Kδ^p.

    ``exponent`` p is 1 for the linear law and 1.5 for Hertz. The dashpot force is
    η √(m* S(δ)) δ̇ with S = dF/dδ, and the total normal force is never tensile.
    """
    from scipy.optimize import brentq

    e = float(restitution)
    if e >= 1.0:
        return 0.0
    hi = 1.0
    while _restitution_of(hi, exponent) > e:
        hi *= 2.0
        if hi > 1e6:
            raise ConfigError("restitution", e, "too small to reach with a viscous dashpot")
    return brentq(lambda h: _restitution_of(h, exponent) - e, 0.0, hi, xtol=1e-12, rtol=1e-12)


def _restitution(a, b, pair, given):
    e = min(a.restitution, b.restitution) if given is None else given
    if not (0.0 < e <= 1.0):
        raise ConfigError(f"pairs[{a.name},{b.name}].restitution", e, "must satisfy 0 < e ≤ 1")
    return e


def _eta(a, b, pair, given):
    return dashpot_coefficient(pair.restitution, pair.law.exponent)


def _eta_t(a, b, pair, given):
    ratios = [m.shear_damping_ratio for m in (a, b) if m.shear_damping_ratio is not None]
    zt = min(ratios) if ratios and given is None else given
    return pair.eta if zt is None else 2.0 * float(zt)


def _eta_t_normal(a, b, pair, given):
    """ηt √(kt/kn): the shear dashpot referred to √(m* kn), since the ratio of shear to normal
    stiffness is fixed by the spring model; the force pass takes one root for both dashpots."""
    num, den = pair.law.shear_ratio(pair)
    if not (den > 0.0 and num >= 0.0):
        return 0.0
    return pair.eta_t * math.sqrt(num / den)


LAW = ContactLaw(
    name="coulomb", doc=__doc__,
    params=(
        Param("friction", "-", 0.5, "Coulomb friction coefficient μ ≥ 0 (pair: the smaller)", min=0.0),
        Param("restitution", "-", 1.0, "coefficient of restitution 0 < e ≤ 1; sets viscous contact damping",
              min=0.0, max=1.0, min_open=True),
        Param("shear_damping_ratio", "-", None, "critical damping ratio of the shear dashpot (default: as normal)",
              min=0.0),
    ),
    columns=(
        Column("restitution", "-", "e of the pair", _restitution, key="restitution", upload=False),
        Column("friction", "-", "μ of the pair", smaller("friction"), key="friction"),
        Column("eta", "-", "normal dashpot coefficient η (from e)", _eta),
        Column("eta_t", "-", "ζt of the pair", _eta_t, key="shear_damping_ratio"),
        Column("eta_t_normal", "-", "shear dashpot coefficient referred to the normal stiffness", _eta_t_normal),
    ),
    history=(("xi", 3, "m"),),
    flags=(("friction", lambda law: law.friction > 0), ("viscous", lambda law: law.eta > 0 or law.eta_t > 0)),
)
