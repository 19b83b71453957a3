"""Declared configuration keys (Taichi-free): the scene file's sections, the wall kinds'
keys (``dem.walls``) and the protocols' configs all declare theirs with ``Key``."""
from __future__ import annotations

from dataclasses import dataclass

REQUIRED = object()


@dataclass
class Key:
    """One config key: kind, default (or REQUIRED), unit, doc, allowed choices, and for
    numbers an allowed range ``min``/``max`` (inclusive; ``min_open``: strictly above ``min``).
    Scene-file sections and protocols (``protocols.base``) declare their keys with it."""
    kind: str          # "float", "int", "bool", "str", "vec3", "list[str]", "list[float]", "dt", "float|inf", "pair"
    default: object
    unit: str
    doc: str
    choices: tuple = ()
    min: float | None = None
    max: float | None = None
    min_open: bool = False

    def allowed(self) -> str:
        """The allowed range as text, e.g. "> 0 and ≤ 1 (m/s)" ("" when unbounded)."""
        from .contact.law import range_text
        return range_text(self.min, self.max, self.min_open, False, self.unit)

    def in_range(self, value: float) -> bool:
        if self.min is not None and not (value > self.min if self.min_open else value >= self.min):
            return False
        return self.max is None or value <= self.max
