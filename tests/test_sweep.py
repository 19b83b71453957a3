"""Factor studies on dask.distributed (protocols/sweep*.py, app/sweep_*.py).

The mechanics run on a cheap synthetic protocol (tests/sweep_synthetic.py: pure numpy,
y = 10 a + b + 0.1 c + 0.01 ε): a 2-worker LocalCluster gives per run what the run gives
made alone; a worker killed during the sweep loses no run and duplicates none; a rerun
runs nothing; the analysis ranks first the factor built to dominate, by its analytic SRC
and Sobol indices; an external `dask scheduler` / `dask worker` pair gives the same table.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import sweep_synthetic as syn  # tests/ is on the path
from dem.errors import ConfigError, MasticError

# dask warns when a worker's scratch folder is slow to make (a loaded machine): not our bug
pytestmark = pytest.mark.filterwarnings("ignore:Creating scratch directories:UserWarning")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HERE = os.path.dirname(os.path.abspath(__file__))


@pytest.fixture(autouse=True)
def synthetic_registered(monkeypatch):
    """The synthetic protocol in the PROTOCOLS table, for these tests only."""
    from app import protocol_run
    monkeypatch.setitem(protocol_run.PROTOCOLS, "synthetic", syn.ENTRY)


def _sweep(design="grid", factors=None, **sweep):
    """A synthetic sweep (protocols.sweep.Sweep) of the given design and factors."""
    from app.sweep_task import base_document, entries
    from protocols.sweep import sweep_from_dict
    factors = factors or [{"path": "synthetic.a", "values": [0.0, 0.5, 1.0]},
                          {"path": "synthetic.b", "values": [0.0, 1.0]}]
    doc = {"sweep": {"protocol": "synthetic", "design": design, "seed_key": "synthetic.seed", **sweep},
           "factors": factors}
    return sweep_from_dict(doc, HERE, entries(), base_document)


def _alone(sweep, run) -> float:
    """y of ``run`` made one by one, outside Dask."""
    return syn.SyntheticDocument(sweep.document(run)).run().summary["y"]


def _expected(sweep, run) -> float:
    d = sweep.document(run)["synthetic"]
    return syn.response(d.get("a", 0.5), d.get("b", 0.5), d.get("c", 0.5), d["seed"])


def _cluster(processes: bool):
    """A LocalCluster of two workers, one thread each: threads in this process (the cheap
    one) or worker processes (as `mastic sweep` makes); yields its client."""
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=processes, dashboard_address=":0")
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def threads_client():
    yield from _cluster(False)


@pytest.fixture(scope="module")
def process_client():
    yield from _cluster(True)


def _run(sweep, out, client, plots=False):
    from app.sweep_cli import run_sweep
    return run_sweep(sweep, str(out), client, quiet=True, plots=plots)


def test_two_process_workers_give_each_run_what_it_gives_alone(tmp_path, process_client):
    """6 design points × 2 seeds on two worker processes: every row's y equals the same run
    made alone (same seed) to 1e-12, each run id once, both workers used."""
    sweep = _sweep(factors=[{"path": "synthetic.a", "values": [0.0, 0.5, 1.0]},
                            {"path": "synthetic.b", "values": [0.0, 1.0]},
                            {"path": "synthetic.duration", "values": [0.05]}], replicates=2)
    table, _, outcomes = _run(sweep, tmp_path / "s", process_client)
    assert len(table) == 12 and table["run"].is_unique and set(table["status"]) == {"complete"}
    for run, y in zip(sweep.runs, table["y"]):
        assert y == pytest.approx(_alone(sweep, run), abs=1e-12)
    assert len({o["worker"] for o in outcomes.values()}) == 2
    assert os.path.isfile(tmp_path / "s" / "results.parquet")
    import pandas as pd
    back = pd.read_parquet(tmp_path / "s" / "results.parquet")
    np.testing.assert_allclose(back["y"].to_numpy(), table["y"].to_numpy(), rtol=0, atol=0)


def test_killed_worker_loses_no_run_and_duplicates_none(tmp_path):
    """SIGKILL one of two worker processes mid-run: every run of 6 ends complete
    exactly once with its own y, and the runs the dead worker held were resubmitted once
    (the scheduler allows no failures here) and made by another."""
    from distributed import Client, LocalCluster
    from app.sweep_cli import run_sweep
    sweep = _sweep(factors=[{"path": "synthetic.a", "values": [0.1 * k for k in range(6)]},
                            {"path": "synthetic.duration", "values": [1.0]}])
    import dask
    # no allowed failures: the scheduler gives the dead worker's runs up at once (KilledWorker)
    # and the sweep's own resubmission makes them again
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = Client(cluster)
    killed = {}

    def kill_one():
        # 0.3 s after the first run ends both workers are 0.3 s into their second 1-s run
        while not any(os.path.isdir(tmp_path / "s" / "runs" / r.id) for r in sweep.runs):
            time.sleep(0.02)
        time.sleep(0.3)
        while True:
            busy = {w: ts for w, ts in client.processing().items() if ts}
            if busy:
                addr = sorted(busy)[0]
                pid = client.run(os.getpid, workers=[addr])[addr]
                killed.update(pid=pid, tasks=list(busy[addr]))
                os.kill(pid, signal.SIGKILL)
                return
            time.sleep(0.05)
    try:
        t = threading.Thread(target=kill_one, daemon=True)
        t.start()
        table, _, outcomes = run_sweep(sweep, str(tmp_path / "s"), client, quiet=True, plots=False)
        t.join(timeout=5)
    finally:
        client.close()
        cluster.close()
    assert killed, "no worker was killed during the sweep"
    assert len(table) == 6 and table["run"].is_unique and set(table["status"]) == {"complete"}
    for run, y in zip(sweep.runs, table["y"]):
        assert y == pytest.approx(_expected(sweep, run), abs=1e-12)
    lost = [k.split("-")[-2] for k in killed["tasks"]]
    assert lost and all(not outcomes[r]["worker"].endswith(f":{killed['pid']}") for r in lost)
    assert all(outcomes[r]["attempts"] == 2 for r in lost)
    assert all(o["attempts"] == 1 for r, o in outcomes.items() if r not in lost)
    assert sorted(os.listdir(tmp_path / "s" / "runs")) == sorted([r.id for r in sweep.runs]
                                                                 + [f"{r.id}.json" for r in sweep.runs])


def test_rerun_runs_nothing_and_retries_failed_runs(tmp_path, threads_client):
    """A finished sweep rerun makes no run (another sweep into its folder is refused); a
    failed run is recorded (its one-line error), does not stop the others and is the only
    one a rerun makes again."""
    sweep = _sweep()
    out = tmp_path / "s"
    first, _, made = _run(sweep, out, threads_client)
    assert len(made) == 6
    again, _, made = _run(sweep, out, threads_client)
    assert made == {} and again.drop(columns="wall_time").equals(first.drop(columns="wall_time"))
    with pytest.raises(ConfigError, match="holds a different sweep"):    # another design, same folder
        _run(_sweep(replicates=2), out, threads_client)

    failing = _sweep(factors=[{"path": "synthetic.a", "values": [0.0, 1.0]},
                              {"path": "synthetic.fail", "values": [False, True]}])
    table, _, made = _run(failing, tmp_path / "f", threads_client)
    assert list(table["status"]) == ["complete", "failed", "complete", "failed"]
    assert all("the synthetic run failed as asked" in e and "\n" not in e for e in table["error"][table["fail"] == "true"])
    assert table["y"][table["status"] == "complete"].notna().all()
    _, _, made = _run(failing, tmp_path / "f", threads_client)
    assert sorted(made) == ["0002", "0004"]


def test_sensitivity_ranks_the_dominant_factor_src(tmp_path, threads_client):
    """LHS of 40 points over a, b, c ∈ [0, 1]: SRCs 0.995, 0.0995, 0.00995 (analytic, ± 0.05)
    and a ranked first; R² ≈ 1 (a linear response, ± 0.001)."""
    sweep = _sweep("lhs", [{"path": f"synthetic.{k}", "range": [0.0, 1.0]} for k in "abc"], samples=40)
    _, sens, _ = _run(sweep, tmp_path / "s", threads_client, plots=True)
    y = sens[sens["response"] == "y"].set_index("factor")
    norm = np.sqrt(sum(v * v for v in syn.COEFFICIENTS.values()))
    for k, c in syn.COEFFICIENTS.items():
        assert y.loc[k, "src"] == pytest.approx(c / norm, abs=0.05)
    assert y.loc["a", "rank"] == 1 and y.loc["b", "rank"] == 2
    assert y["r2"].iloc[0] == pytest.approx(1.0, abs=1e-3)
    for name in ("sensitivity.png", "sensitivity.csv", "main_effects_y.png", "interaction_y.png"):
        assert os.path.getsize(tmp_path / "s" / name) > 0


def test_sensitivity_ranks_the_dominant_factor_sobol(tmp_path, threads_client):
    """Saltelli design, N = 64 (320 runs): Sobol S1 and ST of a ≈ 0.990, of b ≈ 0.0099
    (analytic c_i²/Σc², ± 0.1) and a ranked first."""
    sweep = _sweep("saltelli", [{"path": f"synthetic.{k}", "range": [0.0, 1.0]} for k in "abc"], samples=64)
    assert len(sweep.runs) == 64 * (3 + 2)
    _, sens, _ = _run(sweep, tmp_path / "s", threads_client)
    y = sens[sens["response"] == "y"].set_index("factor")
    total = sum(v * v for v in syn.COEFFICIENTS.values())
    for k, c in syn.COEFFICIENTS.items():
        assert y.loc[k, "S1"] == pytest.approx(c * c / total, abs=0.1)
        assert y.loc[k, "ST"] == pytest.approx(c * c / total, abs=0.1)
    assert y.loc["a", "rank"] == 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_external_scheduler_gives_the_local_cluster_table(tmp_path, threads_client):
    """`dask scheduler` and `dask worker` started here: the sweep sent to --scheduler gives
    the LocalCluster's table (same rows, y to 1e-12)."""
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([ROOT, HERE, os.environ.get("PYTHONPATH", "")])}
    dask = [sys.executable, "-m", "dask"]          # the `dask` command of this interpreter
    sched = subprocess.Popen(dask + ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen(dask + ["worker", f"tcp://127.0.0.1:{port}",
                               "--nworkers", "2", "--nthreads", "1", "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from app.sweep_cli import client_for
        deadline = time.time() + 60
        while True:
            try:
                client, cluster = client_for(f"tcp://127.0.0.1:{port}", None)
                break
            except ConfigError:
                if time.time() > deadline:
                    raise
                time.sleep(0.5)
        assert cluster is None
        client.wait_for_workers(2, timeout=60)
        sweep = _sweep(replicates=2)
        remote, _, outcomes = _run(sweep, tmp_path / "remote", client)
        client.close()
        local, _, _ = _run(sweep, tmp_path / "local", threads_client)
        cols = ["run", "a", "b", "seed", "status"]
        assert remote[cols].equals(local[cols])
        np.testing.assert_allclose(remote["y"], local["y"], rtol=0, atol=1e-12)
        assert all(o["worker"].split(":")[1] not in (str(os.getpid()),) for o in outcomes.values())
    finally:
        for p in (worker, sched):
            p.send_signal(signal.SIGTERM)
        for p in (worker, sched):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_cli_synthetic_sweep_json_on_stdout(tmp_path, capsys):
    """`mastic sweep CONFIG --out DIR --workers 1 --json`: the table alone on stdout (JSON,
    one record per run, y as the run gives it), messages on stderr."""
    from app.cli import main
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('[sweep]\nprotocol = "synthetic"\nseed_key = "synthetic.seed"\n'
                   '[[factors]]\npath = "synthetic.a"\nvalues = [0.0, 1.0]\n')
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "s"), "--workers", "1", "--json", "--quiet"]) == 0
    out, err = capsys.readouterr()
    rows = json.loads(out)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    assert [r["y"] for r in rows] == pytest.approx([syn.response(a, 0.5, 0.5, 1) for a in (0.0, 1.0)], abs=1e-12)
    assert "Dask dashboard" in err and "most influential" in err


