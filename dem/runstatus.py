"""``status.json``: the marker that makes a folder a Mastic run directory.

Every run directory holds a small ``status.json``::

    {"format": "mastic-run", "version": 1, "status": "complete", "command": "run",
     "updated": "2025-01-01T12:00:00Z"}

``--overwrite`` replaces a folder only when this marker is there and every entry in it is
a file a run writes (``RUN_FILES``, or a file the marker's ``files`` list names: a
protocol's plots and tables, or a ``RUN_FOLDERS`` folder of its VTK frames); anything
else is somebody's data and is never removed.
The ``status`` field has room for the states of a run in progress (running, interrupted,
failed, with the last checkpoint) that later versions add; readers accept any state.
"""
from __future__ import annotations

import json
import os
import time

from . import atomic

FORMAT = "mastic-run"
VERSION = 1
NAME = "status.json"
STATES = ("complete",)
# every name a run may write into its directory; anything else marks a folder as not ours
RUN_FILES = frozenset({NAME, "config.toml", "result.json", "history.csv", "checkpoint.npz"})
# sub-folders a run may write, each with the file name endings it may hold (``--vtk``:
# ParaView's frames and their indexes); a folder holding anything else is not ours
RUN_FOLDERS = {"vtk": (".vtu", ".pvd")}


def _own_folder(entry) -> bool:
    """Whether ``entry`` (a ``DirEntry``) is a run's sub-folder holding only its files (a
    run writes frames into it: an empty one is not a run's)."""
    ends = RUN_FOLDERS.get(entry.name)
    if ends is None or not entry.is_dir(follow_symlinks=False):
        return False
    with os.scandir(entry.path) as it:
        kinds = [e.is_file(follow_symlinks=False) and e.name.endswith(ends) for e in it]
    return bool(kinds) and all(kinds)


def record(status: str = "complete", **fields) -> dict:
    """The status.json contents: format, version, ``status`` (one of STATES), the time
    (UTC, ISO 8601) and any extra ``fields`` (JSON-ready)."""
    if status not in STATES:
        raise ValueError(f"run status {status!r} is not one of {STATES}")
    return {"format": FORMAT, "version": VERSION, "status": status,
            "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **fields}


def write(folder: str, status: str = "complete", **fields) -> str:
    """Write ``folder``/status.json atomically; returns its path."""
    return atomic.write_text(os.path.join(folder, NAME), json.dumps(record(status, **fields), indent=2) + "\n")


def read(folder: str) -> dict | None:
    """The status record of a run directory, or None when ``folder`` holds no readable
    status.json of this format (then it is not a Mastic run directory)."""
    try:
        with open(os.path.join(folder, NAME), encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        return None
    return data


def foreign_entries(folder: str) -> list[str]:
    """Sorted names in ``folder`` that a run does not write (sub-folders and links included)."""
    status = read(folder) or {}
    listed = status.get("files", [])
    own = RUN_FILES | {n for n in listed if isinstance(n, str)} if isinstance(listed, list) else RUN_FILES
    out = []
    for entry in os.scandir(folder):
        if _own_folder(entry):
            continue
        if entry.name not in own or not entry.is_file(follow_symlinks=False):
            out.append(entry.name)
    return sorted(out)
