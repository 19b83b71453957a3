"""Materials and the material-pair contact table.

A material carries the parameters of the contact laws in ``dem/contact/`` (its spring model,
``linear`` or ``hertz``, chosen by ``model``, and the laws every contact has: dashpots and
friction, rolling resistance, cohesion); the keys, units, defaults and allowed ranges are
those the laws declare (``dem.contact.registry``). A pair of materials gets its contact law
by each law's mixing rule (or an explicit ``[[pairs]]`` override): ``dem.contact.registry.mix``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .contact import registry
from .contact.coulomb import dashpot_coefficient  # noqa: F401  (re-exported)
from .contact.registry import PairLaw, foreign_keys, mix  # noqa: F401  (re-exported)
from .errors import ConfigError

MODELS = registry.MODEL_CODES
MODEL_LINEAR = MODELS["linear"]
MODEL_HERTZ = MODELS["hertz"]


def _validate(self, where: str | None = None) -> None:
    """Raise ConfigError naming ``where.key`` (default ``materials[<name>]``)."""
    k = where or f"materials[{self.name}]"
    if self.model not in registry.MODELS:
        raise ConfigError(f"{k}.model", self.model, "allowed: " + " or ".join(f'"{m}"' for m in registry.MODELS))
    if not self.density > 0 or not math.isfinite(self.density):
        raise ConfigError(f"{k}.density", self.density, "must be a finite number > 0 (kg/m³)")
    for law in registry.LAWS:
        if law.model and law.name != self.model:
            continue
        for p in law.params:
            p.check(getattr(self, p.name), f"{k}.{p.name}")


def _material_doc() -> str:
    lines = ["Parameters of one material (all SI), as the contact laws declare them.", "",
             "name: identifier used by balls, walls and pairs.",
             "model: the spring model, " + " or ".join(f'"{m}"' for m in registry.MODELS) + ".",
             "density: kg/m³ (balls only)."]
    lines += [f"{p.name}: {p.doc} ({p.unit}); default {p.default}." for p in registry.PARAMS.values()]
    return "\n    ".join(lines)


Material = dataclasses.make_dataclass(
    "Material",
    [("name", str), ("model", str, field(default="hertz")), ("density", float, field(default=2650.0))]
    + [(p.name, float if p.default is not None else float | None, field(default=p.default))
       for p in registry.PARAMS.values()],
    namespace={"validate": _validate, "__doc__": _material_doc(), "__module__": __name__})


@dataclass
class MaterialTable:
    """Materials by index, and the pair table ``pairs[i, j]`` of resolved laws."""
    materials: list[Material]
    laws: list[list[PairLaw]] = field(default_factory=list)

    def index(self, name: str, where: str) -> int:
        for i, m in enumerate(self.materials):
            if m.name == name:
                return i
        names = ", ".join(m.name for m in self.materials) or "none defined"
        raise ConfigError(where, name, f"unknown material; defined: {names}")

    def array(self) -> np.ndarray:
        """(M, M, ncol) float64 table in ``registry.COLUMNS`` order."""
        m = len(self.materials)
        out = np.zeros((m, m, len(registry.COLUMNS)))
        for i in range(m):
            for j in range(m):
                out[i, j] = self.laws[i][j].row()
        return out


def build_table(materials: list[Material], overrides: dict[tuple[str, str], dict] | None = None,
                needed: set[tuple[int, int]] | None = None) -> MaterialTable:
    """Resolve every pair law. Pairs not in ``needed`` that cannot be mixed get a dummy law."""
    overrides = overrides or {}
    seen = set()
    for m in materials:
        if m.name in seen:
            raise ConfigError("materials.name", m.name, "each material name must be unique")
        seen.add(m.name)
    t = MaterialTable(materials)
    n = len(materials)
    t.laws = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            a, b = materials[i], materials[j]
            o = overrides.get((a.name, b.name)) or overrides.get((b.name, a.name))
            try:
                law = mix(a, b, o)
            except ConfigError:
                if needed is not None and (i, j) not in needed and (j, i) not in needed:
                    law = registry.dummy(a.model)
                else:
                    raise
            t.laws[i][j] = t.laws[j][i] = law
    return t
