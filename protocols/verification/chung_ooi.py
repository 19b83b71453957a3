r"""Reference solutions for the eight Chung & Ooi (2011) DEM verification tests.

Y.C. Chung, J.Y. Ooi, "Benchmark tests for verifying discrete element modelling codes
at particle impact level", Granular Matter 13 (2011) 643-656, doi 10.1007/s10035-011-0277-0.

Everything is SI: m, s, kg, Pa, N, rad/s; angles are given in degrees where the name says
``_deg``.  Only numpy and scipy are used (no Taichi), so the module can be imported by
tests and by post-processing code without starting the engine.

Contents
--------
1. ``MATERIALS`` (the engine's ``dem.materials.Material``: youngs_modulus, poisson_ratio,
   density) and ``TESTS`` (``ChungOoiTest``: radius,
   speeds, mu, e, the swept input, what the wall is, sources), plus ``wall_material``.
2. Hertz theory: ``hertz_normal`` (peak overlap, peak force, contact duration) and
   ``hertz_history`` (force-time and force-overlap curves by ODE integration).
3. Rigid-body oblique impact theory with Coulomb friction and normal restitution:
   ``rigid_impact`` (general 3-D, two spheres or sphere-plane), ``sphere_plane_impact``
   and ``sphere_sphere_impact`` (planar scalar wrappers).
4. Per test ``theory_testN(...)`` and ``measure_testN(...)`` returning dicts with the same
   keys, ``pre_state_testN`` (initial velocities in the frame below, for setting up a
   simulation) and ``compare`` (an assert helper).

Frame and sign conventions (used everywhere in this module)
-----------------------------------------------------------
Sphere-plane (tests 2-6)::

              z = n  (outward normal of the plane)
              ^
              |        .-----.
              |      /    G    \        v_t > 0 : centre moves in +x
              |     |     o-----|--> v_t
              |      \         /        omega_y > 0 : turns CLOCKWISE in this view,
              |        '--C--'                        i.e. forward ("top") spin
     =========+===========*=================> x = t   plane z = 0, C = contact point
             (y = z cross x points INTO the page; b = n x t = +y is the spin axis)

  * Pre-impact normal velocity of the centre is ``v_z = -v_n`` with the approach speed
    ``v_n > 0``; the rebound speed is ``v_n' = +v_z' = e v_n``.
  * Contact point C is at ``-R n`` from the centre, so its velocity (the *slip*) is
    ``s = v_x - R omega_y``.  Rolling without slip on the plane is ``v_x = R omega_y``:
    **positive omega_y is forward rolling for positive v_t.**
  * A friction impulse opposing s > 0 points in -x and *increases* omega_y.
  * The paper's figures (as reproduced by Kratos and pysph) show spins in a 2-D frame
    x right, y = normal up, omega about z out of the page (counter-clockwise positive).
    There forward spin is negative: ``omega_paper = -omega_y``.  Keys ending in ``_paper`` use that sign, so
    e.g. test 4's post-impact spin comes out as the paper's -750...0 rad/s curve.

Sphere-sphere (tests 1, 7, 8): the same picture with the plane replaced by sphere 2
below sphere 1.  ``n`` is the unit vector from the centre of sphere 2 to the centre of
sphere 1 (+z), ``t`` = +x, spin axis ``b = n x t`` = +y.  The contact point is at
``-R1 n`` from centre 1 and ``+R2 n`` from centre 2, so the relative contact velocity is
``s = (v1_t - R1 w1_b) - (v2_t + R2 w2_b)`` and the approach speed is
``v_n = v2_n - v1_n > 0``.  All measure functions take an optional ``frame=(n, t)`` so a
simulation set up along other axes can be post-processed without rotating data.

Rigid-body oblique impact theory
--------------------------------
Solid spheres (I = k m R^2, k = 2/5), instantaneous impulse at the contact point, no
tangential compliance, Coulomb friction mu and Newton normal restitution e.
With ``1/m* = 1/m1 + 1/m2`` the normal impulse on sphere 1 is ``P_n = m* (1+e) v_n``
(it passes through both centres, so it applies no torque), and a tangential impulse
``P_t`` changes the slip by ``P_t (1/m1 (1+1/k1) + 1/m2 (1+1/k2)) = (7/2) P_t / m*``.
Hence, for two solid spheres of any radii and masses exactly as for a sphere on an
immovable plane (m2 = R2 = inf):

* sliding throughout the impact iff ``|s| >= (7/2) mu (1+e) v_n``;
  then ``P_t = -mu P_n s/|s|`` and ``s' = s - (7/2) mu (1+e) v_n s/|s|``;
* otherwise the contact sticks (rolls) before separation: ``P_t = -(2/7) m* s`` and
  ``s' = 0``.

Both branches give the same result at the threshold (continuity).  Sphere-plane closed
forms (k = 2/5): sliding ``v_t' = v_t - mu(1+e) v_n``,
``R omega_y' = R omega_y + (5/2) mu (1+e) v_n``; sticking ``v_t' = v_t - (2/7) s``,
``R omega_y' = R omega_y + (5/7) s``.  Angular momentum about the contact point
``m R v_x + I omega_y`` is conserved (the impulse acts at that point); for two spheres
total linear and angular momentum are conserved; kinetic energy never increases for
0 <= e <= 1.

What the rigid theory can and cannot be compared with: a DEM contact law with a
tangential spring (Mindlin-Deresiewicz, or a linear spring + Coulomb cap) reproduces the
rigid theory *exactly only in the gross-sliding regime* (the tangential force is mu F_n
throughout).  In the sticking regime the tangential compliance lets the contact velocity
reverse (Maw, Barber & Fawcett 1976): the paper's own curves there are DEM results, and
differ from rigid theory (e.g. test 4 e_t 0.62-0.95 instead of 5/7, test 6 beta up to
+0.11 / down to -0.34 instead of 0, test 5 gross sliding starting near Psi ~ 4-5 instead
of 7).  Every ``theory_testN`` for tests 4-8 therefore also returns ``sliding`` (bool);
compare a simulation with ``rtol=0.02`` on ``sliding`` points, and expect deviations of
the above size elsewhere unless the contact law has no tangential compliance.

Normalised quantities (definitions as in the paper; checked against Kratos' digitised
copies of the paper's curves, see the self-tests)
-------------------------------------------------------------------------------------
Test 4 (V = 3.9 m/s at incidence theta from the normal; v_t = V sin theta,
v_n = V cos theta, no initial spin):
  ``e_t = v_t'/v_t`` (tangential restitution of the *centre*: Kratos and YADE use the
  centre and the paper's curve is 1 - mu(1+e)/tan(theta) in the sliding range, which
  only the centre definition gives), ``rebound_angle_deg = atan(s'/v_n')`` (of the
  *contact point*, as Kratos and YADE; the paper's curve goes negative, which the centre
  rebound angle cannot; the centre angle is returned too as
  ``rebound_angle_centre_deg``), ``omega_paper`` = post-impact spin (rad/s, paper sign).
Test 5 (v_n = 5 m/s, v_t swept, no spin, e = 1):
  ``psi_in = v_t/(mu v_n)`` (normalised incident angle), ``psi_recoil = s'/(mu v_n')``
  (normalised recoil angle of the contact point), ``spin_norm_paper = R omega_paper'/(mu v_n)``.
  With e = 1 these equal Thornton's Psi1 = 2 v_t/(mu (1+e) v_n) and
  Psi2 = 2 s'/(mu (1+e) v_n) (also returned as ``psi1``, ``psi2``).  Rigid theory:
  sliding for psi1 >= 7, then psi2 = psi1 - 7 and spin_norm_paper = -(5/2)(1+e) = -5.
Test 6 (v_n = 0.2 m/s, no tangential centre velocity, contact-point speed
v_s = v_n tan(theta) given by an initial *spin* omega_y = -v_s/R):
  ``chi = (7/2) mu (1+e) v_n / v_s``, ``beta = -s'/s`` (tangential restitution of the
  contact point; -1 = unchanged, 0 = stops, > 0 = reverses), ``tan_incident = s/v_n``,
  ``tan_recoil = s'/v_n'``; plus ``v_t_post`` and ``omega_b_post``.
  Rigid theory: sliding iff chi <= 1, beta = chi - 1; sticking beta = 0.
Test 7 (two identical spheres, each at 0.2 m/s towards the other, spins of equal magnitude
and *opposite vectors*, w1_b = +omega, w2_b = -omega, as Kratos and pysph set it up):
  the contact points then move together, the slip is zero, so the rigid (and elastic)
  result is ``v_t1_post = 0`` and ``omega1_post = omega`` (unchanged), v_n' = e 0.2.  Kratos'
  reference for the paper's figure is exactly omega' = omega and it checks v_t' against
  zero with an absolute error.  This test catches sign errors of the omega x r term.
  ``theory_test7(spin_sense="same")`` gives the non-trivial slipping variant (not in the
  paper).
Test 8 (sphere of R = 0.1 m at 0.2 m/s with spin, as in test 6, onto a sphere of 5R at
rest and 1000 times denser, m2/m1 = 125000): the same outputs as test 6; the rigid theory
depends on the masses only through m*, so it equals test 6 to ~1e-5.  Its paper cases A
and B differ in properties the rigid theory does not see (pysph reads them as different
shear moduli); both have the same rigid reference.

Sources and where they disagree (the choice made is stated next to each value):
Kratos DEMApplication (Chung_Ooi_class.py, DEM_benchmarks_class.py, Materials*.json and
paper_data/*.dat digitised from the paper), YADE scripts Test1-4.py (Angelidakis, Chareyre,
Caulk 2023), pysph dem examples (chung test 4, 5, 7, 8).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Mapping, Optional

import numpy as np
from scipy.integrate import solve_ivp
from scipy.special import beta as _beta_fn

from dem.materials import Material   # the engine's material (numpy only; no Taichi)

# ---------------------------------------------------------------------------------------
# Materials
# ---------------------------------------------------------------------------------------


def _elastic(name: str, E: float, nu: float, rho: float) -> Material:
    """The engine's Hertz material with the paper's Young's modulus E (Pa), Poisson ratio nu
    and density rho (kg/m^3); friction and restitution are set per test (``TESTS``)."""
    return Material(name, model="hertz", youngs_modulus=E, poisson_ratio=nu, density=rho)


MATERIALS: dict[str, Material] = {
    # test 1 (Kratos, YADE Test1.py, pysph)
    "glass": _elastic("glass", 4.8e10, 0.20, 2800.0),
    "limestone": _elastic("limestone", 2.0e10, 0.25, 2500.0),
    # test 2: Kratos Materials2.json and YADE Test2.py both use nu = 0.30, rho = 2699;
    # tests 4, 6, 8 use the paper's other Al alloy entry nu = 0.33, rho = 2700 (YADE Test4.py,
    # pysph tests 4 and 8).  The stiffness difference (2 % in E*) is inside all tolerances.
    "al_alloy_test2": _elastic("al_alloy_test2", 7.0e10, 0.30, 2699.0),
    "mg_alloy": _elastic("mg_alloy", 4.0e10, 0.35, 1800.0),
    # tests 3 and 4
    "al_oxide": _elastic("al_oxide", 3.8e11, 0.23, 4000.0),
    "cast_iron": _elastic("cast_iron", 1.0e11, 0.25, 7000.0),
    "al_alloy": _elastic("al_alloy", 7.0e10, 0.33, 2700.0),
    # test 5 (pysph chung test 5)
    "steel": _elastic("steel", 2.08e11, 0.30, 7850.0),
    "polyethylene": _elastic("polyethylene", 1.0e9, 0.40, 1400.0),
    # tests 6 and 8 (pysph test 8)
    "nylon": _elastic("nylon", 2.5e9, 0.40, 1000.0),
    # test 7 (pysph test 7; note pysph's Al alloy there has E = 7e11, a typo for 7e10)
    "copper": _elastic("copper", 1.2e11, 0.35, 8900.0),
}


def wall_material(sphere: Material | str) -> Material:
    """The plane of tests 2-6: rigid (E = inf) with the sphere's nu and rho.

    The paper calls it a rigid plane.  Kratos gives the plane E = 7e20 Pa (rigid for all
    purposes), YADE gives it the sphere's material with E x 1000 (E* 0.1 % below the rigid
    value), pysph gives it the sphere's material unchanged (an elastic half-space, which
    halves E* for same materials).  The paper's test 2 force-overlap curve (as digitised in
    Kratos' paper_data) matches E* = E/(1 - nu^2), i.e. the rigid plane, and not the
    elastic one; the rigid-body results of tests 4-6 do not depend on it at all.
    """
    m = MATERIALS[sphere] if isinstance(sphere, str) else sphere
    return dataclasses.replace(m, name=m.name + "_rigid_plane", youngs_modulus=np.inf)


def sphere_mass(radius, rho):
    """Mass of a solid sphere (kg)."""
    return rho * 4.0 / 3.0 * np.pi * np.asarray(radius, dtype=float) ** 3


# ---------------------------------------------------------------------------------------
# Test specifications
# ---------------------------------------------------------------------------------------

_ANGLES_5_85 = np.arange(5.0, 86.0, 5.0)  # 17 incidences 5, 10, ..., 85 degrees


@dataclass(frozen=True)
class ChungOoiTest:
    """Inputs of one Chung & Ooi test.

    ``radius`` is the (first) sphere's radius; ``radius2`` the second sphere's (None for a
    plane).  ``v1`` is the speed of sphere 1 towards the contact, ``v2`` that of body 2
    (0 for the plane).  ``sweep`` is the swept input (name and unit in ``sweep_name``).
    """

    number: int
    title: str
    materials: tuple
    radius: float
    radius2: Optional[float]
    wall: str
    v1: float
    v2: float
    mu: float
    e: float
    sweep_name: str
    sweep: Optional[np.ndarray]
    compare: str
    density_ratio2: float = 1.0
    extra: Mapping = field(default_factory=dict)
    sources: str = ""


TESTS: dict[int, ChungOoiTest] = {
    1: ChungOoiTest(
        1, "Elastic normal impact of two identical spheres",
        ("glass", "limestone"), radius=0.010, radius2=0.010,
        wall="sphere 2: identical sphere (same material), head-on",
        v1=10.0, v2=10.0,  # each sphere at 10 m/s towards the other: approach speed 20 m/s
        mu=0.0, e=1.0, sweep_name="none", sweep=None,
        compare="force-overlap, force-time; peak force, peak overlap, duration vs Hertz",
        sources="Kratos Benchmark1 (+-10 m/s), YADE Test1.py (+-10 m/s, mu irrelevant)",
    ),
    2: ChungOoiTest(
        2, "Elastic normal impact of a sphere with a rigid plane",
        ("al_alloy_test2", "mg_alloy"), radius=0.10, radius2=None,
        wall="rigid plane (E = inf); see wall_material",
        v1=0.2, v2=0.0, mu=0.0, e=1.0, sweep_name="none", sweep=None,
        compare="force-overlap, force-time; peak force, peak overlap, duration vs Hertz",
        sources="Kratos Benchmark2 (plane E = 7e20), YADE Test2.py (plane E x 1000)",
    ),
    3: ChungOoiTest(
        3, "Normal contact with different coefficients of restitution",
        ("al_oxide", "cast_iron"), radius=0.0025, radius2=None,
        wall="rigid plane (E = inf)",
        v1=3.9, v2=0.0, mu=0.0, e=np.nan,
        sweep_name="input restitution e (-)", sweep=np.linspace(0.0, 1.0, 6),
        compare="rebound/impact normal speed ratio equals the input e",
        sources="Kratos Benchmark3 (e = 0, 0.2, ..., 1), YADE Test3.py (0.2 ... 1.0)",
    ),
    4: ChungOoiTest(
        4, "Oblique impact of a sphere with a rigid plane, constant speed, varying incidence",
        ("al_oxide", "al_alloy"), radius=0.0025, radius2=None,
        wall="rigid plane (E = inf)",
        v1=3.9, v2=0.0, mu=0.092, e=0.98,
        # the 13 incidences of the paper's curves (Kratos paper_data); Kratos runs 5..85 by 5
        sweep_name="incident angle from the normal (deg); v_t = V sin, v_n = V cos",
        sweep=np.array([5, 10, 15, 20, 25, 30, 35, 40, 50, 60, 70, 80, 85], dtype=float),
        compare="e_t = v_t'/v_t (centre), contact-point rebound angle, post-impact spin",
        extra={"speed": 3.9},
        sources="Kratos Benchmark4 + Materials4.json, YADE Test4.py, pysph test 4",
    ),
    5: ChungOoiTest(
        5, "Oblique impact with a rigid plane, constant normal speed, varying tangential speed",
        ("steel", "polyethylene"), radius=1.0e-5, radius2=None,
        wall="rigid plane (E = inf); pysph uses an elastic wall of the same material",
        v1=5.0, v2=0.0,
        # mu = 0.3 (Kratos Benchmark5, pysph test 5).  e = 1 (pysph en = 1; the paper's
        # saturated spin r w'/(mu v_n) = -5.0 equals -(5/2)(1+e) only for e = 1).
        mu=0.3, e=1.0,
        # tangential speeds behind the paper's plotted points (Psi = v_t/(mu v_n) = 0.067 ...
        # 20, read from Kratos' digitisation); pysph sweeps 0.1 ... 70 m/s.
        sweep_name="tangential centre speed v_t (m/s)",
        sweep=np.array([0.1, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.5, 5.0, 6.0, 7.5, 9.0,
                        15.0, 30.0]),
        compare="psi_recoil = s'/(mu v_n') and R w'/(mu v_n) vs psi_in = v_t/(mu v_n)",
        sources="Kratos Benchmark5, pysph test 5",
    ),
    6: ChungOoiTest(
        6, "Impact of a spinning sphere with a rigid plane, constant normal speed",
        ("al_alloy", "nylon"), radius=0.10, radius2=None,
        wall="rigid plane (E = inf)",
        v1=0.2, v2=0.0, mu=0.4, e=0.5,
        sweep_name="incidence (deg) of the contact point: v_s = v_n tan, spin w_y = -v_s/R "
                   "(0.175 ... 22.9 rad/s), centre tangential velocity 0",
        sweep=_ANGLES_5_85,
        compare="beta = -s'/s vs chi = 3.5 mu (1+e) v_n/v_s; tan recoil vs tan incidence",
        sources="Kratos Benchmark6",
    ),
    7: ChungOoiTest(
        7, "Impact of two identical spheres, constant normal speed, opposite spins",
        ("al_alloy", "copper"), radius=0.10, radius2=0.10,
        wall="sphere 2: identical sphere, head-on, spin vector opposite to sphere 1's",
        v1=0.2, v2=0.2, mu=0.4, e=0.5,
        sweep_name="incidence (deg): spin magnitude w = (v/R) tan = 0.175 ... 22.9 rad/s",
        sweep=_ANGLES_5_85,
        compare="post-impact tangential centre velocity (0) and spin (= initial) vs w",
        sources="Kratos Benchmark7 (+ paper_data graph2 = identity), pysph test 7",
    ),
    8: ChungOoiTest(
        8, "Impact of two differently sized spheres, constant normal speed, varying spin",
        ("al_alloy", "nylon"), radius=0.10, radius2=0.50,
        wall="sphere 2: radius 5R, same E and nu, 1000 x denser, initially at rest",
        v1=0.2, v2=0.0, mu=0.4, e=0.5, density_ratio2=1000.0,
        sweep_name="incidence (deg) of the contact point as in test 6",
        sweep=_ANGLES_5_85,
        compare="as test 6 (paper cases A and B; same rigid-body reference)",
        sources="Kratos Benchmark8 (only sphere 1 moves), pysph test 8 (rho2 = 1000 rho1)",
    ),
}


# ---------------------------------------------------------------------------------------
# Hertz theory
# ---------------------------------------------------------------------------------------

#: t_c = HERTZ_DURATION_COEFF * delta_max / v, the exact Hertz integral
#: 2 * int_0^1 dx / sqrt(1 - x^(5/2)) = (4/5) B(2/5, 1/2) = 2.94328 ...
HERTZ_DURATION_COEFF = 0.8 * float(_beta_fn(0.4, 0.5))
#: the same in the form t_c = c (m*^2 / (R* E*^2 v))^(1/5): c = 2.94328 (15/16)^(2/5) = 2.86827;
#: the commonly quoted 2.87 is this number rounded (0.06 % high).
HERTZ_DURATION_COEFF_MRE = HERTZ_DURATION_COEFF * (15.0 / 16.0) ** 0.4


def _harmonic(a, b):
    """1/(1/a + 1/b) with inf allowed (1/inf = 0)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return 1.0 / (1.0 / a + 1.0 / b)


