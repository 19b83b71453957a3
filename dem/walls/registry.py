"""The registry of wall kinds (Taichi-free).

A wall kind is one module that subclasses ``WallKind`` and calls ``register``: it declares
its scene-file keys, turns a builder's walls of its kind into model arrays, and makes the
engine's group of fields and Taichi functions for them (``dem.walls.group.WallGroup``).
Builder, scene file, engine (force pass, integrator, list rebuild, readings), time step and
viewer dispatch through the registered kinds, so a new kind touches no other file.

The kind's code (its place in registration order) is what the engine's ``wall_kind``
field holds; the kernels are compiled with a ``ti.static`` branch for each kind present in
the scene only.
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError

_KINDS: dict[str, "WallKind"] = {}
_LISTENERS: list = []


class WallKind:
    """Declaration of one wall kind; subclass it in the kind's own module and ``register``
    one instance. Units: SI (m, m/s, rad/s)."""

    name: str = ""            # the scene file's ``type`` and the builder's kind
    doc: str = ""             # one line for ``mastic run --help``
    keys: dict = {}           # scene-file keys of this kind besides the common ones (dem.keys.Key)
    required: tuple = ()      # of those, the keys a wall of this kind must give
    radial: bool = False      # has a radius that can move (radius handle, radial servo)
    radius_key: str = ""      # radial kinds: the model array of the radii at time zero
    code: int = -1            # set by ``register``

    def validate(self, where: str, **geometry) -> dict:
        """The builder's keys of one wall (SI) checked and normalised; a ``ConfigError``
        names ``where.key``."""
        return dict(geometry)

    def add(self, builder, entry: dict, where: str, base_dir: str) -> int:
        """Add one resolved ``[[walls]]`` table of this kind to ``builder``; returns its index.
        The default passes the kind's own keys to ``SceneBuilder.add_wall``."""
        for key in self.required:
            if entry.get(key) is None:
                raise ConfigError(f"{where}.{key}", None, f"is required for a {self.name} wall")
        return builder.add_wall(self.name, entry["name"], entry["material"], entry["velocity"], where,
                                **{k: entry[k] for k in self.keys})

    def table(self, walls: list[dict]) -> dict[str, np.ndarray]:
        """Model arrays (named as the engine's fields) of the walls of this kind, in order;
        each wall dict holds its validated geometry, ``velocity`` (m/s) and ``mat`` (index)."""
        raise NotImplementedError

    def points(self, table: dict) -> list[np.ndarray]:
        """Points (m) the broad-phase domain must cover (finite walls); none by default."""
        return []

    def near(self, table: dict, x: np.ndarray, r: np.ndarray, skin: float) -> int:
        """How many ball–wall entries the balls at ``x`` (m) of radii ``r`` (m) need now
        (a capacity estimate: closer than the skin, rims and caps included)."""
        return len(x) * self.count(table)

    def count(self, table: dict) -> int:
        return len(table["velocity"])

    def reference(self, table: dict, k: int) -> np.ndarray:
        """Reference point (m) of wall k at time zero: moments are taken about it and the
        viewer moves the drawing by its displacement."""
        raise NotImplementedError

    def surface(self, table: dict, k: int, lo: np.ndarray, hi: np.ndarray, radius: float | None = None):
        """Drawing of wall k at time zero (vertices m, triangle faces) within the domain box
        lo–hi (m); ``radius`` (m): a radial kind's current radius."""
        raise NotImplementedError

    def __init__(self, group_class=None):
        # () → the kind's ``WallGroup`` subclass: built on first call, so that declaring
        # and registering a kind does not import Taichi
        self._group_class = group_class

    def engine_group(self, table: dict, code: int, gids: list[int], real, preal, n_balls: int, caps):
        """The engine's fields and Taichi functions for these walls (a ``WallGroup``);
        imports Taichi, so it is only called when a simulation is built."""
        return self._group_class()(self, table, code, gids, real, preal, n_balls, caps)


def register(kind: WallKind) -> WallKind:
    """Register ``kind`` (an instance) under ``kind.name``; returns it. Registering the same
    name again replaces the declaration but keeps its code."""
    if not kind.name or not kind.name.isidentifier():
        raise ValueError(f"wall kind name must be an identifier, got {kind.name!r}")
    old = _KINDS.get(kind.name)
    kind.code = old.code if old is not None else len(_KINDS)
    _KINDS[kind.name] = kind
    for f in _LISTENERS:
        f()
    return kind


def unregister(name: str) -> None:
    """Remove a kind registered for a test (codes of the others are kept)."""
    _KINDS.pop(name, None)
    for f in _LISTENERS:
        f()


def on_change(listener) -> None:
    """Call ``listener()`` whenever the registered kinds change (the scene-file schema)."""
    _LISTENERS.append(listener)


def kinds() -> list[WallKind]:
    """Registered kinds, in registration order."""
    return sorted(_KINDS.values(), key=lambda k: k.code)


def get(name: str, where: str = "walls.type") -> WallKind:
    """The kind named ``name``; a ``ConfigError`` naming ``where`` if none is registered."""
    try:
        return _KINDS[name]
    except (KeyError, TypeError):
        raise ConfigError(where, name, "unknown wall type; allowed: " + ", ".join(_KINDS)) from None
