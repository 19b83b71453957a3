"""Run a ``Scene`` into a run directory: config.toml, history.csv, result.json, checkpoint."""
from __future__ import annotations

import math
import os
import sys

import tomli_w

from dem.rundir import RunDirectory, summary, toml_ready
from dem.scenefile import Scene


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


def run_scene(scene: Scene, out: str, overwrite: bool = False, quiet: bool = False, resume: str | None = None,
              label: str = "mastic run", vtk: int | None = None) -> dict:
    """Run ``scene`` and write its run directory; returns the result summary. The folder of
    the scene file (``scene.path``) and its parents are never replaced. ``vtk``: write
    VTK frames for ParaView into its ``vtk`` folder every so many steps (``app.export.vtk``),
    at the start and at the end."""
    if vtk is not None:
        from .export.vtk import check_every
        vtk = check_every(vtk)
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
        frames = None
        if vtk is not None:
            from .export.vtk import FOLDER, VtkFrames
            frames = VtkFrames(rd.path(FOLDER), vtk)
            frames.write(sim)
        update, close = progress_bar(label, quiet)
        try:
            sim.run(steps=steps, progress=update, **({} if frames is None else
                                                      {"callback": frames.callback, "callback_every": vtk}))
        finally:
            close()
        if frames is not None:
            frames.write(sim)
        res = summary(sim)
        rd.write_text("config.toml", tomli_w.dumps(toml_ready(scene.config)))
        rd.write_text("history.csv", sim.history.to_csv())
        rd.write_json("result.json", res)
        if scene.checkpoint:
            sim.save_checkpoint(rd.path("checkpoint.npz"))
        # the scene file's folder: `mastic export` finds its template and mesh files there
        rd.commit(command="run", **({"scene_dir": os.path.dirname(scene.path)} if scene.path else {}))
    return res
