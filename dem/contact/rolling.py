"""Rolling resistance (PFC rrlinear): a rolling spring kr = st R*² (N·m/rad) on the relative
rolling rotation, its moment limited to μr R* Fn (N·m) and keeping only the limited part
when it rolls. A pair takes the smaller μr of its materials. History: the rolling moment
Mr (N·m). Its stiffness does not set the critical step (the shear mode is stiffer).
"""
from types import SimpleNamespace

from .law import Column, ContactLaw, Param, smaller


def _kernels():
    import taichi as ti

    from .lanes import col, dot, norm_sqr, pick, scale
    from .registry import column
    from .response import onto_plane
    MUR = column("rolling_friction")

    @ti.func
    def rolling(law, n, r_eff, fn, st, w_rel, mr, dt):
        """New rolling moment on body i (N·m) and the work its slider dissipated (J), lane by
        lane (w_rel = ω_i − ω_j, rad/s; fn the normal force, N; st the shear stiffness, N/m)."""
        kr = st * r_eff * r_eff
        wb = w_rel - scale(dot(w_rel, n), n)
        mr_old = onto_plane(mr, n)
        mr = mr_old - scale(kr, wb) * dt
        mlim = col(law, MUR) * r_eff * fn
        mrn = ti.sqrt(norm_sqr(mr))
        over = mrn > mlim
        e = fn * 0.0
        if over.any():
            scaled = scale(mlim / ti.max(mrn, 1e-300), mr)
            # as for the slider: work on the rolling spring less what it kept
            rolled = (-0.5 * dot(mr_old + scaled, wb) * dt
                      - 0.5 * (norm_sqr(scaled) - norm_sqr(mr_old)) / ti.max(kr, 1e-300))
            e = ti.select(over & (kr > 0.0), rolled, 0.0)
            mr = pick(over, scaled, mr)
        return mr, e

    @ti.func
    def energy(st, r_eff, mr):
        """Energy in the rolling spring (J), one contact: |Mr|²/(2 kr)."""
        kr = st * r_eff * r_eff
        e = 0.0
        if kr > 0.0:
            e = 0.5 * mr.norm_sqr() / kr
        return e

    return SimpleNamespace(rolling=rolling, energy=energy)


LAW = ContactLaw(
    name="rolling", doc=__doc__,
    params=(Param("rolling_friction", "-", 0.0, "rolling resistance coefficient μr ≥ 0 (PFC rrlinear)", min=0.0),),
    columns=(Column("rolling_friction", "-", "μr of the pair", smaller("rolling_friction"), key="rolling_friction"),),
    history=(("mr", 3, "N·m"),),
    flags=(("rolling", lambda law: law.rolling_friction > 0),),
    kernels=_kernels,
)