@pytest.mark.parametrize("factors, sweep, key, words", [
    ([{"path": "synthetic.d", "values": [1.0]}], {}, "factors.d (path synthetic.d)",
     "synthetic.d = 1.0: unknown key; allowed: a, b, c, seed, duration, fail"),
    ([{"path": "synthetic.a.x", "values": [1.0]}], {}, "factors.x (path synthetic.a.x)", "synthetic.a = "),
    ([{"path": "synthetic.a", "values": [0.0, 1.0]}, {"path": "synthetic.b", "values": [1.0]}],
     {"design": "list"}, "factors", "every factor needs as many values"),
    ([{"path": "synthetic.a", "values": [0.0]}], {"design": "lhs", "samples": 8}, "factors[0].values",
     "give range = [low, high]"),
    ([{"path": "synthetic.a", "range": [1.0, 0.0]}], {"design": "lhs", "samples": 8}, "factors[0].range",
     "low < high"),
    ([{"path": "synthetic.a", "values": [0.0]}], {"design": "random"}, "sweep.design", "grid, list, lhs, saltelli"),
    ([{"path": "synthetic.a", "values": [0.0], "step": 1}], {}, "factors[0].step", "allowed: path, name"),
])
def test_config_errors_are_one_line(factors, sweep, key, words):
    """A bad sweep config is one ConfigError line naming the key (the factor's path) and
    what is allowed."""
    from app.sweep_cli import check_levels
    from app.sweep_task import entries
    with pytest.raises(ConfigError) as exc:
        s = _sweep(factors=factors, **{"design": "grid", **sweep})
        check_levels(s, entries()["synthetic"])
    msg = str(exc.value)
    assert msg.startswith(key) and words in msg and "\n" not in msg


