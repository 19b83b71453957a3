"""Run control with the null backend: streaming rate, pause/resume/step, parameters,
scene files and a protocol plugged in from outside. The session serves on the test's (Taichi)
thread; each test script controls it from another thread, as the browser does."""
import os
import time

import numpy as np
import pytest

from app.viewer import DemoProtocol, NullViewer, RunSession, SceneFileProtocol, sources
from app.viewer.session import Pacer
from dem.errors import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "assets", "scenes", "chung_ooi_1_glass.toml")
# drawing threads at normal priority: every core runs a test worker, and the default idle
# class would leave them no CPU, so waits for a drawn frame would time out
NICE = 0


def demo_session(rate=10.0, autostart=True, clock=None, **params):
    """A session (demo, 300 balls, long enough never to finish) with a null viewer."""
    v = NullViewer(nice=NICE)
    p = DemoProtocol(**({"balls": 300, "duration": 50.0} | params))
    return RunSession(p, v, rate=rate, autostart=autostart, sources=sources(), clock=clock), v


def drive(s, v, script):
    """Serve the session on this (the Taichi) thread while ``script`` controls it."""
    try:
        s.drive(script, timeout=60)
    finally:
        v.close()
    assert not v.errors


def wait_until(condition, timeout=180.0, what="the condition"):
    """Poll ``condition()`` until it holds; the timeout only bounds a hang (a cold kernel
    cache on a busy machine takes tens of seconds to compile the demo)."""
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, f"{what} did not happen in {timeout} s"
        time.sleep(0.02)


def test_the_pacer_keeps_a_grid_and_restarts_it_after_a_stall():
    p = Pacer()
    assert p.due(0.0)
    p.published(0.0, rate=10.0)
    assert not p.due(0.0999) and p.due(0.1)
    p.published(0.13, rate=10.0)           # published late: the next stays on the 0.1 s grid
    assert p.next == pytest.approx(0.2, abs=1e-12)
    p.published(0.75, rate=10.0)           # a stall of several periods: no burst to catch up
    assert p.next == pytest.approx(0.85, abs=1e-12) and not p.due(0.84)
    p.published(0.85, rate=2.0)            # a new rate applies from the next period
    assert p.next == pytest.approx(1.35, abs=1e-12)


def test_snapshots_follow_the_clock_at_the_configured_rate():
    """With a clock that reads 1/256 s per simulated step (binary fractions: the schedule's
    sums are exact), an 8 Hz session publishes a snapshot every 32 steps exactly; set to
    2 Hz while running, every 128 from the next one on. The clock is the session's, so this
    holds however fast the machine runs."""
    box = {}
    s, v = demo_session(rate=8.0, clock=lambda: box["s"].sim.step_count / 256.0)
    box["s"] = s

    def script(s):
        assert s.wait_state("running", 120)
        wait_until(lambda: len(v.received) >= 12, what="12 snapshots at 8 Hz")
        s.rate = 2.0                                    # the rate can change while running
        # snapshots taken before the change may still be on their way: wait for three gaps
        # of the new period
        wait_until(lambda: np.count_nonzero(np.diff([k for _, k in v.received]) == 128) >= 3,
                   what="3 snapshots at 2 Hz")
        s.pause().result(60)
        steps = [k for _, k in v.received]
        assert steps[-1] == s.step                      # the paused state's own snapshot
        gaps = np.diff(steps[:-1]).tolist()             # the ones published while running
        k = gaps.index(128) if 128 in gaps else len(gaps)      # the first gap at 2 Hz
        assert k >= 11 and gaps[:k] == [32] * k, gaps
        assert len(gaps) - k >= 3 and gaps[k:] == [128] * (len(gaps) - k), gaps
        # paused, no snapshot follows, so the mailbox empties even on a loaded machine
        assert v.wait_drawn(timeout=60)
        assert v.frame is not None and len(v.frame.balls) == 300
        # history rows stream with the snapshots, none lost or repeated
        rows = v.history.array()
        assert v.history.columns[:2] == ["step", "time"]
        assert len(rows) >= 5 and np.all(np.diff(rows[:, 0]) == 100)   # the demo records every 100 steps
    drive(s, v, script)


def test_pause_stops_the_step_counter_and_resume_restarts_it():
    s, v = demo_session(rate=10.0)

    def script(s):
        assert s.wait_state("running", 120)
        time.sleep(0.5)
        s.pause().result(120)                           # at the end of the chunk (maybe compiling)
        assert s.state == "paused"
        paused_at = s.step
        n = len(v.received)
        time.sleep(0.8)
        assert s.step == paused_at                       # nothing advances while paused
        assert s.call(lambda sim: sim.step_count).result(120) == paused_at
        assert len(v.received) == n                      # and nothing is streamed
        s.step_once(37).result(30)
        assert s.state == "paused" and s.step == paused_at + 37
        assert v.received[-1][1] == paused_at + 37
        s.resume().result(120)
        # the first history row and health check may compile first
        wait_until(lambda: s.step > paused_at + 37, timeout=60, what="a step after the resume")
        assert s.state == "running" and s.step > paused_at + 37
        s.stop().result(120)
        assert s.state == "stopped"
        stopped_at = s.step
        time.sleep(0.3)
        assert s.step == stopped_at
    drive(s, v, script)


