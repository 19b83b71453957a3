"""Normal and tangential spring laws: linear and Hertz–Mindlin.

Columns of a pair-law row (see ``dem.materials.PairLaw.COLUMNS``):
0 model, 1 kn (N/m), 2 ks (N/m), 3 E* (Pa), 4 G* (Pa), 5 μ, 6 η (normal dashpot),
7 μr, 8 ηt (shear dashpot), 9 ηt √(kt/kn) (the shear dashpot referred to the normal stiffness).
"""
import taichi as ti

from .lanes import col

COL_MODEL, COL_KN, COL_KS, COL_ESTAR, COL_GSTAR, COL_MU, COL_ETA, COL_MUR, COL_ETA_T, COL_ETA_TN = range(10)


@ti.func
def spring(law, r_eff, delta, LINEAR: ti.template(), HERTZ: ti.template()):
    """Elastic normal force fe (N), normal tangent stiffness sn and shear stiffness st (N/m).

    Hertz: fe = 4/3 E* √R* δ^1.5, sn = 2 E* √(R* δ), st = 8 G* √(R* δ) (Mindlin, no slip).
    Linear: fe = kn δ, sn = kn, st = ks. One contact (law: a row, r_eff and delta in m) or
    L lanes (law: ncol × L, r_eff and delta L-vectors; see ``lanes``); delta ≥ 0.
    """
    fe = delta * 0.0
    sn = delta * 0.0
    st = delta * 0.0
    if ti.static(HERTZ):
        a = ti.sqrt(r_eff * delta)
        fe = 4.0 / 3.0 * col(law, COL_ESTAR) * a * delta
        sn = 2.0 * col(law, COL_ESTAR) * a
        st = 8.0 * col(law, COL_GSTAR) * a
    if ti.static(LINEAR and HERTZ):
        hertz = col(law, COL_MODEL) > 0.5
        fe = ti.select(hertz, fe, col(law, COL_KN) * delta)
        sn = ti.select(hertz, sn, col(law, COL_KN))
        st = ti.select(hertz, st, col(law, COL_KS))
    elif ti.static(not HERTZ):
        fe = col(law, COL_KN) * delta
        sn = delta * 0.0 + col(law, COL_KN)
        st = delta * 0.0 + col(law, COL_KS)
    return fe, sn, st


@ti.func
def normal_strain_energy(law, r_eff, delta, LINEAR: ti.template(), HERTZ: ti.template()):
    """Energy stored in the normal spring (J): 8/15 E* √R* δ^2.5 (Hertz) or kn δ²/2 (linear)."""
    e = 0.0
    if ti.static(LINEAR and HERTZ):
        if law[COL_MODEL] > 0.5:
            e = 8.0 / 15.0 * law[COL_ESTAR] * ti.sqrt(r_eff) * delta ** 2.5
        else:
            e = 0.5 * law[COL_KN] * delta * delta
    elif ti.static(HERTZ):
        e = 8.0 / 15.0 * law[COL_ESTAR] * ti.sqrt(r_eff) * delta ** 2.5
    else:
        e = 0.5 * law[COL_KN] * delta * delta
    return e
