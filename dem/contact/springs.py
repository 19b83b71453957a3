"""The spring models' Taichi functions, dispatched at compile time on the scene's features.

Each spring model (``linear.py``, ``hertz.py``, any model in ``registry.MODELS``) gives
``spring(law, r_eff, delta) → (fe, sn, st)`` and ``energy(law, r_eff, delta)``; a scene
compiles in only the models its pairs use (``Features``), and where it uses several, a
pair's ``model`` column picks its own lane by lane. Column indices come from the registry.
"""
import taichi as ti

from .lanes import col
from .registry import column, cutting_models, used_models

COL_MODEL = column("model")
COL_KN, COL_KS = column("kn"), column("ks")


@ti.func
def spring(law, r_eff, delta, feats: ti.template()):
    """Elastic normal force fe (N), normal tangent stiffness sn and shear stiffness st (N/m)
    of the pair's spring model. One contact (law: a row, r_eff and delta in m) or L lanes
    (law: ncol × L, r_eff and delta L-vectors; see ``lanes``); delta ≥ 0."""
    fe = delta * 0.0
    sn = delta * 0.0
    st = delta * 0.0
    for k, m in ti.static(enumerate(used_models(feats))):
        f1, s1, t1 = m.ti.spring(law, r_eff, delta)
        if ti.static(k == 0):
            fe, sn, st = f1, s1, t1
        else:
            mine = is_model(law, m)
            fe = ti.select(mine, f1, fe)
            sn = ti.select(mine, s1, sn)
            st = ti.select(mine, t1, st)
    return fe, sn, st


@ti.func
def normal_strain_energy(law, r_eff, delta, feats: ti.template()):
    """Energy stored in the pair's normal spring (J), one contact."""
    e = 0.0
    for m in ti.static(used_models(feats)):
        if ti.static(len(used_models(feats)) == 1):
            e = m.ti.energy(law, r_eff, delta)
        elif is_model(law, m):
            e = m.ti.energy(law, r_eff, delta)
    return e


@ti.func
def is_model(law, m: ti.template()):
    """1 in the lanes whose pair uses spring model ``m`` (a law declaration)."""
    return ti.abs(col(law, COL_MODEL) - m.code) < 0.5


@ti.func
def no_tension(law, fn, feats: ti.template()):
    """The spring–dashpot force fn (N) cut off at zero where the pair's spring model says so
    (its ``no_tension``); lane by lane."""
    cut = ti.static(cutting_models(feats))
    if ti.static(len(cut) == len(used_models(feats))):
        fn = ti.max(fn, 0.0)
    else:
        for m in ti.static(cut):
            fn = ti.select(is_model(law, m), ti.max(fn, 0.0), fn)
    return fn
