"""Critical time step estimates (s).

For every ball material (its smallest, lightest ball) and every partner material it can
touch (balls and walls), the stiffest contact mode gives √(m*/sn) in the normal direction
and √(m*/(3.5 st)) in the tangential–rotational one (solid sphere). The pair's spring model
(``dem/contact/``) gives sn and st at an overlap (``stiffness``) and the overlap an impact
reaches (``impact_overlap``; zero for linear springs, whose stiffness is constant; for
Hertz, whose stiffness grows with overlap, at a reference speed: twice the fastest ball,
plus the fastest wall, plus the free-fall speed across the scene).
"""
from __future__ import annotations

import math

import numpy as np

from .model import Model

SPHERE_TANGENTIAL = 3.5


def _mode_step(law, m_eff: float, r_eff: float, delta: float, friction: bool) -> float:
    sn, st = law.law.stiffness(law, r_eff, delta)
    dt = math.sqrt(m_eff / sn)
    if friction and law.friction > 0 and st > 0:
        dt = min(dt, math.sqrt(m_eff / (SPHERE_TANGENTIAL * st)))
    return dt


def reference_speed(model: Model, gravity) -> float:
    """Speed (m/s) at which contacts are assumed to be hit when estimating the step."""
    vb = float(np.linalg.norm(model.velocity, axis=1).max()) if model.n_balls else 0.0
    vw = max([0.0] + [float(np.linalg.norm(v)) for v in model.walls.velocity])
    g = float(np.linalg.norm(gravity))
    lo, hi = model.domain(pad=0.0)
    fall = math.sqrt(2.0 * g * float(np.max(hi - lo))) if g > 0 else 0.0
    return 2.0 * vb + vw + fall


def critical_step(model: Model, gravity, speed: float | None = None) -> float:
    """A-priori critical time step (s) of ``model`` for contacts hit at ``speed`` (m/s)."""
    if model.n_balls == 0:
        return math.inf
    speed = reference_speed(model, gravity) if speed is None else speed
    speed = max(speed, 1e-6)
    table = model.materials
    wall_mats = set(int(m) for m in model.walls.material)
    ball_mats = sorted(set(int(m) for m in model.material))
    best = math.inf
    for a in ball_mats:
        sel = model.material == a
        r, m = float(model.radius[sel].min()), float(model.mass[sel].min())
        for b, is_wall in [(b, False) for b in ball_mats] + [(b, True) for b in sorted(wall_mats)]:
            law = table.laws[a][b]
            if is_wall:
                r_eff, m_eff = r, m
            else:
                sel_b = model.material == b
                rb, mb = float(model.radius[sel_b].min()), float(model.mass[sel_b].min())
                r_eff, m_eff = r * rb / (r + rb), m * mb / (m + mb)
            delta = law.law.impact_overlap(law, m_eff, r_eff, speed)
            best = min(best, _mode_step(law, m_eff, r_eff, delta, model.features.friction))
    return best
