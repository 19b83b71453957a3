"""Short-range cohesion (LIGGGHTS ``cohesion sjkr``): a pull between touching bodies
proportional to their contact area,

    F_coh = k_coh · A,   A = π a² = π R* δ   (N; a² = R* δ the Hertz contact radius),

k_coh the cohesion energy density (J/m³ = N/m², material key ``cohesion_energy_density``),
R* the effective radius (m) and δ the overlap (m). It acts only while the bodies overlap
(δ > 0, so it vanishes smoothly as they part) and is added after the spring model's
no-tension cut-off, so the contact carries tension; the Coulomb and rolling limits use the
repulsive part. Its potential is U = −½ π k_coh R* δ² (J, in the strain energy). With the
Hertz law the net normal force 4/3 E* √R* δ^1.5 − π k_coh R* δ is most tensile at
√δ* = π k_coh √R* / (2 E*), so a quasi-static pull separates the bodies at the pull-off force

    F_po = π³ k_coh³ R*² / (12 E*²)   (N).

(With linear springs the net force (kn − π k_coh R*) δ has no pull-off: cohesion then only
softens the contact.) A pair takes √(k1 k2) of its materials (zero if either is zero). It
does not shorten the critical step (it softens the contact). The restitution calibration of
the dashpot does not include it.
"""
import math
from types import SimpleNamespace

from .law import Column, ContactLaw, Param, geometric


def pull_off_force(k_coh: float, r_eff: float, e_star: float) -> float:
    """Hertz pull-off force (N) of a cohesive contact: π³ k³ R*² / (12 E*²)."""
    return math.pi ** 3 * k_coh ** 3 * r_eff ** 2 / (12.0 * e_star ** 2)


def _kernels():
    import taichi as ti

    from .lanes import col
    from .registry import column
    K = column("k_coh")

    @ti.func
    def normal_force(law, r_eff, delta):
        """Cohesive pull π k_coh R* δ (N, tension positive), lane by lane."""
        return math.pi * col(law, K) * r_eff * delta

    @ti.func
    def energy(law, r_eff, delta):
        """−½ π k_coh R* δ² (J), one contact."""
        return -0.5 * math.pi * law[K] * r_eff * delta * delta

    return SimpleNamespace(normal_force=normal_force, energy=energy)


LAW = ContactLaw(
    name="cohesion", doc=__doc__,
    params=(Param("cohesion_energy_density", "J/m³", 0.0,
                  "cohesion k_coh ≥ 0: a pull k_coh·π R* δ while touching (LIGGGHTS sjkr; pair: √(k1 k2))",
                  min=0.0),),
    columns=(Column("k_coh", "J/m³", "k_coh of the pair", geometric("cohesion_energy_density"),
                    key="cohesion_energy_density"),),
    flags=(("cohesion", lambda law: law.k_coh > 0),),
    kernels=_kernels,
)
