"""Between two steps whose state nobody reads, a run takes one step's final half kick and
the next step's first half kick and drift in one pass over the balls. That is the same
arithmetic in the same order as two separate passes, so a run must not depend on it beyond
round-off: not through rebuilds taken between the two halves, dashpots, local damping,
rolling resistance, energy books or walls; a run still ends synchronised (the comparison
with a run synchronised after every step shows it), and its clock is the sum of the steps
it took, also when a rebuild shrinks the automatic step between the two halves."""
import numpy as np
import pytest

from test_energy import _packing
from test_lanes import _pour


class _Spy:
    """Counts the engine's step calls and the steps fused with the next one."""

    def __init__(self, sim):
        self.engine = sim.engine
        self.kernel = sim.engine.advance
        self.calls = self.fused = 0
        self.last_fuse = False
        self.dts = []
        sim.engine.advance = self

    def __call__(self, dt, alpha, fuse, dt_next):
        self.calls += 1
        self.fused += int(fuse)
        self.last_fuse = bool(fuse)
        self.dts.append(dt)
        return self.kernel(dt, alpha, fuse, dt_next)


@pytest.mark.slow     # a 1 500-step pour run twice; fused steps run in every default test
def test_fused_steps_change_nothing_beyond_round_off():
    steps = 1500
    sync = _pour(4, steps=0)
    spy_s = _Spy(sync)
    # a callback after every step reads the state each time: no step is fused
    sync.run(steps=steps, callback=lambda s: None, callback_every=1)
    fused = _pour(4, steps=0)
    spy_f = _Spy(fused)
    fused.run(steps=steps)
    assert spy_s.fused == 0 and spy_s.calls == steps
    # all but the last step (and the health checks') run on into the next one
    assert spy_f.calls == steps and spy_f.fused >= steps - 1 - steps // fused.settings.check_every
    assert fused.engine.rebuilds == sync.engine.rebuilds >= 3       # rebuilds between the halves too
    a, b = fused.engine.ball_arrays(), sync.engine.ball_arrays()
    # f64 round-off over 1 500 steps of a settling pour stays far below 1e-12 m
    # (a dashpot velocity left behind by a rebuild between the halves moved balls by mm)
    assert np.abs(a["position"] - b["position"]).max() < 1e-12
    assert np.abs(a["velocity"] - b["velocity"]).max() < 1e-9
    assert np.abs(a["angular_velocity"] - b["angular_velocity"]).max() < 1e-5
    assert np.abs(a["force"] - b["force"]).max() < 1e-9 * np.abs(b["force"]).max()
    assert fused.wall_vector(0, "force") == pytest.approx(sync.wall_vector(0, "force"), rel=1e-9, abs=1e-12)
    e1, e2 = fused.energies(), sync.energies()
    for term in ("kinetic", "strain", "body", "boundary", "damping", "local_damping", "friction"):
        assert e1[term] == pytest.approx(e2[term], rel=1e-8, abs=1e-15), term
    assert e1["friction"] > 0 and e1["damping"] > 0 and e1["local_damping"] > 0


def test_a_fused_run_keeps_its_clock_when_a_rebuild_shrinks_the_step():
    """Compressed by a moving wall, the packing's contacts stiffen and each rebuild shrinks
    the automatic step; a fused step keeps the step its drift was taken with."""
    sim = _packing(mu=0.4, e=0.5, wall_speed=0.05)
    spy = _Spy(sim)
    dt0, t0 = sim.dt, sim.time
    duration = 2000 * dt0
    sim.run(duration=duration)
    assert sim.dt < 0.95 * dt0                       # the step did shrink during the run
    assert spy.fused > 0.95 * spy.calls
    assert sim.time == pytest.approx(t0 + sum(spy.dts), rel=1e-12)
    assert abs(sim.time - (t0 + duration)) <= 0.5 * spy.dts[-1] * (1 + 1e-9)
    # energy books still balance within the packing test's tolerance
    en = sim.energies()
    moved = en["friction"] + en["damping"] + abs(en["boundary"]) + abs(en["body"])
    assert abs(en["total"]) < 0.01 * moved


def _tight(sim):
    """The same simulation with a pair table just large enough for its current list: the
    settling pour soon needs more, and the table grows (a new engine, restored from a
    snapshot) in the middle of the run, between the two halves of a fused step too."""
    import dataclasses
    snap = sim.engine.snapshot()
    caps = dataclasses.replace(sim.engine.caps, pairs=int(sim.engine.n_pairs[None]) + 1)
    sim.engine = sim._new_engine(caps)
    sim.engine.restore(snap)
    return sim


@pytest.mark.slow     # three engines compile (about a minute on two cores)
def test_a_table_that_grows_between_the_halves_of_a_step_keeps_the_run():
    steps = 400
    ref = _pour(4, steps=0)
    ref.run(steps=steps)
    sim = _tight(_pour(4, steps=0))
    small = sim.engine.caps.pairs
    spy = _Spy(sim)
    grown_while_kicked = []
    rebuild = sim.rebuild

    def watched():
        # a growth right after a fused call: the state holds the next step's first half
        before = sim.engine.caps.pairs
        rebuild()
        if sim.engine.caps.pairs > before and spy.last_fuse:
            grown_while_kicked.append(before)
        # the spy must follow the new engine
        if sim.engine is not spy.engine:
            spy.engine, spy.kernel = sim.engine, sim.engine.advance
            sim.engine.advance = spy

    sim.rebuild = watched
    sim.run(steps=steps)
    assert sim.engine.caps.pairs > small and grown_while_kicked
    a, b = sim.engine.ball_arrays(), ref.engine.ball_arrays()
    assert np.abs(a["position"] - b["position"]).max() < 1e-12
    assert np.abs(a["velocity"] - b["velocity"]).max() < 1e-9
