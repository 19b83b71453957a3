"""The built-in demo: pour spheres into a cylinder under gravity and measure the bed.

The scene is embedded (no files to prepare): ``count`` aggregate-like spheres of 2–3 mm
radius rain from a loose cloud into a steel cylinder with a floor (Ø76 mm for 2000 balls;
the mould is sized for a bed about 48 mm deep), settle under gravity, and the porosity and
coordination number of the bed core are measured and printed.
"""
from __future__ import annotations

import math

import numpy as np

from dem import scenefile
from dem.measure import Region
from dem.simulation import Simulation
from dem.rundir import RunDirectory, summary, toml_ready
from .runner import progress_bar

RMIN, RMAX = 0.002, 0.003   # m
BED_HEIGHT = 16 * RMAX      # m, the mould is sized so the settled bed is about this deep


def mould_radius(count: int) -> float:
    """Mould radius (m) giving a bed of about BED_HEIGHT for ``count`` balls (φ ≈ 0.6)."""
    solid = count * 4.0 / 3.0 * math.pi * (0.5 * (RMIN + RMAX)) ** 3
    return max(math.sqrt(solid / (0.6 * math.pi * BED_HEIGHT)), 4 * RMAX)


def demo_config(count: int = 2000, duration: float = 0.5) -> dict:
    """Scene config of the pour (SI units); ``count`` balls, ``duration`` seconds."""
    rmax = RMAX
    cyl = mould_radius(count)
    # a loose cloud (solid fraction ≈ 0.25) above the floor
    solid = count * 4.0 / 3.0 * math.pi * (0.5 * (RMIN + RMAX)) ** 3
    height = solid / 0.25 / (math.pi * (cyl - rmax) ** 2) + 4 * rmax
    return {
        "simulation": {"dt": "auto", "safety": 0.3, "duration": duration, "gravity": [0.0, 0.0, -9.81],
                       "local_damping": 0.0},
        "materials": [{"name": "aggregate", "model": "hertz", "youngs_modulus": 5.0e7, "poisson_ratio": 0.25,
                       "density": 2650.0, "friction": 0.5, "restitution": 0.3},
                      {"name": "steel", "model": "hertz", "youngs_modulus": 2.1e11, "poisson_ratio": 0.3,
                       "density": 7850.0, "friction": 0.5, "restitution": 0.3}],
        "ball_clouds": [{"material": "aggregate", "count": count, "radius_min": RMIN, "radius_max": rmax,
                         "shape": "cylinder", "center": [0.0, 0.0, 0.001], "axis": [0.0, 0.0, 1.0],
                         "radius": cyl - 0.001, "length": height, "seed": 1}],
        "walls": [{"type": "plane", "name": "floor", "material": "steel", "point": [0.0, 0.0, 0.0],
                   "normal": [0.0, 0.0, 1.0]},
                  {"type": "cylinder", "name": "mould", "material": "steel", "point": [0.0, 0.0, 0.0],
                   "axis": [0.0, 0.0, 1.0], "radius": cyl, "inside": True}],
        "history": {"every": 100, "record": ["energy:kinetic", "contacts:count", "wall:floor:force",
                                             "contacts:max_overlap"]},
    }


def bed_region(sim: Simulation) -> Region:
    """Core of the settled bed: 2 max-radii away from the mould, floor and free surface."""
    b = sim.engine.ball_arrays()
    rmax = float(b["radius"].max())
    top = float(np.percentile(b["position"][:, 2] + b["radius"], 98))
    cyl = float(sim.model.walls.cyl_radius[0])
    return Region.cylinder([0.0, 0.0, 2 * rmax], [0, 0, 1], cyl - 2 * rmax, max(top - 4 * rmax, rmax), "bed")


def run_demo(out: str, count: int = 2000, duration: float = 0.5, overwrite: bool = False, quiet: bool = False) -> dict:
    """Run the pour, write its run directory to ``out``, return the result summary."""
    config = scenefile.resolve(demo_config(count, duration))
    scene = scenefile.build(config)
    with RunDirectory(out, overwrite) as rd:
        sim = Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)
        update, close = progress_bar("pouring", quiet)
        try:
            sim.run(duration=scene.duration, progress=update)
        finally:
            close()
        region = bed_region(sim)
        sim.regions["bed"] = region
        res = summary(sim, {"bed": {"porosity": None, "coordination_number": None}})
        bed = res["measurements"]["bed"]
        res["bed"] = {"porosity": bed["porosity"], "coordination_number": bed["coordination_number"],
                      "height": region.length + 4 * float(sim.model.radius.max()),
                      "mould_diameter": 2 * float(sim.model.walls.cyl_radius[0]),
                      "kinetic_energy": sim.energies()["kinetic"]}
        import tomli_w
        rd.write_text("config.toml", tomli_w.dumps(toml_ready(config)))
        rd.write_text("history.csv", sim.history.to_csv())
        rd.write_json("result.json", res)
        sim.save_checkpoint(rd.path("checkpoint.npz"))
        rd.commit(command="demo")
    return res
