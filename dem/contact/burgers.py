"""Burgers viscoelastic element: Kelvin (Kk ∥ Ck) in series with Maxwell (Km, Cm).

Force F and displacement u (normal: compression and approach positive; shear: vectors along
the motion of ball a relative to ball b). u = uk + um + F/Km with Kk uk + Ck u̇k = F and
Cm u̇m = F. One step of length dt with displacement increment Δu:

* the Kelvin element is integrated exactly for the step-average force F̄ = (F0 + F1)/2:
  uk1 = uk0 E + β F̄ with E = exp(−Kk dt/Ck), β = (1 − E)/Kk;
* the Maxwell dashpot with the trapezoidal rule: Δum = dt F̄/Cm;
* so F1 = [Δu + F0 (1/Km − β/2 − dt/(2Cm)) + uk0 (1 − E)] / (1/Km + β/2 + dt/(2Cm)).

Both parts are A-stable, exact for a constant force (creep), and the incremental stiffness
1/(1/Km + …) never exceeds Km: the step is limited by the elastic Km alone. An infinite
viscosity removes its dashpot (1/Cm = 0; Kk/Ck = 0); an infinite Kk removes the Kelvin
element (1/Kk = 0, E = 0). Energy: the work F̄·Δu minus the change of ½F²/Km + ½Kk uk² is
what the dashpots dissipate, ≥ 0 in every step.
"""
import math
from types import SimpleNamespace

from .contact_bond import STRENGTHS
from .law import BondKind, Param, taichi_names


def _kernels():
    import taichi as ti

    @ti.func
    def burgers_step(f0, uk0, du, inv_km, inv_kk, rate, inv_cm, dt):
        """New force and Kelvin displacement (scalars or vectors alike)."""
        e = ti.exp(-rate * dt)
        beta = inv_kk * (1.0 - e)
        half = 0.5 * beta + 0.5 * dt * inv_cm
        f1 = (du + f0 * (inv_km - half) + uk0 * (1.0 - e)) / (inv_km + half)
        return f1, kelvin_step(f0, f1, uk0, inv_kk, rate, dt)

    @ti.func
    def kelvin_step(f0, f1, uk0, inv_kk, rate, dt):
        """Kelvin displacement after a step whose force went from f0 to f1."""
        e = ti.exp(-rate * dt)
        return uk0 * e + inv_kk * (1.0 - e) * 0.5 * (f0 + f1)

    return SimpleNamespace(burgers_step=burgers_step, kelvin_step=kelvin_step)


def _element(d: str) -> tuple:
    return (
        Param(f"{d}_kelvin_stiffness", "N/m", None, f"Kelvin spring Kk, {d} (inf: no Kelvin)", min=0.0, min_open=True,
              inf=True, required=True),
        Param(f"{d}_kelvin_viscosity", "N·s/m", None, f"Kelvin dashpot Ck, {d} (inf: none)", min=0.0, min_open=True,
              inf=True, required=True),
        Param(f"{d}_maxwell_stiffness", "N/m", None, f"Maxwell spring Km, {d}", min=0.0, min_open=True, required=True),
        Param(f"{d}_maxwell_viscosity", "N·s/m", None, f"Maxwell dashpot Cm, {d} (inf: none)", min=0.0, min_open=True,
              inf=True, required=True),
    )


LAW = BondKind(
    name="burgers", code=2, doc=__doc__, flag="burgers", replaces_contact=True, kernels=_kernels,
    params=_element("normal") + _element("shear") + (
        Param("friction", "-", math.inf, "shear slider |Fs| ≤ μ·Fn (inf: no slider)", min=0.0, inf=True),
        Param("tension", "-", True, "carry tension (false: cut-off at zero force)", kind="bool"),
    ) + STRENGTHS,
    history=(("bu_fn", 1, "N"), ("bu_ukn", 1, "m"), ("bu_fs", 3, "N"), ("bu_uks", 3, "m")),
)


# the Taichi functions, for ``from .burgers import …`` in the bond pass
__getattr__ = taichi_names(LAW)
