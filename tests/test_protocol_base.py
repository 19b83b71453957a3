"""The protocol base (protocols/base.py): config validation, run() with stop criteria, and
the result written as a run directory and read back.

The protocol under test drops a ball onto a rigid floor and stops when it first rebounds
(leaves the floor moving up). Free fall from gap h at speed v0 reaches the floor at
v = √(v0² + 2 g h) after (v − v0)/g, and a Hertz contact whose damping is set from e
sends it back up at e·v: gravity acts during the contact too (g·t_c ≈ 3e-3 m/s against
1 m/s), so the measured e is within 1 % of the input.
"""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dem.errors import ConfigError
from protocols.base import Key, Protocol, ProtocolResult, SimTime, Steps, Table, When, line_plot

G = 9.81
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class BallDrop(Protocol):
    """A ball dropped onto a rigid floor; the run ends when it first leaves the floor."""
    name = "ball_drop"
    chunk_steps = 4
    keys = {
        "radius": Key("float", 0.01, "m", "ball radius", min=0.0, min_open=True),
        "gap": Key("float", 2e-3, "m", "initial gap between the ball and the floor", min=0.0),
        "speed": Key("float", 1.0, "m/s", "initial downward speed", min=0.0),
        "restitution": Key("float", 0.8, "-", "coefficient of restitution", min=0.0, max=1.0, min_open=True),
        "youngs_modulus": Key("float", 1e9, "Pa", "Young's modulus of the ball", min=0.0, min_open=True),
        "density": Key("float", 2500.0, "kg/m³", "ball density", min=0.0, min_open=True),
        "max_time": Key("float", 0.05, "s", "simulated time after which the run ends anyway", min=0.0),
    }

    def build(self):
        from dem import Material, SceneBuilder, Settings, Simulation
        c = self.config
        b = SceneBuilder()
        b.add_material(Material("ball", model="hertz", youngs_modulus=c["youngs_modulus"], poisson_ratio=0.25,
                                density=c["density"], friction=0.0, restitution=c["restitution"]))
        b.add_material(Material("floor", model="hertz", youngs_modulus=math.inf, poisson_ratio=0.25,
                                friction=0.0, restitution=c["restitution"]))
        b.add_ball(c["radius"], [0.0, 0.0, c["radius"] + c["gap"]], [0.0, 0.0, -c["speed"]], material="ball")
        b.add_plane([0, 0, 0], [0, 0, 1], "floor", name="floor")
        return Simulation(b.finalize(), Settings(gravity=(0, 0, -G), safety=0.05),
                          record=["ball:0:position", "ball:0:velocity", "contacts:count"])

    def _rebounded(self, sim):
        z, vz = sim.ball_vector(0, "position")[2], sim.ball_vector(0, "velocity")[2]
        return z > self.config["radius"] and vz > 0

    def stop_criteria(self):
        return [When(self._rebounded, "first rebound"), SimTime(self.config["max_time"])]

    def summarize(self, sim):
        h = sim.history
        vz, touch = h.column("ball:0:velocity:z"), h.column("contacts:count") > 0
        impact = float(-vz.min())
        rebound = float(sim.ball_vector(0, "velocity")[2])
        return {"impact_speed": impact, "rebound_speed": rebound, "restitution": rebound / impact,
                "fall_time": float(h.column("time")[touch][0]) if touch.any() else math.nan}

    def tables(self, sim):
        h = sim.history
        return {"bounce": Table.from_columns(time=h.column("time"), height=h.column("ball:0:position:z"))}

    def figures(self, sim):
        return {"height": line_plot(self.tables(sim)["bounce"], "time", ["height"], "t (s)", "z (m)")}


@pytest.fixture(scope="module")
def dropped():
    proto = BallDrop()
    calls = []
    res = proto.run(progress=lambda done, total, msg: calls.append((done, total, msg)))
    return proto, res, calls


