"""stdout carries only the output asked for: JSON that parses, a report, no Taichi banner or
log line; progress bars and messages go to stderr. Every command runs as ``mastic`` does,
in a process of its own (Taichi prints its banner on import, once per process)."""
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MESH = os.path.join(ROOT, "assets", "meshes", "ellipsoid_6x4x2mm.stl")


def mastic(*args, cwd=ROOT):
    """Run ``mastic ARGS`` from the source tree with Taichi's own defaults (no banner
    switch set from outside); returns the finished process."""
    env = {k: v for k, v in os.environ.items() if k != "ENABLE_TAICHI_HEADER_PRINT"}
    env["PYTHONPATH"] = ROOT
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=600)


def no_taichi_line(text):
    return not any(line.lstrip().startswith(("[Taichi]", "[I ", "[W ", "[E ")) for line in text.splitlines())


@pytest.mark.parametrize("args", [["--help"], ["run", "--help"], ["bench", "--help"]], ids=" ".join)
def test_help_is_alone_on_stdout(args):
    p = mastic(*args)
    assert p.returncode == 0 and p.stdout.startswith("usage: mastic") and no_taichi_line(p.stdout)


def test_a_bad_input_is_one_line_on_stderr_and_nothing_on_stdout(tmp_path):
    p = mastic("run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "run"))
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1 and p.stderr.startswith("mastic: error:")


def test_shape_params_json_parses():
    """The issue's pipe: ``mastic shape params FILE --json | python3 -m json.tool``; the
    ellipsoid's semi-axes 6, 4, 2 mm give L, S = 12, 4 mm (1 % for the mesh facets)."""
    p = mastic("shape", "params", MESH, "--json")
    assert p.returncode == 0, p.stderr
    row = json.loads(p.stdout)[0]
    assert row["L"] == pytest.approx(12e-3, rel=0.01) and row["S"] == pytest.approx(4e-3, rel=0.01)


def test_shape_fill_json_parses(tmp_path):
    p = mastic("shape", "fill", MESH, "--spheres", "4", "--candidates", "200", "--samples",
               "2000", "--out", str(tmp_path / "t.npz"), "--json")
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    assert report["n_spheres"] == 4 and (tmp_path / "t.npz").exists()


def test_run_prints_one_summary_line_and_its_bar_on_stderr(tmp_path):
    p = mastic("run", os.path.join(ROOT, "assets", "scenes", "chung_ooi_1_glass.toml"), "--out", str(tmp_path / "r"))
    assert p.returncode == 0, p.stderr
    assert len(p.stdout.splitlines()) == 1 and " steps, " in p.stdout and no_taichi_line(p.stdout)
    assert "mastic run" in p.stderr


def _bench(name, args, tmp_path):
    out = tmp_path / f"{name}.json"
    p = mastic("bench", name, *args, "--json", str(out))
    assert p.returncode == 0, p.stderr
    assert no_taichi_line(p.stdout) and p.stdout.strip()
    # one bar for the whole benchmark on stderr, naming each run in turn
    assert f"bench {name}" in p.stderr and "run 1/" in p.stderr
    return p, json.loads(out.read_text())


@pytest.mark.slow   # the default-run budget; default run: the shape --json, help and run stdout tests; test_bench runs the benchmark
def test_bench_throughput_report_on_stdout_figures_in_json(tmp_path):
    p, res = _bench("throughput", ["--n", "1000", "--steps", "5", "--repeat", "1"], tmp_path)
    assert res["runs"][0]["n"] == 1000 and "1000 balls: timed run 1/1" in p.stderr


@pytest.mark.slow   # 22 s; default run: the other commands' stdout
def test_bench_agreement_keeps_its_workers_output_off_stdout(tmp_path):
    """Two worker processes (each imports Taichi, which would print its banner); two CPU
    runs of the same scene agree to the bit."""
    p, res = _bench("agreement", ["--arch", "cpu", "--n", "1000", "--steps", "5"], tmp_path)
    assert res["max_position_difference_over_radius"] == 0.0 and len(p.stdout.splitlines()) == 1


@pytest.mark.slow     # the same path as throughput's (in process) and agreement's (workers) checks above
@pytest.mark.parametrize("name,args", [("polydisperse", ["--n", "500", "--steps", "5"]), ("compile", [])],
                         ids=["polydisperse", "compile"])
def test_other_benchmarks_keep_stdout_for_their_report(name, args, tmp_path):
    _, res = _bench(name, args, tmp_path)
    assert res["benchmark"] == name