def test_cli_bad_path_and_missing_extra_are_one_line(tmp_path, monkeypatch, capsys):
    """`mastic sweep` on a triaxial factor with a misspelt key: exit 2, one line naming the
    path and the keys allowed, nothing written; without the sweep extra installed: one line
    naming pip install "mastic[sweep]"."""
    from app.cli import main
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('[sweep]\nprotocol = "triaxial"\n[[factors]]\npath = "materials.aggregate.frction"\n'
                   'values = [0.2, 0.8]\n')
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "materials.aggregate.frction" in err and "allowed: youngs_modulus" in err
    assert not os.path.exists(tmp_path / "s")
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "SALib" else real(name, *a))
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and 'pip install "mastic[sweep]"' in err and "SALib" in err


def test_import_does_not_start_taichi():
    """Importing the sweep modules and building a study's design starts no Taichi (a
    fresh interpreter: taichi never imported)."""
    code = ("import sys; import protocols.sweep, protocols.sweep_exec, protocols.sweep_analysis, app.sweep_cli; "
            "from app.sweep_cli import load; s = load(None, 'friction', 'small'); "
            "print(len(s.runs), 'taichi' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": ROOT})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["2", "False"]


def test_pile_study_not_available_is_one_line(monkeypatch):
    """`--study binder-segregation` without the pile protocol: one line saying so."""
    from app import protocol_run
    from app.sweep_cli import load
    monkeypatch.delitem(protocol_run.PROTOCOLS, "pile", raising=False)
    with pytest.raises(MasticError, match=r"^--study = 'binder-segregation': not available: it needs the pile"):
        load(None, "binder-segregation", "small")


