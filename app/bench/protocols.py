"""``mastic bench specimen`` and ``mastic bench triaxial``: what a virtual test costs.

specimen: build time of the AC-13 sphere specimen (stones above 4.75 mm, the default mix)
and of the same with polyhedral clumps, with the particle (stone) and sphere counts, the
steps and the sphere-steps per second.

triaxial: wall time of one test (σ3 = 0.2 MPa) and of the default four-pressure series on
one AC-13 sphere specimen, with sphere-steps per second; and, with ``safeties``, the same
single test at each further time-step safety factor: its peak deviator stress against the
one at the smallest safety (the error a larger step costs) and its wall time against that run's,
the measurement each protocol's default safety is chosen from.

Size "full" is the Ø100 × 150 mm laboratory cylinder, "small" the Ø60 × 60 mm of the
embedded triaxial default (a check that the benchmark runs). Every figure comes from runs in
the same process on the same machine: compare ratios, not absolute times across machines.
"""
from __future__ import annotations

import time

from dem.errors import MasticError

from .progress import bench_progress

#: moulds of the benchmark: diameter × height (m)
SIZES = {"full": (0.100, 0.150), "small": (0.060, 0.060)}
CUT_SIZE = 0.00475          # m: AC-13 stones above 4.75 mm, as the triaxial default
SINGLE_PRESSURE = 2.0e5     # Pa, the single test
SERIES = [0.0, 1.0e5, 2.0e5, 4.0e5]


def specimen_config(size: str, shape: str = "sphere", seed: int = 1) -> dict:
    """The benchmark's specimen config (keys of `mastic specimen make`)."""
    d, h = SIZES[size]
    return {"seed": seed, "mould": {"diameter": d, "height": h},
            "gradation": {"name": "AC-13", "cut_size": CUT_SIZE}, "particles": {"shape": shape}}


def _specimen(size: str, shape: str):
    from protocols.specimen import Specimen
    spec = Specimen(specimen_config(size, shape))
    t0 = time.perf_counter()
    res = spec.run()
    wall = time.perf_counter() - t0
    spheres = int(spec.sim.model.n_balls)
    steps = int(res.run["steps"])
    s = res.summary
    return spec, {"shape": shape, "particles": int(s["particles"]), "spheres": spheres, "steps": steps,
                  "wall_time": wall, "sphere_steps_per_second": spheres * steps / wall,
                  "coarse_volume_fraction": s["coarse_volume_fraction"], "air_voids_percent": s["air_voids_percent"]}


def specimen_bench(size: str = "full", shapes=("sphere", "polyhedron")) -> dict:
    """Build the benchmark specimen once per particle shape; figures per shape (s, counts)."""
    rows = []
    # a clump specimen costs about its spheres per stone more per step than a sphere one
    with bench_progress("bench specimen", [1.0 if s == "sphere" else 4.0 for s in shapes]) as bar:
        for shape in shapes:
            with bar.run(f"{size} {shape}"):
                rows.append(_specimen(size, shape)[1])
    return {"benchmark": "specimen", "size": size, "mould_m": list(SIZES[size]), "cut_size": CUT_SIZE,
            "runs": rows, "machine": _machine()}


def _machine() -> dict:
    from .throughput import machine
    return machine()


def default_test_keys() -> dict:
    """The [triaxial] keys of the embedded default (`mastic run triaxial`), pressures aside:
    the benchmark times the test a user runs."""
    import tomllib
    from protocols.triaxial import DEFAULT_CONFIG
    keys = dict(tomllib.loads(DEFAULT_CONFIG).get("triaxial", {}))
    keys.pop("confining_pressures", None)
    return keys


def _timed(protocol) -> tuple[object, float]:
    t0 = time.perf_counter()
    res = protocol.run()
    return res, time.perf_counter() - t0


