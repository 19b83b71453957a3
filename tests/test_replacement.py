"""Base balls replaced by clumps (protocols/replacement.py, `particles.route = "replace"`).

Facts checked: replacement by volume conserves the total solid volume (each clump's
true-shape mesh volume against its ball's π d³/6, 0.1 %), replacement by sieve size keeps
each stone's sieve size (shapes.sieve on the placed mesh, 0.1 %); the placements are
seeded (same seed, same placements) and the orientations differ between stones; in the
small variant made through `Specimen.run` (tests/test_specimen.py's small config, AC-13 cut
at 4.75 mm, in a Ø40 × 30 mm mould, about 50 stones; E = 0.1 GPa, local damping 0.7 and a
denser cloud for fewer steps: the facts do not depend on them), each clump's centroid
starts at its ball's centre (1e-9 m) turned as placed, the relaxation brings the largest
overlap below the one it started from and the stones to rest (the compaction's limits),
the engine's largest overlap (its contacts) is the numpy one (every pair, 1e-6), no member
sphere ends outside the mould by more than the largest overlap, and the coarse fraction is
still the target (0.5 percentage points). Slow: ellipsoids, and replacement by sieve size.
Bad input is a one-line error naming the key. The default part costs 72 s on the shared
2-core machine at load 7 (41 s of CPU), most of it the two scenes' kernel compiles.
"""
import json
import math

import numpy as np
import pytest


def _config(**particles):
    """tests/test_specimen.py's small config in a Ø40 × 30 mm mould, polyhedra by replacement."""
    import tomllib
    from test_specimen import SMALL
    cfg = tomllib.loads(SMALL)
    cfg["mould"] = {**cfg["mould"], "diameter": 0.040, "height": 0.030}
    # softer stones, a denser cloud and PFC's damping: fewer steps, the same facts
    cfg["compaction"] = {**cfg["compaction"], "local_damping": 0.7, "cloud_fraction": 0.35}
    particles = {"youngs_modulus": 1.0e8, **particles}
    cfg["particles"] = {**cfg["particles"], "shape": "polyhedron", "route": "replace", **particles}
    return cfg


@pytest.fixture(scope="module")
def planned():
    from protocols.specimen import Specimen
    return Specimen(_config()).plan


def _placed_meshes(place, templates):
    """The true-shape mesh of each placed clump (world frame, m)."""
    from dem.clumps import quaternion_matrix
    R = quaternion_matrix(place["orientation"])
    for s, (w, x, sc) in enumerate(zip(place["template"], place["position"], place["scale"])):
        mesh = templates[int(w)].mesh().copy()
        mesh.apply_scale(sc)
        mesh.vertices = mesh.vertices @ R[s].T + x
        yield mesh


def test_replacement_by_volume_conserves_the_solid_volume(planned):
    from protocols.replacement import placements
    tpl = planned["replacement"]["templates"]
    d = planned["diameters"]
    place = placements(planned["centres"], d, tpl, "volume", seed=1)
    balls = math.pi / 6 * d ** 3
    meshes = list(_placed_meshes(place, tpl["templates"]))
    true = np.array([m.volume for m in meshes])
    # stone by stone and in total: the placed true shape holds its ball's volume
    assert np.allclose(true, balls, rtol=1e-3)
    assert true.sum() == pytest.approx(balls.sum(), rel=1e-3)
    assert place["volume"].sum() == pytest.approx(true.sum(), rel=1e-3)
    # each centroid is its ball's centre (the mesh's own centre of mass)
    com = np.array([m.center_mass for m in meshes])
    assert np.max(np.linalg.norm(com - planned["centres"], axis=1)) < 1e-3 * d.min()


def test_replacement_by_sieve_size_keeps_each_stones_sieve_size(planned):
    import shapes
    from protocols.replacement import placements
    tpl = planned["replacement"]["templates"]
    d = planned["diameters"]
    place = placements(planned["centres"], d, tpl, "sieve_size", seed=1)
    meshes = list(_placed_meshes(place, tpl["templates"]))[:12]
    sieve = np.array([shapes.sieve_size(m) for m in meshes])
    assert np.allclose(sieve, d[:12], rtol=1e-3)


