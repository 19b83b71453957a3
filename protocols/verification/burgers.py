"""Analytic responses of the Burgers model (numpy): a Kelvin element (Kk ∥ Ck) in series
with a Maxwell element (Km, Cm), in force–displacement form (N, m, s).

Compliance in the Laplace domain: C(s) = 1/Km + 1/(Cm s) + 1/(Kk + Ck s); the complex
stiffness is K*(iω) = 1/C(iω). Under a step displacement the force relaxes as a sum of two
exponentials whose rates are the roots of Ck Cm s² + (Cm Kk + Km Ck + Km Cm) s + Km Kk = 0.
"""
from __future__ import annotations

import numpy as np


def creep(t, force, km, cm, kk, ck):
    """Displacement (m) under a constant force applied at t = 0:
    u = F [1/Km + t/Cm + (1 − exp(−Kk t/Ck))/Kk]."""
    t = np.asarray(t, float)
    return force * (1.0 / km + t / cm + (1.0 - np.exp(-kk * t / ck)) / kk)


def _relaxation_terms(km, cm, kk, ck):
    """Rates r (1/s, negative) and amplitudes a (N/m) with G(t) = Σ a e^{r t} (step response)."""
    p2, p1, p0 = ck * cm, cm * kk + km * ck + km * cm, km * kk
    r = np.roots([p2, p1, p0]).real
    # F(s)/u0 = Km Cm (Kk + Ck s) / (Ck Cm s² + p1 s + p0), residues at the two roots
    a = np.array([km * cm * (kk + ck * r[0]) / (p2 * (r[0] - r[1])),
                  km * cm * (kk + ck * r[1]) / (p2 * (r[1] - r[0]))])
    return r, a


def relaxation(t, u0, km, cm, kk, ck):
    """Force (N) after a step displacement u0 (m) at t = 0 (G(0) = Km)."""
    r, a = _relaxation_terms(km, cm, kk, ck)
    t = np.asarray(t, float)
    return u0 * (a[0] * np.exp(r[0] * t) + a[1] * np.exp(r[1] * t))


def ramp_hold(t, u0, t_ramp, km, cm, kk, ck):
    """Force (N) when the displacement rises linearly to u0 over t_ramp and is then held:
    F(t) = (u0/t_ramp) ∫ G(t − s) ds over the ramp (exact, Boltzmann superposition)."""
    r, a = _relaxation_terms(km, cm, kk, ck)
    t = np.asarray(t, float)
    v = u0 / t_ramp
    out = np.zeros_like(t)
    for ri, ai in zip(r, a):
        lo = np.maximum(t - t_ramp, 0.0)
        # ∫_0^{min(t, tr)} e^{r (t − s)} ds = (e^{r t} − e^{r (t − min(t,tr))}) / (−r)
        out += v * ai * (np.exp(ri * t) - np.exp(ri * lo)) / ri
    return out


def complex_stiffness(freq, km, cm, kk, ck):
    """K*(iω) (N/m) at frequency ``freq`` (Hz)."""
    s = 2j * np.pi * np.asarray(freq, float)
    return 1.0 / (1.0 / km + 1.0 / (cm * s) + 1.0 / (kk + ck * s))


def dynamic_modulus(freq, km, cm, kk, ck):
    """|K*| (N/m) and phase angle δ (rad) by which the force leads the displacement."""
    k = complex_stiffness(freq, km, cm, kk, ck)
    return np.abs(k), np.angle(k)
