"""``mastic specimen gradation``: the table, the JSON, the sieve curve, and bad input.

The JSON figures are checked against the library and against the volumetrics of the
worked example (../shared/reference/volumetrics.md: about 1.7 kg of coarse aggregate above
2.36 mm in a Ø100 × 150 mm AC-13 specimen); the coarse mass of a specimen config scales
with its mould's volume. Bad input is one line on stderr, exit code 2, nothing written.
"""
import json
import math
import os

import pytest

from app.cli import main
from test_cli_startup import probe

CONFIG = """
seed = 1
[mould]
shape = "cylinder"
diameter = 0.150
height = 0.150
[gradation]
name = "AC-13"
cut_size = 0.00236
[mix]
binder_content_percent = 4.8
aggregate_density = 2700.0
binder_density = 1030.0
air_voids_percent = 4.0
[particles]
shape = "sphere"
"""


def test_json_alone_on_stdout_without_taichi():
    res = probe(["specimen", "gradation", "AC-13", "--cut-size", "0.00236", "--json"])
    assert res["rc"] == 0, res["stderr"]
    rep = json.loads(res["stdout"])
    assert rep["name"] == "AC-13" and rep["sieves_mm"][0] == 16.0
    assert rep["coarse_aggregate_mass"] == pytest.approx(1.7, abs=0.05)
    assert sum(f["mass"] for f in rep["fractions"]) == pytest.approx(rep["coarse_aggregate_mass"], rel=1e-12)
    assert rep["volumetrics"]["vma_percent"] == pytest.approx(15.2, abs=0.05)
    assert res["taichi"] == [] and res["heavy"] == []


@pytest.mark.parametrize("argv", [["specimen", "--help"], ["specimen", "gradation", "--help"]])
def test_help_never_imports_taichi(argv):
    res = probe(argv)
    assert res["rc"] == 0 and res["stdout"].startswith("usage: mastic specimen")
    assert res["taichi"] == [] and res["heavy"] == []


def run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_table_lists_every_sieve_with_the_mass_retained(capsys):
    rc, out, err = run(["specimen", "gradation", "SMA-13", "--cut-size", "0.00475"], capsys)
    assert rc == 0
    lines = out.splitlines()
    assert lines[0].startswith("SMA-13: JTG F40-2004")
    body = {ln.split()[0]: ln.split() for ln in lines[2:12]}
    assert body["9.5"][1:4] == ["50.0", "75.0", "62.50"]
    # retained on 4.75 mm: (62.5 − 27) % of the aggregate, over the 73 % above the cut
    coarse = float(lines[-2].split("; ")[1].split(" kg")[0])
    assert float(body["4.75"][5]) == pytest.approx(coarse * 35.5 / 73.0, rel=1e-3)
    assert len(body["2.36"]) == 4          # below the cut: nothing retained as particles
    assert "default mould" in err


def test_specimen_config_uses_its_mould(tmp_path, capsys):
    """Ø150 × 150 holds 2.25 times the coarse aggregate of Ø100 × 150."""
    cfg = tmp_path / "specimen.toml"
    cfg.write_text(CONFIG)
    rc, out, err = run(["specimen", "gradation", str(cfg), "--json"], capsys)
    assert rc == 0 and err == ""
    big = json.loads(out)
    rc, out, _ = run(["specimen", "gradation", "AC-13", "--cut-size", "0.00236", "--json"], capsys)
    small = json.loads(out)
    assert big["coarse_aggregate_mass"] == pytest.approx(2.25 * small["coarse_aggregate_mass"], rel=1e-12)
    assert big["mould"]["volume"] == pytest.approx(math.pi * 0.075 ** 2 * 0.15, rel=1e-12)


