"""``mastic run PROTOCOL [CONFIG.toml] --out DIR``: a virtual test from its config document.

PROTOCOLS names each protocol's document class (validated on construction, before Taichi
starts; ``run(progress)`` returns a ``ProtocolResult``) and its embedded default config,
used when no CONFIG is given. A new protocol is one line here.
"""
from __future__ import annotations

import os
import sys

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
    import importlib
    import tomllib
    from dem.errors import ConfigError
    from dem.scenefile import load_toml
    module, cls, default = PROTOCOLS[name]
    mod = importlib.import_module(module)
    if config is None:
        return getattr(mod, cls)(tomllib.loads(getattr(mod, default))), None
    if not os.path.isfile(config):
        raise ConfigError("config", config, ("is a folder" if os.path.isdir(config) else "no such file")
                          + f"; expected a {name} config (TOML)")
    return getattr(mod, cls)(load_toml(config), base_dir=os.path.dirname(os.path.abspath(config))), config


def run_protocol(name: str, config: str | None, out: str, overwrite: bool = False, quiet: bool = False) -> dict:
    """Run protocol ``name`` into run directory ``out``; returns result.json's figures."""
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
    with sigterm_raises():
        try:
            res = doc.run(progress=progress)
        finally:
            bar["close"]()
        res.write(out, overwrite=overwrite, protect=protect)
    return res.result_json()
