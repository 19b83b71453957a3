"""``mastic bench throughput``: particle-steps per second on the dense confined lattice,
optionally against LIGGGHTS on the same scene and the same number of cores.

Figures are measured in the same run; compare ratios, not absolute times across machines.
"""
from __future__ import annotations

import json
import os
import re
import resource
import shutil
import subprocess
import tempfile
import time
from typing import Callable

import numpy as np

from .lattice import DIAMETER, SPACING, lattice_model, lattice_side
from .progress import QUIET, bench_progress

DT = 1.0e-6


def field_bytes(engine) -> int:
    """Bytes held by the engine's Taichi fields (all tables at their capacity)."""
    import taichi as ti
    total = 0
    walls = getattr(engine, "walls", None)
    # the engine's own fields, the walls' container and its kind groups
    holders = [engine] + ([walls, *walls.groups] if walls is not None else [])
    for v in (v for h in holders for v in vars(h).values()):
        if isinstance(v, (ti.Field, ti.lang.matrix.MatrixField)):
            n = int(np.prod(v.shape)) if v.shape else 1
            per = 4 if v.dtype in (ti.f32, ti.i32) else 8
            total += n * per * (v.n * v.m if isinstance(v, ti.lang.matrix.MatrixField) else 1)
    return total


def run_mastic(n: int, steps: int, precision: str = "f64", arch: str = "cpu", repeat: int = 1,
               between: Callable[[int], None] | None = None, phases: bool = False, progress=QUIET) -> dict:
    """Throughput of the engine on the lattice of about ``n`` balls: ``repeat`` timed runs of
    ``steps`` steps on one warmed-up simulation; ``between(k)`` is called after run k (the
    peer's turn), so both codes meet the machine in the same state. The figure is the
    median of the runs (each run's rate is kept in ``repeats``). ``progress.run(label)``
    frames each run (see ``run_costs``)."""
    from dem import Settings, Simulation
    with progress.run(f"{n} balls: build and compile"):
        model = lattice_model(n)
        sim = Simulation(model, Settings(dt=DT, precision=precision, arch=arch, check_every=10 ** 9))
        sim.run(steps=10)                      # compile and warm up
    e = sim.engine
    nb = model.n_balls
    rebuilds0 = e.rebuilds
    rates, walls = [], []
    for k in range(max(1, int(repeat))):
        with progress.run(f"{n} balls: timed run {k + 1}/{repeat}"):
            t0 = time.perf_counter()
            sim.run(steps=steps)
            wall = time.perf_counter() - t0
        walls.append(wall)
        rates.append(nb * steps / wall)
        if between is not None:
            with progress.run(f"{n} balls: LIGGGHTS run {k + 1}/{repeat}"):
                between(k)
    out = {"n": nb, "steps": steps, "wall_time": float(np.median(walls)),
           "particle_steps_per_second": float(np.median(rates)), "repeats": rates,
           "rebuilds": (sim.engine.rebuilds - rebuilds0) / len(rates), "pairs": int(sim.engine.n_pairs[None]),
           "contacts": sim.contact_figures()["count"], "bytes_per_particle": field_bytes(sim.engine) / nb,
           "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
           "precision": precision, "backend": sim.backend}
    if phases:
        from .phases import phase_times
        with progress.run(f"{n} balls: phases"):
            out["phases_ms"] = phase_times(sim.engine, DT)
    return out


def run_costs(n: int, steps: int, repeat: int, peer: bool, phases: bool) -> list[float]:
    """Relative costs (about particle-steps) of ``run_mastic``'s runs, in order: the start-up
    costs about a compile (~1e7 particle-steps' time on 2 cores) plus building the lattice;
    the phases about 200 steps and their compiles."""
    costs = [1e7 + 30.0 * n]
    for _ in range(max(1, int(repeat))):
        costs += [float(n * steps)] * (2 if peer else 1)
    if phases:
        costs.append(1e7 + 200.0 * n)
    return costs


def liggghts_input(n: int, steps: int) -> str:
    """The same lattice as a LIGGGHTS 3.8 input (Hertz, tangential history, six walls)."""
    k = lattice_side(n)
    L = k * SPACING
    r = DIAMETER / 2
    lo = SPACING / 2 - r + 1.5e-6
    hi = L - SPACING / 2 + r - 1.5e-6
    walls = "\n".join(
        f"fix w{a}{s} all wall/gran model hertz tangential history primitive type 1 {a}plane {pos:.9g}"
        for a in "xyz" for s, pos in (("lo", lo), ("hi", hi)))
    return f"""# Mastic throughput lattice: {k}^3 balls, d = {DIAMETER} m on a {SPACING} m lattice
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
region box block 0 {L:.9g} 0 {L:.9g} 0 {L:.9g} units box
create_box 1 box
neighbor {0.2 * r:.9g} bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype 5.0e7
fix m2 all property/global poissonsRatio peratomtype 0.25
fix m3 all property/global coefficientRestitution peratomtypepair 1 0.5
fix m4 all property/global coefficientFriction peratomtypepair 1 0.5
pair_style gran model hertz tangential history
pair_coeff * *
timestep {DT}
fix grav all gravity 9.81 vector 0.0 0.0 -1.0
lattice sc {SPACING} origin 0.5 0.5 0.5
create_atoms 1 box
set group all diameter {DIAMETER} density 2700
{walls}
fix integr all nve/sphere
thermo 100000
run 10
run {steps}
"""


