"""The throughput benchmark's scene and report (figures themselves are not tested)."""
import json

import numpy as np
import pytest

from app.bench.lattice import DIAMETER, SPACING, lattice_model
from app.bench.throughput import liggghts_input
from app.cli import main


def test_lattice_has_six_contacts_per_ball_and_memory_under_1_kib(tmp_path):
    out = tmp_path / "b.json"
    assert main(["bench", "throughput", "--n", "1000", "--steps", "5", "--repeat", "2", "--phases",
                 "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    run = res["runs"][0]
    assert run["n"] == 1000
    # 10×10×10 lattice: 3 × 10 × 10 × 9 ball pairs, each overlapping by 3 µm
    assert run["pairs"] == 2700
    assert run["contacts"] == 2700 + 6 * 100
    assert len(run["repeats"]) == 2 and run["particle_steps_per_second"] > 0
    assert run["bytes_per_particle"] < 1024
    # the phases of the step, each timed alone (figures themselves are not tested)
    assert set(run["phases_ms"]) == {"kick_drift", "move_walls", "contacts", "final_kick", "step",
                                     "final_kick_fused", "step_fused"}
    assert all(v > 0 for v in run["phases_ms"].values())


def test_liggghts_twin_describes_the_same_scene():
    text = liggghts_input(1000, 10)
    assert text.count("wall/gran model hertz tangential history primitive") == 6
    assert f"diameter {DIAMETER}" in text and f"lattice sc {SPACING}" in text
    assert "youngsModulus peratomtype 5.0e7" in text and "coefficientFriction peratomtypepair 1 0.5" in text
    m = lattice_model(1000)
    assert m.n_balls == 1000 and np.allclose(m.radius, DIAMETER / 2)


def test_accuracy_benchmark_at_the_default_step(tmp_path):
    """At the default 0.2 of the critical step the Hertz peak force is within 0.5 % and the
    restitution within 1 % (the accuracy benchmark's criterion for the default)."""
    from app.bench.accuracy import accuracy, plot
    res = accuracy(safeties=(0.05, 0.2), precisions=("f64",), packing=False)
    by = {r["safety"]: r for r in res["rows"]}
    assert by[0.2]["test1_peak_force_error"] < 0.005 and by[0.2]["test3_restitution_error"] < 0.01
    assert by[0.05]["test3_restitution_error"] < by[0.2]["test3_restitution_error"]
    assert res["recommended_safety"] == 0.2
    plot(res, str(tmp_path / "acc.png"))
    assert (tmp_path / "acc.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow     # the accuracy benchmark runs in the default run at the default step
def test_packing_accuracy_converges_to_the_reference_run():
    """A settled polydisperse bed under a sudden load: at the default 0.2 of the critical
    step the positions stay within 1e-3 of a radius and the peak contact force within 1 %
    of a run at 0.01 (measured 1.9e-5 and 0.04 % on 300 balls), and 0.05 is closer still."""
    from app.bench.packing_accuracy import packing_accuracy
    rows = {r["safety"]: r for r in packing_accuracy((0.05, 0.2), ("f64",), n=120)}
    assert rows[0.2]["packing_position_error"] < 1e-3 and rows[0.2]["packing_force_error"] < 0.01
    assert rows[0.05]["packing_position_error"] < rows[0.2]["packing_position_error"]


@pytest.mark.slow   # 31 s; the other benchmarks' figures and JSON stay covered by default in this file
def test_polydisperse_benchmark_writes_its_figures(tmp_path):
    out = tmp_path / "p.json"
    assert main(["bench", "polydisperse", "--n", "2000", "--steps", "20", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    poly, mono = res["polydisperse"], res["monodisperse"]
    assert poly["n"] == mono["n"] == 2000
    assert poly["radius_max"] / poly["radius_min"] > 8 and mono["radius_max"] == mono["radius_min"]
    assert poly["grid_levels"] > 1 and mono["grid_levels"] == 1
    for r in (poly, mono):
        for key in ("particle_steps_per_second", "wall_time", "bytes_per_particle", "peak_rss_bytes", "dt"):
            assert r[key] > 0
        assert r["rebuilds"] >= 0 and 0 <= r["rebuild_time"] <= r["wall_time"]
    assert res["cost_ratio"] > 0 and res["target_cost_ratio"] == 2.0


def test_agreement_benchmark_compares_two_backends_ball_by_ball(tmp_path):
    """Two CPU processes of the perturbed lattice (serial below 15 000 balls) agree to the
    last bit; the benchmark maps balls by scene index, not storage slot."""
    out = tmp_path / "a.json"
    assert main(["bench", "agreement", "--arch", "cpu", "--n", "1000", "--steps", "50", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["backends"] == ["cpu", "cpu"] and res["n"] == 1000
    assert res["max_position_difference_over_radius"] == 0.0
    assert res["max_velocity_difference_over_max_speed"] == 0.0


@pytest.mark.parametrize("argv, key", [(["bench", "triaxial", "--safety", "0.2,2"], "--safety"),
                                       (["bench", "triaxial", "--safety", "x"], "--safety"),
                                       (["bench", "specimen", "--shapes", "sphere,cube"], "--shapes")])
def test_protocol_benchmarks_refuse_bad_options(argv, key, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0]


@pytest.mark.slow   # two triaxial tests of 150 spheres
def test_triaxial_benchmark_safety_study():
    """The safety study runs the single test again at each further safety factor. Doubling
    the safety doubles the time step, so a run that consolidates takes about half the steps
    (the shearing, a set strain at a set rate, exactly half); a run that cannot reach
    equilibrium at its step is recorded as the study's finding, not raised (measured:
    safeties 0.4 and 0.7 never reached the equilibrium ratio 0.01, 0.2 did)."""
    from app.bench.protocols import triaxial_bench
    from dem.materials import Material
    from protocols.triaxial import Packing
    stone = Material(name="stone", model="linear", density=2700.0, normal_stiffness=1e6, shear_stiffness=1e6,
                     friction=0.5, restitution=0.5)
    loose = Packing.cloud(150, 0.002, 0.003, 0.016, 0.05, stone, seed=2)
    dense = loose.compacted(1e5, friction=0.0, servo_max_speed=0.5, safety=0.5, consolidation_tolerance=0.02)
    res = triaxial_bench(safeties=(0.4,), series=False, packing=dense, overrides={"max_consolidation_steps": 150_000})
    ref, doubled = res["safety_study"]
    assert ref is res["single"] or ref == res["single"]
    assert ref["safety"] == 0.2 and doubled["safety"] == 0.4 and ref["peak_error"] == 0.0
    assert res["single"]["sphere_steps_per_second"] == pytest.approx(
        150 * res["single"]["steps"] / res["single"]["wall_time"], rel=1e-12)
    if "error" in doubled:
        assert "max_consolidation_steps" in doubled["error"]
    else:
        assert doubled["dt"] == pytest.approx(2 * ref["dt"], rel=1e-6)
        assert 0.35 < doubled["steps"] / ref["steps"] < 0.65
