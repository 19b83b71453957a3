"""Full contact response: the pair's spring model with its dashpot (and the model's
tension cut-off), added normal forces (cohesion), the Coulomb tangential spring with history
(``coulomb.py``) and rolling resistance (``rolling.py``). Shared by ball–ball and ball–wall
contacts; which laws it contains is decided at compile time by the scene's ``Features``.

Written for L contacts side by side (``lanes``): per-contact scalars are L-vectors,
3-vectors 3 × L matrices; a single contact is one lane.
"""
import taichi as ti

from . import rolling
from .lanes import scale, dot, norm_sqr, pick, col
from .registry import column, used_addons
from .springs import no_tension, spring

COL_MU, COL_ETA, COL_ETA_TN = column("friction"), column("eta"), column("eta_t_normal")


@ti.func
def onto_plane(h, n):
    """Rotate history vectors h onto the current tangent planes (unit normals n), keeping
    their lengths (3 × L each)."""
    out = h - scale(dot(h, n), n)
    n1sq = norm_sqr(out)
    live = n1sq > 1e-300
    # one root for the length ratio; a vanished projection leaves no history
    ratio = ti.select(live, ti.sqrt(norm_sqr(h) / ti.max(n1sq, 1e-300)), 0.0)
    return scale(ratio, out)


@ti.func
def respond(law, n, delta, r_eff, m_eff, v_rel, v_damp, w_rel, xi, mr, dt, feats: ti.template()):
    """Force on body i (N), rolling moment on i (N·m) and updated histories, lane by lane.

    law: one pair-law row for all lanes, or ncol × L (a row per lane); n: unit normals from
    body i towards body j; delta: overlaps (m) ≥ 0; r_eff (m), m_eff (kg): L-vectors;
    v_rel: velocity of i's contact point minus j's over the step (m/s); v_damp: the same at
    the end of the step, seen by the dashpots (m/s); w_rel: ω_i − ω_j (rad/s);
    xi: tangential spring displacement (m); mr: rolling moment (N·m); dt: s.
    feats: the scene's ``Features`` (the laws compiled in).
    Returns (force_i, moment_i, fn, xi, mr, damping_work, friction_work) per lane, fn the
    repulsive normal force (N) the Coulomb and rolling limits use. The shear dashpot acts
    only while the contact sticks. A lane without contact must be masked by the caller
    (delta = 0 there gives no elastic force, but dashpots may act).
    """
    fe, sn, st = spring(law, r_eff, delta, feats)
    vn = dot(v_rel, n)
    vdn = dot(v_damp, n)
    root_mk = ti.sqrt(m_eff * sn)   # the shear dashpot scales with it too (COL_ETA_TN)
    gn = col(law, COL_ETA) * root_mk
    fn = no_tension(law, fe + gn * vdn, feats)   # the spring model's choice
    # dashpot work (J), ≥ 0 up to the cut-off: the force acts through the kicks around the
    # end of the step, so its work is taken with the end-of-step velocity it was made from
    e_damp = (fn - fe) * vdn * dt
    e_fric = fn * 0.0
    f_net = fn
    for a in ti.static(used_addons(feats, "normal_force")):
        f_net = f_net - a.ti.normal_force(law, r_eff, delta)   # cohesion: tension after the cut-off
    force = -scale(f_net, n)
    moment = n * 0.0
    if ti.static(feats.friction):
        vt = v_rel - scale(vn, n)
        vdt = v_damp - scale(vdn, n)
        xi_old = onto_plane(xi, n)
        du = vt * dt
        xi = xi_old + du
        limit = col(law, COL_MU) * fn
        gt = col(law, COL_ETA_TN) * root_mk
        ft = -scale(st, xi) - scale(gt, vdt)
        slip = norm_sqr(ft) > limit * limit
        e_damp += ti.select(slip, 0.0, gt * dot(vdt, vdt) * dt)
        if slip.any():
            # sliding: elastic force of the trial spring scaled to the Coulomb limit,
            # the dashpot is inactive and the spring keeps only the limited part
            fsn = st * ti.sqrt(norm_sqr(xi))
            keep = ti.select(fsn > 0.0, limit / ti.max(fsn, 1e-300), 0.0)
            new_xi = pick(slip, scale(keep, xi), xi)
            ft = pick(slip, -scale(st, new_xi), ft)
            # the slider dissipates the work done on the spring over the step (mean of its
            # old and new force times the displacement) less what the spring kept; this
            # stays exact when the limit itself drops (a contact unloading while sheared),
            # where limit × slip would miss most of it
            slid = st * (0.5 * dot(xi_old + new_xi, du) - 0.5 * (norm_sqr(new_xi) - norm_sqr(xi_old)))
            e_fric = ti.select(slip, slid, e_fric)
            xi = new_xi
        force += ft
        if ti.static(feats.rolling):
            mr, e_roll = rolling.LAW.ti.rolling(law, n, r_eff, fn, st, w_rel, mr, dt)
            e_fric += e_roll
            moment = mr
    return force, moment, fn, xi, mr, e_damp, e_fric
