"""The Taichi runtime is re-initialised for a new simulation once no earlier engine lives:
the old fields are freed, the new engine's kernels load from the offline cache (a repeated
scene compiles nothing) and its results are those of a fresh process; a live simulation
keeps the runtime and its fields."""
import os

import numpy as np

from dem import Material, SceneBuilder, Settings, Simulation, runtime


def _drop():
    """A ball 1 µm above a plane at 1 m/s: it touches it within the 50 steps run."""
    b = SceneBuilder()
    b.add_material(Material("glass", model="hertz", youngs_modulus=4.8e10, poisson_ratio=0.2, density=2800.0))
    b.add_ball(0.01, [0.0, 0.0, 0.010001], velocity=[0.0, 0.0, -1.0])
    b.add_plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], material="glass")
    return Simulation(b.finalize(), Settings(dt=2e-7, gravity=(0.0, 0.0, -9.81)))


def _final(sim):
    sim.run(steps=50)
    return sim.engine.ball_arrays()["position"].copy(), sim.energies()["kinetic"]


def _cache_entries(folder):
    return sorted(n for n in os.listdir(folder) if n.endswith(".tic"))


def test_a_repeated_scene_after_the_first_is_gone_compiles_nothing_and_matches(tmp_path, monkeypatch):
    cfg = runtime.RuntimeConfig(arch="cpu", precision="f64")
    # a cache folder of its own, so the count below sees only this test's kernels
    monkeypatch.setenv("TI_OFFLINE_CACHE_FILE_PATH", str(tmp_path))
    try:
        runtime.restart()                 # ti.init reads the folder from the environment
        first = _drop()
        gen = runtime.generation()
        x1, ke1 = _final(first)
        del first
        second = _drop()                  # the first is gone: a fresh runtime (its cache written)
        assert runtime.generation() == gen + 1
        stored = _cache_entries(tmp_path)
        assert stored                     # the first engine's kernels, written at the reset
        x2, ke2 = _final(second)
        assert np.array_equal(x1, x2) and ke1 == ke2      # bit for bit: the same kernels
        del second
        runtime.ensure(cfg)               # idle again: the reset writes what the second compiled
        assert _cache_entries(tmp_path) == stored         # nothing: every kernel came from the cache
    finally:
        monkeypatch.undo()
        runtime.restart()                 # back on the worker's own cache folder


def test_a_live_simulation_keeps_the_runtime_and_its_fields():
    first = _drop()
    gen = runtime.generation()
    second = _drop()
    assert runtime.generation() == gen
    x1, ke1 = _final(first)           # still valid: its fields were not freed
    x2, ke2 = _final(second)
    assert np.array_equal(x1, x2) and ke1 == ke2