def triaxial_bench(size: str = "full", safeties=(), series: bool = True, specimen_file: str | None = None,
                   packing=None, overrides: dict | None = None) -> dict:
    """Time the single test and the series on one specimen (see the module doc): the
    benchmark's own (``size``), a specimen file, or a ``protocols.triaxial.Packing``;
    ``overrides``: further [triaxial] keys of every test."""
    from protocols.triaxial import TriaxialSeries, TriaxialTest, packing_from_specimen, stone_material
    costs = [1.0] + ([4.0] if series else []) + [1.0] * len(set(safeties) - {0.2})
    out = {"benchmark": "triaxial", "size": size, "machine": _machine()}
    with bench_progress("bench triaxial", [0.5 if (specimen_file or packing) else 1.0] + costs) as bar:
        with bar.run("specimen"):
            if packing is not None:
                out["specimen"] = {"packing": int(packing.radius.size)}
            elif specimen_file:
                from protocols.specimen import load_specimen
                data = load_specimen(specimen_file)
                particles, density = data["header"].get("stone", {}), data["header"]["mix"]["aggregate_density"]
                out["specimen"] = {"file": specimen_file}
            else:
                spec, fig = _specimen(size, "sphere")
                data = spec.specimen_data(spec.sim)
                particles, density = spec.config["particles"], spec.config["mix"]["aggregate_density"]
                out["specimen"] = fig
        if packing is None:
            packing = packing_from_specimen(data, stone_material(particles, density))
        n = int(packing.radius.size)

        def one(config, label):
            with bar.run(label):
                test = TriaxialTest({**default_test_keys(), **(overrides or {}), **config}, packing=packing)
                res, wall = _timed(test)
            steps = int(res.run["steps"])
            return {"confining_pressure": config["confining_pressure"], "safety": test.config["safety"],
                    "wall_time": wall, "steps": steps, "spheres": n, "sphere_steps_per_second": n * steps / wall,
                    "peak_deviator_stress": res.summary["peak_deviator_stress"],
                    "axial_strain_at_peak": res.summary["axial_strain_at_peak"], "dt": test.sim.dt}
        out["single"] = one({"confining_pressure": SINGLE_PRESSURE}, f"one test σ3 = {SINGLE_PRESSURE / 1e6:g} MPa")
        if series:
            with bar.run("series of four"):
                s = TriaxialSeries({**default_test_keys(), **(overrides or {}), "confining_pressures": SERIES},
                                   packing=packing)
                res, wall = _timed(s)
            steps = int(res.run["steps"])
            out["series"] = {"confining_pressures": SERIES, "wall_time": wall, "steps": steps, "spheres": n,
                             "sphere_steps_per_second": n * steps / wall, "cohesion": res.summary["cohesion"],
                             "friction_angle_deg": res.summary["friction_angle_deg"], "r2": res.summary["r2"]}
        # the single test is the study's run at its own safety (the default)
        runs = [out["single"]]
        for f in sorted(set(safeties) - {out["single"]["safety"]}):
            # a step too large for the test is a finding of the study, not the end of it
            try:
                runs.append(one({"confining_pressure": SINGLE_PRESSURE, "safety": float(f)}, f"safety {f:g}"))
            except MasticError as exc:
                runs.append({"confining_pressure": SINGLE_PRESSURE, "safety": float(f), "error": str(exc)})
        runs = sorted(runs, key=lambda r: r["safety"]) if safeties else []
    ok = [r for r in runs if "error" not in r]
    if ok:
        ref = ok[0]
        for r in ok:
            r["peak_error"] = r["peak_deviator_stress"] / ref["peak_deviator_stress"] - 1.0
            r["wall_time_ratio"] = r["wall_time"] / ref["wall_time"]
    if runs:
        out["safety_study"] = runs
    return out


def specimen_report(res: dict) -> str:
    d, h = res["mould_m"]
    lines = [f"AC-13 specimen Ø{d * 1e3:g} × {h * 1e3:g} mm, stones above {res['cut_size'] * 1e3:g} mm:"]
    for r in res["runs"]:
        lines.append(f"  {r['shape']:<10} {r['particles']:>6} stones {r['spheres']:>7} spheres {r['steps']:>9} steps "
                     f"{r['wall_time']:8.1f} s  {r['sphere_steps_per_second']:.3g} sphere-steps/s  "
                     f"coarse fraction {r['coarse_volume_fraction']:.3f}")
    if len(res["runs"]) > 1:
        a, b = res["runs"][0], res["runs"][1]
        lines.append(f"  {b['shape']} / {a['shape']}: wall time × {b['wall_time'] / a['wall_time']:.2f}")
    return "\n".join(lines)


