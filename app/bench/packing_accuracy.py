"""Accuracy of a settled polydisperse packing against a reference run at a tiny step.

A bed of polydisperse Hertz–Mindlin spheres (radii 1–4 mm, friction, damping) is settled
once under gravity; from that state every run applies the same sudden load (gravity
doubled) for a few contact periods. Positions and the largest contact force at the end are
compared with a run at 0.01 of the critical step in f64. Trajectories of a short loading
event stay close enough to compare ball by ball (a long flow would diverge chaotically).
"""
from __future__ import annotations

import time

import numpy as np

from dem import Material, SceneBuilder, Settings, Simulation

from .progress import QUIET

REFERENCE_SAFETY = 0.01
EVENT = 3.0e-3            # s of loading, about five contact periods


def _material():
    return Material("gravel", model="hertz", youngs_modulus=5e7, poisson_ratio=0.25, density=2650.0,
                    friction=0.5, restitution=0.5)


def _scene(radius, position):
    b = SceneBuilder()
    b.add_material(_material())
    b.add_balls(radius, position)
    side = 0.04
    for p, nrm in (([0, 0, 0], [0, 0, 1]), ([0, 0, 0], [1, 0, 0]), ([side, 0, 0], [-1, 0, 0]),
                   ([0, 0, 0], [0, 1, 0]), ([0, side, 0], [0, -1, 0])):
        b.add_plane(p, nrm)
    return b.finalize()


def settled_bed(n: int = 300, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Radii (m) and centres (m) of a polydisperse bed settled under gravity in a 40 mm box."""
    from dem.generate import cloud
    spec = {"count": n, "radius_min": 1e-3, "radius_max": 4e-3, "shape": "box", "lo": [0, 0, 0],
            "hi": [0.04, 0.04, 0.08], "seed": seed}
    radius, pos = cloud(spec, "packing")
    sim = Simulation(_scene(radius, pos), Settings(safety=0.2, local_damping=0.7))
    sim.run(duration=0.25)
    return radius, sim.engine.ball_arrays()["position"]


def _event(radius, position, safety, precision):
    sim = Simulation(_scene(radius, position), Settings(safety=safety, precision=precision,
                                                        gravity=(0.0, 0.0, -2 * 9.81)))
    t0 = time.perf_counter()
    sim.run(duration=EVENT)
    wall = time.perf_counter() - t0
    return sim.engine.ball_arrays()["position"], sim.contact_figures()["max_normal_force"], wall, sim.step_count


def packing_costs(safeties, precisions) -> list[float]:
    """Relative costs of ``packing_accuracy``'s runs, in order, for a progress bar (each
    event costs about its engine's start-up; settling two, the reference one and a half)."""
    return [2.0, 1.5] + [1.0] * (len(safeties) * len(precisions))


def packing_accuracy(safeties, precisions, n: int = 300, progress=QUIET) -> list[dict]:
    """Rows of position error (RMS / mean radius) and peak contact force error per run;
    ``progress.run(label)`` frames each run (see ``packing_costs``)."""
    with progress.run(f"packing: settle {n} balls"):
        radius, pos = settled_bed(n)
    with progress.run(f"packing: reference at safety {REFERENCE_SAFETY:g}"):
        ref_pos, ref_force, _, _ = _event(radius, pos, REFERENCE_SAFETY, "f64")
    rows = []
    for precision in precisions:
        for s in safeties:
            with progress.run(f"packing, {precision}, safety {s:g}"):
                p, f, wall, steps = _event(radius, pos, s, precision)
            err = float(np.sqrt(np.mean(np.sum((p - ref_pos) ** 2, axis=1))) / radius.mean())
            rows.append({"precision": precision, "safety": s, "packing_position_error": err,
                         "packing_force_error": abs(f / ref_force - 1.0), "packing_wall_time": wall,
                         "packing_steps": steps})
    return rows
