"""The end of a run: its last history row, its progress count, and the contact-force
recorder (a ball's contacts alone, without gravity, body force or damping)."""
import csv
import json

import numpy as np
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


def _resting(alpha: float):
    """A 10 mm glass ball settled on a floor under gravity (Hertz, e = 0.3, 0.1 s)."""
    b = SceneBuilder()
    b.add_material(Material("glass", youngs_modulus=5e7, restitution=0.3, friction=0.5))
    b.add_ball(0.01, [0.0, 0.0, 0.0101])
    b.add_plane([0, 0, 0], [0, 0, 1], name="floor")
    sim = Simulation(b.finalize(), Settings(local_damping=alpha),
                     record=["ball:0:force", "ball:0:contact_force"], every=50)
    sim.run(duration=0.1)
    return sim


def test_contact_force_of_a_ball_resting_on_a_floor_is_its_weight():
    """At rest the floor carries the ball: contact force m g upward (to 1e-6), and the
    recorded force (contacts plus gravity, no damping here) is zero to the same tolerance;
    at every row contact_force = force − m g (to round-off), through the bounces too."""
    sim = _resting(0.0)
    m = float(sim.model.mass[0])
    weight = np.array([0.0, 0.0, 9.81 * m])
    assert sim.ball_vector(0, "contact_force") == pytest.approx(weight, rel=1e-6, abs=1e-6 * weight[2])
    assert np.abs(sim.ball_vector(0, "force")).max() < 1e-6 * weight[2]
    h = sim.history
    force = np.stack([h.column(f"ball:0:force:{c}") for c in "xyz"], axis=1)[1:]
    contact = np.stack([h.column(f"ball:0:contact_force:{c}") for c in "xyz"], axis=1)[1:]
    assert contact[:, 2].max() > 2 * weight[2]        # the rows include the bounces
    assert contact == pytest.approx(force + weight, abs=1e-12 * contact[:, 2].max())


def test_contact_force_leaves_out_local_damping():
    """With local damping α = 0.7 the recorded force also holds the damping force
    −α |F| sign(v) per component, F the contacts plus gravity: at every row its z part is
    (1 ∓ α) times that of contact_force − m g (to round-off); the resting ball's contact
    force is still m g (to 1e-6)."""
    alpha = 0.7
    sim = _resting(alpha)
    m = float(sim.model.mass[0])
    assert sim.ball_vector(0, "contact_force") == pytest.approx([0.0, 0.0, 9.81 * m], rel=1e-6, abs=1e-6 * 9.81 * m)
    h = sim.history
    force = np.abs(h.column("ball:0:force:z")[1:])
    undamped = np.abs(h.column("ball:0:contact_force:z")[1:] - 9.81 * m)
    tol = 1e-9 * undamped.max()
    assert np.all(np.minimum(np.abs(force - (1 - alpha) * undamped), np.abs(force - (1 + alpha) * undamped)) < tol)
    assert np.abs(force - undamped).max() > 0.5 * undamped.max()
