"""History recorders (stable names, DESIGN.md contract 3) and the history table.

Names:
  ball:<i>:position|velocity|angular_velocity|force|contact_force   (m, m/s, rad/s, N, N; x, y, z)
      force: contacts, bonds, gravity, body force and local damping (what moves the ball);
      contact_force: its contacts and bonds alone
  wall:<name|i>:force|moment|position|velocity             (N, N·m, m, m/s; x, y, z)
  wall:<name|i>:servo_error              (-; (measured − target) / target of its servo, NaN without one)
  clump:<k>:position|velocity|angular_velocity|orientation (m, m/s, rad/s; orientation w x y z)
  contacts:count|ball_count|wall_count|max_normal_force|max_overlap   (-, N, m)
  energy:kinetic|strain|body|boundary|damping|local_damping|friction|bond_strain|burgers|bond_break|total   (J)
  bonds:count|intact|broken|broken_tension|broken_shear     (-)
  measure:<region>:porosity|coordination_number|stress      (-, -, Pa; stress as xx yy zz xy yz xz)
  simulation:dt                                             (s)
Vector recorders give one column per component: ``ball:0:velocity:x``.
A ball's or clump's recorder follows its body when balls or clumps are removed or added
(``Simulation.remove_balls`` renumbers; its column keeps its name) and reads NaN once the
body is removed. Recorders read through ``Simulation.snapshot`` and the simulation's
readings.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import ConfigError

XYZ = ("x", "y", "z")
ENERGIES = ("kinetic", "strain", "body", "boundary", "damping", "local_damping", "friction", "bond_strain", "burgers",
            "bond_break", "total")
BONDS = ("count", "intact", "broken", "broken_tension", "broken_shear")
CONTACTS = ("count", "ball_count", "wall_count", "max_normal_force", "max_overlap")
STRESS = ("xx", "yy", "zz", "xy", "yz", "xz")
_BALL = ("position", "velocity", "angular_velocity", "force", "contact_force")
_WALL = ("force", "moment", "position", "velocity")
_CLUMP = ("position", "velocity", "angular_velocity", "orientation")
_MEASURE = ("porosity", "coordination_number", "stress")


@dataclass
class Recorder:
    name: str
    columns: list[str]
    read: Callable[["object"], list[float]]
    # a ball's or clump's recorder: ("ball" | "clump", [its current index, −1 once removed])
    follows: tuple | None = None


def _following(kind: str, index: int, what: str, columns: list[str], name: str) -> Recorder:
    """Recorder of ball or clump ``index`` that keeps to it when the scene is renumbered
    (``History.renumber``) and reads NaN once it is removed."""
    target = [index]
    vector = {"ball": "ball_vector", "clump": "clump_vector"}[kind]

    def read(s):
        if target[0] < 0:
            return [math.nan] * len(columns)
        return list(getattr(s, vector)(target[0], what))
    return Recorder(name, columns, read, (kind, target))


def _allowed(kind):
    return {"ball": "ball:<i>:" + "|".join(_BALL), "wall": "wall:<name|i>:" + "|".join(_WALL + ("servo_error",)),
            "clump": "clump:<k>:" + "|".join(_CLUMP),
            "energy": "energy:" + "|".join(ENERGIES), "contacts": "contacts:" + "|".join(CONTACTS),
            "measure": "measure:<region>:" + "|".join(_MEASURE), "bonds": "bonds:" + "|".join(BONDS)}.get(
        kind, "ball:…, wall:…, clump:…, contacts:…, energy:…, bonds:…, measure:…, simulation:dt")


def parse(name: str, sim, key: str = "history.record") -> Recorder:
    """Recorder for ``name`` reading from simulation ``sim``; ConfigError if unknown."""
    parts = str(name).split(":")
    kind = parts[0]
    bad = ConfigError(key, name, f"unknown recorder; allowed: {_allowed(kind)}")
    if kind == "ball" and len(parts) == 3 and parts[2] in _BALL:
        if not parts[1].isdigit() or int(parts[1]) >= sim.model.n_balls:
            raise ConfigError(key, name, f"ball index must be 0 … {sim.model.n_balls - 1}")
        return _following("ball", int(parts[1]), parts[2], [f"{name}:{c}" for c in XYZ], name)
    if kind == "wall" and len(parts) == 3 and parts[2] == "servo_error":
        try:
            h = sim.walls[parts[1]]
        except ConfigError:
            raise ConfigError(key, name, f"unknown wall; walls: {', '.join(sim.model.walls.names) or 'none'}") from None
        return Recorder(name, [name], lambda s: [h.servo_control.error if h.servo_control else math.nan])
    if kind == "wall" and len(parts) == 3 and parts[2] in _WALL:
        try:
            g = sim.model.walls.find(parts[1])
        except KeyError:
            raise ConfigError(key, name, f"unknown wall; walls: {', '.join(sim.model.walls.names) or 'none'}") from None
        what = parts[2]
        return Recorder(name, [f"{name}:{c}" for c in XYZ], lambda s: list(s.wall_vector(g, what)))
    if kind == "clump" and len(parts) == 3 and parts[2] in _CLUMP:
        if not parts[1].isdigit() or int(parts[1]) >= sim.model.n_clumps:
            raise ConfigError(key, name, f"clump index must be 0 … {sim.model.n_clumps - 1}" if sim.model.n_clumps
                              else "the scene has no clumps")
        comps = ("w", "x", "y", "z") if parts[2] == "orientation" else XYZ
        return _following("clump", int(parts[1]), parts[2], [f"{name}:{c}" for c in comps], name)
    if kind == "energy" and len(parts) == 2 and parts[1] in ENERGIES:
        what = parts[1]
        return Recorder(name, [name], lambda s: [s.energies()[what]])
    if kind == "contacts" and len(parts) == 2 and parts[1] in CONTACTS:
        what = parts[1]
        return Recorder(name, [name], lambda s: [s.contact_figures()[what]])
    if kind == "bonds" and len(parts) == 2 and parts[1] in BONDS:
        what = parts[1]
        return Recorder(name, [name], lambda s: [s.bond_figures()[what]])
    if kind == "measure" and len(parts) == 3 and parts[2] in _MEASURE:
        region = parts[1]
        if region not in sim.regions:
            raise ConfigError(key, name, f"unknown region; [[measurements]] names: {', '.join(sim.regions) or 'none'}")
        what = parts[2]
        if what == "stress":
            def read(s):
                t = s.measure(region)["stress"]
                return [t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[1, 2], t[0, 2]]
            return Recorder(name, [f"{name}:{c}" for c in STRESS], read)
        return Recorder(name, [name], lambda s: [s.measure(region)[what]])
    if name == "simulation:dt":
        return Recorder(name, [name], lambda s: [s.dt])
    raise bad


class History:
    """Rows of (step, time, recorder columns...) taken every ``every`` steps."""

    def __init__(self, recorders: list[Recorder], every: int):
        self.recorders = recorders
        self.every = int(every)
        self.columns = ["step", "time"] + [c for r in recorders for c in r.columns]
        self.rows: list[list[float]] = []

    def take(self, sim) -> None:
        row = [sim.step_count, sim.time]
        for r in self.recorders:
            row.extend(float(v) for v in r.read(sim))
        self.rows.append(row)

    def renumber(self, new_ball: np.ndarray, new_clump: np.ndarray) -> None:
        """Balls and clumps were renumbered (old index → new, −1 removed): the recorders
        follow theirs."""
        for r in self.recorders:
            if r.follows is not None:
                kind, target = r.follows
                table = new_ball if kind == "ball" else new_clump
                if target[0] >= 0:
                    target[0] = int(table[target[0]]) if target[0] < len(table) else -1

    def array(self) -> np.ndarray:
        return np.array(self.rows, float).reshape(-1, len(self.columns))

    def column(self, name: str) -> np.ndarray:
        return self.array()[:, self.columns.index(name)]

    def final(self) -> dict[str, float]:
        """Last recorded value of every column."""
        if not self.rows:
            return {}
        return {c: float(v) for c, v in zip(self.columns, self.rows[-1])}

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for row in self.rows:
            w.writerow([int(row[0])] + [repr(float(v)) for v in row[1:]])
        return buf.getvalue()
