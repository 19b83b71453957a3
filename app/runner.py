"""Run a ``Scene`` into a run directory: config.toml, history.csv, result.json, checkpoint."""
from __future__ import annotations

import math
import platform
import sys

import numpy as np
import tomli_w

from dem.scenefile import Scene
from .rundir import RunDirectory


def versions() -> dict:
    import taichi
    from importlib import metadata
    try:
        mastic = metadata.version("mastic")
    except metadata.PackageNotFoundError:
        mastic = "0.1.0+src"
    return {"mastic": mastic, "taichi": taichi.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def _toml_ready(x):
    if isinstance(x, dict):
        return {k: _toml_ready(v) for k, v in x.items() if v is not None}
    if isinstance(x, list):
        return [_toml_ready(v) for v in x]
    return x


def progress_bar(total_label: str, quiet: bool):
    """A callback progress(done, total) drawing a tqdm bar on stderr (or nothing)."""
    if quiet:
        return None, lambda: None
    from tqdm import tqdm
    bar = {"b": None, "last": 0}

    def update(done, total):
        if bar["b"] is None:
            bar["b"] = tqdm(total=total, desc=total_label, unit="step", file=sys.stderr, mininterval=0.5,
                            dynamic_ncols=True)
        if total != bar["b"].total:    # a duration's step count is re-estimated as dt changes
            bar["b"].total = total
        bar["b"].update(done - bar["last"])
        bar["last"] = done

    def close():
        if bar["b"] is not None:
            bar["b"].close()
    return update, close


def summary(sim: Simulation, extra: dict | None = None) -> dict:
    """The result.json contents of a finished simulation."""
    n = sim.model.n_balls
    res = {"steps": sim.step_count, "simulated_time": sim.time, "wall_time": sim.wall_time, "dt": sim.dt,
           "critical_dt": sim.critical_dt,
           "particle_steps_per_second": (n * sim.step_count / sim.wall_time) if sim.wall_time > 0 else math.nan,
           "balls": n, "walls": sim.model.walls.count, "rebuilds": sim.engine.rebuilds,
           "backend": sim.backend, "precision": sim.settings.precision, "versions": versions(),
           "final": sim.history.final(), "contacts": sim.contact_figures()}
    if sim.model.features.energy:
        res["energies"] = sim.energies()
    res["measurements"] = {name: sim.measure(name) for name in sim.regions}
    if extra:
        res.update(extra)
    return res


def run_scene(scene: Scene, out: str, overwrite: bool = False, quiet: bool = False, resume: str | None = None,
              label: str = "mastic run") -> dict:
    """Run ``scene`` and write its run directory; returns the result summary. The folder of
    the scene file (``scene.path``) and its parents are never replaced."""
    with RunDirectory(out, overwrite, protect=[scene.path] if scene.path else ()) as rd:
        from dem.simulation import Simulation   # starts Taichi: only once the run directory is accepted
        sim = Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)
        if resume:
            sim.load_checkpoint(resume)
        steps = scene.steps
        if steps is None:
            steps = max(0, int(math.ceil((scene.duration - sim.time) / sim.dt - 1e-9)))
        elif resume:
            steps = max(0, steps - sim.step_count)
        update, close = progress_bar(label, quiet)
        try:
            sim.run(steps=steps, progress=update)
        finally:
            close()
        res = summary(sim)
        rd.write_text("config.toml", tomli_w.dumps(_toml_ready(scene.config)))
        rd.write_text("history.csv", sim.history.to_csv())
        rd.write_json("result.json", res)
        if scene.checkpoint:
            sim.save_checkpoint(rd.path("checkpoint.npz"))
        rd.commit(command="run")
    return res