@pytest.mark.slow   # 32 s; default run: the scheduling, pause and step
def test_parameters_are_edited_before_start_and_locked_while_running():
    s, v = demo_session(autostart=False, balls=200)

    def script(s):
        assert s.wait_state("ready", 120)
        assert v.wait_drawn(timeout=120) and v.info.n_balls == 200 and s.step == 0
        assert s.set_params({"balls": 150, "friction": 0.3}).result(120)["balls"] == 150
        with pytest.raises(ConfigError, match="demo.nonsense"):
            s.set_params({"nonsense": 1}).result(120)
        with pytest.raises(ConfigError, match="demo.balls"):
            s.set_params({"balls": 2.5}).result(120)
        s.start().result(120)
        assert s.state == "running"
        assert v.wait_drawn(timeout=120)
        assert v.info.n_balls == 150 and v.snapshot.n_balls == 150
        with pytest.raises(RuntimeError, match="before a start"):
            s.set_params({"balls": 100}).result(120)
        assert s.protocol.config["balls"] == 150
    drive(s, v, script)


def test_a_scene_file_runs_to_the_end_with_its_recorders():
    proto = SceneFileProtocol(SCENE)
    assert [p.name for p in proto.params][:1] in (["duration"], ["steps"])
    v = NullViewer(nice=NICE)
    s = RunSession(None, v, rate=50.0, sources=sources(SCENE))

    def script(s):
        assert os.path.basename(SCENE) in s.sources
        s.select(os.path.basename(SCENE)).result(120)
        assert s.state == "ready"
        s.start().result(120)
        assert s.wait_state("finished", 120)
        assert s.progress == pytest.approx(1.0)
        assert v.wait_drawn(timeout=120)
        assert v.snapshot.state == "finished"
        assert "contacts:max_normal_force" in v.history.columns
        assert len(v.history.rows) == s.call(lambda sim: len(sim.history.rows)).result(120)
        assert any("max_normal_force" in k for k in v.info.curves)
        assert v.snapshot.step == s.call(lambda sim: sim.step_count).result(120)
    drive(s, v, script)


class MovingFloor(DemoProtocol):
    """A protocol from outside: drives the floor down and plots its own curve."""
    name = "moving-floor"

    def default_params(self):
        return super().default_params() + [
            __import__("app.viewer", fromlist=["Param"]).Param("floor_speed", 0.02, "m/s", "", "float", 0, 1)]

    def scene_config(self):
        cfg = super().scene_config()
        cfg["history"]["record"] = ["wall:floor:position"]
        return cfg

    def build(self):
        sim = super().build()
        sim.set_wall_velocity("floor", [0.0, 0.0, -self.config["floor_speed"]])
        self.advanced = 0
        return sim

    def remaining_steps(self, sim):
        return max(0, 3000 - sim.step_count)

    def advance(self, sim, steps, callback=None, callback_every=100):
        self.advanced += steps
        super().advance(sim, steps, callback, callback_every)

    def curves(self, sim):
        return {"floor height (m)": ["wall:floor:position:z"]}


def test_a_protocol_plugs_into_the_session_and_moves_its_walls():
    proto = MovingFloor(balls=100, duration=1.0)
    v = NullViewer(nice=NICE)
    s = RunSession(proto, v, rate=20.0, autostart=True)

    def script(s):
        assert s.wait_state("finished", 120)
        assert v.wait_drawn(timeout=120)
        assert s.step == 3000 and proto.advanced == 3000
        assert v.info.curves == {"floor height (m)": ["wall:floor:position:z"]}
        g = s.call(lambda sim: sim.model.walls.find("floor")).result(120)
        t = v.snapshot.time
        assert v.snapshot.wall_offset[g] == pytest.approx([0.0, 0.0, -0.02 * t], rel=1e-9, abs=1e-15)
        floor = v.frame.walls[g]
        assert floor.name == "floor" and np.allclose(floor.offset, v.snapshot.wall_offset[g])
        z = v.history.column("wall:floor:position:z")
        assert z[-1] == pytest.approx(-0.02 * v.history.column("time")[-1], rel=1e-9)
    drive(s, v, script)


class Broken(DemoProtocol):
    def build(self):
        raise ConfigError("broken.key", 1, "is broken on purpose")


def test_a_failing_build_is_an_error_state_with_the_message():
    v = NullViewer(nice=NICE)
    s = RunSession(Broken(), v, autostart=True)

    def script(s):
        assert s.wait_state("error", 30)
        assert "broken.key" in s.message
    drive(s, v, script)


def test_fast_snapshots_match_the_engine_api():
    """Snapshots copy raw engine tables; what the viewer derives equals Engine.contacts()."""
    from app.viewer.snapshot import Capturer
    sim = DemoProtocol(balls=300, duration=1.0).build()
    sim.run(duration=0.3)                              # the bed has formed: many contacts
    cap = Capturer(sim)
    snap = cap()
    assert cap.raw                                     # the fast path is in use for this engine
    c, ref = dict(snap.contacts), sim.engine.contacts()
    assert len(ref["i"]) > 200
    for k in ref:
        if np.issubdtype(np.asarray(ref[k]).dtype, np.integer):
            assert np.array_equal(c[k], ref[k]), k
        else:
            assert np.allclose(c[k], ref[k], rtol=1e-9, atol=0.0), k
    b = sim.engine.ball_arrays()
    assert np.array_equal(snap.position, b["position"]) and np.array_equal(snap.velocity, b["velocity"])
