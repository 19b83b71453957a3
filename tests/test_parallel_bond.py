"""Parallel bonds (PFC linearpbond): static response, strength and break mode, moment–rotation
stiffness, and a bonded cantilever chain against its analytic solution.

Ball 0 is a clamp: a ball a billion times denser, so its motion under the loads stays below
1e-9 of the displacements measured. The balls are 1e-4 R apart, so the ordinary linear
contact never engages and the bond alone carries the load.
"""
import math

import numpy as np
import pytest

from dem import Material, SceneBuilder, Settings, Simulation

R = 0.01                     # ball radius (m)
GAP = 1e-4 * R               # surface gap (m)
KN, KS = 2.0e10, 1.0e10      # k̄n, k̄s (Pa/m)
A, I, J = math.pi * R ** 2, math.pi * R ** 4 / 4, math.pi * R ** 4 / 2
ARM = R + 0.5 * GAP          # centre → bond centre (m)


def _chain(n, loads, sigma=math.inf, tau=math.inf, spin=None, record=(), damping=0.7, safety=0.3):
    """n balls along x (ball 0 the clamp), bonded in a chain; loads: {ball: force (N)}."""
    b = SceneBuilder()
    b.add_material(Material("clamp", model="linear", density=2.6e12, normal_stiffness=1e6, shear_stiffness=1e6,
                            friction=0.5))
    b.add_material(Material("rock", model="linear", density=2600.0, normal_stiffness=1e6, shear_stiffness=1e6,
                            friction=0.5))
    for k in range(n):
        w = spin if (spin is not None and k == n - 1) else (0, 0, 0)
        b.add_ball(R, [k * (2 * R + GAP), 0, 0], angular_velocity=w, material="clamp" if k == 0 else "rock",
                   force=loads.get(k, (0, 0, 0)))
    b.add_bonds("parallel", gap=2 * GAP, bond_normal_stiffness=KN, bond_shear_stiffness=KS,
                tensile_strength=sigma, cohesion=tau)
    return Simulation(b.finalize(), Settings(gravity=(0, 0, 0), local_damping=damping, safety=safety,
                                             body_forces=True), record=list(record))


def _displacement(sim, k, axis):
    x0 = k * (2 * R + GAP) if axis == 0 else 0.0
    return sim.ball_vector(k, "position")[axis] - x0


def test_tension_below_strength_holds_with_the_analytic_stretch():
    """A tensile force F = ½ σ̄c A stretches the bond by F/(k̄n A) (within 1 %) and it holds."""
    sigma = 2.0e6
    F = 0.5 * sigma * A
    sim = _chain(2, {1: (F, 0, 0)}, sigma=sigma, tau=sigma)
    sim.run(steps=6000)
    u = _displacement(sim, 1, 0)
    assert sim.bond_figures()["intact"] == 1
    assert abs(u / (F / (KN * A)) - 1) < 0.01


def test_shear_below_strength_holds_with_the_analytic_displacement():
    """A shear force F at the centre of ball 1: the bond carries F and the moment F·arm, so
    the centre moves F/(k̄s A) + arm² F/(k̄n I) (shear spring plus rigid rotation), 1 %."""
    F = 5.0
    sim = _chain(2, {1: (0, F, 0)})
    sim.run(steps=12000)
    expect = F / (KS * A) + ARM ** 2 * F / (KN * I)
    assert abs(_displacement(sim, 1, 1) / expect - 1) < 0.01
    m = sim.engine.bond_arrays()["moment"][0]
    assert abs(abs(m[2]) / (F * ARM) - 1) < 0.01


def _ramp_to_break(sim, ball, direction, f_start, f_end, steps, every=20):
    """Raise the force on ``ball`` linearly (slowly against the bond's period, so the
    response is quasi-static); the force (N) applied when the bond broke."""
    seen = {}

    def ramp(s):
        if s.bond_figures()["broken"] and "f" not in seen:
            seen["f"] = s._applied
            return True
        f = f_start + (f_end - f_start) * min(s.step_count / steps, 1.0)
        s._applied = f
        s.set_body_force(ball, np.asarray(direction, float) * f)
        return False
    sim._applied = f_start
    sim.run(steps=steps, callback=ramp, callback_every=every)
    return seen.get("f")


@pytest.mark.slow   # the default-run budget; default run: the shear break at cohesion × area
def test_tensile_break_at_strength_times_area():
    """Slowly pulled apart, the bond breaks in tension at σ̄c A (within 1 %), its force and
    moment vanish, and the released strain energy is booked."""
    sigma = 2.0e6
    sim = _chain(2, {}, sigma=sigma, tau=10 * sigma, record=["energy:bond_break"])
    f = _ramp_to_break(sim, 1, (1, 0, 0), 0.0, 1.1 * sigma * A, 20000)
    assert f is not None and abs(f / (sigma * A) - 1) < 0.01
    bd = sim.engine.bond_arrays()
    assert bd["state"][0] == 1 and sim.bond_figures()["broken_tension"] == 1
    assert np.all(bd["force"][0] == 0) and np.all(bd["moment"][0] == 0)
    assert sim.energies()["bond_break"] > 0


def test_shear_break_at_cohesion_times_area():
    """Sheared (with σ̄c high enough that the bending stress 4F/A stays below it), the bond
    breaks in shear at τ̄c A (within 1 %) and the mode is recorded."""
    tau = 1.0e6
    sim = _chain(2, {}, sigma=10 * tau, tau=tau)
    f = _ramp_to_break(sim, 1, (0, 1, 0), 0.0, 1.1 * tau * A, 30000)
    assert f is not None and abs(f / (tau * A) - 1) < 0.01
    assert sim.bond_figures() == {"count": 1, "intact": 0, "broken": 1, "broken_tension": 0, "broken_shear": 1}


