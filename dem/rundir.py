"""Run directories (DESIGN.md contract 2), written atomically and never over anyone's files.

Files go to a hidden temporary folder beside the target; ``commit()`` marks it with
``status.json`` (dem/runstatus.py) and swaps it into place, so a failed or interrupted run
leaves no partial directory behind and a failed rerun leaves the earlier results intact.
An existing folder is replaced only with ``overwrite`` and only when it is a Mastic run
directory holding nothing but run files; the current directory, its parents, the folder of
the scene file, its parents and the home directory are never replaced.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import threading
from typing import Iterable

import numpy as np

from . import atomic, runstatus
from .errors import ConfigError


class Terminated(BaseException):
    """SIGTERM arrived during a run; raised so that cleanup (``with`` blocks) runs.
    A BaseException, like KeyboardInterrupt, so ``except Exception`` does not swallow it."""


@contextlib.contextmanager
def sigterm_raises():
    """Within the block SIGTERM raises ``Terminated`` in the main thread instead of killing
    the process, so a RunDirectory discards its temporary folder. A second SIGTERM during
    that cleanup is ignored. Elsewhere than the main thread the block does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated()
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _within(path: str, folder: str) -> bool:
    """Whether ``path`` is ``folder`` or inside it (both real, absolute)."""
    return os.path.commonpath([path, folder]) == folder


def protected_reason(out: str, protect: Iterable[str] = ()) -> str | None:
    """Why the folder ``out`` must never be replaced, or None: it is the current directory
    or a parent of it, the home directory, or holds (directly or below) a ``protect`` file."""
    real = os.path.realpath(out)
    cwd = os.path.realpath(os.getcwd())
    if real == cwd:
        return "is the current directory"
    if _within(cwd, real):
        return "is a parent of the current directory"
    if real == os.path.realpath(os.path.expanduser("~")):
        return "is the home directory"
    for p in protect:
        folder = os.path.dirname(os.path.realpath(p))
        if real == folder:
            return f"holds the scene file {os.path.basename(p)}"
        if _within(folder, real):
            return "is a parent of the scene file's folder"
    return None


def check_target(out: str, overwrite: bool, protect: Iterable[str] = (), given: str | None = None) -> None:
    """Raise ConfigError (naming the folder and why) unless ``out`` is absent, an empty
    folder, or (with ``overwrite``) a Mastic run directory holding only run files."""
    given = out if given is None else given
    if os.path.islink(out):
        raise ConfigError("--out", given, "is a symbolic link; give the folder it points to, or a new folder")
    if not os.path.exists(out):
        return
    if not os.path.isdir(out):
        raise ConfigError("--out", given, "exists and is not a directory")
    reason = protected_reason(out, protect)
    if reason:
        raise ConfigError("--out", given, f"{out} {reason}; a run never replaces it, choose a new folder")
    if not os.listdir(out):
        return
    foreign = runstatus.foreign_entries(out)
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise ConfigError("--out", given, f"{out} is not a Mastic run directory (it holds {shown}, which a run "
                                          "does not write); it is never replaced, choose a new folder")
    if runstatus.read(out) is None:
        raise ConfigError("--out", given, f"{out} has no {runstatus.NAME} marking it as a Mastic run directory; "
                                          "it is never replaced, choose a new folder")
    if not overwrite:
        raise ConfigError("--out", given, f"{out} holds an earlier run; pass --overwrite to replace it")


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM back for the few renames of a commit (delivered after it)."""
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class RunDirectory:
    """Collects the files of a run; use as a context manager and call ``commit()``.

    out: the run directory to write; overwrite: replace an earlier run directory there;
    protect: files (the scene file) whose folder and its parents are never replaced.
    """

    def __init__(self, out: str, overwrite: bool = False, protect: Iterable[str] = ()):
        self.given = out
        self.out = os.path.abspath(out)
        self.overwrite = overwrite
        self.protect = [os.path.abspath(p) for p in protect]
        check_target(self.out, overwrite, self.protect, out)
        parent = os.path.dirname(self.out)
        os.makedirs(parent, exist_ok=True)
        self.tmp = atomic.make_temp_dir(parent, f".{os.path.basename(self.out)}.tmp-")
        self.committed = False

    def path(self, name: str) -> str:
        return os.path.join(self.tmp, name)

    def write_text(self, name: str, text: str) -> None:
        with open(self.path(name), "w", encoding="utf-8") as fh:
            fh.write(text)

    def write_json(self, name: str, data) -> None:
        self.write_text(name, json.dumps(_plain(data), indent=2, allow_nan=True) + "\n")

    def commit(self, **status) -> str:
        """Mark the run complete (status.json with ``status`` fields) and swap it into place;
        the target is checked again, as files may have arrived there during the run. Files
        beyond ``runstatus.RUN_FILES`` (plots, further tables) are listed in status.json's
        ``files``, so that a later ``overwrite`` knows them as this run's own."""
        extra = sorted(n for n in os.listdir(self.tmp) if n not in runstatus.RUN_FILES and n not in runstatus.RUN_FOLDERS)
        if extra:
            status.setdefault("files", extra)
        runstatus.write(self.tmp, "complete", **status)
        check_target(self.out, self.overwrite, self.protect, self.given)
        with _signals_held():
            if os.path.isdir(self.out):
                head, name = os.path.split(self.tmp)
                old = os.path.join(head, name.replace(".tmp-", ".old-", 1))
                os.replace(self.out, old)
                try:
                    os.replace(self.tmp, self.out)
                except BaseException:
                    os.replace(old, self.out)
                    raise
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(self.tmp, self.out)
            self.committed = True
        return self.out

    def discard(self) -> None:
        if not self.committed:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.discard()
        return False


def versions() -> dict:
    """Versions of Mastic, Taichi, numpy and Python for result.json (imports Taichi)."""
    import platform
    from importlib import metadata
    import taichi
    try:
        mastic = metadata.version("mastic")
    except metadata.PackageNotFoundError:
        mastic = "0.1.0+src"
    return {"mastic": mastic, "taichi": taichi.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def toml_ready(x):
    """A copy of a resolved config that TOML can hold: None values (no default) are left out."""
    if isinstance(x, dict):
        return {k: toml_ready(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [toml_ready(v) for v in x]
    return x


def summary(sim, extra: dict | None = None) -> dict:
    """The engine's figures of a finished simulation for result.json: steps, simulated and
    wall time (s), dt (s), particle-steps per second, counts, versions, final recorder values,
    contact figures, energies (J) when tracked and the measurement regions."""
    import math
    sim.finish_history()   # final holds the end of the run, and so does history.csv written after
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


def _plain(x):
    """JSON-ready copy: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x
