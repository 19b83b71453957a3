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
