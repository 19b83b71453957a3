"""``mastic run PROTOCOL [CONFIG.toml] --out DIR``: a virtual test from its config document.

PROTOCOLS names each protocol's document class (validated on construction, before Taichi
starts; ``run(progress)`` returns a ``ProtocolResult``) and its embedded default config,
used when no CONFIG is given. A new protocol is one line here.
"""
from __future__ import annotations

import contextlib
import os

#: protocol name → (module, document class, name of the embedded default config text)
PROTOCOLS = {
    "triaxial": ("protocols.triaxial", "TriaxialDocument", "DEFAULT_CONFIG"),
    "penetration": ("protocols.penetration", "PenetrationDocument", "DEFAULT_CONFIG"),
    "pile": ("protocols.segregation", "PileDocument", "DEFAULT_CONFIG"),
}


def is_protocol(name: str) -> bool:
    """Whether ``mastic run NAME`` names a protocol (a file of that name is a scene file)."""
    return name in PROTOCOLS and not os.path.exists(name)


def load_document(name: str, config: str | None):
    """The protocol's document object from CONFIG (a TOML file) or its embedded default."""
    from dem.errors import ConfigError
    from dem.scenefile import load_toml
    if config is None:
        return make_document(PROTOCOLS[name], default_document(name)), None
    if not os.path.isfile(config):
        raise ConfigError("config", config, ("is a folder" if os.path.isdir(config) else "no such file")
                          + f"; expected a {name} config (TOML)")
    return make_document(PROTOCOLS[name], load_toml(config), os.path.dirname(os.path.abspath(config))), config


def default_document(name: str) -> dict:
    """Protocol ``name``'s embedded default config, parsed."""
    import importlib
    import tomllib
    module, _, default = PROTOCOLS[name]
    return tomllib.loads(getattr(importlib.import_module(module), default))


def make_document(entry, doc: dict, base_dir: str | None = None):
    """The document object of the PROTOCOLS ``entry`` (module, class, default) for the
    parsed config ``doc`` (validated on construction), its relative file names read from
    ``base_dir`` (a sweep's runs make theirs this way)."""
    import importlib
    module, cls = entry[0], entry[1]
    return getattr(importlib.import_module(module), cls)(doc, base_dir=base_dir)


def run_protocol(name: str, config: str | None, out: str, overwrite: bool = False, quiet: bool = False,
                 vtk: int | None = None) -> dict:
    """Run protocol ``name`` into run directory ``out``; returns result.json's figures.
    ``vtk``: VTK frames for ParaView every so many steps of each simulation of the run (the
    specimen, each test) into the run directory's ``vtk`` folder (``app.export.vtk``)."""
    from dem.rundir import check_target
    from .rundir import sigterm_raises
    from .runner import progress_bar
    doc, path = load_document(name, config)           # bad input fails here, before Taichi starts
    protect = [os.path.abspath(path)] if path else []
    check_target(os.path.abspath(out), overwrite, protect, out)
    bar = {"label": None, "update": None, "close": lambda: None}

    def progress(done, total, message):
        # one bar per stage (the specimen, each test's consolidation and shearing)
        label = message.split(":")[0]
        if label != bar["label"]:
            bar["close"]()
            bar["label"] = label
            bar["update"], bar["close"] = progress_bar(f"{name}: {label}", quiet)
        if bar["update"] is not None:
            bar["update"](done, total if total is not None else max(done, 1))
    frames = None
    if vtk is not None:
        from .export.vtk import check_every
        vtk = check_every(vtk)
    with sigterm_raises(), contextlib.ExitStack() as stack:
        if vtk is not None:
            # frames go to a hidden folder beside the run directory until it is written
            import shutil
            from dem import atomic
            from protocols.base import observe_chunks
            from .export.vtk import FOLDER, VtkFrames
            target = os.path.abspath(out)
            os.makedirs(os.path.dirname(target), exist_ok=True)
            tmp = atomic.make_temp_dir(os.path.dirname(target), f".{os.path.basename(target)}.vtk-")
            stack.callback(shutil.rmtree, tmp, ignore_errors=True)
            frames = VtkFrames(os.path.join(tmp, FOLDER), vtk)
            stack.enter_context(observe_chunks(frames.observe))
        try:
            res = doc.run(progress=progress)
        finally:
            bar["close"]()
        if frames is not None:
            res.folders[FOLDER] = frames.folder
        res.write(out, overwrite=overwrite, protect=protect)
    return res.result_json()