def run_liggghts(n: int, steps: int, cores: int = 2) -> dict:
    """Run the LIGGGHTS twin (Debian package ``liggghts``) with ``mpirun -np cores``."""
    exe = shutil.which("liggghts") or shutil.which("lmp_auto")
    mpirun = shutil.which("mpirun")
    if exe is None or mpirun is None:
        return {"error": "liggghts or mpirun not found (Debian: apt-get install liggghts)"}
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "in.lattice")
        with open(path, "w") as fh:
            fh.write(liggghts_input(n, steps))
        cmd = [mpirun, "--allow-run-as-root", "--oversubscribe", "-np", str(cores), exe, "-in", path]
        p = subprocess.run(cmd, cwd=d, capture_output=True, text=True, timeout=3600)
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", p.stdout)
    if p.returncode != 0 or not loops:
        tail = (p.stdout + p.stderr).strip().splitlines()[-3:]
        return {"error": f"liggghts failed (exit {p.returncode}): {' | '.join(tail)}"}
    t, procs, st, atoms = loops[-1]
    t, st, atoms = float(t), int(st), int(atoms)
    return {"n": atoms, "steps": st, "cores": int(procs), "wall_time": t,
            "particle_steps_per_second": atoms * st / t, "version": "LIGGGHTS (Debian package)"}


def throughput(sizes, steps: int, peer: str | None = None, precision: str = "f64", cores: int = 2,
               repeat: int = 3, phases: bool = False, arch: str = "cpu") -> dict:
    """Benchmark result: {"runs": [...], "peer": {...}} (see the issue for the keys).

    With a peer, the two codes take turns ``repeat`` times per size and the ratio is the
    median of the turn-by-turn ratios: on a shared machine the speed of both drifts by
    tens of per cent over minutes, and turns keep the ratio out of that drift."""
    out = {"benchmark": "throughput", "dt": DT, "machine": machine(), "runs": [], "repeat": int(repeat)}
    if peer == "liggghts":
        out["peer"] = {"name": "liggghts", "runs": []}
    costs = [c for n in sizes for c in run_costs(n, steps, repeat, peer == "liggghts", phases)]
    with bench_progress("bench throughput", costs) as bar:
        for n in sizes:
            turns = []

            def peer_turn(k, n=n):
                turns.append(run_liggghts(n, steps, cores))
            r = run_mastic(n, steps, precision, arch, repeat=repeat,
                           between=peer_turn if peer == "liggghts" else None, phases=phases, progress=bar)
            out["runs"].append(r)
            if peer == "liggghts":
                good = [(m, lg) for m, lg in zip(r["repeats"], turns) if "particle_steps_per_second" in lg]
                if not good:
                    out["peer"]["runs"].append(turns[-1] if turns else {"error": "no run"})
                    continue
                lg = dict(good[-1][1])
                peer_rates = [t["particle_steps_per_second"] for _, t in good]
                lg["particle_steps_per_second"] = float(np.median(peer_rates))
                lg["repeats"] = peer_rates
                lg["mastic_over_peer"] = float(np.median([m / p for (m, _), p in zip(good, peer_rates)]))
                out["peer"]["runs"].append(lg)
    return out


def machine() -> dict:
    import platform
    cpu = ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((l.split(":", 1)[1].strip() for l in fh if l.startswith("model name")), "")
    except OSError:
        pass
    gpu = ""
    smi = shutil.which("nvidia-smi")
    if smi:
        try:
            gpu = subprocess.run([smi, "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                                 text=True, timeout=30).stdout.strip().splitlines()[0]
        except (OSError, subprocess.SubprocessError, IndexError):
            gpu = ""
    return {"cpu": cpu, "cores": os.cpu_count(), "gpu": gpu, "python": platform.python_version()}


def report(res: dict) -> str:
    gpu = res["machine"].get("gpu")
    backend = res["runs"][0]["backend"] if res["runs"] else "cpu"
    lines = [f"machine: {res['machine']['cpu']} ({res['machine']['cores']} cores)" + (f", GPU {gpu}" if gpu else "")
             + f"; backend {backend}, {res['runs'][0]['precision'] if res['runs'] else ''}",
             f"{'N':>9} {'steps':>6} {'particle-steps/s':>17} {'rebuilds':>8} {'B/particle':>10}"
             + ("  LIGGGHTS p-s/s   ratio" if "peer" in res else "")]
    for k, r in enumerate(res["runs"]):
        row = (f"{r['n']:>9} {r['steps']:>6} {r['particle_steps_per_second']:>17.3e} {r['rebuilds']:>8} "
               f"{r['bytes_per_particle']:>10.0f}")
        if "peer" in res:
            p = res["peer"]["runs"][k]
            row += (f"  {p['particle_steps_per_second']:>14.3e}  {p['mastic_over_peer']:>5.2f}"
                    if "particle_steps_per_second" in p else f"  {p.get('error')}")
        lines.append(row)
    for r in res["runs"]:
        if "phases_ms" in r:
            ph = r["phases_ms"]
            lines.append(f"{r['n']:>9} balls, ms per call: " + ", ".join(f"{k} {v:.2f}" for k, v in ph.items())
                         + f" (contacts {100 * ph['contacts'] / ph['step']:.0f} % of a step)")
    if "peer" in res and res.get("repeat", 1) > 1:
        lines.append(f"medians of {res['repeat']} turns per size (Mastic and LIGGGHTS alternating); "
                     "ratio: median of the turn-by-turn ratios")
    if len(res["runs"]) > 1:
        base = res["runs"][0]["particle_steps_per_second"]
        lines.append("cost per particle-step relative to the smallest size: "
                     + ", ".join(f"{base / r['particle_steps_per_second']:.2f}" for r in res["runs"]))
    return "\n".join(lines)


def write_json(path: str, data: dict) -> None:
    from dem import atomic
    atomic.write_text(path, json.dumps(data, indent=2))
