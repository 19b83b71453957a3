"""Mastic DEM engine: spheres, walls and contact laws in Taichi.

Public API: ``Material``, ``SceneBuilder``, ``Settings``, ``Simulation``, ``Region``.
"""
import os

# stdout carries only the output a command was asked for (JSON with --json): Taichi prints
# its version banner there on import unless told not to (a user may still set it to 1)
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .errors import ConfigError, MasticError, NumericalError
from .materials import Material
from .builder import SceneBuilder
from .measure import Region
from .simulation import Settings, Simulation
from . import scenefile

__all__ = ["ConfigError", "MasticError", "NumericalError", "Material", "SceneBuilder", "Region",
           "Settings", "Simulation", "scenefile"]
