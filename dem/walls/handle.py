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

from ..builder import _vec3
from ..errors import ConfigError
from .cylinder import UNBOUNDED


def wall_contacts(engine) -> dict[str, np.ndarray]:
    """Per wall: touching balls (count), Σ of their normal stiffnesses (N/m) and, for
    cylinders, the total radial force (N) (``WallKernels.compute_wall_contacts``)."""
    engine.compute_wall_contacts()
    return {"count": engine.wall_contact_count.to_numpy(), "stiffness": engine.wall_stiffness_sum.to_numpy(),
            "radial": engine.wall_radial_force.to_numpy()}


class WallHandle:
    """One wall of a running simulation. Units: m, m/s, N, N·m, N/m."""

    def __init__(self, sim, index: int):
        self._sim = sim
        self.index = int(index)
        w = sim.model.walls
        self.name = w.names[self.index]
        self.kind = w.kinds[self.index]          # "plane" | "cylinder" | "mesh"
        self._local = w.local_index[self.index]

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
        v = _vec3(value, f"walls.{self.name}.velocity", "m/s")
        self.fit_step(float(np.linalg.norm(v)))
        self._sim.set_wall_velocity(self.index, v.tolist())

    def fit_step(self, speed: float) -> None:
        """Shrink an automatic time step to safety × the critical step of contacts hit at
        the scene's reference speed plus ``speed`` (m/s) of this wall: the step chosen at
        the start only knew the walls' initial speeds."""
        sim, ws = self._sim, self._sim.walls
        if sim.auto_dt and speed > ws.fitted_speed:
            from ..timestep import critical_step, reference_speed
            ws.fitted_speed = speed
            crit = critical_step(sim.model, sim.gravity, reference_speed(sim.model, sim.gravity) + speed)
            sim.dt = min(sim.dt, sim.settings.safety * crit)

    def _cylinder(self, what: str) -> None:
        if self.kind != "cylinder":
            raise ConfigError(f"walls.{self.name}.{what}", self.kind, "only cylinder walls have one")

    @property
    def radius(self) -> float:
        """Current radius of a cylinder (m)."""
        self._cylinder("radius")
        return float(self._sim.engine.cyl_radius[self._local])

    @property
    def length(self) -> float:
        """Length of a cylinder along its axis (m; inf when unbounded)."""
        self._cylinder("length")
        return float(self._sim.model.walls.cyl_length[self._local])

    @property
    def axis(self) -> np.ndarray:
        """Unit axis of a cylinder."""
        self._cylinder("axis")
        return np.asarray(self._sim.model.walls.cyl_axis[self._local], float)

    @property
    def inside(self) -> bool:
        """Whether the balls are inside the cylinder."""
        self._cylinder("inside")
        return bool(self._sim.model.walls.cyl_inside[self._local])

    @property
    def radial_velocity(self) -> float:
        """Rate of change of a cylinder's radius (m/s; > 0 grows)."""
        self._cylinder("radial_velocity")
        return float(self._sim.engine.cyl_radial_velocity[self._local])

    @radial_velocity.setter
    def radial_velocity(self, value: float) -> None:
        self._cylinder("radial_velocity")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"walls.{self.name}.radial_velocity", value, "must be a finite number (m/s)")
        self.fit_step(abs(v))
        self._sim.engine.cyl_radial_velocity[self._local] = v

    @property
    def normal(self) -> np.ndarray:
        """Unit normal of a plane, towards its balls."""
        if self.kind != "plane":
            raise ConfigError(f"walls.{self.name}.normal", self.kind, "only plane walls have one")
        return np.asarray(self._sim.model.walls.plane_normal[self._local], float)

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
        return self._sim._read("wall_contacts", lambda: wall_contacts(self._sim.engine))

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
        self._cylinder("radial_force")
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
        self.fitted_speed = 0.0     # the largest wall speed (m/s) the time step was fitted to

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
