"""``mastic bench agreement``: the same short run on the CPU and on another backend (CUDA),
compared ball by ball.

Each backend runs in a process of its own (Taichi holds one runtime per process) on the
throughput lattice, perturbed so that the balls move and rub: random initial velocities
(0.05 m/s per component, seeded) under gravity. After ``steps`` steps the positions and
velocities are compared in scene order. Agreement within round-off means differences of
the order of the precision's epsilon times the number of steps, relative to the radius
(positions) and to the largest speed (velocities).
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import numpy as np

from .lattice import lattice_model
from .progress import bench_progress

DT = 1.0e-6


def _run(arch: str, precision: str, n: int, steps: int, out: str) -> None:
    """Worker: run the perturbed lattice and write positions and velocities to ``out``."""
    from dem import Settings, Simulation
    model = lattice_model(n)
    rng = np.random.default_rng(1)
    model.velocity[:] = rng.normal(0.0, 0.05, model.velocity.shape)
    sim = Simulation(model, Settings(dt=DT, precision=precision, arch=arch, check_every=10 ** 9))
    sim.run(steps=steps)
    b = sim.engine.ball_arrays()
    np.savez(out, position=b["position"], velocity=b["velocity"], radius=b["radius"],
             backend=np.array(sim.backend))


def agreement(arch: str = "cuda", precision: str = "f64", n: int = 8000, steps: int = 500) -> dict:
    """Largest position difference over the radius and velocity difference over the largest
    speed between the CPU run and the ``arch`` run of the same scene."""
    results = {}
    # the workers' own output is captured (kept off this command's stdout and bar); one
    # bar over both, each costing about its start-up and steps
    with tempfile.TemporaryDirectory() as d, bench_progress("bench agreement", [1.0, 1.0]) as bar:
        for name, a in (("reference", "cpu"), ("other", arch)):
            path = os.path.join(d, f"{name}.npz")
            cmd = [sys.executable, "-m", "app.bench.agreement", "--worker", a, precision, str(n), str(steps), path]
            with bar.run(f"{name} run on {a}, {n} balls, {steps} steps"):
                p = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
            if p.returncode != 0:
                tail = (p.stdout + p.stderr).strip().splitlines()[-3:]
                return {"benchmark": "agreement", "error": f"{a} run failed: {' | '.join(tail)}"}
            with np.load(path, allow_pickle=False) as z:
                results[name] = {k: z[k] for k in z.files}
    ref, oth = results["reference"], results["other"]
    r = float(ref["radius"].min())
    vmax = float(np.abs(ref["velocity"]).max())
    return {"benchmark": "agreement", "n": int(len(ref["radius"])), "steps": steps, "precision": precision,
            "arch": arch, "backends": [str(ref["backend"]), str(oth["backend"])],
            "max_position_difference_over_radius": float(np.abs(oth["position"] - ref["position"]).max() / r),
            "max_velocity_difference_over_max_speed": float(np.abs(oth["velocity"] - ref["velocity"]).max() / vmax),
            "epsilon_times_steps": float(np.finfo(np.float64 if precision == "f64" else np.float32).eps * steps)}


def report(res: dict) -> str:
    if "error" in res:
        return res["error"]
    return (f"{res['n']} balls, {res['steps']} steps, {res['precision']}: {res['backends'][0]} against "
            f"{res['backends'][1]}: positions differ by at most {res['max_position_difference_over_radius']:.2e} "
            f"of a radius, velocities by {res['max_velocity_difference_over_max_speed']:.2e} of the largest speed "
            f"(epsilon × steps = {res['epsilon_times_steps']:.1e})")


if __name__ == "__main__":
    if len(sys.argv) == 7 and sys.argv[1] == "--worker":
        _run(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), sys.argv[6])
    else:
        print("usage: python -m app.bench.agreement --worker ARCH PRECISION N STEPS OUT.npz", file=sys.stderr)
        sys.exit(2)
