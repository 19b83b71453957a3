"""Scene files and the command line: the run directory, the help, bad input."""
import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from app.cli import main
from dem import scenefile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "assets", "scenes", "chung_ooi_1_glass.toml")


def test_run_writes_run_directory_matching_hertz(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", SCENE, "--out", str(out), "--quiet"]) == 0
    assert sorted(os.listdir(out)) == ["checkpoint.npz", "config.toml", "history.csv", "result.json", "status.json"]
    with open(out / "history.csv") as fh:
        header = next(csv.reader(fh))
    assert header[:2] == ["step", "time"]
    assert "ball:0:velocity:x" in header and "ball:0:angular_velocity:z" in header
    res = json.loads((out / "result.json").read_text())
    for key in ("steps", "simulated_time", "wall_time", "dt", "particle_steps_per_second"):
        assert key in res
    assert res["simulated_time"] == pytest.approx(6.0e-5, abs=res["dt"])
    hist = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    # Hertz theory for the scene (see its header): peak force 10.70 kN
    es = 1 / (2 * (1 - 0.2 ** 2) / 4.8e10)
    m = 2800 * 4 / 3 * math.pi * 0.01 ** 3 / 2
    delta = (15 * m * 20 ** 2 / (16 * es * math.sqrt(0.005))) ** 0.4
    assert hist["contactsmax_normal_force"].max() == pytest.approx(4 / 3 * es * math.sqrt(0.005) * delta ** 1.5, rel=0.01)
    assert res["final"]["ball:0:velocity:x"] == pytest.approx(-10.0, rel=1e-3)
    # config.toml is the resolved scene, with the keys of each material's model only
    import tomllib
    resolved = tomllib.loads((out / "config.toml").read_text())
    assert {m["model"] for m in resolved["materials"]} == {"hertz"}
    for m in resolved["materials"]:
        assert "youngs_modulus" in m and "normal_stiffness" not in m and "shear_stiffness" not in m
    # ... and it runs again to the same result
    out2 = tmp_path / "again"
    assert main(["run", str(out / "config.toml"), "--out", str(out2), "--quiet"]) == 0
    res2 = json.loads((out2 / "result.json").read_text())
    assert res2["final"] == pytest.approx(res["final"], rel=1e-12)


@pytest.mark.slow     # checkpoint resume is in the default run (test_checkpoint)
def test_resume_from_checkpoint_continues_the_run(tmp_path):
    cfg = scenefile.load_toml(SCENE)
    cfg["simulation"]["duration"] = 3.0e-5
    import tomli_w
    half = tmp_path / "half.toml"
    half.write_text(tomli_w.dumps(cfg))
    assert main(["run", str(half), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert main(["run", SCENE, "--out", str(tmp_path / "b"), "--quiet",
                 "--resume", str(tmp_path / "a" / "checkpoint.npz")]) == 0
    assert main(["run", SCENE, "--out", str(tmp_path / "c"), "--quiet"]) == 0
    rb = json.loads((tmp_path / "b" / "result.json").read_text())
    rc = json.loads((tmp_path / "c" / "result.json").read_text())
    assert rb["steps"] == rc["steps"]
    assert rb["final"] == pytest.approx(rc["final"], rel=1e-9, abs=1e-12)


def test_help_documents_every_key_with_unit(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    for sec, (schema, _) in scenefile.SECTIONS.items():
        assert sec in text
        for key, k in schema.items():
            assert f"  {key} " in text or f"  {key:<18}" in text
            assert f"[{k.unit}]" in text


BASE = """
[simulation]
steps = 10
{sim}
[[materials]]
name = "glass"
{mat}
[[balls]]
material = "{ball_mat}"
radius = {radius}
position = [0.0, 0.0, 0.02]
[[walls]]
type = "plane"
normal = {normal}
"""

BAD = {
    "unknown key": (dict(sim="dtt = 1e-6"), "simulation.dtt"),
    "missing material": (dict(ball_mat="steel"), "balls[0].material"),
    "negative radius": (dict(radius="-0.01"), "balls[0].radius"),
    "poisson ratio": (dict(mat="poisson_ratio = 0.5"), "poisson_ratio"),
    "zero normal": (dict(normal="[0.0, 0.0, 0.0]"), "walls[0].normal"),
    "dt above critical": (dict(sim="dt = 1.0e-3"), "simulation.dt"),
    "bad toml": (dict(sim="dt = = 1"), "scene"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_line_and_leaves_nothing(case, tmp_path, capsys):
    fields, key = BAD[case]
    text = BASE.format(**{**dict(sim="", mat="", ball_mat="glass", radius="0.01", normal="[0.0, 0.0, 1.0]"),
                          **fields})
    path = tmp_path / "scene.toml"
    path.write_text(text)
    out = tmp_path / "run"
    code = main(["run", str(path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0
    assert len(err) == 1 and key in err[0], err
    if case == "dt above critical":
        assert "critical time step" in err[0]
    assert not out.exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".run")]


def test_bad_input_from_a_fresh_process_has_no_traceback(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(BASE.format(sim="", mat="poisson_ratio = 0.7", ball_mat="glass", radius="0.01",
                                normal="[0.0, 0.0, 1.0]"))
    p = subprocess.run([sys.executable, "-m", "app.cli", "run", str(path), "--out", str(tmp_path / "r")],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "materials[0].poisson_ratio" in lines[0] and "Traceback" not in p.stderr


@pytest.mark.slow   # 42 s; the pour runs by default in the viewer's demo tests
def test_demo_writes_a_settled_bed(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--pour", "--out", str(out), "--balls", "400", "--duration", "0.3", "--quiet"]) == 0
    res = json.loads((out / "result.json").read_text())
    bed = res["bed"]
    # a settled bed of frictional spheres: random loose to dense packing
    assert 0.33 < bed["porosity"] < 0.48
    assert 3.0 < bed["coordination_number"] < 7.0
    assert bed["kinetic_energy"] < 1e-3 * res["balls"] * 2650 * 4 / 3 * math.pi * 0.0025 ** 3 * 9.81 * 0.02
    assert "porosity" in capsys.readouterr().out


@pytest.mark.slow     # the scene keys are validated in the default run
def test_threads_key_picks_serial_or_parallel_loops():
    from dem.simulation import Simulation
    for value, serial in (("serial", True), ("parallel", False), ("auto", True)):
        cfg = scenefile.resolve({"simulation": {"steps": 1, "threads": value}, "materials": [{"name": "m"}],
                                 "balls": [{"radius": 0.01, "position": [0, 0, 0]}]})
        sc = scenefile.build(cfg)
        assert Simulation(sc.model, sc.settings).engine.serial is serial
    with pytest.raises(scenefile.ConfigError, match="simulation.threads"):
        scenefile.resolve({"simulation": {"steps": 1, "threads": "many"}, "materials": [{"name": "m"}]})


def test_ball_clouds_avoid_balls_already_placed():
    """Two clouds in the same box and an explicit ball: no two balls overlap."""
    from scipy.spatial.distance import pdist
    cloud = {"count": 200, "radius_min": 0.002, "radius_max": 0.003, "shape": "box",
             "lo": [0, 0, 0], "hi": [0.05, 0.05, 0.05]}
    cfg = scenefile.resolve({"simulation": {"steps": 1}, "materials": [{"name": "m"}],
                             "balls": [{"radius": 0.01, "position": [0.025, 0.025, 0.025]}],
                             "ball_clouds": [dict(cloud, seed=1), dict(cloud, seed=2)]})
    m = scenefile.build(cfg).model
    assert m.n_balls == 401
    gap = pdist(m.position) - (m.radius[:, None] + m.radius[None, :])[np.triu_indices(401, 1)]
    assert gap.min() >= 0.0


def test_resolved_materials_hold_only_their_models_keys():
    """Defaults of the other contact model are left out; keys the file gives stay (a
    [[pairs]] model override may read them)."""
    cfg = scenefile.resolve({"simulation": {"steps": 1},
                             "materials": [{"name": "h"}, {"name": "l", "model": "linear"},
                                           {"name": "g", "normal_stiffness": 5.0e6}]})
    h, lin, g = cfg["materials"]
    assert h["youngs_modulus"] == 7.0e10 and "normal_stiffness" not in h and "shear_stiffness" not in h
    assert lin["normal_stiffness"] == 1.0e6 and "youngs_modulus" not in lin and "poisson_ratio" not in lin
    assert g["normal_stiffness"] == 5.0e6 and "shear_stiffness" not in g


@pytest.mark.parametrize("raw, line", [
    ({"simulation": {"steps": 1}, "materials": [{}]},
     "materials[0].name is missing: is required (material name, referenced by balls, walls and pairs)"),
    ({"simulation": {}, "materials": [{"name": "m"}]},
     "simulation.duration is missing: give exactly one of duration (s) or steps"),
])
def test_missing_keys_say_missing(raw, line):
    with pytest.raises(scenefile.ConfigError) as exc:
        scenefile.resolve(raw)
    assert str(exc.value) == line


def test_a_folder_or_binary_file_as_scene_is_one_line(tmp_path, capsys):
    (tmp_path / "scene.toml").write_bytes(b"\xff\xfe\x00binary")
    cases = {str(tmp_path): "is a folder; expected a scene file (TOML)",
             str(tmp_path / "scene.toml"): "is not text (not UTF-8); expected a scene file (TOML)",
             str(tmp_path / "none.toml"): "file not found; expected a scene file (TOML)"}
    for path, what in cases.items():
        assert main(["run", path, "--out", str(tmp_path / "run"), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"mastic: error: scene = {path!r}: {what}, e.g. scene.toml"], err
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]


def test_help_gives_each_default_once(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    lines = capsys.readouterr().out.splitlines()
    assert "  skin               [m] Verlet-list skin (default 0.2 × mean ball radius)" in lines
    assert "  name               [-] material name, referenced by balls, walls and pairs (required)" in lines
    for line in lines:
        assert not ("(default: none)" in line and line.count("default") > 1), line
        assert "(default: required)" not in line, line


def test_a_key_of_another_wall_kind_is_named_with_the_kinds_own(tmp_path, capsys):
    """The [[walls]] schema is the union of the registered kinds' keys; a plane given a
    cylinder's radius is an error naming the key and listing the plane's keys (exit 2)."""
    path = tmp_path / "scene.toml"
    path.write_text(BASE.format(sim="", mat="", ball_mat="glass", radius="0.01", normal="[0.0, 0.0, 1.0]")
                    + "radius = 0.05\n")
    code = main(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "walls[0].radius = 0.05: not a plane-wall key; allowed: type, name, material, velocity, servo, point, normal" \
        in err[0]
    assert not (tmp_path / "run").exists()
