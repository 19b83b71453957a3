"""Energy bookkeeping: an undamped, frictionless elastic packing conserves total energy."""
import numpy as np
import pytest

from dem import SceneBuilder, Settings, Simulation
from helpers import hertz


def _packing(mu=0.0, e=1.0, gravity=(0, 0, -9.81), wall_speed=0.0, seed=3, safety=0.2):
    """4×4×4 balls on a slightly compressed cubic lattice in a box of six planes."""
    rng = np.random.default_rng(seed)
    r, s = 0.005, 0.0099            # spacing < 2r: every neighbour pair starts overlapping
    b = SceneBuilder()
    b.add_material(hertz("m", 5e7, 0.25, 2700.0, mu=mu, e=e))
    idx = np.arange(4)
    pts = np.stack(np.meshgrid(idx, idx, idx, indexing="ij"), -1).reshape(-1, 3) * s + r
    b.add_balls(r, pts + rng.normal(0, 2e-5, pts.shape), rng.normal(0, 0.05, pts.shape), material="m")
    hi = 3 * s + 2 * r - 1e-4
    for k in range(3):
        n = np.eye(3)[k]
        b.add_plane(np.zeros(3), n, "m", name=f"lo{k}")
        b.add_plane(n * hi, -n, "m", velocity=-n * wall_speed if k == 2 else (0, 0, 0), name=f"hi{k}")
    return Simulation(b.finalize(), Settings(gravity=gravity, safety=safety),
                      record=["energy:kinetic", "energy:strain", "energy:body", "energy:boundary",
                              "energy:total"], every=100)


def test_undamped_frictionless_packing_conserves_energy():
    # velocity Verlet's energy error is bounded and O(dt²): at 0.2 of the critical step it
    # oscillates at about 0.1 % of the energy in motion, at 0.1 about 0.03 %
    sim = _packing(safety=0.1)
    sim.run(steps=100_000)
    h = sim.history
    moved = h.column("energy:kinetic")[0] + h.column("energy:strain")[0]
    assert moved > 0 and np.max(np.abs(h.column("energy:body"))) > 0   # gravity did work
    # total = kinetic + strain − body work − boundary work stays at its initial value
    assert np.max(np.abs(h.column("energy:total"))) < 1e-3 * moved
    assert sim.contact_figures()["ball_count"] > 50                      # it stayed a packing


@pytest.mark.slow   # 22 s; default run: the undamped packing conserves energy
def test_friction_and_damping_account_for_the_loss():
    """With friction, damping and a moving wall, the books still balance (within 1 %)."""
    sim = _packing(mu=0.4, e=0.5, wall_speed=0.01)
    sim.run(steps=20_000)
    en = sim.energies()
    assert en["friction"] > 0 and en["damping"] > 0 and en["boundary"] > 0
    moved = en["friction"] + en["damping"] + abs(en["boundary"]) + abs(en["body"])
    assert abs(en["total"]) < 0.01 * moved
