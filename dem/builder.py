"""SceneBuilder: Python lists of materials, balls and walls → a finalized ``Model``.

Everything is in SI units: metres, kilograms, seconds, pascals, newtons.
"""
from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from .bondlaws import BOND_KINDS, BondRule, install as install_bonds, make_law
from .errors import ConfigError
from .contact.registry import feature_flags
from .materials import Material, build_table
from .model import Features, Model, Walls


def _vec3(value, key: str, unit: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(key, value, f"must be a list of 3 numbers ({unit})") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(key, value, f"must be a list of 3 finite numbers ({unit})")
    return v


def _unit(value, key: str) -> np.ndarray:
    v = _vec3(value, key, "direction")
    n = float(np.linalg.norm(v))
    if not n > 1e-12:
        raise ConfigError(key, list(value), "must be a non-zero vector")
    return v / n


def _positive(value, key: str, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(key, value, f"must be a number > 0 ({unit})") from None
    if not (x > 0 and math.isfinite(x)):
        raise ConfigError(key, value, f"must be a finite number > 0 ({unit})")
    return x


class SceneBuilder:
    """Collects a scene; ``finalize()`` validates it and returns a ``Model``.

    Example::

        b = SceneBuilder()
        b.add_material(Material("glass", model="hertz", youngs_modulus=4.8e10, poisson_ratio=0.2,
                                density=2800.0, friction=0.35, restitution=1.0))
        b.add_ball(0.01, [0, 0, 0.01], material="glass")
        b.add_plane([0, 0, 0], [0, 0, 1], material="glass")
        model = b.finalize()
    """

    def __init__(self):
        self.materials: list[Material] = []
        self.pair_overrides: dict[tuple[str, str], dict] = {}
        self._balls: list[tuple] = []   # (radius, pos, vel, omega, material name, where)
        self._walls: list[dict] = []
        self._forces: dict[int, np.ndarray] = {}
        self._templates: list = []          # Template objects, in first-use order
        self._clumps: list[tuple] = []     # (template index, pos, quat, vel, omega, material, where)
        self._bond_rules: list[BondRule] = []
        self._servos: dict[int, dict] = {}     # wall index → servo keys

    # ---- materials -------------------------------------------------------------------
    def add_material(self, material: Material | None = None, **params) -> Material:
        """Add a material (a ``Material`` or its fields as keywords; SI units)."""
        m = material if material is not None else Material(**params)
        m.validate(f"materials[{len(self.materials)}]")
        if any(o.name == m.name for o in self.materials):
            raise ConfigError(f"materials[{len(self.materials)}].name", m.name, "material names must be unique")
        self.materials.append(m)
        return m

    def set_pair(self, a: str, b: str, **override) -> None:
        """Override the mixed contact law of the material pair (a, b) (keys as in ``[[pairs]]``)."""
        self.pair_overrides[(a, b)] = dict(override)

    # ---- balls -----------------------------------------------------------------------
    def add_ball(self, radius: float, position, velocity=(0.0, 0.0, 0.0),
                 angular_velocity=(0.0, 0.0, 0.0), material: str | None = None,
                 where: str | None = None, force=(0.0, 0.0, 0.0)) -> int:
        """Add a sphere: radius (m), position (m), velocity (m/s), angular velocity (rad/s),
        and a constant body force (N) acting on it besides gravity."""
        i = len(self._balls)
        w = where or f"balls[{i}]"
        r = _positive(radius, f"{w}.radius", "m")
        f = _vec3(force, f"{w}.force", "N")
        if np.any(f != 0):
            self._forces[i] = f
        self._balls.append((r, _vec3(position, f"{w}.position", "m"), _vec3(velocity, f"{w}.velocity", "m/s"),
                            _vec3(angular_velocity, f"{w}.angular_velocity", "rad/s"), material, w))
        return i

    def add_balls(self, radius, position, velocity=None, material: str | None = None) -> range:
        """Add many spheres at once from arrays: radius (N,) m, position (N,3) m, velocity (N,3) m/s."""
        radius = np.broadcast_to(np.asarray(radius, float), (len(position),))
        position = np.asarray(position, float)
        velocity = np.zeros_like(position) if velocity is None else np.asarray(velocity, float)
        if position.ndim != 2 or position.shape[1] != 3:
            raise ConfigError("balls.position", position.shape, "must have shape (N, 3) (m)")
        if np.any(~(radius > 0)) or not np.all(np.isfinite(radius)):
            bad = int(np.flatnonzero(~(radius > 0) | ~np.isfinite(radius))[0])
            raise ConfigError(f"balls[{len(self._balls) + bad}].radius", float(radius[bad]),
                              "must be a finite number > 0 (m)")
        start = len(self._balls)
        zero = np.zeros(3)
        for r, p, v in zip(radius, position, velocity):
            self._balls.append((float(r), p.copy(), v.copy(), zero, material, f"balls[{len(self._balls)}]"))
        return range(start, len(self._balls))

    def ball_spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (m) and radii (m) of the balls added so far."""
        if not self._balls:
            return np.zeros((0, 3)), np.zeros(0)
        return np.array([b[1] for b in self._balls]), np.array([b[0] for b in self._balls])

    # ---- clumps ----------------------------------------------------------------------
    def _template_index(self, template, key: str) -> int:
        from .clumps import as_template
        is_path = isinstance(template, (str, os.PathLike))
        for k, (src, _) in enumerate(self._templates):
            if src is template or (is_path and isinstance(src, (str, os.PathLike))
                                   and os.fspath(src) == os.fspath(template)):
                return k
        self._templates.append((template, as_template(template, key)))
        return len(self._templates) - 1

    def add_clump(self, template, position, orientation="random", velocity=(0.0, 0.0, 0.0),
                  angular_velocity=(0.0, 0.0, 0.0), material: str | None = None, scale: float = 1.0,
                  seed: int | None = None, where: str | None = None) -> int:
        """Add a rigid clump of ``template`` (a ``dem.clumps.Template``, a
        ``shapes.ClumpTemplate`` or a template .npz file) with its centroid at ``position``
        (m); orientation: unit quaternion (w, x, y, z) body → world, or "random" (uniform,
        from ``seed``); velocity (m/s); angular velocity (rad/s, world); scale multiplies
        the template's lengths. Its mass and inertia come from the template's true shape
        at the material's density. Returns the clump index."""
        from .clumps import random_quaternions, unit_quaternion
        k = len(self._clumps)
        w = where or f"clumps[{k}]"
        s = _positive(scale, f"{w}.scale", "-")
        t = self._template_index(template, f"{w}.template")
        if isinstance(orientation, str):
            if orientation != "random":
                raise ConfigError(f"{w}.orientation", orientation, 'must be 4 numbers (w, x, y, z) or "random"')
            q = random_quaternions(1, np.random.default_rng(seed if seed is not None else k))[0]
        else:
            q = unit_quaternion(orientation, f"{w}.orientation")
        self._clumps.append((t, _vec3(position, f"{w}.position", "m"), q, _vec3(velocity, f"{w}.velocity", "m/s"),
                             _vec3(angular_velocity, f"{w}.angular_velocity", "rad/s"), material, w, s))
        return k

    def add_clumps(self, template, positions, orientation="random", velocity=None, material: str | None = None,
                   scale=1.0, seed: int = 0) -> range:
        """Add many clumps of one template at ``positions`` (M,3) m, randomly oriented
        (from ``seed``) unless ``orientation`` is one quaternion (w, x, y, z); velocity
        (M,3) m/s; scale: one factor or (M,) factors."""
        from .clumps import random_quaternions
        positions = np.asarray(positions, float).reshape(-1, 3)
        scale = np.broadcast_to(np.asarray(scale, float), (len(positions),))
        vel = np.zeros_like(positions) if velocity is None else np.broadcast_to(np.asarray(velocity, float), positions.shape)
        quats = (random_quaternions(len(positions), np.random.default_rng(seed)) if isinstance(orientation, str)
                 and orientation == "random" else [orientation] * len(positions))
        start = len(self._clumps)
        for p, q, v, s in zip(positions, quats, vel, scale):
            self.add_clump(template, p, q, v, material=material, scale=float(s))
        return range(start, len(self._clumps))

    def clump_spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """Centroids (m) and bounding radii (m) of the clumps added so far."""
        if not self._clumps:
            return np.zeros((0, 3)), np.zeros(0)
        return (np.array([c[1] for c in self._clumps]),
                np.array([self._templates[c[0]][1].bounding_radius * c[7] for c in self._clumps]))

    # ---- walls -----------------------------------------------------------------------
    def add_wall(self, kind: str, name: str | None = None, material: str | None = None, velocity=(0.0, 0.0, 0.0),
                 where: str | None = None, **geometry) -> int:
        """Add a wall of a registered ``kind`` ("plane", "cylinder", "mesh" or one a module
        registers, ``dem.walls.registry``) with its geometry keys (SI, as the kind declares
        them), translational ``velocity`` (m/s) and material; returns the wall's index."""
        from .walls import registry
        g = len(self._walls)
        w = where or f"walls[{g}]"
        geo = registry.get(kind, f"{w}.type").validate(w, **geometry)
        self._walls.append(dict(kind=kind, name=str(name) if name is not None else str(g), material=material,
                                where=w, velocity=_vec3(velocity, f"{w}.velocity", "m/s"), **geo))
        return g

    def add_plane(self, point, normal, material: str | None = None, velocity=(0.0, 0.0, 0.0),
                  name: str | None = None, where: str | None = None) -> int:
        """Infinite plane wall through ``point`` (m); balls touch its ``normal`` side; velocity m/s."""
        return self.add_wall("plane", name, material, velocity, where, point=point, normal=normal)

    def add_cylinder(self, point, axis, radius: float, material: str | None = None, inside: bool = True,
                     length: float = math.inf, velocity=(0.0, 0.0, 0.0), angular_velocity: float = 0.0,
                     name: str | None = None, where: str | None = None) -> int:
        """Cylinder wall: axis through ``point`` (m) along ``axis``, ``radius`` (m).

        inside: balls are inside the cylinder (True) or outside it (False).
        length: extent along the axis from ``point`` (m); inf for unbounded.
        velocity: translation (m/s); angular_velocity: spin about the axis (rad/s).
        """
        return self.add_wall("cylinder", name, material, velocity, where, point=point, axis=axis, radius=radius,
                             inside=inside, length=length, angular_velocity=angular_velocity)

    def add_mesh(self, mesh, material: str | None = None, velocity=(0.0, 0.0, 0.0), name: str | None = None,
                 where: str | None = None, scale: float = 1.0, offset=(0.0, 0.0, 0.0)) -> int:
        """Triangle-mesh wall from a file path (STL/OBJ/PLY via trimesh) or an (T,3,3) array (m).

        scale multiplies the vertex coordinates (e.g. 1e-3 for a file in mm); offset (m) is added.
        Contact is two-sided: a ball touches the closest point of the surface.
        """
        return self.add_wall("mesh", name, material, velocity, where, triangles=mesh, scale=scale, offset=offset)

    def add_servo(self, wall, where: str | None = None, **keys) -> None:
        """Servo-control wall ``wall`` (the index returned by ``add_*`` or its name) from the
        start of the run; ``keys`` as in ``WallHandle.servo`` (stress Pa, force N,
        radial_stress Pa, area m², direction, gain -, max_speed m/s, every steps)."""
        from .walls.servo import validate
        g = next((k for k, wd in enumerate(self._walls) if k == wall or wd["name"] == str(wall)), None)
        if g is None or isinstance(wall, bool):
            raise ConfigError(where or "servo.wall", wall, "unknown wall; add the wall first")
        wd = self._walls[g]
        where = where or f"{wd['where']}.servo"
        validate(wd["kind"], wd.get("length", math.inf), where, **keys)
        self._servos[g] = dict(keys)

    # ---- bonds -----------------------------------------------------------------------
    def add_bonds(self, kind: str, gap: float | None = None, materials=None, region=None, pairs=None,
                  where: str | None = None, **params) -> int:
        """Install bonds of ``kind`` ("contact", "parallel" or "burgers") when the scene is
        finalized: between all balls whose surface gap is at most ``gap`` (m; overlapping
        balls included), optionally only between the two ``materials`` (names) and where the
        bond centre lies in ``region`` (a ``Region``); or between the explicit ``pairs`` of
        ball indices. A pair gets one bond at most: the first rule reaching it wins.
        ``params`` are the law's keys (``dem.bondlaws.BondLaw``, SI units). Returns the rule's
        index (its bond group)."""
        w = where or f"bonds[{len(self._bond_rules)}]"
        law = make_law(kind, w, **params)
        if pairs is None:
            if gap is None:
                raise ConfigError(f"{w}.gap", None, "give gap (m) or explicit pairs")
            try:
                gap = float(gap)
            except (TypeError, ValueError):
                raise ConfigError(f"{w}.gap", gap, "must be a number ≥ 0 (m)") from None
            if not (gap >= 0 and math.isfinite(gap)):
                raise ConfigError(f"{w}.gap", gap, "must be a finite number ≥ 0 (m)")
        else:
            try:
                pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            except (TypeError, ValueError):
                raise ConfigError(f"{w}.pairs", pairs, "must be a list of [i, j] ball index pairs") from None
        if materials is not None:
            if isinstance(materials, str) or len(materials) != 2:
                raise ConfigError(f"{w}.materials", materials, "must be two material names")
            materials = (str(materials[0]), str(materials[1]))
        self._bond_rules.append(BondRule(law=law, where=w, gap=gap, materials=materials, region=region,
                                         pairs=pairs))
        return len(self._bond_rules) - 1

    # ---- finalize --------------------------------------------------------------------
    def finalize(self, energy: bool = True, local_damping: float = 0.0) -> Model:
        """Validate references and build the ``Model`` (material table and feature flags)."""
        if not self.materials:
            raise ConfigError("materials", [], "at least one [[materials]] entry is required")
        names = [m.name for m in self.materials]
        tab_index = {n: i for i, n in enumerate(names)}

        def mat(name, key):
            if name is None:
                if len(self.materials) == 1:
                    return 0
                raise ConfigError(key, None, f"a material is required; defined: {', '.join(names)}")
            if name not in tab_index:
                raise ConfigError(key, name, f"unknown material; defined: {', '.join(names)}")
            return tab_index[name]

        clumps, members = self._clump_table(mat)
        balls = self._balls + members
        n = len(balls)
        radius = np.array([b[0] for b in balls], float)
        pos = np.array([b[1] for b in balls], float).reshape(n, 3)
        vel = np.array([b[2] for b in balls], float).reshape(n, 3)
        omg = np.array([b[3] for b in balls], float).reshape(n, 3)
        bmat = np.array([mat(b[4], f"{b[5]}.material") for b in balls], np.int32)
        dens = np.array([self.materials[m].density for m in bmat], float)
        mass = dens * 4.0 / 3.0 * math.pi * radius ** 3
        if clumps.count:
            # a member's mass is the clump's effective mass at the member's centre (see
            # Model); contacts further out see less, which the step's safety factor covers
            mem = clumps.ball_clump >= 0
            c = clumps.ball_clump[mem]
            d2 = np.sum(clumps.member_offset[mem] ** 2, axis=1)
            mass[mem] = 1.0 / (1.0 / clumps.mass[c] + d2 / clumps.moments[c].min(axis=1))
        inertia = 0.4 * mass * radius ** 2

        from .walls import registry
        walls = Walls(servos={g: dict(k) for g, k in self._servos.items()})
        by_kind: dict[str, list[dict]] = {}
        seen = set()
        for wd in self._walls:
            if wd["name"] in seen:
                raise ConfigError(f"{wd['where']}.name", wd["name"], "wall names must be unique")
            seen.add(wd["name"])
            walls.names.append(wd["name"])
            walls.kinds.append(wd["kind"])
            walls.local_index.append(len(by_kind.setdefault(wd["kind"], [])))
            wd["mat"] = mat(wd["material"], f"{wd['where']}.material")
            by_kind[wd["kind"]].append(wd)
        if self._walls:
            walls.velocity = np.array([wd["velocity"] for wd in self._walls])
            walls.material = np.array([wd["mat"] for wd in self._walls], np.int32)
        walls.tables = {k: registry.get(k).table(ws) for k, ws in by_kind.items()}

        ball_mats = set(int(m) for m in np.unique(bmat))
        wall_mats = {w["mat"] for w in self._walls}
        needed = needed_pairs(ball_mats, wall_mats)
        table = build_table(self.materials, self.pair_overrides, needed)
        feats = Features(contact=law_features(table, needed), energy=bool(energy), local_damping=local_damping > 0,
                         wall_kinds=tuple(walls.kinds_present()))
        body = np.zeros((n, 3))
        for i, f in self._forces.items():
            body[i] = f
        feats = dataclasses.replace(feats, body_forces=bool(self._forces), clumps=clumps.count > 0)
        bonds = None
        if self._bond_rules:
            bonds = install_bonds(self._bond_rules, pos, radius, bmat, lambda nm, key: mat(nm, key),
                                  lambda a, b: table.laws[a][b], body=clumps.ball_clump)
            kinds = set(int(k) for k in bonds.kind)
            # each bond law's flag (contact_bonds, parallel_bonds, burgers), from its declaration
            feats = dataclasses.replace(feats, bonds=bonds.count > 0,
                                        **{law.flag: law.code in kinds for law in BOND_KINDS.values()})
        return Model(radius=radius, mass=mass, inertia=inertia, material=bmat, position=pos, velocity=vel,
                     angular_velocity=omg, materials=table, walls=walls, features=feats, body_force=body,
                     clumps=clumps, bonds=bonds)

    def _clump_table(self, mat):
        """The ``ClumpSet`` and the member balls (appended after the free balls)."""
        from .clumps import ClumpSet, quaternion_matrix
        n_free = len(self._balls)
        cs = ClumpSet(templates=[t[1] for t in self._templates])
        if not self._clumps:
            cs.ball_clump = -np.ones(n_free, np.int32)
            cs.member_offset = np.zeros((n_free, 3))
            return cs, []
        members, first, owner, offset = [], [n_free], [], []
        tpl, pos, quat, vel, omg, cmat, cmass, cmom, scales = [], [], [], [], [], [], [], [], []
        for k, (t, p, q, v, w, material, where, s) in enumerate(self._clumps):
            T = cs.templates[t]
            m = mat(material, f"{where}.material")
            rho = self.materials[m].density
            R = quaternion_matrix(q)
            for c, r in zip(T.centres * s, T.radii * s):
                x = p + R @ c
                members.append((float(r), x, v + np.cross(w, x - p), w.copy(), material, where))
                owner.append(k)
                offset.append(c)
            first.append(first[-1] + T.n_spheres)
            tpl.append(t); pos.append(p); quat.append(q); vel.append(v); omg.append(w); cmat.append(m)
            cmass.append(rho * T.volume * s ** 3); cmom.append(rho * T.principal_moments * s ** 5); scales.append(s)
        cs.template = np.array(tpl, np.int32)
        cs.position, cs.orientation = np.array(pos), np.array(quat)
        cs.velocity, cs.angular_velocity = np.array(vel), np.array(omg)
        cs.mass, cs.moments, cs.material = np.array(cmass), np.array(cmom), np.array(cmat, np.int32)
        cs.first = np.array(first, np.int32)
        cs.scale = np.array(scales, float)
        cs.ball_clump = np.concatenate([-np.ones(n_free, np.int32), np.array(owner, np.int32)])
        cs.member_offset = np.concatenate([np.zeros((n_free, 3)), np.array(offset)])
        return cs, members


def needed_pairs(ball_mats: set, wall_mats: set) -> set:
    """Material pairs (indices) that can meet: ball–ball and ball–wall."""
    return {(a, b) for a in ball_mats for b in ball_mats | wall_mats}


def law_features(table, needed: set) -> frozenset:
    """The contact laws' feature flags (``Features.contact``) the pairs ``needed`` switch on."""
    flags = feature_flags([table.laws[a][b] for a, b in needed])
    return frozenset(f for f, on in flags.items() if on)


def load_triangles(mesh, key: str) -> np.ndarray:
    """Triangles (T,3,3) in m from a trimesh, an array, or a mesh file (STL/OBJ/PLY)."""
    if isinstance(mesh, np.ndarray):
        tris = np.asarray(mesh, float)
    elif hasattr(mesh, "triangles"):
        tris = np.asarray(mesh.triangles, float)
    else:
        import os
        import trimesh
        path = str(mesh)
        if not os.path.isfile(path):
            raise ConfigError(key, path, "mesh file not found")
        try:
            m = trimesh.load(path, force="mesh")
        except Exception as exc:  # trimesh raises many kinds on corrupt files
            raise ConfigError(key, path, f"not a readable STL/OBJ/PLY mesh ({type(exc).__name__})") from None
        tris = np.asarray(getattr(m, "triangles", np.zeros((0, 3, 3))), float)
    if tris.ndim != 3 or tris.shape[1:] != (3, 3) or len(tris) == 0 or not np.all(np.isfinite(tris)):
        raise ConfigError(key, getattr(mesh, "shape", str(mesh)), "must hold at least one finite triangle")
    return tris
