"""``mastic bench polydisperse``: cost per particle-step of a settling bed whose radii span a
factor of 10, against a monodisperse bed of the same size run in the same process.

The bed: ``n`` Hertz–Mindlin spheres (the throughput lattice's material: E = 50 MPa,
ν = 0.25, μ = 0.5, e = 0.5, ρ = 2700 kg/m³) with radii from 0.25 to 2.5 mm, number density
∝ r⁻⁴ (equal solid volume in every logarithmic size interval, a Fuller-like grading),
scattered without overlap at a solid fraction of 0.25 in a closed box (base L × L, height
1.5 L, six plane walls), with gravity and random initial velocities (Gaussian, 0.5 m/s per
component, as in a pour), so the balls collide and the neighbour list is rebuilt every few
tens of steps. The monodisperse reference is the same bed with every radius equal to the
number-mean radius of the polydisperse one, so both get the same Verlet skin (0.2 × mean
radius), and it runs with the same time step (0.2 × the critical step of the polydisperse
bed): same skin, same step and the same velocities give the same rebuild rate.

Figures are measured in the same run; compare ratios, not absolute times across machines.
"""
from __future__ import annotations

import resource
import time

import numpy as np

from .progress import bench_progress
from .throughput import field_bytes, machine

R_MIN = 0.25e-3        # m
R_MAX = 2.5e-3         # m
EXPONENT = 4.0         # number density ∝ r^-EXPONENT
SOLID_FRACTION = 0.25
SPEED = 0.5            # m/s, standard deviation of each initial velocity component
ASPECT = 1.5           # box height / base side


def bed_model(n: int, polydisperse: bool = True, seed: int = 0):
    """The settling bed of ``n`` balls (see the module doc); with ``polydisperse`` False,
    every radius is the number-mean radius of the polydisperse bed of the same seed."""
    from dem import Material, SceneBuilder
    from dem.generate import power_law_radii, scatter_in_box
    rng = np.random.default_rng(seed)
    r = power_law_radii(n, R_MIN, R_MAX, rng, EXPONENT)
    if not polydisperse:
        r = np.full(n, float(r.mean()))
    side = (float(np.sum(4.0 / 3.0 * np.pi * r ** 3)) / SOLID_FRACTION / ASPECT) ** (1.0 / 3.0)
    hi = np.array([side, side, ASPECT * side])
    x = scatter_in_box(r, np.zeros(3), hi, rng)
    v = rng.normal(0.0, SPEED, (n, 3))
    b = SceneBuilder()
    b.add_material(Material("grain", model="hertz", youngs_modulus=5.0e7, poisson_ratio=0.25, density=2700.0,
                            friction=0.5, restitution=0.5))
    b.add_balls(r, x, v, material="grain")
    for a in range(3):
        nrm = np.eye(3)[a]
        b.add_plane(np.zeros(3), nrm, "grain", name=f"lo{'xyz'[a]}")
        b.add_plane(nrm * hi[a], -nrm, "grain", name=f"hi{'xyz'[a]}")
    return b.finalize()


def run_bed(model, steps: int, dt: float | str, grid_levels: int | None = None) -> dict:
    """Run ``steps`` steps of ``model`` after a 10-step warm-up (compilation); figures."""
    from dem import Settings, Simulation
    t_build = time.perf_counter()
    sim = Simulation(model, Settings(dt=dt, check_every=10 ** 9, grid_levels=grid_levels))
    sim.run(steps=10)
    setup = time.perf_counter() - t_build
    e = sim.engine
    r0, rt0 = e.rebuilds, e.rebuild_time
    t0 = time.perf_counter()
    sim.run(steps=steps)
    wall = time.perf_counter() - t0
    if sim.engine is not e:            # a table grew: the engine was rebuilt (and recompiled)
        e, r0, rt0 = sim.engine, 0, 0.0
    nb = model.n_balls
    reb = e.rebuild_time - rt0
    return {"n": nb, "steps": steps, "dt": sim.dt, "grid_levels": e.n_levels,
            "radius_min": float(model.radius.min()), "radius_max": float(model.radius.max()),
            "wall_time": wall, "particle_steps_per_second": nb * steps / wall,
            "rebuilds": e.rebuilds - r0, "rebuild_time": reb, "step_time": wall - reb,
            "rebuild_fraction": reb / wall if wall > 0 else 0.0, "setup_time": setup,
            "pairs": int(e.n_pairs[None]), "contacts": sim.contact_figures()["count"],
            "bytes_per_particle": field_bytes(e) / nb,
            "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
            "backend": sim.backend}


