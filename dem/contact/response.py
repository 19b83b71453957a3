"""Full contact response: spring–dashpot normal force, Coulomb tangential spring with
history, and rolling resistance (PFC rrlinear). Shared by ball–ball and ball–wall contacts.
"""
import taichi as ti

from .springs import spring, COL_MU, COL_ETA, COL_MUR, COL_ETA_TN


@ti.func
def onto_plane(h, n):
    """Rotate a history vector onto the current tangent plane, keeping its length."""
    out = h - h.dot(n) * n
    n1sq = out.norm_sqr()
    if n1sq > 1e-300:
        out *= ti.sqrt(h.norm_sqr() / n1sq)   # one root for the length ratio
    else:
        out = out * 0.0
    return out


@ti.func
def respond(law, n, delta, r_eff, m_eff, v_rel, v_damp, w_rel, xi, mr, dt,
            LINEAR: ti.template(), HERTZ: ti.template(), FRICTION: ti.template(),
            ROLLING: ti.template()):
    """Force on body i (N), rolling moment on i (N·m) and updated histories.

    n: unit normal from body i towards body j; delta: overlap (m) > 0;
    v_rel: velocity of i's contact point minus j's over the step (m/s); v_damp: the same at
    the end of the step, seen by the dashpots (m/s); w_rel: ω_i − ω_j (rad/s);
    xi: tangential spring displacement (m); mr: rolling moment (N·m); dt: s.
    Returns (force_i, moment_i, fn, xi, mr, damping_work, friction_work).
    The shear dashpot acts only while the contact sticks.
    """
    fe, sn, st = spring(law, r_eff, delta, LINEAR, HERTZ)
    eta = law[COL_ETA]
    vn = v_rel.dot(n)
    vdn = v_damp.dot(n)
    root_mk = ti.sqrt(m_eff * sn)   # the shear dashpot scales with it too (COL_ETA_TN)
    gn = eta * root_mk
    fn = ti.max(fe + gn * vdn, 0.0)         # no tension across a frictional contact
    # dashpot work (J), ≥ 0 up to the cut-off: the force acts through the kicks around the
    # end of the step, so its work is taken with the end-of-step velocity it was made from
    e_damp = (fn - fe) * vdn * dt
    e_fric = 0.0
    force = -fn * n
    moment = ti.Vector([0.0, 0.0, 0.0])
    if ti.static(FRICTION):
        vt = v_rel - vn * n
        vdt = v_damp - vdn * n
        xi_old = onto_plane(xi, n)
        du = vt * dt
        xi = xi_old + du
        limit = law[COL_MU] * fn
        gt = law[COL_ETA_TN] * root_mk
        ft = -st * xi - gt * vdt
        if ft.norm_sqr() <= limit * limit:
            e_damp += gt * vdt.dot(vdt) * dt
        else:
            # sliding: elastic force of the trial spring scaled to the Coulomb limit,
            # the dashpot is inactive and the spring keeps only the limited part
            fs = -st * xi
            fsn = fs.norm()
            ft = ft * 0.0
            new_xi = xi * 0.0
            if fsn > 0.0:
                ft = fs * (limit / fsn)
                new_xi = xi * (limit / fsn)
            # the slider dissipates the work done on the spring over the step (mean of its
            # old and new force times the displacement) less what the spring kept; this
            # stays exact when the limit itself drops (a contact unloading while sheared),
            # where limit × slip would miss most of it
            e_fric = st * (0.5 * (xi_old + new_xi).dot(du) - 0.5 * (new_xi.norm_sqr() - xi_old.norm_sqr()))
            xi = new_xi
        force += ft
        if ti.static(ROLLING):
            kr = st * r_eff * r_eff
            wb = w_rel - w_rel.dot(n) * n
            mr_old = onto_plane(mr, n)
            mr = mr_old - kr * wb * dt
            mlim = law[COL_MUR] * r_eff * fn
            mrn = mr.norm()
            if mrn > mlim:
                scaled = mr * (mlim / mrn)
                if kr > 0.0:
                    # as for the slider: work on the rolling spring less what it kept
                    e_fric += (-0.5 * (mr_old + scaled).dot(wb) * dt
                               - 0.5 * (scaled.norm_sqr() - mr_old.norm_sqr()) / kr)
                mr = scaled
            moment = mr
    return force, moment, fn, xi, mr, e_damp, e_fric