def effective_modulus(E1, nu1, E2, nu2):
    """E* = 1 / ((1 - nu1^2)/E1 + (1 - nu2^2)/E2); E2 = inf for a rigid body."""
    return 1.0 / ((1.0 - np.asarray(nu1) ** 2) / np.asarray(E1, dtype=float)
                  + (1.0 - np.asarray(nu2) ** 2) / np.asarray(E2, dtype=float))


def hertz_normal(E1, nu1, E2, nu2, R1, R2, m1, m2, v):
    """Elastic Hertz impact at relative approach speed v (m/s).

    Use R2 = inf and m2 = inf for a plane, E2 = inf for a rigid body.  Returns a dict of
    floats/arrays: ``peak_overlap`` (m) = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5),
    ``peak_force`` (N) = 4/3 E* sqrt(R*) delta^(3/2), ``duration`` (s) = 2.9433 delta/v
    (exact; compare simulations with this one), ``duration_rounded`` (s) =
    2.87 (m*^2/(R* E*^2 v))^(1/5) (the usual rounded form, 0.06 % high), and
    ``E_star``, ``R_star``, ``m_star``.
    """
    E_star = effective_modulus(E1, nu1, E2, nu2)
    R_star = _harmonic(R1, R2)
    m_star = _harmonic(m1, m2)
    v = np.asarray(v, dtype=float)
    k = 4.0 / 3.0 * E_star * np.sqrt(R_star)
    delta = (15.0 * m_star * v ** 2 / (16.0 * E_star * np.sqrt(R_star))) ** 0.4
    return {
        "peak_overlap": delta,
        "peak_force": k * delta ** 1.5,
        "duration": HERTZ_DURATION_COEFF * delta / v,
        "duration_rounded": 2.87 * (m_star ** 2 / (R_star * E_star ** 2 * v)) ** 0.2,
        "E_star": E_star,
        "R_star": R_star,
        "m_star": m_star,
    }


