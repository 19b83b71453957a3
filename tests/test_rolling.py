"""Rolling resistance (PFC rrlinear): a rolling ball decelerates at μr g / (1 + 2/5)."""
import math

import pytest

from dem import SceneBuilder, Settings, Simulation
from helpers import hertz

E, NU, RHO, R, G = 1.0e8, 0.3, 2700.0, 0.01, 9.81


@pytest.mark.parametrize("mur", [0.05, 0.2])
def test_rolling_ball_decelerates_at_analytic_rate(mur):
    mass = RHO * 4 / 3 * math.pi * R ** 3
    es = 1 / (2 * (1 - NU ** 2) / E)
    delta = (mass * G / (4 / 3 * es * math.sqrt(R))) ** (2 / 3)
    v0 = 0.2
    b = SceneBuilder()
    b.add_material(hertz("al", E, NU, RHO, mu=0.5, e=0.3, mur=mur))
    b.add_ball(R, [0, 0, R - delta], [v0, 0, 0], [0, v0 / R, 0], "al")
    b.add_plane([0, 0, 0], [0, 0, 1], "al")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, -G), safety=0.2))
    assert sim.model.features.rolling
    expected = -mur * G / 1.4                # M = μr R Fn against rolling without slip
    sim.run(duration=0.01)
    t0, va = sim.time, sim.ball_vector(0, "velocity")[0]
    sim.run(duration=0.1 * v0 / abs(expected))
    a = (sim.ball_vector(0, "velocity")[0] - va) / (sim.time - t0)
    assert a == pytest.approx(expected, rel=0.01)
    # and it comes to rest instead of creeping on
    sim.run(duration=1.2 * v0 / abs(expected))
    assert abs(sim.ball_vector(0, "velocity")[0]) < 1e-3 * v0


def test_scene_without_rolling_resistance_compiles_without_it():
    b = SceneBuilder()
    b.add_material(hertz("al", E, NU, RHO, mu=0.5))
    b.add_ball(R, [0, 0, R])
    sim = Simulation(b.finalize(), Settings())
    f = sim.model.features
    assert not f.rolling and f.wall_kinds == () and not f.linear
    # rolling-history tables are not even allocated
    assert sim.engine.pair_mr.shape == (1,)
