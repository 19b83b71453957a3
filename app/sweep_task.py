"""One run of a sweep, as a Dask task (``run_task``), and the protocols a sweep may run.

A sweep runs any protocol of ``app.protocol_run.PROTOCOLS`` (looked up by name, so a new
protocol there is a new sweep protocol), a specimen (``mastic specimen make``) or a scene
file. ``run_task`` runs in a worker: it is the only place Taichi starts, and it never
raises for a failed run: the error comes back in its outcome, so the sweep goes on.
"""
from __future__ import annotations

import os
import socket
import threading
import time

#: Taichi is not thread-safe: a worker of several threads makes its runs one at a time
_ONE_RUN_AT_A_TIME = threading.Lock()

#: the sweep's own kinds beside the PROTOCOLS table's: how a worker makes each
SPECIMEN = ("protocols.specimen", "Specimen", None)
SCENE = ("dem.scenefile", "build", None)


def entries() -> dict:
    """Protocol name → entry (module, class, default config's name) a sweep may run."""
    from .protocol_run import PROTOCOLS
    return {**PROTOCOLS, "specimen": SPECIMEN, "scene": SCENE}


def base_document(protocol: str, path: str | None) -> dict:
    """The base config document of a sweep: the file ``path`` (TOML), or without one the
    protocol's embedded default (a specimen and a scene need a file)."""
    from dem.errors import ConfigError
    from dem.scenefile import load_toml
    entry = entries()[protocol]
    if path is None:
        if entry[2] is None:
            raise ConfigError("sweep.base", None, f"a {protocol} sweep needs base = \"{protocol}.toml\" (its config)")
        import importlib
        import tomllib
        return tomllib.loads(getattr(importlib.import_module(entry[0]), entry[2]))
    if not os.path.isfile(path):
        raise ConfigError("sweep.base", path, ("is a folder" if os.path.isdir(path) else "no such file")
                          + f"; expected a {protocol} config (TOML)")
    return load_toml(path)


def make(entry, doc: dict, base_dir: str | None):
    """The object that runs ``doc``, validated (no Taichi yet): a protocol's document, a
    ``Specimen`` or a ``Scene``."""
    if tuple(entry) == SCENE:
        from dem import scenefile
        return scenefile.build(scenefile.resolve(doc), base_dir or ".")
    if tuple(entry) == SPECIMEN:
        from protocols.specimen import Specimen
        proto = Specimen.__new__(Specimen)
        proto.base_dir = base_dir
        proto.__init__(doc)
        return proto
    from .protocol_run import make_document
    return make_document(entry, doc, base_dir)


def check(entry, doc: dict, base_dir: str | None) -> None:
    """Validate ``doc`` as ``make`` would, without building a scene (that starts Taichi)."""
    if tuple(entry) == SCENE:
        from dem import scenefile
        scenefile.resolve(doc)
        return
    make(entry, doc, base_dir)


def run_task(spec: dict) -> dict:
    """Run one sweep run (``protocols.sweep_exec.spec``) into its run directory; returns its
    outcome: id, status (complete, failed), error (one line), wall time (s: the run's own,
    not its wait for another run of the same worker), worker."""
    from protocols.sweep_exec import is_complete
    out = spec["out"]
    outcome = {"id": spec["id"], "worker": f"{socket.gethostname()}:{os.getpid()}", "wall_time": None}
    t0 = None
    try:
        with _ONE_RUN_AT_A_TIME:
            if is_complete(out):            # a rerun of a task whose first try finished after all
                return {**outcome, "status": "complete", "error": "", "wall_time": 0.0}
            t0 = time.perf_counter()
            entry = spec["entry"]
            job = make(entry, spec["document"], spec["base_dir"])
            if tuple(entry) == SCENE:
                from .runner import run_scene
                run_scene(job, out, quiet=True)
            else:
                job.run().write(out)
        outcome.update(status="complete", error="")
    except Exception as exc:        # any failure of one run is its row's error, never the sweep's
        from dem.errors import MasticError
        msg = str(exc) if isinstance(exc, MasticError) else f"{type(exc).__name__}: {exc}"
        outcome.update(status="failed", error=" ".join(msg.split()))
    if t0 is not None:
        outcome["wall_time"] = time.perf_counter() - t0
    return outcome