def hertz_history(E_star, R_star, m_star, v, n=401):
    """Force-time and force-overlap curves of an undamped Hertz impact.

    Integrates m* delta'' = -4/3 E* sqrt(R*) delta^(3/2), delta(0) = 0, delta'(0) = v, to
    separation.  Returns dict(t, overlap, force, duration) with n samples over the contact.
    """
    k = 4.0 / 3.0 * E_star * np.sqrt(R_star)
    d_max = (15.0 * m_star * v ** 2 / (16.0 * E_star * np.sqrt(R_star))) ** 0.4
    t_c = HERTZ_DURATION_COEFF * d_max / v

    def rhs(_t, y):
        return [y[1], -k * max(y[0], 0.0) ** 1.5 / m_star]

    def separated(_t, y):
        return y[0]

    separated.terminal = True
    separated.direction = -1
    sol = solve_ivp(rhs, (0.0, 2.0 * t_c), [0.0, v], method="DOP853", rtol=1e-11,
                    atol=1e-14 * max(d_max, 1e-300), events=separated, dense_output=True)
    t_end = float(sol.t_events[0][0]) if sol.t_events[0].size else float(sol.t[-1])
    t = np.linspace(0.0, t_end, n)
    d = np.clip(sol.sol(t)[0], 0.0, None)
    return {"t": t, "overlap": d, "force": k * d ** 1.5, "duration": t_end}