def _moment_rotation(spin, axis, steps=600, chunk=5):
    """Free oscillation of ball 1 spun about ``axis`` against the clamp: the bond moment
    on ball 1 against its rotation angle (trapezoid integral of the recorded ω)."""
    sim = _chain(2, {}, spin=spin, damping=0.0, safety=0.1, record=["ball:1:angular_velocity"])
    col = f"ball:1:angular_velocity:{'xyz'[axis]}"
    th, mom = [], []
    for _ in range(steps // chunk):
        sim.run(steps=chunk)
        w = sim.history.column(col)
        th.append(float(np.trapezoid(w, dx=sim.dt)))
        mom.append(-float(sim.engine.bond_arrays()["moment"][0][axis]))   # on ball 1
    return sim, np.array(th), np.array(mom)


def test_twist_moment_rotation_is_ks_J():
    """Twist: M̄n = −k̄s J θn (slope of moment against rotation within 1 %); the oscillation
    period matches 2π √(I_ball / (k̄s J))."""
    sim, th, mom = _moment_rotation((50.0, 0, 0), 0, steps=2000)
    slope = np.polyfit(th, mom, 1)[0]
    assert abs(-slope / (KS * J) - 1) < 0.01
    w = sim.history.column("ball:1:angular_velocity:x")
    t = sim.history.column("time")
    down = np.flatnonzero((w[:-1] > 0) & (w[1:] <= 0))
    period = float(np.mean(np.diff(t[down]))) if len(down) > 1 else 2 * (t[down[0]])
    i_ball = 0.4 * float(sim.model.mass[1]) * R ** 2
    assert abs(period / (2 * math.pi * math.sqrt(i_ball / (KS * J))) - 1) < 0.01


def test_bending_moment_rotation_is_kn_I():
    """Bending: M̄s = −k̄n I θs (slope within 1 %), whatever the ball's translation."""
    sim, th, mom = _moment_rotation((0, 0, 50.0), 2, steps=2000)
    slope = np.polyfit(th, mom, 1)[0]
    assert abs(-slope / (KN * I) - 1) < 0.01


@pytest.mark.slow   # the default-run budget; default run: the bending and twist stiffness kn I, ks J
def test_cantilever_chain_tip_deflection_and_rotation():
    r"""A straight chain of N+1 bonded balls (ball 0 clamped), tip load P ⊥ the chain.

    Derivation (small deflections). Balls are rigid; joint k (k = 1…N) between balls k−1
    and k lies at arm a = R + g/2 from both centres, centre spacing L = 2a. Beyond joint k
    the chain carries the shear force P and the moment M_k = P (N − k + ½) L about the
    joint. The bending spring gives the relative rotation Δθ_k = M_k/(k̄n I), the shear
    spring the jump Δw_k = P/(k̄s A) between the contact points. With θ_0 = 0:
        θ_k = Σ_{m≤k} Δθ_m,   w_k = w_{k−1} + a (θ_{k−1} + θ_k) + P/(k̄s A),
    so the tip rotation is θ_N = c N²/2 with c = P L/(k̄n I), θ_k = c (kN − k²/2), and
    Σ_k (θ_{k−1} + θ_k) = 2 Σ θ_k − θ_N = c (4N³ − N)/6, hence the tip deflection
        w_N = N P/(k̄s A) + P L² N³/(3 k̄n I) − P L² N/(12 k̄n I).
    Euler–Bernoulli for a beam of length ℓ = N L with EI = k̄n I L (one bending spring per
    length L) gives θ = Pℓ²/(2EI), the same as the chain, and w = Pℓ³/(3EI) =
    P L² N³/(3 k̄n I). The chain differs by + N P/(k̄s A) (its shear springs; a Timoshenko
    beam's shear term) and − P L² N/(12 k̄n I) (the moment is lumped at the joints): for
    the N = 5 chain below, +1.5 % and −1/(4N²) = −1.0 % of the Euler–Bernoulli deflection.
    """
    n_j, P = 5, 0.02
    sim = _chain(n_j + 1, {n_j: (0, P, 0)}, record=[f"ball:{n_j}:angular_velocity"], damping=0.8, safety=0.4)
    sim.run(steps=40000)
    L = 2 * ARM
    dtheta = np.array([P * (n_j - k + 0.5) * L / (KN * I) for k in range(1, n_j + 1)])
    theta = np.concatenate([[0.0], np.cumsum(dtheta)])
    w = 0.0
    for k in range(1, n_j + 1):
        w += ARM * (theta[k - 1] + theta[k]) + P / (KS * A)
    tip = _displacement(sim, n_j, 1)
    rot = float(np.trapezoid(sim.history.column(f"ball:{n_j}:angular_velocity:z"), dx=sim.dt))
    assert abs(tip / w - 1) < 0.02, (tip, w)
    assert abs(rot / theta[-1] - 1) < 0.02, (rot, theta[-1])
    # against Euler–Bernoulli: the same rotation; the deflection differs by the shear and
    # joint-lumping terms of the docstring
    ell, ei = n_j * L, KN * I * L
    w_eb, th_eb = P * ell ** 3 / (3 * ei), P * ell ** 2 / (2 * ei)
    assert abs(theta[-1] / th_eb - 1) < 1e-12
    shear, lumping = n_j * P / (KS * A), -P * L ** 2 * n_j / (12 * KN * I)
    assert abs((w - w_eb) / (shear + lumping) - 1) < 1e-9
    assert 0.014 < shear / w_eb < 0.016 and abs(lumping / w_eb + 1 / (4 * n_j ** 2)) < 1e-12