def polydisperse(n: int = 100_000, steps: int = 200, grid_levels: int | None = None, seed: int = 0) -> dict:
    """Benchmark result: the polydisperse and the monodisperse run and their cost ratio."""
    # relative costs (about particle-steps): scattering a bed; a run's compile (~1e7) and
    # steps, the polydisperse bed's about twice the monodisperse one's per particle-step
    run = float(n * (steps + 10))
    costs = [30.0 * n, 30.0 * n, 1e7 + run, 1e7 + 2 * run]
    with bench_progress("bench polydisperse", costs) as bar:
        with bar.run(f"polydisperse bed of {n}: generate"):
            t = time.perf_counter()
            poly = bed_model(n, True, seed)
            gen = time.perf_counter() - t
        with bar.run(f"monodisperse bed of {n}: generate"):
            mono = bed_model(n, False, seed)
        # the monodisperse bed runs first (its engine is the smaller one, so the peak RSS after
        # it is its own); the step is the polydisperse bed's, for both
        from dem import Settings
        from dem.timestep import critical_step
        dt = Settings().safety * critical_step(poly, Settings().gravity)   # no contacts yet: as dt = "auto"
        runs = {}
        with bar.run(f"monodisperse bed: compile and {steps} steps"):
            runs["monodisperse"] = run_bed(mono, steps, dt)
        with bar.run(f"polydisperse bed: compile and {steps} steps"):
            runs["polydisperse"] = run_bed(poly, steps, dt, grid_levels)
    runs["polydisperse"]["generate_time"] = gen
    ratio = runs["monodisperse"]["particle_steps_per_second"] / runs["polydisperse"]["particle_steps_per_second"]
    return {"benchmark": "polydisperse", "machine": machine(), "n": n, "steps": steps,
            "scene": {"radius_min": R_MIN, "radius_max": R_MAX, "number_density_exponent": EXPONENT,
                      "solid_fraction": SOLID_FRACTION, "initial_speed_sd": SPEED,
                      "monodisperse_radius": float(mono.radius[0])},
            "polydisperse": runs["polydisperse"], "monodisperse": runs["monodisperse"],
            "cost_ratio": ratio, "target_cost_ratio": 2.0}


def report(res: dict) -> str:
    lines = [f"machine: {res['machine']['cpu']} ({res['machine']['cores']} cores)",
             f"{'bed':>13} {'N':>8} {'levels':>6} {'particle-steps/s':>17} {'rebuilds':>8} {'rebuild s':>9} "
             f"{'step s':>7} {'pairs':>9} {'B/particle':>10}"]
    for key in ("monodisperse", "polydisperse"):
        r = res[key]
        lines.append(f"{key:>13} {r['n']:>8} {r['grid_levels']:>6} {r['particle_steps_per_second']:>17.3e} "
                     f"{r['rebuilds']:>8} {r['rebuild_time']:>9.2f} {r['step_time']:>7.2f} {r['pairs']:>9} "
                     f"{r['bytes_per_particle']:>10.0f}")
    lines.append(f"cost per particle-step, polydisperse / monodisperse: {res['cost_ratio']:.2f} "
                 f"(target ≤ {res['target_cost_ratio']:.0f}); peak RSS "
                 f"{res['polydisperse']['peak_rss_bytes'] / 2 ** 20:.0f} MiB")
    return "\n".join(lines)
