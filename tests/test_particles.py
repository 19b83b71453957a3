"""Balls and clumps added and removed during a run (Simulation.add_balls, remove_balls,
add_clumps, remove_clumps): free fall after a removal, untouched contact history kept
bit for bit, exact mass and momentum books of a feed, the impact speed of a fed ball,
clumps with their members, the insertion overlap check, and how indices and recorders
follow a renumbering."""
import math

import numpy as np
import pytest

from dem import ConfigError, Material, SceneBuilder, Settings, Simulation
from dem.clumps import template_from_spheres

R = 0.01          # m
RHO = 2700.0      # kg/m³
G = 9.81          # m/s²


def rock():
    return Material("rock", model="linear", normal_stiffness=2e5, shear_stiffness=1.5e5, density=RHO,
                    friction=0.5, restitution=0.3)


def settled_scene(record=()):
    """A column of three balls on the floor (0 bottom, 1, 2 top) and a heap of three
    (3 and 4 side by side on the floor, 5 resting on both: its contacts carry tangential
    force), settled with local damping, which is then switched off."""
    b = SceneBuilder()
    b.add_material(rock())
    for k in range(3):
        b.add_ball(R, [0, 0, R + 2 * R * k])
    b.add_ball(R, [0.1, 0, R])
    b.add_ball(R, [0.1 + 2 * R, 0, R])
    b.add_ball(R, [0.1 + R, 0, R + math.sqrt(3) * R])
    b.add_plane([0, 0, 0], [0, 0, 1], name="floor")
    sim = Simulation(b.finalize(), Settings(local_damping=0.7), record=list(record))
    sim.run(steps=3000)
    sim.settings.local_damping = 0.0    # a run reads it at its start: from here on, no damping
    return sim


def canonical(c):
    """Contacts by (lower ball, higher ball or wall) → force on the lower ball (N)."""
    out = {}
    for i, j, f in zip(c["i"], c["j"], c["force"]):
        i, j = int(i), int(j)
        if j >= 0 and j < i:
            i, j, f = j, i, -f
        out[(i, j)] = np.array(f)
    return out


def test_removed_ball_lets_the_column_above_fall_freely_and_keeps_the_others_history():
    sim = settled_scene(record=["ball:1:velocity", "ball:2:velocity", "ball:5:position"])
    before = sim.snapshot(("balls", "contacts"))
    c0 = before["contacts"]
    assert len(c0["i"]) == 7            # 0–1, 1–2, 3–5, 4–5, and 0, 3, 4 on the floor
    books = sim.energies()["total"]
    sim.remove_balls([1])
    # ids are renumbered: the balls after the removed one move down by one, in order
    new_of_old = np.array([0, -1, 1, 2, 3, 4])
    after = sim.snapshot(("balls", "contacts"))
    assert sim.model.n_balls == 5
    assert np.array_equal(after["balls"]["position"], before["balls"]["position"][[0, 2, 3, 4, 5]])
    old = {k: f for k, f in canonical(c0).items() if 1 not in k}
    old = {(int(new_of_old[i]), j if j < 0 else int(new_of_old[j])): f for (i, j), f in old.items()}
    new = canonical(after["contacts"])
    assert set(new) == set(old)         # the contacts of ball 1 went with it
    for k in old:                       # the others' forces, tangential part included, bit for bit
        assert np.array_equal(new[k], old[k]), k
    heap = [k for k in old if k[0] >= 2]
    tangential = [np.linalg.norm(old[k] - np.dot(old[k], n) * n) for k in heap
                  for n in [_normal(after, k)]]
    assert max(tangential) > 1e-3 * G * RHO * R ** 3       # the heap's contacts do carry friction
    # the energy balance reads on from where it was (the removed ball's energy left the books)
    assert sim.energies()["total"] == pytest.approx(books, abs=1e-12)
    # the top ball (now 1) falls freely from rest: v = v0 − g t, Δz = v0 t − g t²/2 (exact
    # in velocity Verlet under a constant force), 20 ms, before it meets ball 0
    v0, z0 = after["balls"]["velocity"][1].copy(), after["balls"]["position"][1].copy()
    sim.run(duration=0.02)
    t = sim.time - after["time"]
    b = sim.snapshot(("balls",))["balls"]
    assert b["velocity"][1][2] == pytest.approx(v0[2] - G * t, rel=1e-9, abs=1e-12)
    assert b["position"][1][2] - z0[2] == pytest.approx(v0[2] * t - 0.5 * G * t * t, rel=1e-9, abs=1e-12)
    assert len(sim.snapshot(("contacts",))["contacts"]["i"]) == 5    # nothing touches the faller yet
    # recorders follow their ball: ball:2 is the faller (now 1), ball:1 records NaN once removed
    h = sim.history
    assert h.column("ball:2:velocity:z")[-1] == b["velocity"][1][2]
    assert np.isnan(h.column("ball:1:velocity:z")[-1]) and not np.isnan(h.column("ball:1:velocity:z")[0])
    assert h.column("ball:5:position:z")[-1] == b["position"][4][2]
    with pytest.raises(ConfigError, match="remove_balls.*ball index must be 0 … 4"):
        sim.remove_balls([5])


