"""Mastic DEM engine: spheres, walls and contact laws in Taichi.

Public API: ``Material``, ``SceneBuilder``, ``Settings``, ``Simulation``, ``Region``.
"""
import importlib
import os

# stdout carries only the output a command was asked for (JSON with --json): Taichi prints
# its version banner there on import unless told not to (a user may still set it to 1)
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .errors import ConfigError, MasticError, NumericalError

# The engine's names load on first use, so the Taichi-free modules (errors, atomic) can be
# imported by shapes/ and the command line without starting Taichi.
_LAZY = {"Material": "materials", "SceneBuilder": "builder", "Region": "measure", "Settings": "settings",
         "Simulation": "simulation", "scenefile": None}

__all__ = ["ConfigError", "MasticError", "NumericalError", "Material", "SceneBuilder", "Region",
           "Settings", "Simulation", "scenefile"]


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'dem' has no attribute {name!r}")
    module = importlib.import_module(f".{_LAZY[name] or name}", __name__)
    return module if _LAZY[name] is None else getattr(module, name)
