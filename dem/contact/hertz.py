"""Hertz–Mindlin (no slip): fe = 4/3 E* √R* δ^1.5 (N), normal tangent stiffness
sn = 2 E* √(R* δ) and shear stiffness st = 8 G* √(R* δ) (N/m).

A pair's moduli mix as 1/E* = (1−ν1²)/E1 + (1−ν2²)/E2 and
1/G* = 2(2−ν1)(1+ν1)/E1 + 2(2−ν2)(1+ν2)/E2 (Pa; an infinite modulus is rigid). The
stiffness grows with the overlap, so the critical step is taken at the peak overlap of an
elastic impact, (15 m* v² / (16 E* √R*))^0.4 (m).
"""
import math
from types import SimpleNamespace

from ..errors import ConfigError
from .law import Column, ContactLaw, Param


def _inv(x):
    return 0.0 if math.isinf(x) else 1.0 / x


def _e_star(a, b, pair, given):
    se = sum((1 - m.poisson_ratio ** 2) * _inv(m.youngs_modulus) for m in (a, b))
    if given is None and se <= 0:
        raise ConfigError(f"pairs[{a.name},{b.name}].youngs_modulus", "inf",
                          "two rigid hertz materials cannot touch; give one a finite modulus")
    return 1.0 / se if given is None else given


def _g_star(a, b, pair, given):
    sg = sum(2 * (2 - m.poisson_ratio) * (1 + m.poisson_ratio) * _inv(m.youngs_modulus) for m in (a, b))
    return (1.0 / sg if sg > 0 else math.inf) if given is None else given


def _stiffness(law, r_eff, delta):
    a = math.sqrt(r_eff * max(delta, 1e-12 * r_eff))
    return 2.0 * law.e_star * a, 8.0 * law.g_star * a


def _impact_overlap(law, m_eff, r_eff, speed):
    return (15.0 * m_eff * speed ** 2 / (16.0 * law.e_star * math.sqrt(r_eff))) ** 0.4


def _kernels():
    import taichi as ti

    from .lanes import col
    from .registry import column
    ES, GS = column("e_star"), column("g_star")

    @ti.func
    def spring(law, r_eff, delta):
        """fe (N), sn and st (N/m), lane by lane."""
        a = ti.sqrt(r_eff * delta)
        return 4.0 / 3.0 * col(law, ES) * a * delta, 2.0 * col(law, ES) * a, 8.0 * col(law, GS) * a

    @ti.func
    def energy(law, r_eff, delta):
        """8/15 E* √R* δ^2.5 (J), one contact."""
        return 8.0 / 15.0 * law[ES] * ti.sqrt(r_eff) * delta ** 2.5

    return SimpleNamespace(spring=spring, energy=energy)


LAW = ContactLaw(
    name="hertz", doc=__doc__, model=True, code=1, exponent=1.5, 
    flags=(("hertz", lambda law: law.model == 1),),
    params=(
        Param("youngs_modulus", "Pa", 7.0e10, "Young's modulus E (hertz); inf for rigid",
              min=0.0, min_open=True, inf=True),
        Param("poisson_ratio", "-", 0.25, "Poisson's ratio ν, -1 < ν < 0.5 (hertz)",
              min=-1.0, max=0.5, min_open=True, max_open=True),
    ),
    columns=(
        Column("e_star", "Pa", "E* of the pair (hertz)", _e_star, key="effective_modulus"),
        Column("g_star", "Pa", "G* of the pair (hertz)", _g_star, key="effective_shear_modulus"),
    ),
    shear_ratio=lambda law: (4.0 * law.g_star, law.e_star),
    stiffness=_stiffness,
    impact_overlap=_impact_overlap,
    kernels=_kernels,
)
