"""Wall servo: a controller that holds a wall at a target force or stress (PFC's rule).

Between chunks of ``every`` steps it reads the wall's force and its contacts' stiffness
and sets the wall's speed along the servo direction (a cylinder: its radial velocity)

    v = G (F_target − F_measured),   G = α / (k Δt_c)   (for stress: α A / (k Δt_c) on σ)

with k the summed normal stiffness of the wall's current contacts (N/m) and Δt_c the
chunk's duration (``every`` × dt, s), clipped to ``max_speed``; with no contact the wall
approaches at ``max_speed``. Over one chunk the wall moves α (F_target − F) / k, the
fraction α of the move that would close the error if only its own contacts gave way
(they are the stiffest path: the packing behind them is in series), so in the
quasi-static limit the error falls by at least the factor (1 − α) per chunk and cannot
overshoot for 0 < α ≤ 1. PFC applies the same rule every step (every = 1); ten steps
share the two readings, each a serial pass over the balls, so that they cost a few
percent of a step. Runs without a servo are unchanged: ``Simulation.run`` only calls
registered controllers.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..errors import ConfigError
from .cylinder import UNBOUNDED


def _number(value, key: str, unit: str, positive: bool = True) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(key, value, f"must be a number ({unit})") from None
    if isinstance(value, bool) or not math.isfinite(x) or (positive and not x > 0):
        raise ConfigError(key, value, f"must be a finite number > 0 ({unit})")
    return x


def validate(kind: str, length: float, where: str, stress=None, force=None, radial_stress=None, area=None,
             direction=None, gain=0.5, max_speed=0.1, every=10) -> dict:
    """Check a servo's keys for a wall of ``kind`` (cylinder ``length`` in m); returns them
    as plain floats. ``where`` names the servo in errors (``walls[2].servo``)."""
    given = {k: v for k, v in (("stress", stress), ("force", force), ("radial_stress", radial_stress)) if v is not None}
    if len(given) != 1:
        raise ConfigError(f"{where}.stress", given or None, "give exactly one of stress (Pa), force (N) or radial_stress (Pa)")
    (mode, target), = given.items()
    out = {"mode": mode, "target": _number(target, f"{where}.{mode}", "N" if mode == "force" else "Pa"),
           "gain": _number(gain, f"{where}.gain", "-"), "max_speed": _number(max_speed, f"{where}.max_speed", "m/s"),
           "area": None, "direction": None}
    if not out["gain"] < 2.0:
        raise ConfigError(f"{where}.gain", gain, "must satisfy 0 < gain < 2 (0.5 is PFC's usual)")
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ConfigError(f"{where}.every", every, "must be an integer ≥ 1 (steps)")
    out["every"] = int(every)
    if area is not None:
        out["area"] = _number(area, f"{where}.area", "m²")
    if mode == "radial_stress":
        from . import registry
        if not registry.get(kind).radial:
            raise ConfigError(f"{where}.radial_stress", target, f"only a cylinder wall holds a radial stress (this is a {kind})")
        if direction is not None:
            raise ConfigError(f"{where}.direction", direction, "a radial servo moves the radius; leave direction out")
        if out["area"] is None and not length < UNBOUNDED:
            raise ConfigError(f"{where}.area", None, "an unbounded cylinder needs the area (m²) its radial stress acts on")
        return out
    if mode == "stress" and out["area"] is None:
        raise ConfigError(f"{where}.area", None, "a stress servo needs the area (m²) the stress acts on")
    if direction is None:
        if kind != "plane":
            raise ConfigError(f"{where}.direction", None, f"a {kind} wall needs the direction (unit vector) it pushes along")
    else:
        try:
            d = np.asarray(direction, float).reshape(-1)
        except (TypeError, ValueError):
            d = np.zeros(0)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 1e-12:
            raise ConfigError(f"{where}.direction", direction, "must be 3 finite numbers, not all zero")
        out["direction"] = (d / np.linalg.norm(d)).tolist()
    return out


class Servo:
    """Holds one wall at a target force or stress; see the module docstring for the rule.

    error: (measured − target) / target of the force or stress now (-), the value of the
    ``wall:<name>:servo_error`` recorder. Created by ``WallHandle.servo``."""

    def __init__(self, wall, **keys):
        sim = wall._sim
        length = wall.length if wall._kind.radial else math.inf
        spec = validate(wall.kind, length, f"walls.{wall.name}.servo", **keys)
        self.wall = wall
        self.mode = spec["mode"]
        self.target = spec["target"]           # N or Pa
        self.area = spec["area"]               # m² or None (cylinder: 2πRL now)
        self.gain = spec["gain"]               # α (-)
        self.max_speed = spec["max_speed"]     # m/s
        self.every = spec["every"]             # steps per chunk
        d = spec["direction"]
        if self.mode != "radial_stress" and d is None:
            d = wall.normal
        self.direction = None if d is None else np.asarray(d, float)
        self.speed = 0.0                        # m/s along direction (radial: dR/dt)
        # the relative errors seen at the latest updates, newest last (``mean_error``)
        self.errors: deque = deque(maxlen=256)
        wall.fit_step(self.max_speed)
        old = wall.servo_control
        if old is not None:
            sim.controllers.remove(old)
        sim.controllers.append(self)
        self.update(sim)

    def measured(self) -> float:
        """The force (N) the balls press the wall with along its direction, or the stress
        (Pa) it makes (radial: the radial force over the lateral area)."""
        w = self.wall
        if self.mode == "radial_stress":
            return w.radial_force / (self.area if self.area is not None else w.lateral_area)
        f = -float(np.dot(w.force, self.direction))
        return f / self.area if self.mode == "stress" else f

    @property
    def error(self) -> float:
        """Relative error (measured − target) / target (-)."""
        return (self.measured() - self.target) / self.target

    def mean_error(self, updates: int) -> float:
        """Mean relative error (-) over the last ``updates`` updates (fewer if fewer were
        made). A stiff packing's wall force rings from one update to the next (on the
        Ø100 × 150 mm AC-13 specimen of 55 GPa stones the platen's error alternated
        +4.6 % / −5.0 % between updates about a mean of −0.2 %), so whether the wall holds
        its target is judged on this mean, not on one update's sample."""
        recent = list(self.errors)[-max(1, int(updates)):]
        return float(np.mean(recent)) if recent else self.error

    def update(self, sim) -> None:
        """Set the wall's speed from the current error (called every ``every`` steps)."""
        w = self.wall
        scale = 1.0
        if self.mode == "stress":
            scale = self.area
        elif self.mode == "radial_stress":
            scale = self.area if self.area is not None else w.lateral_area
        measured = self.measured()
        self.errors.append((measured - self.target) / self.target)
        df = (self.target - measured) * scale                 # force still missing (N)
        k = w.contact_stiffness * w.contact_count              # N/m
        if k > 0.0:
            v = self.gain * df / (k * self.every * sim.dt)
        else:
            v = math.copysign(self.max_speed, df)
        self.speed = float(np.clip(v, -self.max_speed, self.max_speed))
        if self.mode == "radial_stress":
            # an inside cylinder presses harder as it shrinks, an outside one as it grows
            w.radial_velocity = -self.speed if w.inside else self.speed
        else:
            vel = w.velocity
            d = self.direction
            w.velocity = vel - np.dot(vel, d) * d + self.speed * d

    def stop(self) -> None:
        """Remove the servo and stop the wall's servo motion (other motion is kept)."""
        w = self.wall
        if self in w._sim.controllers:
            w._sim.controllers.remove(self)
        if self.mode == "radial_stress":
            w.radial_velocity = 0.0
        else:
            vel = w.velocity
            w.velocity = vel - np.dot(vel, self.direction) * self.direction
        self.speed = 0.0