def contact_metrics(t, overlap, force=None):
    """Peak overlap, peak force and contact duration from sampled histories.

    ``overlap`` may be clipped at 0 outside contact or be a signed overlap (negative =
    gap).  The start and end of contact are the zeros of the straight line through the
    two samples either side of the crossing when the outside sample is negative, otherwise
    of the line through the first (last) two in-contact samples: near both ends the Hertz
    overlap is linear in time (delta'' ~ delta^1.5 -> 0), so this is accurate to a small
    fraction of the sampling interval.  Returns dict(peak_overlap, peak_force (nan if
    force is None), duration).
    """
    t = np.asarray(t, dtype=float)
    d = np.asarray(overlap, dtype=float)
    on = np.flatnonzero(d > 0.0)
    if on.size < 2:
        raise ValueError("fewer than two samples in contact in the given history")
    i0, i1 = on[0], on[-1]

    def zero_of_line(ia, ib):
        return t[ia] - d[ia] * (t[ib] - t[ia]) / (d[ib] - d[ia])

    if i0 > 0 and d[i0 - 1] < 0.0:
        start = zero_of_line(i0 - 1, i0)
    else:
        start = zero_of_line(i0, i0 + 1) if d[i0 + 1] != d[i0] else t[i0]
        start = max(start, t[i0 - 1]) if i0 > 0 else start
    if i1 < d.size - 1 and d[i1 + 1] < 0.0:
        end = zero_of_line(i1, i1 + 1)
    else:
        end = zero_of_line(i1 - 1, i1) if d[i1 - 1] != d[i1] else t[i1]
        end = min(end, t[i1 + 1]) if i1 < d.size - 1 else end
    return {
        "peak_overlap": float(d.max()),
        "peak_force": float(np.max(force)) if force is not None else float("nan"),
        "duration": float(end - start),
    }


