"""Normal and tangential spring laws: linear and Hertz–Mindlin.

Columns of a pair-law row (see ``dem.materials.PairLaw.COLUMNS``):
0 model, 1 kn (N/m), 2 ks (N/m), 3 E* (Pa), 4 G* (Pa), 5 μ, 6 η (normal dashpot),
7 μr, 8 ηt (shear dashpot), 9 ηt √(kt/kn) (the shear dashpot referred to the normal stiffness).
"""
import taichi as ti

COL_MODEL, COL_KN, COL_KS, COL_ESTAR, COL_GSTAR, COL_MU, COL_ETA, COL_MUR, COL_ETA_T, COL_ETA_TN = range(10)


@ti.func
def spring(law, r_eff, delta, LINEAR: ti.template(), HERTZ: ti.template()):
    """Elastic normal force fe (N), normal tangent stiffness sn and shear stiffness st (N/m).

    Hertz: fe = 4/3 E* √R* δ^1.5, sn = 2 E* √(R* δ), st = 8 G* √(R* δ) (Mindlin, no slip).
    Linear: fe = kn δ, sn = kn, st = ks.
    """
    fe = 0.0
    sn = 0.0
    st = 0.0
    if ti.static(LINEAR and HERTZ):
        if law[COL_MODEL] > 0.5:
            a = ti.sqrt(r_eff * delta)
            fe = 4.0 / 3.0 * law[COL_ESTAR] * a * delta
            sn = 2.0 * law[COL_ESTAR] * a
            st = 8.0 * law[COL_GSTAR] * a
        else:
            fe = law[COL_KN] * delta
            sn = law[COL_KN]
            st = law[COL_KS]
    elif ti.static(HERTZ):
        a = ti.sqrt(r_eff * delta)
        fe = 4.0 / 3.0 * law[COL_ESTAR] * a * delta
        sn = 2.0 * law[COL_ESTAR] * a
        st = 8.0 * law[COL_GSTAR] * a
    else:
        fe = law[COL_KN] * delta
        sn = law[COL_KN]
        st = law[COL_KS]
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