def triaxial_report(res: dict) -> str:
    lines = []
    s = res["single"]
    lines.append(f"one test (σ3 = {s['confining_pressure'] / 1e6:g} MPa, {s['spheres']} spheres): {s['wall_time']:.1f} s, "
                 f"{s['steps']} steps, {s['sphere_steps_per_second']:.3g} sphere-steps/s, dt {s['dt']:.3g} s, "
                 f"peak σ1−σ3 {s['peak_deviator_stress'] / 1e6:.4g} MPa")
    if "series" in res:
        r = res["series"]
        lines.append(f"series σ3 = {', '.join(f'{p / 1e6:g}' for p in r['confining_pressures'])} MPa: "
                     f"{r['wall_time']:.1f} s ({r['wall_time'] / 60:.1f} min), {r['steps']} steps, "
                     f"{r['sphere_steps_per_second']:.3g} sphere-steps/s; c = {r['cohesion'] / 1e6:.4g} MPa, "
                     f"φ = {r['friction_angle_deg']:.1f}°")
    for r in res.get("safety_study", []):
        if "error" in r:
            lines.append(f"  safety {r['safety']:<5g} failed: {r['error']}")
            continue
        lines.append(f"  safety {r['safety']:<5g} dt {r['dt']:.3g} s  peak {r['peak_deviator_stress'] / 1e6:.4g} MPa "
                     f"({100 * r['peak_error']:+.2f} %)  wall × {r['wall_time_ratio']:.2f}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# mastic bench pile
# ---------------------------------------------------------------------------------------

#: the piles of ``mastic bench pile``: the embedded default's mass and a 10 kg one (kg)
PILE_MASSES = {"default": None, "10kg": 10.0}


def pile_bench(sizes=("default", "10kg")) -> dict:
    """Wall time, steps and particle-steps per second of the embedded default pile
    (``mastic run pile``) and of the same at 10 kg, in this process (Taichi's compile
    included in the wall time, as a user's run has it; ``run_wall_time`` is the stepping)."""
    import tomllib
    from protocols.segregation import DEFAULT_CONFIG, PileDocument
    base = tomllib.loads(DEFAULT_CONFIG)
    rows = []
    with bench_progress("bench pile", [1.0 if s == "default" else 10.0 for s in sizes]) as bar:
        for size in sizes:
            doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
            if PILE_MASSES[size] is not None:
                doc["feed"] = {**doc["feed"], "mass": PILE_MASSES[size]}
            with bar.run(f"pile {size}"):
                d = PileDocument(doc)
                res, wall = _timed(d)
            n, steps = int(res.run["balls"]), int(res.run["steps"])
            s = res.summary
            rows.append({"size": size, "mass": d.config["feed"]["mass"], "particles": n, "steps": steps,
                         "simulated_time": res.run["simulated_time"], "wall_time": wall,
                         "run_wall_time": res.run["wall_time"], "dt": res.run["dt"],
                         "particle_steps_per_second": n * steps / res.run["wall_time"],
                         "angle_of_repose_deg": s["angle_of_repose_deg"], "lacey_index": s["lacey_index"],
                         "settled": s["settled"]})
    return {"benchmark": "pile", "runs": rows, "machine": _machine()}


def pile_report(res: dict) -> str:
    lines = ["segregation pile (the embedded default of `mastic run pile`, SMA-13 spheres above 4.75 mm):"]
    for r in res["runs"]:
        lines.append(f"  {r['size']:<8} {r['mass']:6.3g} kg {r['particles']:>7} spheres {r['steps']:>9} steps "
                     f"{r['simulated_time']:.3g} s simulated in {r['wall_time']:.1f} s "
                     f"({r['particle_steps_per_second']:.3g} particle-steps/s), angle {r['angle_of_repose_deg']:.1f}°"
                     + ("" if r["settled"] else " (not settled)"))
    return "\n".join(lines)