# ---------------------------------------------------------------------------------------
# Rigid-body impact theory
# ---------------------------------------------------------------------------------------

_N0 = np.array([0.0, 0.0, 1.0])
_T0 = np.array([1.0, 0.0, 0.0])
DEFAULT_FRAME = (_N0, _T0)  # (n, t); spin axis b = n x t = +y


def _inv(x):
    """1/x elementwise with 1/inf = 0 (no warnings)."""
    x = np.asarray(x, dtype=float)
    return np.where(np.isinf(x), 0.0, 1.0 / np.where(np.isinf(x), 1.0, x))


def _finite_or_zero(x):
    x = np.asarray(x, dtype=float)
    return np.where(np.isfinite(x), x, 0.0)


def rigid_impact(n, v1, w1, v2, w2, R1, R2, m1, m2, mu, e, k1=0.4, k2=0.4):
    """Rigid-body impact of sphere 1 on body 2 with Coulomb friction and restitution.

    Parameters (broadcast; vectors have a trailing axis of 3):
      n      unit normal from body 2's centre to sphere 1's centre (plane: its outward
             normal); the contact point is at -R1 n from centre 1 and +R2 n from centre 2.
      v1, w1, v2, w2   pre-impact centre velocities and angular velocities.
      R1, R2, m1, m2   radii and masses; body 2 = plane: R2 = m2 = inf (w2 must be 0).
      mu, e  friction coefficient and normal coefficient of restitution (0 <= e <= 1).
      k1, k2 I = k m R^2 (2/5 for solid spheres).
    Returns dict: v1, w1, v2, w2 (post-impact), impulse (on sphere 1), slip_pre, slip_post
    (relative contact velocity vectors, tangential part), approach (v_n > 0), sliding
    (bool: slides throughout), regime ("sliding" / "sticking").
    """
    n = np.asarray(n, dtype=float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    v1, w1, v2, w2 = (np.asarray(a, dtype=float) for a in (v1, w1, v2, w2))
    inv_m1, inv_m2 = _inv(m1), _inv(m2)
    # R/I = 1/(k m R): angular velocity change per unit of (n x impulse); 0 for a plane
    rI1 = _inv(np.asarray(k1) * np.asarray(m1, dtype=float) * np.asarray(R1, dtype=float))
    rI2 = _inv(np.asarray(k2) * np.asarray(m2, dtype=float) * np.asarray(R2, dtype=float))
    R1f = np.asarray(R1, dtype=float)[..., None]
    R2f = _finite_or_zero(R2)[..., None]

    g = (v1 - R1f * np.cross(w1, n)) - (v2 + R2f * np.cross(w2, n))
    g_n = np.sum(g * n, axis=-1)
    approach = -g_n
    if np.any(approach <= 0.0):
        raise ValueError("bodies are not approaching (v_n must be > 0)")
    g_t = g - g_n[..., None] * n
    slip = np.linalg.norm(g_t, axis=-1)

    A = inv_m1 + inv_m2  # normal compliance 1/m*
    B = inv_m1 * (1.0 + 1.0 / np.asarray(k1)) + inv_m2 * (1.0 + 1.0 / np.asarray(k2))
    p_n = (1.0 + np.asarray(e, dtype=float)) * approach / A
    limit = np.asarray(mu, dtype=float) * B * p_n  # slip change if sliding throughout
    sliding = slip >= limit
    safe_slip = np.where(slip > 0.0, slip, 1.0)
    p_t_slide = -(np.asarray(mu, dtype=float) * p_n / safe_slip)[..., None] * g_t
    p_t_stick = -g_t / B[..., None]
    P = p_n[..., None] * n + np.where(sliding[..., None], p_t_slide, p_t_stick)

    nxP = np.cross(n, P)
    out_v1 = v1 + P * inv_m1[..., None]
    out_v2 = v2 - P * inv_m2[..., None]
    out_w1 = w1 - nxP * rI1[..., None]
    out_w2 = w2 - nxP * rI2[..., None]
    g_post = (out_v1 - R1f * np.cross(out_w1, n)) - (out_v2 + R2f * np.cross(out_w2, n))
    g_post_t = g_post - np.sum(g_post * n, axis=-1)[..., None] * n
    return {
        "v1": out_v1, "w1": out_w1, "v2": out_v2, "w2": out_w2,
        "impulse": P, "slip_pre": g_t, "slip_post": g_post_t, "approach": approach,
        "sliding": sliding, "regime": np.where(sliding, "sliding", "sticking"),
    }


def _vec_t_n(t_comp, n_comp, frame=DEFAULT_FRAME):
    n, t = (np.asarray(a, dtype=float) for a in frame)
    return (np.asarray(t_comp, dtype=float)[..., None] * t
            + np.asarray(n_comp, dtype=float)[..., None] * n)


def _vec_b(b_comp, frame=DEFAULT_FRAME):
    n, t = (np.asarray(a, dtype=float) for a in frame)
    return np.asarray(b_comp, dtype=float)[..., None] * np.cross(n, t)


def _components(vec, frame=DEFAULT_FRAME):
    """(t, n, b) components of vectors in the frame (n, t, b = n x t)."""
    n, t = (np.asarray(a, dtype=float) for a in frame)
    vec = np.asarray(vec, dtype=float)
    return vec @ t, vec @ n, vec @ np.cross(n, t)


def sphere_plane_impact(v_n, v_t, omega, R, mu, e, k=0.4):
    """Rigid-body sphere-plane impact in the module frame (normal +z, motion +x, spin +y).

    v_n: approach speed (> 0; the centre moves at v_z = -v_n); v_t: centre velocity along
    +x; omega: spin about +y (positive = forward spin for v_t > 0; contact-point slip
    s = v_t - R omega).  Returns dict(v_t, v_n (rebound speed = e v_n, > 0 away from the
    plane), omega, slip_pre, slip_post, sliding, regime).  Sliding throughout iff
    |s| >= (1 + 1/k) mu (1+e) v_n, i.e. (7/2) mu (1+e) v_n for a solid sphere.
    """
    v_n, v_t, omega = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (v_n, v_t, omega)))
    zero = np.zeros_like(v_n)
    r = rigid_impact(_N0, _vec_t_n(v_t, -v_n), _vec_b(omega), _vec_t_n(zero, zero),
                     _vec_b(zero), R, np.inf, 1.0, np.inf, mu, e, k1=k)
    vt, vn, _ = _components(r["v1"])
    _, _, wb = _components(r["w1"])
    return {
        "v_t": vt, "v_n": vn, "omega": wb,
        "slip_pre": _components(r["slip_pre"])[0], "slip_post": _components(r["slip_post"])[0],
        "sliding": r["sliding"], "regime": r["regime"],
    }


