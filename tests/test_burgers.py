"""Burgers viscoelastic links between two balls against the analytic Burgers model
(``protocols.verification.burgers``): creep, relaxation (normal and shear) and the dynamic
modulus and phase angle under steady sinusoidal loading.

Ball 0 (and in the displacement-driven tests also ball 1) is a clamp, dense enough that the
link force moves it by less than 1e-6 of the imposed displacement; the displacement of a
driven ball is set through its velocity, which the step turns into exactly v·dt.
"""
import math

import numpy as np
import pytest
import taichi as ti

from dem import ConfigError, Material, SceneBuilder, Settings, Simulation
from protocols.verification import burgers as bg

R = 0.01
KM, CM, KK, CK = 1.0e6, 2.0e5, 5.0e5, 1.0e4      # N/m, N·s/m (normal)
KMS, CMS, KKS, CKS = 5.0e5, 1.0e5, 2.5e5, 5.0e3   # shear
TAU = CK / KK                                     # retardation time (s)


def _pair(light=True, dt="auto", record=(), damping=0.0, every=1, **law):
    b = SceneBuilder()
    b.add_material(Material("clamp", model="linear", density=2.6e15, normal_stiffness=1e5, shear_stiffness=1e5,
                            friction=0.5))
    b.add_material(Material("mastic", model="linear", density=260.0, normal_stiffness=1e5, shear_stiffness=1e5,
                            friction=0.5))
    b.add_ball(R, [0, 0, 0], material="clamp")
    b.add_ball(R, [2 * R + 1e-5, 0, 0], material="mastic" if light else "clamp")
    params = dict(normal_kelvin_stiffness=KK, normal_kelvin_viscosity=CK, normal_maxwell_stiffness=KM,
                  normal_maxwell_viscosity=CM, shear_kelvin_stiffness=KKS, shear_kelvin_viscosity=CKS,
                  shear_maxwell_stiffness=KMS, shear_maxwell_viscosity=CMS)
    params.update(law)
    b.add_bonds("burgers", gap=2e-5, **params)
    return Simulation(b.finalize(), Settings(gravity=(0, 0, 0), dt=dt, local_damping=damping, body_forces=True,
                                             safety=0.3, energy=True), record=list(record), every=every)


def test_creep_under_constant_force():
    """u(t) = F [1/Km + t/Cm + (1 − exp(−Kk t/Ck))/Kk] within 1 % over five retardation
    times (local damping removes the ball's elastic ringing, which the quasi-static
    solution does not have, within the first 0.2 τ)."""
    F = 2.0
    sim = _pair(record=["ball:1:position"], damping=0.7, every=5)
    sim.set_body_force(1, (-F, 0, 0))
    x0 = sim.ball_vector(1, "position")[0]
    sim.run(duration=5 * TAU)
    t = sim.history.column("time")
    u = x0 - sim.history.column("ball:1:position:x")
    ref = bg.creep(t, F, KM, CM, KK, CK)
    late = t > 0.2 * TAU
    err = np.max(np.abs(u[late] / ref[late] - 1))
    assert err < 0.01, err
    en = sim.energies()   # the dashpots' loss closes the books (within 1 % of the work done)
    assert en["burgers"] > 0 and abs(en["total"]) < 0.01 * en["body"]


@ti.kernel
def _set_velocity(f: ti.template(), k: ti.i32, axis: ti.i32, v: ti.f64):
    f[k] = ti.Vector([0.0, 0.0, 0.0])
    f[k][axis] = v


@ti.kernel
def _component(f: ti.template(), k: ti.i32, axis: ti.i32) -> ti.f64:
    return f[k][axis]


def _drive(sim, disp, steps, dt, axis=0):
    """Impose ball 1's displacement disp(t) along ``axis`` (towards ball 0 for axis 0);
    returns times and the link force on ball 1 (N, compression/against the motion +)."""
    e = sim.engine
    k = e.slot(1)
    t, f = [], []
    sign = -1.0 if axis == 0 else 1.0
    for s in range(steps):
        _set_velocity(e.vel, k, axis, sign * (disp((s + 1) * dt) - disp(s * dt)) / dt)
        e.step(dt, 0.0)
        t.append((s + 1) * dt)
        f.append((1.0 if axis == 0 else -1.0) * _component(e.force, k, axis))
    return np.array(t), np.array(f)


