"""Virtual specimens (protocols/specimen.py): the small variant of issue 15 (AC-13 cut at
4.75 mm, spheres, a Ø60 × 40 mm mould, about 135 stones) made through the command line.

Facts checked: the platen ends at the height that gives the target coarse-particle volume
fraction, which the stones' exact solid volume then fills to within 0.5 percentage points;
every stone's centre is inside the mould; the exact coarse fraction agrees with an
independent voxel count of the same spheres (0.5 % of it: the voxel error at 0.4 mm voxels
on 4.75–16 mm stones is below that, overlaps are 1e-3 of the volume); the sieve analysis
of the stones meets the design curve at every sieve above the cut (1 percentage point);
VV, VMA and VFA of the specimen are those of the mix design (volumetrics.md) when the
coarse fraction is; the specimen file round-trips and refuses what is not one. The stones
are softer than rock (E = 0.5 GPa) so that the test runs in seconds: the volumetric facts
do not depend on the stiffness.
"""
import json
import math
import os
import pickle

import numpy as np
import pytest

from dem.errors import ConfigError

SMALL = """
seed = 1
[mould]
shape = "cylinder"
diameter = 0.060
height = 0.040
[gradation]
name = "AC-13"
cut_size = 0.00475
[mix]
binder_content_percent = 4.8
aggregate_density = 2700.0
binder_density = 1030.0
air_voids_percent = 4.0
[particles]
shape = "sphere"
youngs_modulus = 5.0e8
[compaction]
density_scaling = 100.0
max_steps = 200000
"""


def _cli(argv, capsys):
    from app.cli import main
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """The small variant made once by `mastic specimen make`."""
    root = tmp_path_factory.mktemp("specimen")
    cfg = root / "small.toml"
    cfg.write_text(SMALL)
    from app.cli import main
    rc = main(["specimen", "make", str(cfg), "--out", str(root / "run"), "--quiet"])
    assert rc == 0
    with open(root / "run" / "result.json", encoding="utf-8") as fh:
        res = json.load(fh)
    return root / "run", res


def test_run_directory_holds_the_specimen_and_its_plots(made):
    run, res = made
    for f in ("specimen.npz", "result.json", "config.toml", "history.csv", "compaction.png", "sieve.png",
              "status.json"):
        assert (run / f).is_file(), f
    s = res["summary"]
    for key in ("sieves_mm", "passing_percent", "target_passing_percent", "coarse_volume_fraction",
                "target_coarse_volume_fraction", "air_voids_percent", "vma_percent", "vfa_percent", "particles",
                "max_overlap_ratio"):
        assert key in s, key
    assert s["scaling"] == {"kind": "density", "factor": 100.0}
    # the compaction curve: height falls from the cloud's top to the target, and the history
    # holds the coarse fraction the height implies
    hist = np.genfromtxt(run / "history.csv", delimiter=",", names=True)
    h = hist["compactionheight"]
    assert h[0] > 1.2 * s["target_height"] and abs(h[-1] - s["target_height"]) < 1e-6
    assert np.allclose(hist["compactioncoarse_fraction"] * h, hist["compactioncoarse_fraction"][-1] * h[-1],
                       rtol=1e-9)


def test_coarse_fraction_within_half_a_point_of_the_target(made):
    _, res = made
    s = res["summary"]
    assert abs(s["coarse_volume_fraction"] - s["target_coarse_volume_fraction"]) < 0.005
    # the target is the mix's: (1 − VMA/100) Pc, Pc = 1 − 53 % passing 4.75 mm for AC-13
    assert s["target_coarse_volume_fraction"] == pytest.approx((1 - s["vma_percent"] / 100) * 0.47, rel=0.01)
    # the stones are at rest and pressed by no more than the platen's servo stress
    assert s["unbalanced_ratio"] < 1e-2 and s["kinetic_energy_per_kg"] < 1e-5
    assert s["max_overlap_ratio"] < 0.1


def test_sieve_analysis_meets_the_design_curve(made):
    s = made[1]["summary"]
    assert s["sieves_mm"] == [16.0, 13.2, 9.5, 4.75]
    assert np.max(np.abs(np.subtract(s["passing_percent"], s["target_passing_percent"]))) < 1.0