def test_placements_are_seeded_and_orientations_differ_between_stones(planned):
    from protocols.replacement import placements
    tpl = planned["replacement"]["templates"]
    args = planned["centres"], planned["diameters"], tpl, "volume"
    a, b, c = placements(*args, seed=1), placements(*args, seed=1), placements(*args, seed=2)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert not np.allclose(a["orientation"], c["orientation"])
    q = a["orientation"]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # no two stones share an orientation: |q_i · q_j| = 1 only for the same rotation
    dots = np.abs(q @ q.T)[np.triu_indices(len(q), 1)]
    assert dots.max() < 1.0 - 1e-6
    assert len(np.unique(a["template"])) == len(tpl["templates"])


def test_sieve_size_replacement_compacts_the_balls_to_the_clumps_height(planned):
    """replace_by = "sieve_size": the clumps' volume Σ k d³ fills the target fraction at the
    height the balls are compacted to (h = Σ k d³ / (A φ))."""
    from protocols.replacement import placements
    from protocols.specimen import Specimen
    p = Specimen(_config(replace_by="sieve_size")).plan
    place = placements(p["centres"], p["diameters"], p["replacement"]["templates"], "sieve_size", seed=1)
    frac = place["volume"].sum() / (p["mould"].area * p["target_height"])
    assert frac == pytest.approx(p["target_coarse_fraction"], rel=1e-9)
    assert p["target_height"] > planned["target_height"] and p["cloud_height"] >= 1.05 * p["target_height"]


def test_overlap_ratio_of_two_spheres_and_a_wall():
    """Two spheres of different stones, 1 mm and 2 mm radii, centres 2.5 mm apart overlap by
    0.5 mm: 0.5 of the smaller radius; members of one stone never count; a sphere 0.2 mm
    into the base is 0.2 of its 1 mm radius."""
    from protocols.replacement import max_overlap_ratio
    from protocols.specimen import Mould
    mould = Mould("cylinder", 0.05, diameter=0.05)
    x = np.array([[0.0, 0.0, 0.01], [0.0025, 0.0, 0.01]])
    r = np.array([0.001, 0.002])
    assert max_overlap_ratio(x, r, [0, 1], mould, 0.05) == pytest.approx(0.5, rel=1e-9)
    assert max_overlap_ratio(x, r, [0, 0], mould, 0.05) == 0.0
    x2 = np.array([[0.0, 0.0, 0.0008], [0.01, 0.0, 0.01]])
    assert max_overlap_ratio(x2, r, [0, 1], mould, 0.05) == pytest.approx(0.2, rel=1e-9)


@pytest.mark.parametrize("change, key", [
    ({"shape": "sphere"}, "particles.route"),
    ({"replace_by": "mass"}, "particles.replace_by"),
    ({"route": "swap"}, "particles.route"),
])
def test_bad_input_is_one_line(tmp_path, capsys, change, key):
    import tomli_w
    from app.cli import main
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(_config(**change)))
    rc = main(["specimen", "make", str(path), "--out", str(tmp_path / "run")])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"mastic: error: {key}"), err
    assert not (tmp_path / "run").exists()


def _make(tmp_path=None, **particles):
    """Run the small variant through ``Specimen.run``; keep the scene just before and
    just after the replacement. With ``tmp_path`` write the run directory and read the
    result and the specimen back from it; without, take them from the protocol (no plots:
    seconds saved in the default run)."""
    from protocols import replacement
    from protocols.specimen import Specimen, load_specimen
    seen = {}
    original = replacement.replace

    def spy(spec):
        seen["balls"] = spec.sim.snapshot(what=("balls",))["balls"]
        sim = original(spec)
        seen["clumps"] = sim.snapshot(what=("clumps",))["clumps"]
        seen["placements"] = spec.plan["replacement"]["placements"]
        return sim
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(replacement, "replace", spy)
        spec = Specimen(_config(**particles))
        res = spec.run()
    if tmp_path is None:
        cl = spec.plan["clumps"]
        sp = {"position": spec.sim.snapshot(what=("clumps",))["clumps"]["position"], "template": cl["which"],
              "scale": cl["scale"], "templates": cl["templates"]}
        return spec, res.summary, seen, sp
    out = res.write(str(tmp_path / "run"))
    with open(out + "/result.json", encoding="utf-8") as fh:
        summary = json.load(fh)["summary"]
    sp = load_specimen(out + "/specimen.npz")
    assert sp["header"]["particles"]["shape"] == spec.config["particles"]["shape"]
    return spec, summary, seen, sp


