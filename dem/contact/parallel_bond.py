"""Parallel bond (PFC linearpbond): a cemented disc acting in parallel with the contact.

Bond radius R̄ (m), area A = πR̄², I = πR̄⁴/4, J = πR̄⁴/2; stiffnesses per area k̄n, k̄s (Pa/m).
State: normal force ``fn`` (N, TENSION POSITIVE — PFC takes tension negative), shear force
``fs`` (N), twisting moment ``mn`` (N·m, about n) and bending moment ``ms`` (N·m), all as
they act on ball a; n points from ball a to ball b. Increments per step:
ΔF̄n = k̄n A Δ(opening), ΔF̄s = −k̄s A Δus, ΔM̄n = −k̄s J Δθn, ΔM̄s = −k̄n I Δθs, where Δus,
Δθ are the motion of a relative to b. Largest stresses on the disc rim:
σmax = F̄n/A + |M̄s| R̄/I (tension +) and τmax = |F̄s|/A + |M̄n| R̄/J.
"""
import math
from types import SimpleNamespace

from .law import BondKind, Param, taichi_names


def _kernels():
    import taichi as ti

    from .follow import follow

    @ti.func
    def bond_section(rbar):
        """Area A (m²), second moment I (m⁴) and polar moment J (m⁴) of a disc of radius R̄."""
        area = math.pi * rbar * rbar
        inertia = 0.25 * math.pi * rbar ** 4
        return area, inertia, 2.0 * inertia

    @ti.func
    def parallel_bond(fn, fs, mn, ms, n, vn, vt, w_rel, twist, dt, kn, ks, rbar):
        """Advance the bond by one step; returns the new state, the force and moment on ball a,
        and the largest tensile and shear stresses (Pa).

        vn: approach rate of a towards b (m/s); vt: tangential velocity of a's contact point
        relative to b's (m/s); w_rel = ω_a − ω_b (rad/s); twist: mean spin about n over the step.
        """
        area, inertia, polar = bond_section(rbar)
        fs = follow(fs, n, twist)
        ms = follow(ms, n, twist)
        wn = w_rel.dot(n)
        fn += -kn * area * vn * dt
        fs += -ks * area * vt * dt
        mn += -ks * polar * wn * dt
        ms += -kn * inertia * (w_rel - wn * n) * dt
        sigma = fn / area + ms.norm() * rbar / inertia
        tau = fs.norm() / area + ti.abs(mn) * rbar / polar
        return fn, fs, mn, ms, fn * n + fs, mn * n + ms, sigma, tau

    @ti.func
    def parallel_bond_energy(fn, fs, mn, ms, kn, ks, rbar):
        """Elastic energy (J) stored in the bond's four springs."""
        area, inertia, polar = bond_section(rbar)
        return 0.5 * (fn * fn / (kn * area) + fs.norm_sqr() / (ks * area)
                      + mn * mn / (ks * polar) + ms.norm_sqr() / (kn * inertia))

    return SimpleNamespace(bond_section=bond_section, parallel_bond=parallel_bond,
                           parallel_bond_energy=parallel_bond_energy)


LAW = BondKind(
    name="parallel", code=1, doc=__doc__, flag="parallel_bonds", kernels=_kernels,
    params=(
        Param("radius_multiplier", "-", 1.0, "bond radius λ·min(R1, R2), λ > 0", min=0.0, min_open=True),
        Param("bond_normal_stiffness", "Pa/m", None, "normal stiffness per area k̄n", min=0.0, min_open=True,
              required=True),
        Param("bond_shear_stiffness", "Pa/m", None, "shear stiffness per area k̄s", min=0.0, min_open=True,
              required=True),
        Param("tensile_strength", "Pa", math.inf, "σ̄c, breaks when F̄n/A + |M̄s|R̄/I ≥ σ̄c", min=0.0, min_open=True,
              inf=True),
        Param("cohesion", "Pa", math.inf, "τ̄c, breaks when |F̄s|/A + |M̄n|R̄/J ≥ τ̄c", min=0.0, min_open=True, inf=True),
    ),
    history=(("pb_fn", 1, "N"), ("pb_fs", 3, "N"), ("pb_mn", 1, "N·m"), ("pb_ms", 3, "N·m")),
)


# the Taichi functions, for ``from .parallel_bond import …`` in the bond pass
__getattr__ = taichi_names(LAW)
