"""Run settings of a simulation, and their validation, without Taichi.

Scene files (dem/scenefile.py) and the command line validate settings before the engine is
imported, so a bad value is reported without starting Taichi; ``dem.simulation`` re-exports
``Settings``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

PRECISIONS = ("f64", "f32", "mixed")   # "mixed": f64 absolute positions, f32 everything else


def check_precision(precision: str) -> None:
    if precision not in PRECISIONS:
        raise ConfigError("simulation.precision", precision, "allowed: " + ", ".join(f'"{p}"' for p in PRECISIONS))


@dataclass
class Settings:
    """Run settings (SI units).

    dt: time step (s) or "auto" (safety × critical step).
    safety: fraction of the critical step used when dt = "auto" (-), 0 < safety ≤ 1.
    gravity: acceleration (m/s²).
    local_damping: PFC local damping coefficient α (-), 0 ≤ α < 1 (PFC's default is 0.7).
    precision: "f64", "f32" or "mixed" (positions of balls, clumps and walls in f64, the
    contact arithmetic, velocities, forces and histories in f32); arch: "cpu" or "cuda"
    (falls back to the CPU).
    deterministic: one CPU thread, bit-identical reruns and resumes.
    skin: Verlet-list skin (m); None → 0.2 × the mean ball radius.
    energy: track the energy terms (needed by energy:* recorders).
    check_every: steps between health checks (non-finite state, runaway overlap and energy);
        each check also sees the largest overlap and displacement of the steps since the last.
    max_overlap_ratio: health limit (-) on a contact's overlap over the smaller ball's radius
        and on a ball's displacement in one step over its radius (|v|·dt / r): a run stops
        with NumericalError above it, and a scene that starts above it is refused.
    body_forces: compile in per-ball body forces so ``set_body_force`` can be used (they are
        on anyway when a ball was given a force).
    parallel: run the kernels' loops on all threads (True) or one (False); None: parallel
        from 15 000 balls, where it starts to pay for the task launches.
    grid_levels: levels of the broad-phase grid (balls binned by size, cells of each level's
        size); None: one per factor 2 of radius, at most 4 (one for a monodisperse scene).
    lanes: ball pairs evaluated side by side per iteration of the force pass (1–8); None: 4
        on the CPU (their square roots and divisions overlap and share SIMD registers), 1
        on a GPU. The results do not depend on it beyond round-off.
    """
    dt: float | str = "auto"
    safety: float = 0.2
    gravity: tuple = (0.0, 0.0, -9.81)
    local_damping: float = 0.0
    precision: str = "f64"
    arch: str = "cpu"
    deterministic: bool = False
    skin: float | None = None
    energy: bool = False
    check_every: int = 200
    max_overlap_ratio: float = 0.5
    body_forces: bool = False
    parallel: bool | None = None
    grid_levels: int | None = None
    lanes: int | None = None

    def validate(self) -> None:
        if isinstance(self.dt, str):
            if self.dt != "auto":
                raise ConfigError("simulation.dt", self.dt, 'must be "auto" or a time step in seconds > 0')
        elif not (float(self.dt) > 0 and math.isfinite(float(self.dt))):
            raise ConfigError("simulation.dt", self.dt, 'must be "auto" or a time step in seconds > 0')
        if not (0.0 < float(self.safety) <= 1.0):
            raise ConfigError("simulation.safety", self.safety, "must satisfy 0 < safety ≤ 1")
        if not (0.0 <= float(self.local_damping) < 1.0):
            raise ConfigError("simulation.local_damping", self.local_damping, "must satisfy 0 ≤ α < 1")
        if self.skin is not None and not (float(self.skin) > 0):
            raise ConfigError("simulation.skin", self.skin, "must be > 0 (m)")
        if self.lanes is not None and (isinstance(self.lanes, bool) or not isinstance(self.lanes, int)
                                       or not 1 <= self.lanes <= 8):
            raise ConfigError("simulation.lanes", self.lanes, "must be an integer from 1 to 8, or absent")
        g = np.asarray(self.gravity, float).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ConfigError("simulation.gravity", self.gravity, "must be 3 finite numbers (m/s²)")
        check_precision(self.precision)
        if self.arch not in ("cpu", "cuda"):
            raise ConfigError("simulation.arch", self.arch, 'allowed: "cpu" or "cuda"')
        if self.grid_levels is not None and not (1 <= int(self.grid_levels) <= 16):
            raise ConfigError("simulation.grid_levels", self.grid_levels, "must be an integer from 1 to 16")
        if int(self.check_every) < 1:
            raise ConfigError("simulation.check_every", self.check_every, "must be an integer ≥ 1")
        if not (0.0 < float(self.max_overlap_ratio) < math.inf):
            raise ConfigError("simulation.max_overlap_ratio", self.max_overlap_ratio,
                              "must be a number > 0 (fraction of a ball radius)")