def test_volumetrics_are_the_mix_design(made):
    """At the target coarse fraction the specimen's VV, VMA, VFA are the mix's: VV 4 %,
    VMA = 100 (1 − Gmb Ps / (100 Gsb)) with Gmm = 100 / (Ps/Gse + Pb/Gb), Gmb = Gmm (1 − VV/100)."""
    s = made[1]["summary"]
    gmm = 100 / (95.2 / 2.7 + 4.8 / 1.03)
    vma = 100 * (1 - gmm * 0.96 * 95.2 / (100 * 2.7))
    assert s["air_voids_percent"] == pytest.approx(4.0, abs=0.05)
    assert s["vma_percent"] == pytest.approx(vma, abs=0.05)
    assert s["vfa_percent"] == pytest.approx(100 * (vma - 4.0) / vma, abs=0.3)


def test_every_stone_inside_the_mould(made):
    from protocols.specimen import load_specimen
    run, res = made
    sp = load_specimen(str(run / "specimen.npz"))
    p, r = sp["position"], sp["radius"]
    h = sp["header"]["mould"]["height"]
    assert len(r) == res["summary"]["particles"]
    # no stone pokes through a wall by more than the contacts' largest overlap
    slack = res["summary"]["max_overlap_ratio"] * r + 1e-9
    assert np.all(np.hypot(p[:, 0], p[:, 1]) + r <= 0.030 + slack)
    assert np.all(p[:, 2] - r >= -slack) and np.all(p[:, 2] + r <= h + slack)


def test_exact_coarse_fraction_against_a_voxel_count(made):
    from scipy.spatial import cKDTree
    from protocols.specimen import load_specimen
    run, res = made
    sp = load_specimen(str(run / "specimen.npz"))
    p, r = sp["position"], sp["radius"]
    H, R = sp["header"]["mould"]["height"], 0.030
    h = 4e-4
    ax = np.arange(-R + h / 2, R, h)
    zs = np.arange(h / 2, H, h)
    X, Y = np.meshgrid(ax, ax, indexing="ij")
    keep = X ** 2 + Y ** 2 <= R ** 2
    xy = np.stack([X[keep], Y[keep]], axis=1)
    tree = cKDTree(p)
    solid = total = 0
    for z in zs:
        pts = np.column_stack([xy, np.full(len(xy), z)])
        d, i = tree.query(pts, k=4)
        inside = np.any(d <= r[np.minimum(i, len(r) - 1)], axis=1)
        solid += int(inside.sum())
        total += len(pts)
    voxel = solid / total
    exact = res["summary"]["coarse_volume_fraction"]
    assert voxel == pytest.approx(exact, rel=5e-3)
    # the engine's porosity estimate of the same mould volume (overlaps counted once)
    assert res["summary"]["dem_porosity"] == pytest.approx(1 - exact, abs=0.01)


def test_report_prints_the_result_figures(made, capsys):
    run, res = made
    rc, out, err = _cli(["specimen", "report", str(run / "specimen.npz"), "--json"], capsys)
    assert rc == 0 and err == ""
    rep = json.loads(out)
    for key in ("sieves_mm", "passing_percent", "target_passing_percent", "coarse_volume_fraction",
                "target_coarse_volume_fraction", "air_voids_percent", "vma_percent", "vfa_percent", "particles",
                "max_overlap_ratio"):
        assert rep[key] == pytest.approx(res["summary"][key], rel=1e-9), key
    rc, out, _ = _cli(["specimen", "report", str(run / "specimen.npz")], capsys)
    assert rc == 0 and "coarse volume fraction" in out


def test_specimen_loads_into_a_new_scene(made):
    from dem import SceneBuilder
    from protocols.specimen import load_specimen, specimen_into_builder
    run, _ = made
    sp = load_specimen(str(run / "specimen.npz"))
    b = SceneBuilder()
    b.add_material(name="stone", density=2700.0)
    specimen_into_builder(str(run / "specimen.npz"), b, material="stone")
    c, r = b.ball_spheres()
    assert np.array_equal(c, sp["position"]) and np.array_equal(r, sp["radius"])
    assert sp["header"]["format"] == "mastic-specimen" and sp["header"]["seed"] == 1
    assert sp["header"]["gradation"]["name"] == "AC-13"


