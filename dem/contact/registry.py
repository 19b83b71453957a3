"""The contact laws Mastic knows, and what is derived from their declarations (Taichi-free).

``LAWS`` lists the law modules in the order their columns appear in the material-pair table
(after column 0, the spring model's code). From it come the material keys (``PARAMS``, which
``dem.materials.Material`` and the scene file's ``[[materials]]``/``[[pairs]]`` schema are
made of), the pair table's columns (``COLUMNS``, ``column``), the resolved ``PairLaw`` of a
material pair (``mix``) and the compile-time feature flags (``FLAGS``, ``feature_flags``).
Adding a law is one module with a ``LAW`` declaration (``dem.contact.law``) and a line here.
"""
from __future__ import annotations

from ..errors import ConfigError
from . import cohesion, coulomb, hertz, linear, rolling

LAWS = (hertz.LAW, linear.LAW, coulomb.LAW, rolling.LAW, cohesion.LAW)
MODELS = {law.name: law for law in LAWS if law.model}
MODEL_CODES = {law.name: law.code for law in MODELS.values()}
PARAMS = {p.name: p for law in LAWS for p in law.params}
ALL_COLUMNS = tuple(c for law in LAWS for c in law.columns)
# uploaded to the engine, in this order: the table row a kernel reads
COLUMNS = ("model",) + tuple(c.name for c in ALL_COLUMNS if c.upload)
FLAGS = tuple(name for law in LAWS for name, _ in law.flags)


def column(name: str) -> int:
    """Index of column ``name`` in a pair-table row."""
    return COLUMNS.index(name)


def model_keys(model: str) -> tuple[str, ...]:
    """The material keys that only spring model ``model`` reads."""
    return tuple(p.name for p in MODELS[model].params)


def foreign_keys(model: str) -> tuple[str, ...]:
    """Material keys of the other spring models, which ``model`` does not read."""
    return tuple(p.name for m, law in MODELS.items() if m != model for p in law.params)


def pair_keys() -> dict:
    """``[[pairs]]`` override key → its column."""
    return {c.key: c for c in ALL_COLUMNS if c.key is not None}


class PairLaw:
    """Resolved contact law of one material pair: ``model`` (the spring model's code), ``law``
    (its declaration) and every pair-table column by name (SI; see ``COLUMNS``)."""

    def __init__(self, model: int, **values):
        self.model = int(model)
        self.law = next(m for m in MODELS.values() if m.code == self.model)
        for c in ALL_COLUMNS:
            setattr(self, c.name, float(values.pop(c.name, 0.0)))
        if values:
            raise TypeError(f"unknown pair-law columns: {', '.join(values)}")

    def row(self) -> list[float]:
        """The row uploaded to the engine, in ``COLUMNS`` order."""
        return [float(getattr(self, c)) for c in COLUMNS]

    def __repr__(self) -> str:
        return f"PairLaw({self.law.name}, " + ", ".join(f"{c.name}={getattr(self, c.name):g}" for c in ALL_COLUMNS) + ")"


def mix(a, b, override: dict | None = None) -> PairLaw:
    """Contact law between materials ``a`` and ``b``: each column's mixing rule, in the
    registry's order, unless ``override`` (``[[pairs]]`` keys) gives its value."""
    o = dict(override or {})
    keys = pair_keys()
    for k in o:
        if k != "model" and k not in keys:
            raise ConfigError(f"pairs[{a.name},{b.name}].{k}", o[k], "unknown key; allowed: model, " + ", ".join(keys))
    model = o.get("model")
    if model is None:
        if a.model != b.model:
            raise ConfigError(f"pairs[{a.name},{b.name}].model", None,
                              f"materials use different models ({a.model}, {b.model}); "
                              "add a [[pairs]] entry with model and its parameters")
        model = a.model
    if model not in MODELS:
        raise ConfigError(f"pairs[{a.name},{b.name}].model", model, "allowed: " + " or ".join(f'"{m}"' for m in MODELS))
    pair = PairLaw(MODEL_CODES[model])
    for law in LAWS:
        if law.model and law.name != model:
            continue
        for c in law.columns:
            setattr(pair, c.name, c.mix(a, b, pair, o.get(c.key) if c.key else None))
    return pair


def dummy(model: str) -> PairLaw:
    """A stand-in law for a pair that never touches (spring columns 1, elastic, frictionless)."""
    return PairLaw(MODEL_CODES[model], restitution=1.0, **{c.name: 1.0 for m in MODELS.values() for c in m.columns})


def feature_flags(laws) -> dict[str, bool]:
    """Feature flag → whether any of the resolved pair ``laws`` needs it."""
    laws = list(laws)
    return {name: any(used(p) for p in laws) for law in LAWS for name, used in law.flags}


def used_models(features) -> list:
    """The spring models a scene with ``features`` is compiled with (registry order)."""
    return [m for m in MODELS.values() if any(getattr(features, f) for f, _ in m.flags)]


def cutting_models(features) -> list:
    """The spring models compiled in that cut their spring–dashpot force off at zero."""
    return [m for m in used_models(features) if m.no_tension]


def used_addons(features, kind: str) -> list:
    """The added laws compiled in whose Taichi functions include ``kind``."""
    return [law for law in LAWS if not law.model and law.kernels is not None
            and any(getattr(features, f) for f, _ in law.flags) and hasattr(law.ti, kind)]
