"""Mastic's live viewer: watch a run in a browser (viser) or headless (null backend).

* ``RunSession`` owns a simulation on its own thread and takes commands (start, pause,
  step, resume, stop, set_params, select) from anywhere; it streams numpy snapshots to
  its viewers at a set rate (default 10 Hz) and never waits for them.
* ``Protocol`` is what a session runs: ``DemoProtocol`` (the built-in pour) and
  ``SceneFileProtocol`` (a TOML scene) here, the virtual tests later.
* ``Viewer`` is the interface; ``NullViewer`` composes frames without drawing (CI, tests);
  ``ViserViewer`` (``app.viewer.viser_backend``) draws them in the browser.
* ``app.viewer.recording``: .viser recordings that play back without Python.

``mastic view`` (``app.viewer.cli``) puts it together; ``app.notebook`` shows the same
view in a notebook cell; ``python -m app.viewer.bench`` measures what streaming costs.

Threads: Taichi's CPU backend runs only on the thread that initialised it, so the session
serves on that thread (``mastic view``: the main thread; tests and notebooks:
``RunSession.drive``). viser's GUI callbacks only enqueue commands. The simulation thread
only copies arrays (a few ms per snapshot at 20 000 balls); contacts, colours and chains
are derived on the viewer thread, which by default runs in the idle scheduling class so it
takes only CPU the simulation leaves (``--viewer-priority`` / ``Viewer.nice``).
"""
import importlib

# Names load on first use: `mastic` builds `mastic view`'s parser from app.viewer.cli without
# importing frames and geometry (trimesh, seconds of start-up) for every other command.
_LAZY = {**dict.fromkeys(("HistoryBuffer", "NullViewer", "Viewer"), "base"),
         **dict.fromkeys(("COLOR_MODES", "DisplayOptions", "Frame", "compose"), "frame"),
         **dict.fromkeys(("DemoProtocol", "Param", "Protocol", "SceneFileProtocol", "sources"), "protocol"),
         "RunSession": "session", "SceneInfo": "snapshot", "Snapshot": "snapshot"}

DEFAULT_RATE = 10.0

__all__ = ["COLOR_MODES", "DEFAULT_RATE", "DemoProtocol", "DisplayOptions", "Frame", "HistoryBuffer", "NullViewer",
           "Param", "Protocol", "RunSession", "SceneFileProtocol", "SceneInfo", "Snapshot", "Viewer", "compose",
           "sources"]


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'app.viewer' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
