"""How a contact law declares itself (Taichi-free, so the scene schema loads without Taichi).

A law is one module in ``dem/contact/`` holding a ``LAW = ContactLaw(...)``:

* ``params``: the material keys it reads (``Param``: name, unit, default, allowed range);
  the ``Material`` class, the scene file's ``[[materials]]`` schema and ``mastic run
  --help`` are made from them (``dem.contact.registry``);
* ``columns``: what it puts in the material-pair table (``Column``: name, unit, the mixing
  rule that makes the pair's value from its two materials, and the ``[[pairs]]`` key that
  overrides it); the table's column order is the registry's order of laws;
* ``history``: its per-contact history (name, components, unit);
* ``flags``: the compile-time feature flags (``Features.<flag>``) it is compiled in under,
  each with whether a resolved pair law needs it;
* ``kernels``: a function returning its Taichi functions (``spring``/``energy`` for a spring
  model, ``normal_force``/``energy`` for an added normal force), imported only when an engine
  is built; ``stiffness`` and ``impact_overlap`` give the critical time step on the host.

A spring model (``model=True``) is the one a material chooses with ``model = "<name>"``;
``no_tension`` says whether its spring–dashpot force is cut off at zero (the law's choice).
Added laws (``model=False``: friction and damping, rolling resistance, cohesion) act on
every contact whose pair has them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

from ..errors import ConfigError


def range_text(lo, hi, lo_open: bool, hi_open: bool, unit: str) -> str:
    """An allowed range as text, e.g. "> 0 and ≤ 1 (m/s)" ("" when unbounded)."""
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '≥'} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '≤'} {hi:g}")
    return " and ".join(parts) + (f" ({unit})" if parts and unit != "-" else "")


@dataclass(frozen=True)
class Param:
    """A material key of a law: name, unit, default, doc and the allowed range
    (``min``/``max``, open ends with ``min_open``/``max_open``; ``inf``: infinity allowed,
    e.g. a rigid body; a ``None`` default: optional, None allowed, unless ``required``);
    ``kind`` "bool" for a switch."""
    name: str
    unit: str
    default: float | bool | None
    doc: str
    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    inf: bool = False
    required: bool = False
    kind: str = "float"

    def allowed(self) -> str:
        """The allowed values as text, e.g. "must be > 0 (Pa), inf allowed"."""
        text = range_text(self.min, self.max, self.min_open, self.max_open, self.unit)
        return f"must be {text}, inf allowed" if self.inf else f"must be a finite number {text}".rstrip()

    def check(self, value, where: str, what: str = "") -> None:
        """Raise ConfigError naming ``where`` unless ``value`` is allowed (``what``: whose key
        it is, for the message of a missing required one)."""
        if value is None and self.required:
            raise ConfigError(where, None, f"is required{what} ({self.unit})")
        if value is None and self.default is None:
            return
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(where, value, "must be true or false")
            return
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and not math.isnan(value)
        if ok and math.isinf(value):
            ok = self.inf and value > 0
        elif ok:
            if self.min is not None:
                ok = value > self.min if self.min_open else value >= self.min
            if ok and self.max is not None:
                ok = value < self.max if self.max_open else value <= self.max
        if not ok:
            raise ConfigError(where, value, self.allowed())


@dataclass(frozen=True)
class Column:
    """A column of the material-pair table: ``mix(a, b, pair, given)`` makes the pair's
    value from materials ``a`` and ``b``, the pair's columns resolved so far (``pair``, a
    ``PairLaw``; ``pair.law`` is its spring model) and the ``[[pairs]]`` value ``given``
    for ``key`` (None when not given). ``upload``: False for a value kept on the host only."""
    name: str
    unit: str
    doc: str
    mix: Callable
    key: str | None = None
    upload: bool = True


@dataclass(frozen=True)
class ContactLaw:
    """A contact law's declaration (see the module docstring)."""
    name: str
    doc: str
    params: tuple = ()
    columns: tuple = ()
    history: tuple = ()             # (name, components, unit)
    flags: tuple = ()               # (flag, used(pair_law) → bool)
    model: bool = False
    code: int | None = None         # value of the pair table's "model" column (spring models)
    exponent: float = 1.0           # force ∝ overlap^exponent (the restitution calibration)
    no_tension: bool = True
    shear_ratio: Callable | None = None      # shear_ratio(pair_law) → kt/kn (spring models)
    stiffness: Callable | None = None        # stiffness(pair_law, r_eff, delta) → (sn, st) N/m
    impact_overlap: Callable | None = None   # (pair_law, m_eff, r_eff, speed) → peak overlap (m)
    kernels: Callable | None = None          # () → namespace of Taichi functions
    extra: dict = field(default_factory=dict)

    @cached_property
    def ti(self):
        """The law's Taichi functions (built, and Taichi imported, on first use)."""
        return self.kernels()


@dataclass(frozen=True)
class BondKind:
    """A bond law's declaration: its ``[[bonds]]`` keys (``params``), its code in the bond
    table, its per-bond state (``history``: name, components, unit), the ``Features`` flag
    its code is compiled under and its Taichi functions (``kernels``, built on first use)."""
    name: str
    code: int
    doc: str
    params: tuple = ()
    history: tuple = ()
    flag: str = ""
    replaces_contact: bool = False    # while intact it acts instead of the ordinary contact
    kernels: Callable | None = None

    @cached_property
    def ti(self):
        """The law's Taichi functions (built, and Taichi imported, on first use)."""
        return self.kernels()


def taichi_names(law):
    """A module ``__getattr__`` serving ``law``'s Taichi functions by name (``from .burgers
    import burgers_step`` in the engine), built on first use; other names (dunders that
    the import machinery probes included) are missing as usual, so the module imports
    without Taichi."""
    def __getattr__(name):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return getattr(law.ti, name)
        except AttributeError:
            raise AttributeError(name) from None
    return __getattr__


def smaller(name: str):
    """Mixing rule: the smaller of the two materials' values (``given`` overrides)."""
    def mix(a, b, pair, given):
        return min(getattr(a, name), getattr(b, name)) if given is None else given
    return mix


def series(name: str):
    """Mixing rule: springs in series, k1 k2 / (k1 + k2) (an infinite one is rigid)."""
    def mix(a, b, pair, given):
        if given is not None:
            return given
        k1, k2 = getattr(a, name), getattr(b, name)
        if math.isinf(k1):
            return k2
        if math.isinf(k2):
            return k1
        return k1 * k2 / (k1 + k2)
    return mix


def geometric(name: str):
    """Mixing rule: √(x1 x2), Berthelot's rule for an adhesion energy (zero if either is)."""
    def mix(a, b, pair, given):
        return math.sqrt(getattr(a, name) * getattr(b, name)) if given is None else given
    return mix
