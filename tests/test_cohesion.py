"""The cohesion law (dem/contact/cohesion.py, LIGGGHTS sjkr): F_coh = k_coh · π R* δ on top of
Hertz. Its pull-off force is analytic, π³ k³ R*² / (12 E*²), reached at √δ* = π k √R* / (2 E*):
two balls pulled apart quasi-statically part there, and a ball hangs from a ceiling only
when that force exceeds its weight."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from dem import Material, SceneBuilder, Settings, Simulation, scenefile
from dem.contact.cohesion import pull_off_force

E, NU, RHO, R = 1.0e7, 0.25, 2650.0, 0.005


def net_force(delta, k, r_eff, e_star):
    """Hertz repulsion less the cohesive pull (N, compression positive) at overlap δ (m)."""
    return 4.0 / 3.0 * e_star * math.sqrt(r_eff) * delta ** 1.5 - math.pi * k * r_eff * delta


def test_pull_off_force_of_two_balls_pulled_apart_slowly():
    """Opposite body forces ramped from 0 past the pull-off force over ~70 contact periods (no
    dashpot, so no rate-dependent force). Up to 95 % of the pull-off force the contact's
    tension follows the pull within 1 % of it (quasi-static); the largest tension it carries
    is the analytic pull-off force within 0.5 % (its maximum over δ is flat, so sampling errs
    only to second order); and the balls part only once the pull has passed it, by less than
    5 % (the time they take to leave the unstable overlap δ*)."""
    e_star = E / (2.0 * (1.0 - NU ** 2))
    r_eff = R / 2.0
    k = 2.0 * e_star / math.pi * 0.1          # δ* = 0.01 R*
    f_po = pull_off_force(k, r_eff, e_star)
    delta0 = 9.0 * math.pi ** 2 * k ** 2 * r_eff / (16.0 * e_star ** 2)   # unloaded equilibrium
    b = SceneBuilder()
    b.add_material(Material("binder", model="hertz", youngs_modulus=E, poisson_ratio=NU, density=RHO,
                            friction=0.0, restitution=1.0, cohesion_energy_density=k))
    b.add_ball(R, [0.0, 0.0, 0.0], material="binder")
    b.add_ball(R, [2.0 * R - delta0, 0.0, 0.0], material="binder")
    sim = Simulation(b.finalize(), Settings(dt="auto", safety=0.2, gravity=(0.0, 0.0, 0.0), body_forces=True))
    mass = RHO * 4.0 / 3.0 * math.pi * R ** 3
    sn = 2.0 * e_star * math.sqrt(r_eff * delta0) - math.pi * k * r_eff     # net stiffness at δ0
    period = 2.0 * math.pi * math.sqrt(0.5 * mass / sn)
    ramp = 70.0 * period
    chunk = max(1, int(period / 40.0 / sim.dt))
    tension, parted_at, lag = 0.0, None, 0.0
    while sim.time < 1.3 * ramp:
        pull = 1.3 * f_po * sim.time / ramp
        sim.set_body_force(0, (-pull, 0.0, 0.0))
        sim.set_body_force(1, (pull, 0.0, 0.0))
        sim.run(steps=chunk)
        c = sim.engine.contacts()
        pair = (c["i"] >= 0) & (c["j"] >= 0)
        if not pair.any():
            parted_at = pull
            break
        f = c["force"][pair][0]
        n = c["normal"][pair][0]
        now = float(np.dot(f, n))     # force on i along n: tension pulls i towards j
        tension = max(tension, now)
        if pull < 0.95 * f_po:
            lag = max(lag, abs(now - pull))
    assert parted_at is not None, "the balls never parted"
    assert lag < 1e-2 * f_po
    assert tension == pytest.approx(f_po, rel=5e-3)
    assert f_po < parted_at < 1.05 * f_po


CEILING = """
[simulation]
duration = {duration}
gravity = [0.0, 0.0, -9.81]
[[materials]]
name = "binder"
youngs_modulus = {E}
poisson_ratio = {nu}
density = {rho}
restitution = 0.3
cohesion_energy_density = {k}
[[materials]]
name = "slab"
youngs_modulus = inf
poisson_ratio = 0.25
restitution = 0.3
cohesion_energy_density = {k}
[[balls]]
material = "binder"
radius = {R}
position = [0.0, 0.0, {z}]
[[walls]]
type = "plane"
material = "slab"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, -1.0]
"""


@pytest.mark.parametrize("ratio", [0.8, 1.25])
def test_ball_hangs_from_a_ceiling_only_when_cohesion_beats_its_weight(ratio, tmp_path):
    """A scene file: a ball under a rigid cohesive ceiling (the pair's k_coh is √(k k) = k),
    its cohesion set so that weight / pull-off force = ``ratio``. At 0.8 it hangs at rest at
    the analytic overlap where Hertz + cohesion balance its weight (1 %, after 0.1 s); at 1.25
    no overlap can hold it and it falls freely (its speed is g t within 5 %: it leaves within a few ms)."""
    e_star = E / (1.0 - NU ** 2)               # against a rigid plane, R* = R
    weight = RHO * 4.0 / 3.0 * math.pi * R ** 3 * 9.81
    k = (12.0 * e_star ** 2 * weight / ratio / (math.pi ** 3 * R ** 2)) ** (1.0 / 3.0)
    assert pull_off_force(k, R, e_star) == pytest.approx(weight / ratio, rel=1e-12)
    d_star = (math.pi * k * math.sqrt(R) / (2.0 * e_star)) ** 2
    if ratio < 1.0:
        # the stable equilibrium: between the most tensile overlap δ* and the unloaded one
        start = brentq(lambda d: net_force(d, k, R, e_star) + weight, d_star, 2.25 * d_star, xtol=1e-16)
    else:
        start = d_star
    path = tmp_path / "ceiling.toml"
    path.write_text(CEILING.format(duration=0.1, E=E, nu=NU, rho=RHO, k=k, R=R, z=-(R - start)))
    scene = scenefile.load(str(path))
    law = scene.model.materials.laws[0][1]
    assert law.k_coh == pytest.approx(k, rel=1e-12)
    sim = Simulation(scene.model, scene.settings)
    sim.run(duration=0.1)
    z = float(sim.ball_vector(0, "position")[2])
    vz = float(sim.ball_vector(0, "velocity")[2])
    if ratio < 1.0:
        assert R + z == pytest.approx(start, rel=1e-2)     # overlap R − |z|
        assert abs(vz) < 1e-3 * math.sqrt(9.81 * R)
    else:
        assert z < -2.0 * R
        assert vz == pytest.approx(-9.81 * sim.time, rel=5e-2)


def test_cohesion_is_a_material_and_pair_key_mixed_by_the_geometric_mean():
    """Declared once in dem/contact/cohesion.py, the key reaches the scene schema, the
    Material class and the pair table: √(k1 k2) for a pair (exact), zero against a material
    without it, a [[pairs]] value overriding both; a pair key no law declares is an error."""
    raw = {"simulation": {"steps": 1},
           "materials": [{"name": "a", "cohesion_energy_density": 4.0e5},
                         {"name": "b", "cohesion_energy_density": 1.0e5}, {"name": "c"}],
           "pairs": [{"materials": ["a", "c"], "cohesion_energy_density": 7.0e4}],
           "balls": [{"material": m, "radius": 0.01, "position": [0.05 * i, 0.0, 0.0]}
                     for i, m in enumerate("abc")]}
    laws = scenefile.build(scenefile.resolve(raw)).model.materials.laws
    assert laws[0][1].k_coh == pytest.approx(2.0e5, rel=1e-15)
    assert laws[1][2].k_coh == 0.0 and laws[0][2].k_coh == 7.0e4
    assert "cohesion_energy_density" in scenefile.reference()
    raw["pairs"][0]["cohesion"] = 1.0
    with pytest.raises(scenefile.ConfigError, match=r"^pairs\[0\]\.cohesion = 1.0: unknown key"):
        scenefile.resolve(raw)
    b = SceneBuilder()
    for name in "ac":
        b.add_material(Material(name))
    b.add_ball(0.01, [0.0, 0.0, 0.0], material="a")
    b.add_ball(0.01, [0.05, 0.0, 0.0], material="c")
    b.set_pair("a", "c", cohesion=1.0)
    with pytest.raises(scenefile.ConfigError, match=r"^pairs\[a,c\]\.cohesion = 1.0: unknown key"):
        b.finalize()
