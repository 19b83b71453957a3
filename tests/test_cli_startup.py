"""The command line starts without Taichi: help, the shape utility, and a bad scene file.

Each command runs in a fresh interpreter through ``app.cli.main`` and reports which modules
it imported; Taichi (1–2 s of start-up) may load only once a simulation is built.
"""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "assets", "scenes", "chung_ooi_1_glass.toml")


def test_scene_schema_and_settings_import_without_taichi():
    """A scene file loads into a Model and validated Settings without the engine."""
    code = ("import sys, dem; from dem import Settings, scenefile; "
            f"s = scenefile.load({SCENE!r}); s.settings.validate(); Settings(precision='f32').validate(); "
            "print(s.model.n_balls, sorted(m for m in sys.modules if m.split('.')[0] == 'taichi'))")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["2", "[]"]
