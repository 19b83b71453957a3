"""Walls: one module per wall kind (``plane``, ``cylinder``, ``mesh``), each declaring its
scene-file keys, model arrays, drawing and engine group (fields and Taichi functions), and
registering itself (``registry``); the public handle ``Simulation.walls`` (``handle``) and
the servo controller (``servo``).

Importing this package does not start Taichi: a kind's Taichi code is built when an engine
asks for its group (``WallKind.engine_group``). A new kind is one module that subclasses
``registry.WallKind`` and ``group.WallGroup`` and calls ``registry.register``.
"""
from . import registry
from . import plane, cylinder, mesh  # noqa: F401  (the built-in kinds register themselves)

__all__ = ["registry"]