def test_cut_size_option_overrides_the_config(tmp_path, capsys):
    cfg = tmp_path / "specimen.toml"
    cfg.write_text(CONFIG)
    rc, out, _ = run(["specimen", "gradation", str(cfg), "--cut-size", "0.00475", "--json"], capsys)
    assert rc == 0 and json.loads(out)["passing_at_cut_percent"] == pytest.approx(53.0, abs=1e-12)
    rc, out, err = run(["specimen", "gradation", str(cfg), "--cut-size", "0.02"], capsys)
    assert rc == 2 and err.startswith("mastic: error: --cut-size = 0.02: ") and "nearest feasible sieve" in err


def test_png_is_written_whole(tmp_path, capsys):
    png = tmp_path / "curve.png"
    rc, out, err = run(["specimen", "gradation", "OGFC-13", "--cut-size", "0.00236", "--png", str(png)], capsys)
    assert rc == 0 and "sieve curve ->" in err and out.startswith("OGFC-13")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert os.listdir(tmp_path) == ["curve.png"]       # no temporary file left beside it


@pytest.mark.parametrize("config, key", [
    ('[gradation]\nsieves_mm = [16.0, 13.2, 9.5]\npassing_percent = [100.0, 90.0, 95.0]\n',
     "gradation.passing_percent"),
    ('[gradation]\nname = "AC-13"\ncut_size = 0.02\n', "gradation.cut_size"),
    ('[gradation]\nname = "AC-13"\n[mix]\nbinder_content_percent = 0.5\naggregate_density = 2600.0\n'
     'effective_aggregate_density = 2700.0\n', "mix.binder_content_percent"),
    ('[gradation]\nname = "AC-13"\n[mould]\nshape = "prism"\nlength = 0.3\nheight = 0.05\n', "mould.width"),
    ('[gradation]\nname = "AC-13"\n[moulds]\n', "moulds"),
    ('[gradation\nname = "AC-13"\n', "gradation"),
])
def test_bad_config_is_one_line_exit_2_nothing_written(tmp_path, capsys, config, key):
    cfg = tmp_path / "specimen.toml"
    cfg.write_text(config)
    png = tmp_path / "curve.png"
    rc, out, err = run(["specimen", "gradation", str(cfg), "--png", str(png), "--json"], capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"mastic: error: {key}"), err
    assert os.listdir(tmp_path) == ["specimen.toml"]


@pytest.mark.parametrize("argv, key", [
    (["AC-14"], "gradation = 'AC-14'"),
    (["AC-13", "--cut-size", "abc"], "--cut-size = 'abc'"),
    (["AC-13", "--cut-size", "0.00001"], "--cut-size = 1e-05"),
    (["AC-13", "--png", "nowhere/curve.png"], "--png = 'nowhere/curve.png'"),
    (["AC-13", "--png", "curve.svg"], "--png = 'curve.svg'"),
    (["missing.toml"], "gradation = 'missing.toml'"),
])
def test_bad_arguments_are_one_line_exit_2(tmp_path, capsys, monkeypatch, argv, key):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(["specimen", "gradation", *argv], capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"mastic: error: {key}"), err
    assert os.listdir(tmp_path) == []


def test_a_gradation_file_beside_the_config(tmp_path, capsys):
    """A config names its own curve file relative to its folder, from any working folder."""
    (tmp_path / "mine.toml").write_text('name = "mine"\nsieves_mm = [19.0, 9.5, 4.75]\n'
                                        'passing_percent = [100.0, 60.0, 30.0]\n')
    cfg = tmp_path / "specimen.toml"
    cfg.write_text('[gradation]\nname = "mine.toml"\ncut_size = 0.00475\n')
    rc, out, _ = run(["specimen", "gradation", str(cfg), "--json"], capsys)
    rep = json.loads(out)
    assert rc == 0 and rep["name"] == "mine"
    # 40 of the 70 % retained lies on 9.5 mm
    assert rep["fractions"][0]["mass"] == pytest.approx(rep["coarse_aggregate_mass"] * 40 / 70, rel=1e-12)
