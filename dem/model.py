"""Static description of a scene (numpy): what does not change while it runs.

A ``Model`` is produced by ``SceneBuilder.finalize()``; the solver uploads it to Taichi
fields once. Feature flags (``Features``) decide which code the kernels are compiled with.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .clumps import ClumpSet
from .contact.registry import FLAGS as _CONTACT_FLAGS
from .materials import MaterialTable


@dataclass(frozen=True)
class Features:
    """What a scene contains; kernels are specialised on these at compile time.

    ``contact`` holds the contact laws' flags the scene needs (those the laws in
    ``dem/contact/`` declare, ``registry.FLAGS``: linear, hertz, friction, viscous, rolling,
    cohesion, …); each reads as an attribute, ``features.rolling``."""
    energy: bool
    local_damping: bool
    body_forces: bool = False
    clumps: bool = False
    # bonds (dem.bonds): any bond, and which kinds the bond pass is compiled with
    bonds: bool = False
    contact_bonds: bool = False
    parallel_bonds: bool = False
    burgers: bool = False
    # the wall kinds in the scene (registry names); each compiles its own branch
    wall_kinds: tuple = ()
    contact: frozenset = frozenset()

    def __getattr__(self, name):
        # only reached for names that are not fields: a contact law's flag
        if name in _CONTACT_FLAGS:
            return name in self.contact
        raise AttributeError(name)

    @property
    def walls(self) -> bool:
        """Any wall of any kind."""
        return bool(self.wall_kinds)

    @property
    def bond_links(self) -> bool:
        """Links that replace the ordinary contact of their pair while intact."""
        return self.contact_bonds or self.burgers


@dataclass
class Walls:
    """Wall geometry at time zero (m), prescribed motion (m/s, rad/s) and materials.

    Per wall (scene order): name, kind (a registered ``dem.walls`` kind), index within its
    kind, initial translational velocity (m/s) and material index. Per kind: ``tables[kind]``,
    the kind's arrays named as the engine's fields (``plane_normal``, ``cyl_radius``,
    ``mesh_triangles``: see the kind's module); they read as attributes too
    (``walls.cyl_radius``)."""
    names: list[str] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    local_index: list[int] = field(default_factory=list)  # index within its kind
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    material: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    tables: dict = field(default_factory=dict)   # kind → {array name → array}
    servos: dict = field(default_factory=dict)   # global index → servo keys (WallHandle.servo)

    def __getattr__(self, name):
        if name.startswith("__") or name == "tables":
            raise AttributeError(name)
        for table in self.tables.values():
            if name in table:
                return table[name]
        raise AttributeError(f"'Walls' has no array {name!r} (kinds in the scene: {', '.join(self.tables) or 'none'})")

    @property
    def count(self) -> int:
        return len(self.names)

    def of_kind(self, kind: str) -> list[int]:
        """Global indices of the walls of ``kind``, in their order within it."""
        return [g for g, k in enumerate(self.kinds) if k == kind]

    def kinds_present(self) -> list[str]:
        """The kinds in the scene, in registration order (the order of their codes)."""
        from .walls import registry
        return [k.name for k in registry.kinds() if k.name in self.tables]

    def global_index(self, kind: str, local: int) -> int:
        for g, (k, l) in enumerate(zip(self.kinds, self.local_index)):
            if k == kind and l == local:
                return g
        raise KeyError((kind, local))

    def find(self, name_or_index) -> int:
        """Global wall index from a name or an integer index (as in recorder names)."""
        s = str(name_or_index)
        if s in self.names:
            return self.names.index(s)
        if s.isdigit() and int(s) < self.count:
            return int(s)
        raise KeyError(s)


@dataclass
class Model:
    """Balls (SI: m, kg, kg·m²), clumps, walls, the material-pair table and the features.

    Members of clumps are balls too (the last ones, contiguous per clump); their ``mass``
    is the clump's effective mass at the member, 1/(1/M + d²/I_min), which sets contact
    damping and the critical step; the clump itself carries the true mass and inertia."""
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    material: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    materials: MaterialTable
    walls: Walls
    features: Features
    body_force: np.ndarray | None = None   # (N,3) N, constant external force per ball
    clumps: ClumpSet = field(default_factory=ClumpSet)
    bonds: "Bonds | None" = None           # installed bonds (dem.bondlaws.Bonds)

    @property
    def n_clumps(self) -> int:
        return self.clumps.count

    @property
    def clump_templates(self) -> list:
        """Clump templates (with ``vertices`` and ``faces`` of the true shape, body frame)."""
        return self.clumps.templates

    @property
    def n_balls(self) -> int:
        return int(self.radius.shape[0])

    def domain(self, pad: float) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box (m) of the balls and finite walls, padded by ``pad``."""
        pts = [self.position - self.radius[:, None], self.position + self.radius[:, None]]
        from .walls import registry
        for kind, table in self.walls.tables.items():
            pts.extend(registry.get(kind).points(table))
        allp = np.concatenate([q for q in pts if len(q)]) if any(len(q) for q in pts) else np.zeros((1, 3))
        return allp.min(axis=0) - pad, allp.max(axis=0) + pad