def sphere_sphere_impact(v1_t, v1_n, w1, v2_t, v2_n, w2, R1, R2, m1, m2, mu, e, k1=0.4, k2=0.4):
    """Planar rigid-body impact of two spheres in the module frame.

    Components along t (+x), n (+z, from centre 2 to centre 1) and spins about b (+y).
    Approach speed v_n = v2_n - v1_n must be > 0.  Relative contact slip
    s = (v1_t - R1 w1) - (v2_t + R2 w2).  Returns dict with post-impact v1_t, v1_n, w1,
    v2_t, v2_n, w2, slip_pre, slip_post, sliding, regime.
    """
    arrs = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (v1_t, v1_n, w1, v2_t, v2_n, w2)))
    v1_t, v1_n, w1, v2_t, v2_n, w2 = arrs
    r = rigid_impact(_N0, _vec_t_n(v1_t, v1_n), _vec_b(w1), _vec_t_n(v2_t, v2_n), _vec_b(w2),
                     R1, R2, m1, m2, mu, e, k1=k1, k2=k2)
    a_t, a_n, _ = _components(r["v1"])
    b_t, b_n, _ = _components(r["v2"])
    return {
        "v1_t": a_t, "v1_n": a_n, "w1": _components(r["w1"])[2],
        "v2_t": b_t, "v2_n": b_n, "w2": _components(r["w2"])[2],
        "slip_pre": _components(r["slip_pre"])[0], "slip_post": _components(r["slip_post"])[0],
        "sliding": r["sliding"], "regime": r["regime"],
    }


# ---------------------------------------------------------------------------------------
# Pre-impact states (module frame) and the normalised quantities
# ---------------------------------------------------------------------------------------
# A "state" is a dict with "v" and "omega" (arrays (..., 3)) for sphere-plane tests, and
# "v1", "omega1", "v2", "omega2" for the two-sphere tests.  Pass frame=(n, t) to the
# measure functions when the simulation uses other axes.


def _spec(number, material):
    spec = TESTS[number]
    mat = MATERIALS[material if material is not None else spec.materials[0]]
    return spec, mat


def _rigid_post_plane(pre, R, mu, e, frame=DEFAULT_FRAME):
    n = np.asarray(frame[0], dtype=float)
    zero = np.zeros_like(np.asarray(pre["v"], dtype=float))
    r = rigid_impact(n, pre["v"], pre["omega"], zero, zero, R, np.inf, 1.0, np.inf, mu, e)
    return {"v": r["v1"], "omega": r["w1"]}, r


def _plane_kinematics(state, R, frame):
    v_t, v_n, _ = _components(state["v"], frame)
    _, _, w_b = _components(state["omega"], frame)
    return v_t, v_n, w_b, v_t - R * w_b  # last: contact-point slip


def _two_sphere_kinematics(state, R1, R2, frame):
    v1_t, v1_n, _ = _components(state["v1"], frame)
    v2_t, v2_n, _ = _components(state["v2"], frame)
    w1_b = _components(state["omega1"], frame)[2]
    w2_b = _components(state["omega2"], frame)[2]
    slip = (v1_t - R1 * w1_b) - (v2_t + R2 * w2_b)
    return v1_t, v1_n, w1_b, v2_t, v2_n, w2_b, slip


# --- test 1 and 2: Hertz ------------------------------------------------------------


def theory_test1(material="glass"):
    """Hertz reference of test 1 for 'glass' or 'limestone' (approach speed 2 x 10 m/s)."""
    spec, m = _spec(1, material)
    mass = float(sphere_mass(spec.radius, m.density))
    return hertz_normal(m.youngs_modulus, m.poisson_ratio, m.youngs_modulus, m.poisson_ratio, spec.radius,
                        spec.radius2, mass, mass, spec.v1 + spec.v2)


def theory_test2(material="al_alloy_test2"):
    """Hertz reference of test 2 for 'al_alloy_test2' or 'mg_alloy' on a rigid plane."""
    spec, m = _spec(2, material)
    w = wall_material(m)
    mass = float(sphere_mass(spec.radius, m.density))
    return hertz_normal(m.youngs_modulus, m.poisson_ratio, w.youngs_modulus, w.poisson_ratio, spec.radius, np.inf,
                        mass, np.inf, spec.v1)


def measure_test1(t, overlap, force=None):
    """Peak overlap (m), peak force (N) and duration (s) from a simulated history."""
    return contact_metrics(t, overlap, force)


measure_test2 = measure_test1


# --- test 3: restitution -----------------------------------------------------------


def theory_test3(e=None):
    """Rebound/impact normal speed ratio for the input restitution values (default sweep)."""
    e = TESTS[3].sweep if e is None else np.asarray(e, dtype=float)
    return {"restitution": np.asarray(e, dtype=float).copy()}


def pre_state_test3(speed=3.9, frame=DEFAULT_FRAME, count=1):
    return {"v": np.repeat(_vec_t_n(0.0, -speed, frame)[None, :], count, axis=0),
            "omega": np.zeros((count, 3))}


def measure_test3(pre, post, frame=DEFAULT_FRAME):
    """restitution = -(post normal velocity)/(pre normal velocity) of the centre."""
    _, vn0, _ = _components(pre["v"], frame)
    _, vn1, _ = _components(post["v"], frame)
    return {"restitution": -vn1 / vn0}


# --- test 4 --------------------------------------------------------------------------


def pre_state_test4(theta_deg=None, speed=None, frame=DEFAULT_FRAME):
    """v = V (sin theta, 0, -cos theta) in (t, b, n) terms, no spin."""
    spec = TESTS[4]
    th = np.radians(spec.sweep if theta_deg is None else np.asarray(theta_deg, dtype=float))
    V = spec.extra["speed"] if speed is None else speed
    return {"v": _vec_t_n(V * np.sin(th), -V * np.cos(th), frame), "omega": _vec_b(0.0 * th, frame)}


