"""Small helpers shared by the verification tests (the Chung & Ooi scenes are protocols:
protocols/verification/chung_ooi_cases.py)."""
import math

from dem import Material
from protocols.base import ContactsEnded


def hertz(name, E, nu, rho, mu=0.0, e=1.0, mur=0.0):
    return Material(name=name, model="hertz", youngs_modulus=E, poisson_ratio=nu, density=rho,
                    friction=mu, restitution=e, rolling_friction=mur)


def run_until_separated(sim, max_steps=400_000, every=5):
    """Run until contacts have happened and all have ended; returns the number of steps."""
    ended = ContactsEnded()
    start = sim.step_count
    sim.run(steps=max_steps, callback=ended.reached, callback_every=every)
    assert ended.reached(sim), "contact did not end"
    return sim.step_count - start


def hertz_reference(E1, nu1, E2, nu2, R_eff, m_eff, v):
    es = 1.0 / ((1 - nu1 ** 2) / E1 + ((1 - nu2 ** 2) / E2 if math.isfinite(E2) else 0.0))
    delta = (15 * m_eff * v ** 2 / (16 * es * math.sqrt(R_eff))) ** 0.4
    force = 4.0 / 3.0 * es * math.sqrt(R_eff) * delta ** 1.5
    duration = 2.9432 * delta / v   # exact Hertz integral (2.87 (m*²/(R*E*²v))^(1/5) rounded)
    return delta, force, duration




def serve_to_end(proto):
    """Serve a viewer session of protocol ``proto`` (null backend) until it finishes;
    returns (its test, that test's simulation, the viewer, the session), the viewer closed
    and free of errors."""
    from app.viewer import NullViewer, RunSession
    v = NullViewer(nice=0)
    s = RunSession(proto, v, rate=10.0, autostart=True)

    def script(s):
        assert s.wait_state("finished", 600)
        return s.call(lambda sim: (proto.test, sim)).result(60)

    try:
        test, sim = s.drive(script, timeout=60)
        v.wait_drawn(timeout=30)
    finally:
        v.close()
    assert not v.errors
    return test, sim, v, s
