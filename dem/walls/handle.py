"""The public handle of a wall: ``sim.walls["top"]`` (by name or index).

Protocols drive walls through these handles, never through engine fields: position,
velocity (settable between launches without recompiling), a cylinder's radius and radial
velocity, force, moment, contact count and mean contact stiffness, and ``servo(...)``.
Readings that need a pass over the balls are taken on demand and shared until the next
step (``Simulation._read``).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from . import registry
from .cylinder import UNBOUNDED


def wall_readings(engine) -> dict[str, np.ndarray]:
    """Per wall: touching balls (count), Σ of their normal stiffnesses (N/m), for cylinders
    the total radial force (N), and the force (N) and moment (N·m) the balls exert on it:
    one launch and one copy (``WallKernels.compute_wall_readings``)."""
    engine.compute_wall_readings()
    t = engine.walls.wall_readings.to_numpy()
    return {"count": t[:, 0].astype(np.int64), "stiffness": t[:, 1], "radial": t[:, 2], "force": t[:, 3:6],
            "moment": t[:, 6:9]}


def read_walls(sim) -> dict[str, np.ndarray]:
    """``wall_readings`` of the current step, shared by every handle until the next step."""
    return sim._read("wall_readings", lambda: wall_readings(sim.engine))


class WallHandle:
    """One wall of a running simulation. Units: m, m/s, N, N·m, N/m."""

    def __init__(self, sim, index: int):
        self._sim = sim
        self.index = int(index)
        w = sim.model.walls
        self.name = w.names[self.index]
        self.kind = w.kinds[self.index]          # "plane" | "cylinder" | "mesh" | a registered kind
        self._kind = registry.get(self.kind)
        self._local = w.local_index[self.index]
        self._table = w.tables[self.kind]

    def __repr__(self) -> str:
        return f"WallHandle({self.name!r}, kind={self.kind!r})"

    # ---- motion --------------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        """Reference point (m): a plane's point, a cylinder's axis point, a mesh's centroid
        plus its displacement; moments are taken about it."""
        return self._sim.wall_vector(self.index, "position")

    @property
    def velocity(self) -> np.ndarray:
        """Translational velocity (m/s). Setting it takes effect at the next step; an
        automatic time step shrinks to what an impact at the new speed needs."""
        return self._sim.wall_vector(self.index, "velocity")

    @velocity.setter
    def velocity(self, value) -> None:
        self._sim.set_wall_velocity(self.index, value)

    def fit_step(self, speed: float) -> None:
        """Shrink an automatic time step for a wall speed of ``speed`` (m/s): see
        ``Simulation.fit_step_to_wall_speed``."""
        self._sim.fit_step_to_wall_speed(speed)

    def _group(self):
        return self._sim.engine.walls.group(self.index)[0]

    def _radial(self, what: str) -> None:
        if not self._kind.radial:
            raise ConfigError(f"walls.{self.name}.{what}", self.kind, "only cylinder walls have one")

    def _geometry(self, what: str):
        geo = getattr(self._kind, "geometry", lambda t, k: {})(self._table, self._local)
        if what not in geo:
            raise ConfigError(f"walls.{self.name}.{what}", self.kind,
                              f"only {'cylinder' if what != 'normal' else 'plane'} walls have one")
        return geo[what]

    @property
    def radius(self) -> float:
        """Current radius of a cylinder (m)."""
        self._radial("radius")
        grp = self._group()
        return float(getattr(grp, grp.radius_field)[self._local])

    @property
    def length(self) -> float:
        """Length of a cylinder along its axis now (m; inf when unbounded)."""
        length = float(self._geometry("length"))
        grp = self._group()
        field = getattr(grp, "length_field", None)
        if field is None or not length < UNBOUNDED:
            return length
        return float(getattr(grp, field)[self._local])

    @property
    def length_rate(self) -> float:
        """Rate of change of a finite cylinder's length (m/s; > 0 grows): its far end, at
        ``position + length·axis``, moves along the axis at this speed relative to the axis
        point (0 for a wall kind without a moving length)."""
        grp = self._group()
        field = getattr(grp, "length_rate_field", None)
        return 0.0 if field is None else float(getattr(grp, field)[self._local])

    @length_rate.setter
    def length_rate(self, value: float) -> None:
        grp = self._group()
        if getattr(grp, "length_rate_field", None) is None or not float(self._geometry("length")) < UNBOUNDED:
            raise ConfigError(f"walls.{self.name}.length_rate", value, "only a finite cylinder's length can move")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"walls.{self.name}.length_rate", value, "must be a finite number (m/s)")
        self.fit_step(abs(v))
        getattr(grp, grp.length_rate_field)[self._local] = v

    @property
    def axis(self) -> np.ndarray:
        """Unit axis of a cylinder."""
        return np.asarray(self._geometry("axis"), float)

    @property
    def inside(self) -> bool:
        """Whether the balls are inside the cylinder."""
        return bool(self._geometry("inside"))

    @property
    def radial_velocity(self) -> float:
        """Rate of change of a cylinder's radius (m/s; > 0 grows)."""
        self._radial("radial_velocity")
        grp = self._group()
        return float(getattr(grp, grp.radial_velocity_field)[self._local])

    @radial_velocity.setter
    def radial_velocity(self, value: float) -> None:
        self._radial("radial_velocity")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"walls.{self.name}.radial_velocity", value, "must be a finite number (m/s)")
        self.fit_step(abs(v))
        grp = self._group()
        getattr(grp, grp.radial_velocity_field)[self._local] = v

    @property
    def normal(self) -> np.ndarray:
        """Unit normal of a plane, towards its balls."""
        return np.asarray(self._geometry("normal"), float)

    @property
    def lateral_area(self) -> float:
        """A finite cylinder's lateral area 2πRL at its current radius (m²)."""
        if not self.length < UNBOUNDED:
            raise ConfigError(f"walls.{self.name}.length", self.length, "an unbounded cylinder has no finite area")
        return 2.0 * math.pi * self.radius * self.length

    # ---- readings ------------------------------------------------------------------------
    @property
    def force(self) -> np.ndarray:
        """Force the balls exert on the wall (N), as of the last force pass."""
        return self._sim.wall_vector(self.index, "force")

    @property
    def moment(self) -> np.ndarray:
        """Moment of that force about ``position`` (N·m)."""
        return self._sim.wall_vector(self.index, "moment")

    def _contacts(self) -> dict:
        return read_walls(self._sim)

    @property
    def contact_count(self) -> int:
        """Number of balls touching the wall now."""
        return int(self._contacts()["count"][self.index])

    @property
    def contact_stiffness(self) -> float:
        """Mean normal tangent stiffness dF/dδ of the wall's current contacts (N/m; Hertz:
        2 E* √(r δ) at each overlap); 0 with no contact."""
        c = self._contacts()
        n = int(c["count"][self.index])
        return float(c["stiffness"][self.index]) / n if n else 0.0

    @property
    def radial_force(self) -> float:
        """A cylinder's total radial force (N): the sum of the radial components of the
        balls' pushes, positive when they press it (outwards for an inside cylinder)."""
        self._radial("radial_force")
        return float(self._contacts()["radial"][self.index])

    @property
    def radial_stress(self) -> float:
        """A finite cylinder's radial force over its lateral area 2πRL (Pa)."""
        return self.radial_force / self.lateral_area

    # ---- control -------------------------------------------------------------------------
    def servo(self, stress: float | None = None, force: float | None = None, radial_stress: float | None = None,
              area: float | None = None, direction=None, gain: float = 0.5, max_speed: float = 0.1,
              every: int = 10):
        """Hold the wall at a target: ``force`` (N) or ``stress`` (Pa, over ``area`` m²)
        pushed along ``direction`` (a plane's normal by default), or a cylinder's
        ``radial_stress`` (Pa, over 2πRL or ``area``). PFC's gain rule: gain α (-),
        speed limit ``max_speed`` (m/s), updated every ``every`` steps. Replaces any
        servo already on this wall; returns the ``Servo`` (``dem.walls.servo``)."""
        from .servo import Servo
        return Servo(self, stress=stress, force=force, radial_stress=radial_stress, area=area, direction=direction,
                     gain=gain, max_speed=max_speed, every=every)

    @property
    def servo_control(self):
        """The servo driving this wall, or None."""
        return next((c for c in self._sim.controllers if getattr(c, "wall", None) is self), None)


class WallSet:
    """The walls of a simulation as a read-only mapping: ``walls["top"]`` or ``walls[0]``
    gives a ``WallHandle``; iteration runs over the handles in scene order."""

    def __init__(self, sim):
        self._sim = sim
        self._handles = [WallHandle(sim, g) for g in range(sim.model.walls.count)]

    def __getitem__(self, key) -> WallHandle:
        try:
            g = self._sim.model.walls.find(key)
        except KeyError:
            raise ConfigError("walls", key, "unknown wall; walls: " + (", ".join(self.names) or "none")) from None
        return self._handles[g]

    def __len__(self) -> int:
        return len(self._handles)

    def __iter__(self):
        return iter(self._handles)

    def __contains__(self, key) -> bool:
        try:
            self._sim.model.walls.find(key)
            return True
        except KeyError:
            return False

    @property
    def names(self) -> list[str]:
        return list(self._sim.model.walls.names)
