"""Contact bond (PFC linearcbond): the pair's linear springs, extended into tension, no slip.

While intact it replaces the ordinary contact of its pair: normal force kn·δ (N; δ the
overlap, m, negative across a gap) and a shear spring ks·ξ (N) without slip, kn and ks the
pair's linear stiffnesses (N/m). It breaks when the tensile force reaches
``normal_strength`` or the shear force ``shear_strength`` (N; inf: never); the ordinary
contact then takes over with the bond's shear spring. Its elastic energy is
½ kn δ² + ½ ks |ξ|² (J); its springs are the pair's, so the critical step is the contact's.

Sign convention: ``fn`` is compression positive; ``xi`` is the shear displacement of ball a
relative to ball b at the contact point.
"""
from types import SimpleNamespace

from .law import BondKind, Param, taichi_names


def _kernels():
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

    return SimpleNamespace(contact_bond=contact_bond, contact_bond_energy=contact_bond_energy)


STRENGTHS = (
    Param("normal_strength", "N", float("inf"), "tensile force that breaks the bond", min=0.0, min_open=True, inf=True),
    Param("shear_strength", "N", float("inf"), "shear force that breaks the bond", min=0.0, min_open=True, inf=True),
)

LAW = BondKind(name="contact", code=0, doc=__doc__, params=STRENGTHS, history=(("cb_xi", 3, "m"),),
               flag="contact_bonds", replaces_contact=True, kernels=_kernels)


# the Taichi functions, for ``from .contact_bond import …`` in the bond pass
__getattr__ = taichi_names(LAW)
