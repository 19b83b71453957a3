"""The end of a run: its last history row and its progress count."""
import csv
import json

import pytest

from app.cli import main
from dem import Material, SceneBuilder, Settings, Simulation

SCENE = """
[simulation]
steps = 250
gravity = [0.0, 0.0, -9.81]
[[materials]]
name = "glass"
youngs_modulus = 5e7
[[balls]]
radius = 0.01
position = [0.0, 0.0, 0.05]
[history]
every = 100
record = ["ball:0:velocity", "ball:0:position"]
"""


def test_history_ends_where_the_run_ends(tmp_path):
    """250 steps recorded every 100: rows at 0, 100, 200 and a final one at 250, where
    result.json's steps and final are; the free fall's last row holds v = −g t (to 1e-9)."""
    scene = tmp_path / "fall.toml"
    scene.write_text(SCENE)
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    with open(out / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["step"]) for r in rows] == [0, 100, 200, 250]
    res = json.loads((out / "result.json").read_text())
    assert res["steps"] == 250 and res["final"]["step"] == 250
    last = {k: float(v) for k, v in rows[-1].items()}
    assert res["final"] == pytest.approx(last, rel=1e-15)
    assert last["time"] == pytest.approx(res["simulated_time"], rel=1e-15)
    assert last["ball:0:velocity:z"] == pytest.approx(-9.81 * last["time"], rel=1e-9)


def test_progress_ends_at_the_steps_taken_when_dt_shrinks():
    """A duration run whose step shrinks by 0.8 at its first rebuild (a fused pass had
    already started the next step with the old one, the demo's 66975/66976): the last
    progress call reports done = total = the steps taken, and the run ends within half a
    step of its duration."""
    b = SceneBuilder()
    b.add_material(Material("glass", youngs_modulus=5e7))
    b.add_ball(0.01, [0.0, 0.0, 0.0], [2.0, 0.0, 0.0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0)))
    dt0 = sim.dt

    def shrink():
        if sim.dt == dt0:
            sim.dt = 0.8 * dt0
    sim._after_rebuild = shrink
    calls = []
    duration = 400 * dt0
    sim.run(duration=duration, progress=lambda done, total: calls.append((done, total)))
    assert sim.engine.rebuilds > 1 and sim.dt < dt0
    assert calls[-1] == (sim.step_count, sim.step_count)
    assert all(d <= t for d, t in calls)
    assert abs(sim.time - duration) <= 0.5 * sim.dt