def test_specimen_file_is_checked(made, tmp_path):
    from protocols.specimen import load_specimen
    run, _ = made
    bad = tmp_path / "pickle.npz"
    bad.write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(ConfigError, match="not a Mastic specimen file"):
        load_specimen(str(bad))
    with np.load(run / "specimen.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    head = json.loads(str(arrays["header"]))
    head["format_version"] = 99
    arrays["header"] = np.array(json.dumps(head))
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(ConfigError, match="format_version is 99"):
        load_specimen(str(tmp_path / "v99.npz"))
    with pytest.raises(ConfigError, match="no such file"):
        load_specimen(str(tmp_path / "none.npz"))


def test_different_seeds_place_different_stones():
    import tomllib
    from protocols.specimen import Specimen
    cfg = tomllib.loads(SMALL)
    a, b, c = Specimen(cfg), Specimen(cfg), Specimen({**cfg, "seed": 2})
    assert np.array_equal(a.plan["centres"], b.plan["centres"])
    assert np.array_equal(a.plan["diameters"], b.plan["diameters"])
    assert len(a.plan["diameters"]) != len(c.plan["diameters"]) or not np.array_equal(a.plan["centres"],
                                                                                      c.plan["centres"])


@pytest.mark.parametrize("change, key", [
    ({"mould": {"diameter": 0.015}}, "mould.diameter"),
    ({"mould": {"height": 0.012}}, "mould.height"),
    ({"mould": {"depth": 0.1}}, "mould.depth"),
    ({"compaction": {"target_coarse_fraction": 0.7}}, "compaction.target_coarse_fraction"),
    ({"compaction": {"max_coarse_fraction": 0.3}}, "mix.air_voids_percent"),
    ({"gradation": {"name": "AC-13", "cut_size": 0.05}}, "gradation.cut_size"),
    ({"compaction": {"density_scaling": 0.5}}, "compaction.density_scaling"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, change, key):
    import tomllib
    import tomli_w
    cfg = tomllib.loads(SMALL)
    for sec, vals in change.items():
        cfg[sec] = {**cfg[sec], **vals}
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(cfg))
    rc, out, err = _cli(["specimen", "make", str(path), "--out", str(tmp_path / "run")], capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"mastic: error: {key}"), err
    assert not (tmp_path / "run").exists()


def test_report_and_make_help_start_without_taichi(made):
    from test_cli_startup import probe
    run, _ = made
    res = probe(["specimen", "report", str(run / "specimen.npz"), "--json"])
    assert res["rc"] == 0 and json.loads(res["stdout"])["particles"] > 0
    assert res["taichi"] == []
    res = probe(["specimen", "make", "--help"])
    assert res["rc"] == 0 and "[compaction]" in res["stdout"] and res["taichi"] == []


TINY = SMALL.replace("diameter = 0.060", "diameter = 0.040").replace("height = 0.040", "height = 0.020")


@pytest.mark.slow   # 47 s (one-thread kernels compile again); the engine's bit-identical determinism stays covered by default by tests/test_checkpoint.py
def test_same_seed_same_specimen_bitwise_in_deterministic_mode():
    import tomllib
    from protocols.specimen import Specimen
    cfg = {**tomllib.loads(TINY), "deterministic": True}
    runs = []
    for _ in range(2):
        proto = Specimen(cfg)
        proto.run()
        runs.append(proto.specimen_data(proto.sim))
    assert len(runs[0]["radius"]) > 10
    assert np.array_equal(runs[0]["position"], runs[1]["position"])
    assert np.array_equal(runs[0]["radius"], runs[1]["radius"])
    assert runs[0]["header"]["volumetrics"] == runs[1]["header"]["volumetrics"]


@pytest.mark.slow
def test_density_scaling_leaves_the_specimen_unchanged(made):
    """The small variant without density scaling (f = 1, ten times the steps) against the
    default f = 100: the same coarse fraction (0.5 percentage point), DEM porosity (0.01)
    and coordination number (15 %)."""
    import tomllib
    from protocols.specimen import Specimen
    cfg = tomllib.loads(SMALL)
    cfg["compaction"] = {**cfg["compaction"], "density_scaling": 1.0, "max_steps": 2_000_000}
    plain = Specimen(cfg).run().summary
    scaled = made[1]["summary"]
    assert plain["scaling"]["factor"] == 1.0
    assert plain["coarse_volume_fraction"] == pytest.approx(scaled["coarse_volume_fraction"], abs=0.005)
    assert plain["dem_porosity"] == pytest.approx(scaled["dem_porosity"], abs=0.01)
    assert plain["coordination_number"] == pytest.approx(scaled["coordination_number"], rel=0.15)


def test_moulds_presets_and_prisms_hold_their_clouds():
    """The Marshall preset and a prism: the stones fill the target coarse fraction of the
    mould (mass sampled to round-off), and the cloud lies inside the extended mould without
    overlap."""
    import tomllib
    from scipy.spatial import cKDTree
    from protocols.specimen import Specimen
    base = tomllib.loads(SMALL)
    marshall = Specimen({**base, "mould": {"preset": "marshall"}}).plan
    assert (marshall["mould"].diameter, marshall["mould"].height) == (0.1016, 0.0635)
    prism = Specimen({**base, "mould": {"shape": "prism", "length": 0.08, "width": 0.05, "height": 0.04}}).plan
    for p in (marshall, prism):
        m, x, r = p["mould"], p["centres"], 0.5 * p["diameters"]
        assert p["target_height"] == pytest.approx(m.height, rel=1e-6)
        assert np.all(m.penetration(x, r, p["cloud_height"]) <= 1e-12)
        pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")
        d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
        assert np.all(d >= r[pairs[:, 0]] + r[pairs[:, 1]])


def test_a_prism_too_narrow_for_the_largest_stone_is_refused():
    import tomllib
    from protocols.specimen import Specimen
    base = tomllib.loads(SMALL)
    with pytest.raises(ConfigError, match=r"mould.width = 0.015: the mould is too small for the largest stone \(16 mm"):
        Specimen({**base, "mould": {"shape": "prism", "length": 0.08, "width": 0.015, "height": 0.04}})


def _clump_config(shape):
    import tomllib
    cfg = tomllib.loads(SMALL)
    cfg["particles"] = {**cfg["particles"], "shape": shape}
    return cfg


def test_clump_stones_meet_the_gradation_and_the_target_volume():
    """Polyhedral clumps sized by the sieve criterion of shapes.sieve: sampled with the
    templates' mean volume per sieve size cubed, the specimen's true solid volume and its
    sieve analysis stay within 3 % and 2 percentage points of the target."""
    import shapes
    from protocols.specimen import Specimen
    plan = Specimen(_clump_config("polyhedron")).plan
    cl = plan["clumps"]
    assert len(cl["templates"]) == 3
    for t, sieve in zip(cl["templates"], cl["sieve"]):
        assert sieve == pytest.approx(shapes.sieve_size(t.mesh()), rel=1e-9)
        assert sieve == pytest.approx(0.01, rel=0.05)     # made at a 10 mm sieve size, then filled
    coarse = plan["solid_volume"] / plan["mould"].volume
    assert coarse == pytest.approx(plan["target_coarse_fraction"], rel=0.03)
    g = plan["gradation"]
    assert np.max(np.abs(np.subtract(g["passing_percent"], g["target_passing_percent"]))) < 2.0


def _voxel_volume_of_clumps(sp, h=2.5e-4):
    """Σ over the stones of the voxels inside each true shape (convex: inside every face
    plane), each counted in full: neither clipped by the mould nor shared with a neighbour."""
    import trimesh
    from dem.clumps import quaternion_matrix
    planes = []
    for t in sp["templates"]:
        mesh = trimesh.Trimesh(t.vertices, t.faces, process=False)
        planes.append((mesh.face_normals, np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles[:, 0]),
                       float(np.max(np.linalg.norm(t.vertices, axis=1)))))
    total = 0.0
    for x, q, sc, k in zip(sp["position"], sp["orientation"], sp["scale"], sp["template"]):
        n, off, reach = planes[int(k)]
        ax = np.arange(-reach * sc + h / 2, reach * sc, h)
        g = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
        body = g @ quaternion_matrix(q) / sc
        total += np.count_nonzero(np.all(body @ n.T <= off, axis=1)) * h ** 3
    return total


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["polyhedron", "ellipsoid"])
def test_clump_specimen_compacts_and_reloads(tmp_path, shape):
    from dem import SceneBuilder
    from protocols.specimen import Specimen, load_specimen, specimen_into_builder
    res = Specimen(_clump_config(shape)).run()
    s = res.summary
    assert abs(s["coarse_volume_fraction"] - s["target_coarse_volume_fraction"]) < 0.005
    out = res.write(str(tmp_path / "run"))
    sp = load_specimen(out + "/specimen.npz")
    assert s["particles"] == len(sp["position"])
    # the exact volumes Σ V_template s³ against a voxel count of the placed true shapes
    m = sp["header"]["mould"]
    volume = math.pi * m["diameter"] ** 2 / 4 * m["height"]
    assert _voxel_volume_of_clumps(sp) / volume == pytest.approx(s["coarse_volume_fraction"], rel=0.01)
    # the members touch, the true shapes' corners may overlap a neighbour or a wall: the
    # engine's true-shape porosity of the mould can only be higher than 1 − coarse
    assert s["dem_porosity"] >= 1 - s["coarse_volume_fraction"] - 0.005
    assert sp["header"]["particles"]["shape"] == shape and len(sp["templates"]) == 3
    b = SceneBuilder()
    b.add_material(name="stone", density=2700.0)
    specimen_into_builder(sp, b, material="stone")
    centroids, _ = b.clump_spheres()
    assert np.allclose(centroids, sp["position"])
