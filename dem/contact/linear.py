"""Linear springs: normal force kn δ (N), shear spring ks (N/m), both constant.

A pair's stiffnesses are its materials' in series, k = k1 k2 / (k1 + k2) (N/m; an
infinite one is rigid), or the ``[[pairs]]`` values. The critical step is √(m*/kn).
"""
import math
from types import SimpleNamespace

from ..errors import ConfigError
from .law import Column, ContactLaw, Param, series


def _stiff(name, key):
    rule = series(key)

    def mix(a, b, pair, given):
        k = rule(a, b, pair, given)
        if not (k > 0 and math.isfinite(k)):
            raise ConfigError(f"pairs[{a.name},{b.name}].{key}", k,
                              "must be finite and > 0 (N/m): two rigid linear materials cannot touch")
        return k
    return mix


def _kernels():
    import taichi as ti

    from .lanes import col
    from .registry import column
    KN, KS = column("kn"), column("ks")

    @ti.func
    def spring(law, r_eff, delta):
        """fe = kn δ (N), sn = kn, st = ks (N/m), lane by lane."""
        return col(law, KN) * delta, delta * 0.0 + col(law, KN), delta * 0.0 + col(law, KS)

    @ti.func
    def energy(law, r_eff, delta):
        """kn δ²/2 (J), one contact."""
        return 0.5 * law[KN] * delta * delta

    return SimpleNamespace(spring=spring, energy=energy)


LAW = ContactLaw(
    name="linear", doc=__doc__, model=True, code=0, exponent=1.0, 
    flags=(("linear", lambda law: law.model == 0),),
    params=(
        Param("normal_stiffness", "N/m", 1.0e6, "normal spring stiffness kn (linear; in series per pair)",
              min=0.0, min_open=True, inf=True),
        Param("shear_stiffness", "N/m", 1.0e6, "shear spring stiffness ks (linear; in series per pair)",
              min=0.0, min_open=True, inf=True),
    ),
    columns=(
        Column("kn", "N/m", "kn of the pair (linear)", _stiff("kn", "normal_stiffness"), key="normal_stiffness"),
        Column("ks", "N/m", "ks of the pair (linear)", _stiff("ks", "shear_stiffness"), key="shear_stiffness"),
    ),
    shear_ratio=lambda law: (law.ks, law.kn),
    stiffness=lambda law, r_eff, delta: (law.kn, law.ks),
    impact_overlap=lambda law, m_eff, r_eff, speed: 0.0,
    kernels=_kernels,
)