def measure_test4(pre, post, R=None, frame=DEFAULT_FRAME):
    """Test 4 quantities from pre/post states of the sphere.

    theta_deg (incidence from the normal), e_t = v_t'/v_t (centre), rebound_angle_deg =
    atan(s'/v_n') (contact point), rebound_angle_centre_deg = atan(v_t'/v_n'),
    omega_paper (rad/s, paper sign = -omega_b), omega_b_post (module sign).
    """
    R = TESTS[4].radius if R is None else R
    vt0, vn0, _, _ = _plane_kinematics(pre, R, frame)
    vt1, vn1, wb1, s1 = _plane_kinematics(post, R, frame)
    return {
        "theta_deg": np.degrees(np.arctan2(vt0, -vn0)),
        "e_t": vt1 / vt0,
        "rebound_angle_deg": np.degrees(np.arctan2(s1, vn1)),
        "rebound_angle_centre_deg": np.degrees(np.arctan2(vt1, vn1)),
        "omega_paper": -wb1,
        "omega_b_post": wb1,
    }


def theory_test4(theta_deg=None, material=None, speed=None, mu=None, e=None, R=None):
    """Rigid-body reference of test 4.  The rigid theory does not depend on the material
    (E, nu, rho); ``material`` is accepted for symmetry with the simulation set-up."""
    spec, _ = _spec(4, material)
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    R = spec.radius if R is None else R
    pre = pre_state_test4(theta_deg, speed)
    post, r = _rigid_post_plane(pre, R, mu, e)
    out = measure_test4(pre, post, R)
    out["sliding"] = r["sliding"]
    return out


# --- test 5 --------------------------------------------------------------------------


def pre_state_test5(v_t=None, v_n=None, frame=DEFAULT_FRAME):
    spec = TESTS[5]
    v_t = spec.sweep if v_t is None else np.asarray(v_t, dtype=float)
    v_n = spec.v1 if v_n is None else v_n
    return {"v": _vec_t_n(v_t, -v_n * np.ones_like(v_t), frame), "omega": _vec_b(0.0 * v_t, frame)}


def measure_test5(pre, post, R=None, mu=None, e=None, frame=DEFAULT_FRAME):
    """psi_in = v_t/(mu v_n), psi_recoil = s'/(mu v_n'), spin_norm_paper = -R w_b'/(mu v_n),
    psi1 = 2 v_t/(mu (1+e) v_n), psi2 = 2 s'/(mu (1+e) v_n) (Thornton; e = the input)."""
    spec = TESTS[5]
    R = spec.radius if R is None else R
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    vt0, vn0, _, s0 = _plane_kinematics(pre, R, frame)
    _, vn1, wb1, s1 = _plane_kinematics(post, R, frame)
    vn = -vn0
    return {
        "psi_in": s0 / (mu * vn),
        "psi_recoil": s1 / (mu * vn1),
        "spin_norm_paper": -R * wb1 / (mu * vn),
        "psi1": 2.0 * s0 / (mu * (1.0 + e) * vn),
        "psi2": 2.0 * s1 / (mu * (1.0 + e) * vn),
    }


def theory_test5(v_t=None, material=None, v_n=None, mu=None, e=None, R=None):
    """Rigid-body reference of test 5 (material-independent)."""
    spec, _ = _spec(5, material)
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    R = spec.radius if R is None else R
    pre = pre_state_test5(v_t, v_n)
    post, r = _rigid_post_plane(pre, R, mu, e)
    out = measure_test5(pre, post, R, mu, e)
    out["sliding"] = r["sliding"]
    return out


# --- test 6 --------------------------------------------------------------------------


def pre_state_test6(theta_deg=None, v_n=None, R=None, frame=DEFAULT_FRAME):
    """Centre v = -v_n n, spin w_b = -v_s/R with v_s = v_n tan(theta) (slip +v_s along t)."""
    spec = TESTS[6]
    th = np.radians(spec.sweep if theta_deg is None else np.asarray(theta_deg, dtype=float))
    v_n = spec.v1 if v_n is None else v_n
    R = spec.radius if R is None else R
    v_s = v_n * np.tan(th)
    return {"v": _vec_t_n(0.0 * th, -v_n * np.ones_like(th), frame), "omega": _vec_b(-v_s / R, frame)}


def _beta_outputs(s0, vn0, s1, vn1, mu, e):
    return {
        "chi": 3.5 * mu * (1.0 + e) * vn0 / s0,
        "tan_incident": s0 / vn0,
        "beta": -s1 / s0,
        "tan_recoil": s1 / vn1,
    }


def measure_test6(pre, post, R=None, mu=None, e=None, frame=DEFAULT_FRAME):
    """chi = 3.5 mu (1+e) v_n/s, beta = -s'/s, tan_incident = s/v_n, tan_recoil = s'/v_n',
    v_t_post (centre, m/s), omega_b_post (rad/s, module sign)."""
    spec = TESTS[6]
    R = spec.radius if R is None else R
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    _, vn0, _, s0 = _plane_kinematics(pre, R, frame)
    vt1, vn1, wb1, s1 = _plane_kinematics(post, R, frame)
    out = _beta_outputs(s0, -vn0, s1, vn1, mu, e)
    out.update({"v_t_post": vt1, "omega_b_post": wb1})
    return out


def theory_test6(theta_deg=None, material=None, v_n=None, mu=None, e=None, R=None):
    """Rigid-body reference of test 6 (material-independent)."""
    spec, _ = _spec(6, material)
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    R = spec.radius if R is None else R
    pre = pre_state_test6(theta_deg, v_n, R)
    post, r = _rigid_post_plane(pre, R, mu, e)
    out = measure_test6(pre, post, R, mu, e)
    out["sliding"] = r["sliding"]
    return out


# --- tests 7 and 8: two spheres ----------------------------------------------------


def _rigid_post_two(pre, R1, R2, m1, m2, mu, e, frame=DEFAULT_FRAME):
    n = np.asarray(frame[0], dtype=float)
    r = rigid_impact(n, pre["v1"], pre["omega1"], pre["v2"], pre["omega2"], R1, R2, m1, m2, mu, e)
    return {"v1": r["v1"], "omega1": r["w1"], "v2": r["v2"], "omega2": r["w2"]}, r


