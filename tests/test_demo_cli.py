"""`mastic demo`: the README's first command runs the embedded small virtual triaxial test
series and prints the Mohr–Coulomb c and φ that its result.json holds."""
import json
import math
import os
import re
import subprocess
import sys

import pytest

from app.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_pour_options_without_pour_are_refused(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--balls", "400", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--balls" in err[0] and "--pour" in err[0]
    assert not out.exists()


@pytest.mark.slow    # the whole embedded series: a few minutes on two cores
def test_demo_runs_the_triaxial_series_and_prints_c_and_phi(tmp_path):
    out = tmp_path / "demo"
    p = subprocess.run([sys.executable, "-m", "app.cli", "demo", "--out", str(out), "--quiet"], cwd=ROOT,
                       capture_output=True, text=True, timeout=3000)
    assert p.returncode == 0, p.stderr
    res = json.loads((out / "result.json").read_text())
    s = res["summary"]
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("Mohr–Coulomb")]
    assert len(line) == 1
    m = re.search(r"c = (\S+) MPa.*φ = (\S+)°", line[0])
    # the printed figures are result.json's (MPa to 4 significant digits, degrees to 0.1°)
    assert float(m.group(1)) == pytest.approx(s["cohesion"] / 1e6, rel=1e-3, abs=1e-7)
    assert float(m.group(2)) == pytest.approx(s["friction_angle_deg"], abs=0.051)
    # a frictional skeleton: φ between 10° and 60°, the envelope a straight line through the peaks
    assert 10.0 < s["friction_angle_deg"] < 60.0 and s["r2"] > 0.95
    assert len(s["tests"]) == 4
    for t in s["tests"]:
        for k in ("confining_pressure", "peak_deviator_stress", "axial_strain_at_peak",
                  "confining_error_max", "confining_error_rms", "inertial_number_max"):
            assert k in t and math.isfinite(t[k])
        # a dry skeleton unconfined cannot stand: no modulus (None, never NaN); every
        # confined test has one
        if t["confining_pressure"] > 0:
            assert math.isfinite(t["e50"]) and t["e50"] > 0
        else:
            assert t["e50"] is None or math.isfinite(t["e50"])
        # the servo holds σ3 within 3 % RMS over the test (2.3 % measured at σ3 = 0.1 MPa); a loose skeleton giving way
        # at its first peak moves it by up to 8.5 % for a moment (σ3 = 0.1 MPa, measured)
        assert t["confining_error_rms"] < 0.03 and t["confining_error_max"] < 0.10
    for f in ("stress_strain.png", "volumetric.png", "mohr_circles.png", "test-1.csv", "specimen.npz",
              "config.toml", "status.json"):
        assert (out / f).is_file(), f
