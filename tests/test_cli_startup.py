"""The command line starts without Taichi: help, the shape utility, and a bad scene file.

Each command runs in a fresh interpreter through ``app.cli.main`` and reports which modules
it imported; Taichi (1–2 s of start-up) may load only once a simulation is built.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MESH = os.path.join(ROOT, "assets", "meshes", "polyhedron_20v_d10mm.stl")
SCENE = os.path.join(ROOT, "assets", "scenes", "chung_ooi_1_glass.toml")

# stdout and stderr of the command are captured so the probe's own line is the only output
PROBE = """
import contextlib, io, json, sys
out, err = io.StringIO(), io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
    import app.cli
    try:
        rc = app.cli.main(sys.argv[1:])
    except SystemExit as exc:      # --help exits through argparse
        rc = exc.code
print(json.dumps({"rc": rc, "stdout": out.getvalue(), "stderr": err.getvalue(),
                  "taichi": sorted(m for m in sys.modules if m.split(".")[0] == "taichi"),
                  "heavy": sorted({m.split(".")[0] for m in sys.modules} & {"scipy", "trimesh", "viser"}),
                  "modules": sorted(m for m in sys.modules if m.split(".")[0] in ("dem", "shapes"))}))
"""


def probe(argv, cwd=ROOT):
    env = dict(os.environ, PYTHONPATH=ROOT)   # this checkout's code, from any working folder
    p = subprocess.run([sys.executable, "-c", PROBE, *argv], cwd=cwd, env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["view", "--help"], ["bench", "--help"],
                                  ["shape", "--help"]])
def test_help_never_imports_taichi(argv):
    res = probe(argv)
    assert res["rc"] == 0 and res["stdout"].startswith("usage: mastic")
    assert res["taichi"] == []
    # nor what only running a command needs (shapes and the viewer load their names lazily)
    assert res["heavy"] == []


def test_run_help_still_lists_every_scene_key():
    """The key reference is rendered when the help is shown, not when the parser is built."""
    from dem.scenefile import reference
    res = probe(["run", "--help"])
    assert reference() in res["stdout"]
    assert res["taichi"] == []


def test_shape_params_json_never_imports_taichi_or_the_engine():
    res = probe(["shape", "params", MESH, "--json"])
    assert res["rc"] == 0, res["stderr"]
    rows = json.loads(res["stdout"])      # the JSON asked for, alone on stdout
    assert rows and rows[0]["file"].endswith("polyhedron_20v_d10mm.stl")
    assert res["taichi"] == []
    # nor the scene schema: only the Taichi-free error, atomic-write and run-directory helpers
    # of dem/ (the run directory's SIGTERM guard wraps every command)
    assert [m for m in res["modules"] if m.startswith("dem")] == ["dem", "dem.atomic", "dem.errors", "dem.rundir",
                                                                  "dem.runstatus"]


def test_bad_scene_file_fails_before_taichi(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(SCENE).read_text().replace("safety = 0.05", "safety = 2.0", 1))
    res = probe(["run", str(bad), "--out", str(tmp_path / "run"), "--quiet"])
    assert res["rc"] == 2
    assert res["stderr"].count("\n") == 1 and res["stderr"].startswith("mastic: error: simulation.safety")
    assert res["taichi"] == [] and not (tmp_path / "run").exists()


def test_refused_run_directory_fails_before_taichi(tmp_path):
    """The run directory is checked before the engine starts: the current folder is refused."""
    scene = tmp_path / "scene.toml"
    scene.write_text(Path(SCENE).read_text())
    res = probe(["run", str(scene), "--out", "."], cwd=tmp_path)
    assert res["rc"] == 2 and res["stderr"].count("\n") == 1 and "mastic: error:" in res["stderr"]
    assert res["taichi"] == []
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]


def test_scene_schema_and_settings_import_without_taichi():
    """A scene file loads into a Model and validated Settings without the engine."""
    code = ("import sys, dem; from dem import Settings, scenefile; "
            f"s = scenefile.load({SCENE!r}); s.settings.validate(); Settings(precision='f32').validate(); "
            "print(s.model.n_balls, sorted(m for m in sys.modules if m.split('.')[0] == 'taichi'))")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["2", "[]"]


def test_lazy_packages_resolve_every_public_name():
    """shapes and app.viewer load their names on first use; every name they export resolves."""
    code = ("import shapes, app.viewer as v\n"
            "for mod in (shapes, v):\n"
            "    missing = [n for n in mod.__all__ if n not in mod._LAZY and n not in vars(mod)]\n"
            "    assert not missing, missing\n"
            "    assert all(getattr(mod, n) is not None for n in mod.__all__)\n"
            "from shapes import fill_spheres, load_mesh\n"
            "from app.viewer import RunSession, NullViewer\n"
            "print('ok')")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["ok"]