def pre_state_test7(theta_deg=None, speed=None, R=None, spin_sense="opposite", frame=DEFAULT_FRAME):
    """Sphere 1 (upper, centre at +n side) moves at -speed n with w1_b = +w; sphere 2 at
    +speed n with w2_b = -w (spin_sense="opposite", the paper's set-up) or +w ("same");
    w = (speed/R) tan(theta)."""
    spec = TESTS[7]
    th = np.radians(spec.sweep if theta_deg is None else np.asarray(theta_deg, dtype=float))
    speed = spec.v1 if speed is None else speed
    R = spec.radius if R is None else R
    w = speed / R * np.tan(th)
    sign2 = {"opposite": -1.0, "same": 1.0}[spin_sense]
    one = np.ones_like(th)
    return {"v1": _vec_t_n(0.0 * th, -speed * one, frame), "omega1": _vec_b(w, frame),
            "v2": _vec_t_n(0.0 * th, speed * one, frame), "omega2": _vec_b(sign2 * w, frame)}


def measure_test7(pre, post, R=None, frame=DEFAULT_FRAME):
    """omega_pre (sphere 1's initial spin w1_b, the abscissa), v_t1_post, omega1_post,
    v_n1_post (sphere 1: tangential, spin, normal; module sign), the same for sphere 2,
    and slip_post (relative contact-point tangential velocity)."""
    R = TESTS[7].radius if R is None else R
    w1_pre = _components(pre["omega1"], frame)[2]
    v1t, v1n, w1b, v2t, v2n, w2b, s1 = _two_sphere_kinematics(post, R, R, frame)
    return {"omega_pre": w1_pre, "v_t1_post": v1t, "omega1_post": w1b, "v_n1_post": v1n,
            "v_t2_post": v2t, "omega2_post": w2b, "v_n2_post": v2n, "slip_post": s1}


def theory_test7(theta_deg=None, material=None, speed=None, mu=None, e=None, R=None,
                 spin_sense="opposite"):
    """Rigid-body reference of test 7.  With the paper's opposite spins the slip is zero:
    v_t' = 0, spins unchanged, v_n' = e v."""
    spec, mat = _spec(7, material)
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    R = spec.radius if R is None else R
    m = float(sphere_mass(R, mat.density))
    pre = pre_state_test7(theta_deg, speed, R, spin_sense)
    post, r = _rigid_post_two(pre, R, R, m, m, mu, e)
    out = measure_test7(pre, post, R)
    out["sliding"] = r["sliding"]  # False (no slip at all) for the paper's opposite spins
    return out


def pre_state_test8(theta_deg=None, v_n=None, R1=None, frame=DEFAULT_FRAME):
    """Sphere 1 (small, upper) moves at -v_n n with w1_b = -v_s/R1, v_s = v_n tan(theta);
    sphere 2 (radius 5 R1, below) at rest."""
    spec = TESTS[8]
    th = np.radians(spec.sweep if theta_deg is None else np.asarray(theta_deg, dtype=float))
    v_n = spec.v1 if v_n is None else v_n
    R1 = spec.radius if R1 is None else R1
    v_s = v_n * np.tan(th)
    zero = 0.0 * th
    return {"v1": _vec_t_n(zero, -v_n * np.ones_like(th), frame), "omega1": _vec_b(-v_s / R1, frame),
            "v2": _vec_t_n(zero, zero, frame), "omega2": _vec_b(zero, frame)}


def measure_test8(pre, post, R1=None, R2=None, mu=None, e=None, frame=DEFAULT_FRAME):
    """As test 6 but with relative quantities: s = relative contact-point slip,
    v_n = relative approach speed, v_n' = relative separation speed; v_t_post and
    omega_b_post are sphere 1's."""
    spec = TESTS[8]
    R1 = spec.radius if R1 is None else R1
    R2 = spec.radius2 if R2 is None else R2
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    _, v1n0, _, _, v2n0, _, s0 = _two_sphere_kinematics(pre, R1, R2, frame)
    v1t, v1n1, w1b, _, v2n1, _, s1 = _two_sphere_kinematics(post, R1, R2, frame)
    out = _beta_outputs(s0, v2n0 - v1n0, s1, v1n1 - v2n1, mu, e)
    out.update({"v_t_post": v1t, "omega_b_post": w1b})
    return out


def theory_test8(theta_deg=None, material=None, v_n=None, mu=None, e=None, R1=None,
                 radius_ratio=None, density_ratio=None):
    """Rigid-body reference of test 8 (depends on the material only through m2/m1 = 125000)."""
    spec, mat = _spec(8, material)
    mu = spec.mu if mu is None else mu
    e = spec.e if e is None else e
    R1 = spec.radius if R1 is None else R1
    R2 = R1 * (spec.radius2 / spec.radius if radius_ratio is None else radius_ratio)
    rho2 = mat.density * (spec.density_ratio2 if density_ratio is None else density_ratio)
    m1, m2 = float(sphere_mass(R1, mat.density)), float(sphere_mass(R2, rho2))
    pre = pre_state_test8(theta_deg, v_n, R1)
    post, r = _rigid_post_two(pre, R1, R2, m1, m2, mu, e)
    out = measure_test8(pre, post, R1, R2, mu, e)
    out["sliding"] = r["sliding"]
    return out


# ---------------------------------------------------------------------------------------
# Comparison helper
# ---------------------------------------------------------------------------------------


def compare(measured, theory, keys=None, rtol=0.02, atol=0.0, sliding_only=False):
    """Assert measured ~ theory key by key (np.allclose semantics); returns the max
    relative error per key.  ``sliding_only`` restricts to theory["sliding"] points."""
    keys = [k for k in theory if k not in ("sliding", "regime")] if keys is None else keys
    mask = np.asarray(theory["sliding"]) if sliding_only else None
    errors = {}
    for k in keys:
        a = np.asarray(measured[k], dtype=float)
        b = np.asarray(theory[k], dtype=float)
        if mask is not None:
            a, b = a[mask], b[mask]
        ok = np.isclose(a, b, rtol=rtol, atol=atol)
        scale = np.where(b != 0.0, np.abs(b), 1.0)
        errors[k] = float(np.max(np.abs(a - b) / scale)) if a.size else 0.0
        if not np.all(ok):
            bad = np.flatnonzero(~ok)
            raise AssertionError(f"{k}: measured {a[bad]} vs theory {b[bad]} (rtol={rtol}, atol={atol})")
    return errors