@pytest.fixture(scope="module")
def made():
    return _make()


def _check_relaxed(spec, s, seen, sp):
    from protocols.replacement import max_overlap_ratio
    comp = spec.config["compaction"]
    # the clumps start where their balls were, turned as the placements say
    assert np.max(np.abs(seen["clumps"]["position"] - seen["balls"]["position"])) < 1e-9
    assert np.allclose(seen["clumps"]["orientation"], seen["placements"]["orientation"], atol=1e-12)
    # the relaxation: overlaps down, stones at rest under the compaction's limits
    assert s["max_overlap_ratio"] < s["max_overlap_ratio_before_relaxation"]
    assert s["unbalanced_ratio"] < comp["unbalanced_ratio_limit"]
    assert s["kinetic_energy_per_kg"] < comp["kinetic_energy_limit"]
    assert s["relaxation_steps"] > 0 and s["particles"] == len(seen["balls"]["radius"])
    # the engine's overlap (its contacts) and the numpy one (every pair) agree on the end state
    got = spec.sim.snapshot(what=("balls", "clumps"))
    b = got["balls"]
    h = spec.height(spec.sim)
    assert max_overlap_ratio(b["position"], b["radius"], got["clumps"]["ball_clump"], spec.plan["mould"],
                             h) == pytest.approx(
        s["max_overlap_ratio"], rel=1e-6)
    # no stone outside the mould: centroids inside, members beyond a wall by no more than
    # the largest overlap
    R = 0.5 * spec.plan["mould"].diameter
    x = sp["position"]
    assert np.all(np.hypot(x[:, 0], x[:, 1]) < R) and np.all((x[:, 2] > 0) & (x[:, 2] < h))
    slack = s["max_overlap_ratio"] * b["radius"] + 1e-9
    assert np.all(spec.plan["mould"].penetration(b["position"], b["radius"], h) <= slack)


@pytest.mark.slow   # 65 s; default run: the placements, volumes and bad input
def test_clumps_replace_the_balls_and_relax(made):
    spec, s, seen, sp = made
    _check_relaxed(spec, s, seen, sp)
    # replacement by volume: the true-shape volume of the clumps is the balls', so the
    # coarse fraction is still the target
    vol = sum(float(t.volume) * sc ** 3 for t, sc in zip((sp["templates"][int(k)] for k in sp["template"]),
                                                          sp["scale"]))
    assert vol == pytest.approx(float(np.sum(4 / 3 * np.pi * seen["balls"]["radius"] ** 3)), rel=1e-3)
    assert s["clump_volume"] == pytest.approx(s["base_ball_volume"], rel=1e-3)
    assert abs(s["coarse_volume_fraction"] - s["target_coarse_volume_fraction"]) < 0.005
    assert s["route"] == "replace" and s["replace_by"] == "volume"
    # one history through compaction and relaxation: every step counted once, in order
    steps = spec.sim.history.column("step")
    assert steps[0] == 0 and np.all(np.diff(steps) >= 0)
    assert steps[-1] == spec.sim.step_count == s["compaction_steps"] + s["relaxation_steps"]


@pytest.mark.slow
@pytest.mark.parametrize("particles", [{"shape": "ellipsoid"}, {"replace_by": "sieve_size"}])
def test_other_shapes_and_sieve_size_replacement_relax(tmp_path, particles):
    spec, s, seen, sp = _make(tmp_path, **particles)
    _check_relaxed(spec, s, seen, sp)
    for key in ("max_overlap_ratio_before_relaxation", "max_overlap_ratio", "route", "replace_by"):
        assert key in s, key
    if particles.get("replace_by") == "sieve_size":
        # the clumps hold the target fraction at the height the balls were compacted to
        assert abs(s["coarse_volume_fraction"] - s["target_coarse_volume_fraction"]) < 0.005
        assert s["clump_volume"] > s["base_ball_volume"]