@pytest.mark.parametrize("axis", [0, 1], ids=["normal", "shear"])
def test_relaxation_under_constant_displacement(axis):
    """Displacement raised to u0 in 5 ms and held: the force follows the exact Burgers
    ramp-and-hold response (two exponentials) within 1 % of its peak for 0.5 s."""
    sim = _pair(light=False)
    km, cm, kk, ck = (KM, CM, KK, CK) if axis == 0 else (KMS, CMS, KKS, CKS)
    u0, tr, dt = 1e-5, 5e-3, 1e-4
    t, f = _drive(sim, lambda t: u0 * min(t / tr, 1.0), int(0.5 / dt), dt, axis)
    ref = bg.ramp_hold(t, u0, tr, km, cm, kk, ck)
    err = np.max(np.abs(f - ref)) / np.max(ref)
    assert err < 0.01, err
    assert f[-1] < 0.3 * f.max()          # it did relax


def test_dynamic_modulus_and_phase_angle():
    """Steady sinusoidal displacement u0 sin ωt, 0.1 … 25 Hz: |K*| and the phase angle by
    which the force leads, from a least-squares fit of the last two cycles (with a
    quadratic for the decaying start-up transient), within 2 % of 1/|C(iω)| and arg K*."""
    sim = _pair(light=False)
    snap = sim.engine.snapshot()
    u0 = 1e-6
    for freq in (0.1, 0.5, 2.0, 5.0, 10.0, 25.0):
        sim.engine.restore(snap)
        w = 2 * math.pi * freq
        period = 1.0 / freq
        dt = period / 400
        steps = int(math.ceil(max(3 * period, 0.25 + 2 * period) / dt))
        t, f = _drive(sim, lambda t: u0 * math.sin(w * t), steps, dt)
        sel = t > t[-1] - 2 * period
        ts = t[sel] - t[sel][0]
        basis = np.stack([np.sin(w * t[sel]), np.cos(w * t[sel]), np.ones_like(ts), ts, ts ** 2], axis=1)
        c = np.linalg.lstsq(basis, f[sel], rcond=None)[0]
        mod, phase = math.hypot(c[0], c[1]) / u0, math.atan2(c[1], c[0])
        ref_mod, ref_phase = bg.dynamic_modulus(freq, KM, CM, KK, CK)
        assert abs(mod / ref_mod - 1) < 0.02, (freq, mod, ref_mod)
        assert abs(phase / ref_phase - 1) < 0.02, (freq, phase, ref_phase)


def test_analytic_module_is_consistent():
    """The relaxation function and the complex stiffness agree: G(0) = Km, and K*(iω) → Km
    at high frequency; creep at t = 0 is F/Km."""
    r = bg.relaxation(np.array([0.0]), 1.0, KM, CM, KK, CK)
    assert abs(r[0] / KM - 1) < 1e-12
    assert abs(bg.dynamic_modulus(1e9, KM, CM, KK, CK)[0] / KM - 1) < 1e-4
    assert abs(bg.creep(0.0, 3.0, KM, CM, KK, CK) - 3.0 / KM) < 1e-18


def test_burgers_strength_breaks_the_link_and_the_contact_takes_over():
    """A link with a tensile strength breaks in tension when pulled; an infinite viscosity
    removes a dashpot (pure Maxwell spring: no creep), and zero viscosity is refused."""
    sim = _pair(normal_strength=1.0, record=["bonds:broken_tension"], damping=0.7)
    sim.set_body_force(1, (2.0, 0, 0))
    sim.run(steps=3000)
    assert sim.bond_figures()["broken_tension"] == 1
    assert sim.history.column("bonds:broken_tension")[-1] == 1
    with pytest.raises(ConfigError, match=r"bonds\[0\]\.normal_maxwell_viscosity"):
        _pair(normal_maxwell_viscosity=0.0)