def test_the_run_stops_at_the_first_rebound_with_the_analytic_speeds(dropped):
    proto, res, calls = dropped
    c, sim = proto.config, proto.sim
    v_impact = math.sqrt(c["speed"] ** 2 + 2 * G * c["gap"])
    assert res.stopped_by == "first rebound"
    assert res.summary["impact_speed"] == pytest.approx(v_impact, rel=1e-3)         # energy conservation
    assert res.summary["restitution"] == pytest.approx(c["restitution"], rel=0.01)
    assert res.summary["fall_time"] == pytest.approx((v_impact - c["speed"]) / G, abs=2 * sim.dt)
    # stopped within one chunk of leaving the floor, not later
    height = sim.ball_vector(0, "position")[2] - c["radius"]
    assert 0 < height <= BallDrop.chunk_steps * sim.dt * res.summary["rebound_speed"]
    # progress: after every chunk, steps done counting up, the time bound as total
    assert [d for d, _, _ in calls] == sorted(d for d, _, _ in calls) and calls[-1][0] == sim.step_count
    assert all(t == pytest.approx(c["max_time"] / sim.dt, abs=2) for _, t, _ in calls)


def test_the_result_is_a_run_directory_that_reads_back(dropped, tmp_path):
    proto, res, _ = dropped
    out = tmp_path / "drop"
    assert res.write(str(out)) == str(out)
    assert sorted(os.listdir(out)) == ["bounce.csv", "config.toml", "height.png", "history.csv", "result.json",
                                       "status.json"]
    back = ProtocolResult.read(str(out))
    # config.toml: the resolved config, every default filled in; it reruns the same protocol
    assert back.protocol == "ball_drop" and back.config == proto.config and set(back.config) == set(BallDrop.keys)
    assert BallDrop.from_toml(str(out / "config.toml")).config == proto.config
    for k in ("impact_speed", "restitution", "fall_time"):
        assert back.summary[k] == res.summary[k]                       # exact: JSON round-trips floats
    assert back.summary["restitution"] == pytest.approx(proto.config["restitution"], rel=0.01)
    assert back.stopped_by == "first rebound" and back.run["steps"] == proto.sim.step_count
    assert back.history.columns == res.history.columns and np.array_equal(back.history.rows, res.history.rows)
    assert np.array_equal(back.tables["bounce"].column("height"), proto.sim.history.column("ball:0:position:z"))
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "complete" and status["protocol"] == "ball_drop"
    assert status["files"] == ["bounce.csv", "height.png"]
    assert (out / "height.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the plot and the table are this run's own files: --overwrite replaces the folder ...
    with pytest.raises(ConfigError, match="--overwrite"):
        res.write(str(out))
    res.write(str(out), overwrite=True)
    # ... but a file somebody added makes it someone's data, never replaced
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not a Mastic run directory"):
        res.write(str(out), overwrite=True)
    assert (out / "notes.txt").read_text() == "mine"


def test_bad_config_is_a_one_line_error_naming_protocol_and_key():
    with pytest.raises(ConfigError) as e:
        BallDrop(radiuss=0.01)
    assert str(e.value).startswith("ball_drop.radiuss = 0.01: unknown key; allowed: radius, gap,")
    with pytest.raises(ConfigError) as e:
        BallDrop({"restitution": 1.5})
    assert str(e.value) == "ball_drop.restitution = 1.5: must be > 0 and ≤ 1"
    with pytest.raises(ConfigError) as e:
        BallDrop(radius="1 cm")
    assert str(e.value) == "ball_drop.radius = '1 cm': must be a number (m)"
    p = BallDrop()
    with pytest.raises(ConfigError, match=r"^ball_drop.gap = -1.0: must be ≥ 0 \(m\)$"):
        p.configure({"gap": -1.0, "speed": 2.0})
    assert p.config["speed"] == 1.0                    # a refused change changes nothing


def test_a_run_needs_a_bounded_stop_criterion_and_steps_stop_exactly():
    class Open(BallDrop):
        def stop_criteria(self):
            return [When(self._rebounded, "first rebound")]
    p = Open()
    with pytest.raises(ConfigError, match=r"^ball_drop.stop = \['first rebound'\]: a run needs a bounded"):
        p.run()
    res = p.run(stop=Steps(37), chunk=10)              # chunks end on the bound exactly
    assert res.stopped_by == "37 steps" and p.sim.step_count == 37


def test_importing_the_protocol_base_does_not_start_taichi():
    code = "import sys, protocols, protocols.base; print(sorted(m for m in sys.modules if m.startswith('taichi')))"
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=ROOT))
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"
