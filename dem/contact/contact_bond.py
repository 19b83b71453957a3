"""Contact bond (PFC linearcbond): the pair's linear springs, extended into tension, no slip.

Sign convention: ``fn`` is compression positive (kn·δ, δ the overlap, negative across a gap);
``xi`` is the shear displacement of ball a relative to ball b at the contact point.
"""
import taichi as ti

from .follow import follow


@ti.func
def contact_bond(kn, ks, delta, n, vt, twist, xi, dt):
    """Normal force fn (N, compression +), shear spring ξ (m) and the force on ball a (N)."""
    xi = follow(xi, n, twist) + vt * dt
    fn = kn * delta
    force = -fn * n - ks * xi
    return fn, xi, force


@ti.func
def contact_bond_energy(kn, ks, delta, xi):
    """Elastic energy (J) of an intact contact bond."""
    return 0.5 * kn * delta * delta + 0.5 * ks * xi.norm_sqr()
