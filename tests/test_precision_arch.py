"""Precision f32 against f64, and the CUDA request falling back to the CPU cleanly."""
import math

import pytest

from dem import Settings, Simulation, SceneBuilder
from helpers import hertz, hertz_reference, run_until_separated


def _impact(precision, arch="cpu"):
    m = hertz("glass", 4.8e10, 0.2, 2800.0)
    b = SceneBuilder()
    b.add_material(m)
    b.add_ball(0.01, [0, 0, 0], [10, 0, 0])
    b.add_ball(0.01, [0.020001, 0, 0], [-10, 0, 0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=0.05, precision=precision, arch=arch),
                     record=["contacts:max_normal_force"])
    run_until_separated(sim)
    return sim


def test_f32_matches_f64_and_hertz():
    f64 = _impact("f64").history.column("contacts:max_normal_force").max()
    f32 = _impact("f32").history.column("contacts:max_normal_force").max()
    mass = 2800 * 4 / 3 * math.pi * 0.01 ** 3
    _, force, _ = hertz_reference(4.8e10, 0.2, 4.8e10, 0.2, 0.005, mass / 2, 20.0)
    assert f32 == pytest.approx(force, rel=0.01)
    # single precision resolves positions near 1 cm to ~1e-9 m against a 0.27 mm overlap
    assert f32 == pytest.approx(f64, rel=1e-3)


def test_cuda_request_falls_back_to_cpu_without_a_gpu():
    import taichi as ti
    if ti.cfg.arch == ti.cuda:      # pragma: no cover - GPU machines
        pytest.fail("this test expects a machine without CUDA")
    with pytest.warns(RuntimeWarning, match="no CUDA device"):
        sim = _impact("f64", arch="cuda")
    assert sim.backend == "cpu"


def test_a_stale_kernel_cache_lock_is_removed_and_a_fresh_one_kept(tmp_path, capsys):
    """A lock left by a killed process (older than STALE_LOCK_S) would make every later
    start compile cold; it is removed with a line on stderr. A lock younger than that
    belongs to a live holder and stays."""
    import os
    import time
    from dem import runtime
    lock = tmp_path / "ticache.lock"
    lock.write_bytes(b"")
    assert not runtime.clear_stale_cache_lock(str(tmp_path))
    assert lock.exists()
    old = time.time() - runtime.STALE_LOCK_S - 5.0
    os.utime(lock, (old, old))
    assert runtime.clear_stale_cache_lock(str(tmp_path))
    assert not lock.exists()
    err = capsys.readouterr().err
    assert "stale Taichi cache lock" in err and str(lock) in err
    assert not runtime.clear_stale_cache_lock(str(tmp_path))   # nothing left to remove