def _normal(snap, key):
    c = snap["contacts"]
    for i, j, n in zip(c["i"], c["j"], c["normal"]):
        if tuple(sorted((int(i), int(j)))) == tuple(sorted(key)) or (int(i), int(j)) == key:
            return np.array(n)
    raise KeyError(key)


@pytest.mark.slow   # 61–76 s (each add/remove recompiles); default run: the removed ball
def test_fed_balls_keep_mass_and_momentum_books_and_hit_the_bed_at_the_free_fall_speed():
    sim = settled_scene()
    b0 = sim.snapshot(("balls",))["balls"]
    mass0 = b0["mass"].sum()
    p0 = (b0["mass"][:, None] * b0["velocity"]).sum(axis=0)
    # a ball overlapping a resting one beyond the limit is refused, in one line, and nothing changes
    with pytest.raises(ConfigError) as err:
        sim.add_balls(R, [[0, 0, 5.5 * R]], material="rock")
    assert "add_balls.position" in str(err.value) and "overlap ball 2" in str(err.value)
    assert "\n" not in str(err.value) and "max_overlap_ratio" in str(err.value)
    assert sim.model.n_balls == 6
    # the feed: one ball 50 mm above the heap's top ball (5), one moving sideways higher up
    h = 0.05
    top = b0["position"][5]
    vel = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]])
    new = sim.add_balls([R, 0.5 * R], [top + [0, 0, 2 * R + h], top + [0.2, 0, 0.2]], velocity=vel)
    assert list(new) == [6, 7]
    b1 = sim.snapshot(("balls",))["balls"]
    m_new = RHO * 4.0 / 3.0 * math.pi * np.array([R, 0.5 * R]) ** 3
    assert b1["mass"][6:] == pytest.approx(m_new, rel=1e-14)
    assert b1["mass"].sum() == pytest.approx(mass0 + m_new.sum(), rel=1e-14)
    p1 = (b1["mass"][:, None] * b1["velocity"]).sum(axis=0)
    assert np.allclose(p1, p0 + (m_new[:, None] * vel).sum(axis=0), rtol=0, atol=1e-15)
    assert np.array_equal(b1["position"][:6], b0["position"])
    # the dropped ball falls freely onto ball 5 and meets it at √(2 g h)
    seen = {}

    def watch(s):
        x = s.snapshot(("balls",))["balls"]
        gap = np.linalg.norm(x["position"][6] - x["position"][5]) - 2 * R
        touching = np.any((s.snapshot(("contacts",))["contacts"]["i"] == 5)
                          & (s.snapshot(("contacts",))["contacts"]["j"] == 6))
        if gap > 0:
            assert not touching
            seen["free"] = (gap, x["velocity"][6][2])
        else:
            seen["hit"] = touching
            return True
    sim.run(duration=0.2, callback=watch, callback_every=1)
    gap, vz = seen["free"]
    assert seen["hit"]                               # the bed felt the new ball when it arrived
    assert math.sqrt(vz ** 2 + 2 * G * gap) == pytest.approx(math.sqrt(2 * G * h), rel=1e-6)


@pytest.mark.slow   # 61–76 s (each add/remove recompiles); default run: the removed ball
def test_clumps_come_and_go_with_their_members():
    sim = settled_scene()
    before = sim.snapshot(("balls",))["balls"]
    pebble = template_from_spheres([[-0.5 * R, 0, 0], [0.5 * R, 0, 0]], [0.6 * R, 0.6 * R], name="pebble")
    k = sim.add_clumps(pebble, [[0.3, 0, 0.1]], orientation=(1, 0, 0, 0))
    assert list(k) == [0] and sim.model.n_clumps == 1 and sim.model.n_balls == 8
    c = sim.snapshot(("clumps",))["clumps"]
    assert list(np.flatnonzero(c["ball_clump"] == 0)) == [6, 7]
    # a clump falls freely as one body
    t0 = sim.time
    sim.run(duration=0.02)
    c = sim.snapshot(("clumps",))["clumps"]
    assert c["velocity"][0] == pytest.approx([0, 0, -G * (sim.time - t0)], rel=1e-9, abs=1e-12)
    assert c["position"][0][2] == pytest.approx(0.1 - 0.5 * G * (sim.time - t0) ** 2, rel=1e-9)
    mid = sim.snapshot(("balls",))["balls"]
    sim.remove_clumps([0])
    assert sim.model.n_clumps == 0 and sim.model.n_balls == 6
    after = sim.snapshot(("balls",))["balls"]
    assert np.array_equal(after["position"], mid["position"][:6])
    assert np.allclose(after["position"], before["position"], atol=1e-4 * R)   # the settled balls rest on
    with pytest.raises(ConfigError, match="remove_clumps"):
        sim.remove_clumps([0])
    # a ball pushed into the floor beyond the overlap limit is refused: the engine's first
    # pass finds the wall contact, and the scene stays as it was
    with pytest.raises(ConfigError) as err:
        sim.add_balls(R, [[0.5, 0, 0.3 * R]])
    assert "wall floor" in str(err.value) and "\n" not in str(err.value)
    assert sim.model.n_balls == 6
    sim.run(steps=10)