@pytest.mark.slow
def test_friction_study_small_end_to_end(tmp_path):
    """`mastic sweep --study friction --size small` on a 2-worker LocalCluster: two real
    triaxial series (μ = 0.1, 0.5) complete, and the rougher stones give the larger
    friction angle by more than the 3° that two seeds of this specimen scatter by."""
    env = {**os.environ, "PYTHONPATH": ROOT}
    r = subprocess.run([sys.executable, "-m", "app.cli", "sweep", "--study", "friction", "--size", "small",
                        "--out", str(tmp_path / "s"), "--workers", "2", "--json", "--quiet"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = json.loads(r.stdout)
    assert [row["status"] for row in rows] == ["complete", "complete"]
    assert [row["friction"] for row in rows] == [0.1, 0.5]
    assert rows[1]["friction_angle_deg"] > rows[0]["friction_angle_deg"] + 3.0
    assert os.path.isfile(tmp_path / "s" / "main_effects_friction_angle_deg.png")


@pytest.mark.slow
def test_scene_file_sweep_rebound_follows_restitution(tmp_path):
    """A sweep of the Chung & Ooi glass-sphere impact scene (±10 m/s) over the coefficient
    of restitution e = 0.5, 1: each run's rebound velocity of ball 0 is e × 10 m/s (± 3 %),
    read from result.json by its dotted path."""
    from distributed import Client, LocalCluster
    from app.sweep_cli import run_sweep
    from app.sweep_task import base_document, entries
    from protocols.sweep import sweep_from_dict
    doc = {"sweep": {"protocol": "scene", "base": os.path.join(ROOT, "assets", "scenes", "chung_ooi_1_glass.toml"),
                     "responses": ["final.ball:0:velocity:x"]},
           "factors": [{"path": "materials.0.restitution", "name": "restitution", "values": [0.5, 1.0]}]}
    sweep = sweep_from_dict(doc, HERE, entries(), base_document)
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = Client(cluster)
    try:
        table, _, _ = run_sweep(sweep, str(tmp_path / "s"), client, quiet=True, plots=False)
    finally:
        client.close()
        cluster.close()
    assert list(table["status"]) == ["complete", "complete"]
    for e, v in zip(table["restitution"], table["final.ball:0:velocity:x"]):
        assert -v == pytest.approx(10.0 * e, rel=0.03)


def _studies():
    from protocols.sweep_studies import STUDIES
    for name, st in STUDIES.items():
        for size in ("small", "full"):
            # the full shape study plans its clump shapes (trimesh): 5 s of CPU
            slow = [pytest.mark.slow] if (name, size) == ("shape", "full") else []
            yield pytest.param(name, size, marks=slow, id=f"{name}-{size}")


@pytest.mark.parametrize("name, size", list(_studies()))
def test_built_in_studies_validate(name, size):
    """Every built-in study, small and full: its levels pass its protocol's
    validation, and it has Π(levels) × replicates runs (small: one seed, 2 levels a factor)."""
    from app.sweep_cli import load
    from protocols.sweep_studies import STUDIES
    s = load(None, name, size)
    levels = int(np.prod([len(f.levels) for f in s.factors]))
    assert len(s.runs) == levels * len(s.seeds)
    assert s.protocol == STUDIES[name]["protocol"]
    if size == "small":
        assert len(s.seeds) == 1 and all(len(f.levels) == 2 for f in s.factors)


def test_designs_have_their_defining_properties():
    """grid: the product of the levels; list: the i-th levels together; lhs: each of the N
    equal strata of every factor's range holds exactly one point (the Latin-hypercube
    property; on the log scale in log(value)); saltelli: N (D + 2) points in the ranges."""
    ranges = [{"path": "synthetic.a", "range": [0.0, 1.0]}, {"path": "synthetic.b", "range": [1e-3, 1e3], "scale": "log"}]
    g = _sweep("grid", [{"path": "synthetic.a", "values": [0, 1, 2]}, {"path": "synthetic.b", "range": [0.0, 1.0],
                                                                       "levels": 3}], replicates=2)
    assert [(p["a"], p["b"]) for p in g.points] == [(a, b) for a in (0, 1, 2) for b in (0.0, 0.5, 1.0)]
    assert len(g.runs) == 18 and [r.seed for r in g.runs[:4]] == [1, 2, 1, 2]
    li = _sweep("list", [{"path": "synthetic.a", "values": [0, 1, 2]}, {"path": "synthetic.b", "values": [5, 6, 7]}])
    assert [(p["a"], p["b"]) for p in li.points] == [(0, 5), (1, 6), (2, 7)]
    n = 16
    lhs = _sweep("lhs", ranges, samples=n)
    a = np.array([p["a"] for p in lhs.points])
    b = np.log10([p["b"] for p in lhs.points])
    assert sorted(np.floor(a * n).astype(int)) == list(range(n))
    assert sorted(np.floor((b + 3.0) / 6.0 * n).astype(int)) == list(range(n))
    sa = _sweep("saltelli", ranges, samples=8)
    assert len(sa.points) == 8 * (2 + 2)
    assert all(0.0 <= p["a"] <= 1.0 and 1e-3 <= p["b"] <= 1e3 for p in sa.points)


def test_dotted_paths_merge_tables_and_index_lists():
    """A table value merges into the table at its path; an integer segment indexes a list;
    a path through a value or past a list's end is a one-line error naming the path."""
    from protocols.sweep import get_path, set_path
    doc = {"specimen": {"particles": {"shape": "sphere", "friction": 0.5}}, "materials": [{"friction": 0.1}]}
    set_path(doc, "specimen.particles", {"shape": "polyhedron", "n_vertices": 8})
    assert doc["specimen"]["particles"] == {"shape": "polyhedron", "friction": 0.5, "n_vertices": 8}
    set_path(doc, "materials.0.friction", 0.3)
    assert get_path(doc, "materials.0.friction") == 0.3
    set_path(doc, "triaxial.max_axial_strain", 0.02)          # a missing table is made
    assert doc["triaxial"] == {"max_axial_strain": 0.02}
    with pytest.raises(ConfigError, match=r"^materials\.2\.friction = '2': indexes a list of 1 entries"):
        set_path(doc, "materials.2.friction", 0.3)
    with pytest.raises(ConfigError, match=r"^specimen\.particles\.shape\.x = 'x': goes into a value"):
        set_path(doc, "specimen.particles.shape.x", 1)
    with pytest.raises(ConfigError, match=r"no such key; keys here: friction, n_vertices, shape"):
        get_path(doc, "specimen.particles.colour")
