"""Factor studies (sweeps): the sweep config, its factors and its design of runs.

A sweep config (TOML) names a base protocol config and the factors to vary::

    [sweep]
    protocol = "triaxial"            # a protocol of `mastic run`, "specimen" or "scene"
    base = "triaxial.toml"           # its config (relative to this file); absent: its embedded default
    design = "grid"                  # grid | list | lhs | saltelli
    replicates = 2                   # seeds per design point (seed, seed + 1, ...)
    seed = 1                         # first replicate seed; also seeds the lhs / saltelli sample
    responses = ["cohesion_MPa", "friction_angle_deg"]   # figures of result.json to analyse

    [[factors]]
    path = "materials.aggregate.friction"   # the config key, by its dotted path
    name = "friction"                        # its column in results.csv (default: the last segment)
    values = [0.2, 0.5, 0.8]                 # grid / list: the levels (numbers, strings, lists, tables)
    # range = [0.2, 0.8]                     # lhs / saltelli (and grid with levels = N): low, high
    # scale = "log"                          # a range sampled uniformly in log(value)

A factor value that is a table is merged into the table at ``path`` (a shape: ``{shape =
"polyhedron", n_vertices = 8}``); ``labels`` names the levels in tables and plots. Integer
segments of a path index lists (``materials.0.friction`` of a scene file).

``grid``: every combination of the factors' levels; ``list``: the i-th level of every factor
together (equal-length lists); ``lhs``: a Latin-hypercube sample of ``samples`` points over
the ranges (scipy.stats.qmc); ``saltelli``: Saltelli's sample of ``samples`` base points
(N (D + 2) runs, SALib) whose Sobol indices the analysis computes. Each design point runs
once per replicate seed, written at ``seed_key`` (default: the protocol's specimen seed).

Nothing here starts Taichi: the runs are tasks (``protocols.sweep_exec``) that start it in
the worker that runs them.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass, field

from dem.errors import ConfigError

__all__ = ["Factor", "Run", "Sweep", "DESIGNS", "SEED_KEYS", "get_path", "set_path", "load_sweep"]

DESIGNS = ("grid", "list", "lhs", "saltelli")

#: the dotted path of each protocol's random seed (its replicate seed goes there)
SEED_KEYS = {"triaxial": "specimen.seed", "penetration": "specimen.seed", "specimen": "seed"}

#: the [sweep] table's keys and what they hold
SWEEP_KEYS = {
    "protocol": "a protocol of `mastic run` (triaxial, penetration, ...), \"specimen\" or \"scene\"",
    "base": "the base config file (TOML; relative to the sweep config); absent: the protocol's embedded default",
    "design": "grid | list | lhs | saltelli",
    "samples": "lhs: number of points; saltelli: number of base points N (N (D + 2) runs)",
    "replicates": "seeds per design point (≥ 1)",
    "seed": "first replicate seed; also seeds the lhs / saltelli sample",
    "seed_key": "dotted path of the run's random seed (\"\" for none)",
    "responses": "figures of result.json's summary to analyse (dotted paths: tests.1.peak_deviator_stress)",
    "interaction": "the two factors of the interaction plot (default: the first two)",
}
FACTOR_KEYS = ("path", "name", "values", "labels", "range", "levels", "scale")


# ---------------------------------------------------------------------------------------
# Dotted paths into a config document
# ---------------------------------------------------------------------------------------

def _step(node, part: str, path: str, create: bool):
    """The child ``part`` of ``node`` (a table or a list) on the way along ``path``."""
    if isinstance(node, list):
        if not part.isdigit() or int(part) >= len(node):
            raise ConfigError(path, part, f"indexes a list of {len(node)} entries: use 0 to {len(node) - 1}")
        return node[int(part)]
    if not isinstance(node, dict):
        raise ConfigError(path, part, f"goes into a value ({node!r}), not a table")
    if part not in node:
        if create:
            node[part] = {}
        else:
            raise ConfigError(path, part, "no such key; keys here: " + (", ".join(sorted(node)) or "none"))
    return node[part]


def get_path(doc: dict, path: str):
    """The value at dotted ``path`` of ``doc`` (ConfigError naming the path when absent)."""
    node = doc
    for part in path.split("."):
        node = _step(node, part, path, create=False)
    return node


def set_path(doc: dict, path: str, value) -> None:
    """Set the value at dotted ``path`` of ``doc`` in place, making missing tables on the way
    (the protocol's own validation then names a key it does not know); a table ``value`` is
    merged into the table there."""
    parts = path.split(".")
    node = doc
    for part in parts[:-1]:
        node = _step(node, part, path, create=True)
    last = parts[-1]
    if isinstance(node, list):
        _step(node, last, path, create=False)
        node[int(last)] = copy.deepcopy(value)
        return
    if not isinstance(node, dict):
        raise ConfigError(path, last, f"goes into a value ({node!r}), not a table")
    if isinstance(value, dict) and isinstance(node.get(last), dict):
        node[last] = {**node[last], **copy.deepcopy(value)}
    else:
        node[last] = copy.deepcopy(value)


# ---------------------------------------------------------------------------------------
# Factors
# ---------------------------------------------------------------------------------------

def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass
class Factor:
    """One factor: the config key at ``path`` (dotted), its column ``name``, its ``levels``
    (grid / list) or its ``range`` (low, high: lhs / saltelli) sampled on a ``scale``
    (linear or log), and the ``labels`` of its levels."""
    path: str
    name: str
    levels: list | None = None
    range: tuple[float, float] | None = None
    scale: str = "linear"
    labels: list[str] | None = None

    @property
    def numeric(self) -> bool:
        """Whether its values are numbers (a regression takes them as they are); otherwise
        its levels are categories."""
        return self.levels is None or all(_is_number(v) for v in self.levels)

    def label(self, value) -> str:
        """The name of level ``value`` in tables and plots."""
        if self.levels is not None and self.labels is not None:
            for lv, lb in zip(self.levels, self.labels):
                if lv == value:
                    return lb
        if _is_number(value):
            return f"{value:g}"
        return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))

    def from_unit(self, u: float) -> float:
        """The value at fraction ``u`` ∈ [0, 1] of the range (linear or log)."""
        lo, hi = self.range
        if self.scale == "log":
            return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
        return float(lo + u * (hi - lo))


def _factor(raw, i: int, design: str) -> Factor:
    where = f"factors[{i}]"
    if not isinstance(raw, dict):
        raise ConfigError(where, raw, "must be a table: path and values (or range)")
    for k in raw:
        if k not in FACTOR_KEYS:
            raise ConfigError(f"{where}.{k}", raw[k], "unknown key; allowed: " + ", ".join(FACTOR_KEYS))
    path = raw.get("path")
    if not isinstance(path, str) or not path or any(not p for p in path.split(".")):
        raise ConfigError(f"{where}.path", path, "required: the dotted path of a config key, e.g. "
                          "materials.aggregate.friction")
    name = raw.get("name", path.split(".")[-1])
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}.name", name, "must be a non-empty string")
    scale = raw.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise ConfigError(f"{where}.scale", scale, "allowed: linear, log")
    rng = raw.get("range")
    values = raw.get("values")
    if rng is not None:
        if values is not None:
            raise ConfigError(f"{where}.range", rng, "give either values or range, not both")
        if (not isinstance(rng, list) or len(rng) != 2 or not all(_is_number(v) for v in rng)
                or not rng[0] < rng[1] or (scale == "log" and rng[0] <= 0)):
            raise ConfigError(f"{where}.range", rng, "must be [low, high] numbers with low < high"
                              + (" and low > 0 (log scale)" if scale == "log" else ""))
        rng = (float(rng[0]), float(rng[1]))
    levels = None
    if values is not None:
        if design in ("lhs", "saltelli"):
            raise ConfigError(f"{where}.values", values, f"a {design} design samples ranges: give range = [low, high]")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}.values", values, "must be a non-empty list of levels")
        levels = list(values)
    elif rng is None:
        raise ConfigError(f"{where}.values", None, "give values = [...] (grid, list) or range = [low, high]")
    elif design in ("grid", "list"):
        n = raw.get("levels")
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ConfigError(f"{where}.levels", n, f"a range in a {design} design needs levels = N (N ≥ 2 points)")
        f = Factor(path, name, range=rng, scale=scale)
        levels = [f.from_unit(k / (n - 1)) for k in range(n)]
    if raw.get("levels") is not None and (values is not None or design in ("lhs", "saltelli")):
        raise ConfigError(f"{where}.levels", raw["levels"], "only with range in a grid or list design")
    labels = raw.get("labels")
    if labels is not None and (levels is None or not isinstance(labels, list) or len(labels) != len(levels)
                               or not all(isinstance(s, str) for s in labels)):
        raise ConfigError(f"{where}.labels", labels, "must be a list of strings, one per level")
    return Factor(path, name, levels, rng, scale, labels)


# ---------------------------------------------------------------------------------------
# Runs and the sweep
# ---------------------------------------------------------------------------------------

@dataclass
class Run:
    """One run of a sweep: its ``id`` (its folder under runs/), design point ``point``
    (index in the design), replicate ``seed`` (or None) and the factor ``values`` by name."""
    id: str
    point: int
    seed: int | None
    values: dict


@dataclass
class Sweep:
    """A validated sweep: its ``protocol``, base config ``base`` (a dict) and ``base_dir``
    (where the base config's relative file names are read from), ``factors``, ``design``,
    the design ``points`` (one dict of factor values per point), ``seeds`` and the
    ``responses`` to analyse."""
    protocol: str
    base: dict
    base_dir: str
    factors: list[Factor]
    design: str
    points: list[dict]
    seeds: list[int | None]
    seed_key: str
    responses: list[str] = field(default_factory=list)
    interaction: list[str] = field(default_factory=list)
    samples: int | None = None
    base_path: str | None = None
    source: dict = field(default_factory=dict)

    @property
    def runs(self) -> list[Run]:
        """Every run: each design point once per seed, numbered from 1 in that order."""
        out = []
        width = max(4, len(str(len(self.points) * len(self.seeds))))
        for p, values in enumerate(self.points):
            for seed in self.seeds:
                out.append(Run(f"{len(out) + 1:0{width}d}", p, seed, values))
        return out

    def document(self, run: Run) -> dict:
        """The run's config document: the base with the run's factor values and seed."""
        doc = copy.deepcopy(self.base)
        for f in self.factors:
            set_path(doc, f.path, run.values[f.name])
        if run.seed is not None and self.seed_key:
            set_path(doc, self.seed_key, int(run.seed))
        return doc

    def fingerprint(self) -> str:
        """A short hash of what the runs are (protocol, base, design points, seeds): a rerun
        into the same folder must have the same one."""
        text = json.dumps({"protocol": self.protocol, "base": self.base, "points": self.points,
                           "seeds": self.seeds, "seed_key": self.seed_key,
                           "paths": [f.path for f in self.factors]}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def manifest(self) -> dict:
        """sweep.json: the sweep's design, JSON-ready."""
        return {"format": "mastic-sweep", "version": 1, "fingerprint": self.fingerprint(),
                "protocol": self.protocol, "base": self.base_path, "design": self.design,
                "factors": [{"name": f.name, "path": f.path, "levels": f.levels, "range": f.range,
                             "scale": f.scale, "labels": f.labels} for f in self.factors],
                "seeds": self.seeds, "seed_key": self.seed_key, "responses": self.responses,
                "runs": [{"id": r.id, "point": r.point, "seed": r.seed, "values": r.values} for r in self.runs]}

    def problem(self) -> dict:
        """The SALib problem of a range design (names, bounds on the unit scale)."""
        return {"num_vars": len(self.factors), "names": [f.name for f in self.factors],
                "bounds": [[0.0, 1.0]] * len(self.factors)}


def _design_points(design: str, factors: list[Factor], samples: int | None, seed: int) -> list[dict]:
    names = [f.name for f in factors]
    if design == "grid":
        return [dict(zip(names, combo)) for combo in itertools.product(*(f.levels for f in factors))]
    if design == "list":
        n = {len(f.levels) for f in factors}
        if len(n) > 1:
            raise ConfigError("factors", [len(f.levels) for f in factors],
                              "a list design pairs the i-th levels: every factor needs as many values")
        return [dict(zip(names, combo)) for combo in zip(*(f.levels for f in factors))]
    if design == "lhs":
        from scipy.stats import qmc
        u = qmc.LatinHypercube(d=len(factors), seed=seed).random(samples)
    else:
        from SALib.sample import sobol
        u = sobol.sample({"num_vars": len(factors), "names": names, "bounds": [[0.0, 1.0]] * len(factors)},
                         samples, calc_second_order=False, scramble=True, seed=seed)
    return [{f.name: f.from_unit(float(x)) for f, x in zip(factors, row)} for row in u]


def _int_key(table: dict, key: str, default, low: int):
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ConfigError(f"sweep.{key}", v, f"must be an integer ≥ {low}")
    return v


def sweep_from_dict(doc: dict, base_dir: str, protocols: dict, base_loader) -> Sweep:
    """A ``Sweep`` from a parsed sweep config ``doc`` (its folder ``base_dir``).
    ``protocols``: the names a sweep may run (the registry); ``base_loader(protocol, path)``
    returns the base config document (a dict) of ``path`` (None: the embedded default)."""
    for k in doc:
        if k not in ("sweep", "factors"):
            raise ConfigError(k, "…", "unknown table; allowed: [sweep], [[factors]]")
    sw = doc.get("sweep")
    if not isinstance(sw, dict):
        raise ConfigError("sweep", sw, "a sweep config needs [sweep] (protocol, design) and [[factors]]")
    for k in sw:
        if k not in SWEEP_KEYS:
            raise ConfigError(f"sweep.{k}", sw[k], "unknown key; allowed: " + ", ".join(SWEEP_KEYS))
    protocol = sw.get("protocol")
    if protocol not in protocols:
        raise ConfigError("sweep.protocol", protocol, "allowed: " + ", ".join(protocols))
    design = sw.get("design", "grid")
    if design not in DESIGNS:
        raise ConfigError("sweep.design", design, "allowed: " + ", ".join(DESIGNS))
    raw_factors = doc.get("factors")
    if not isinstance(raw_factors, list) or not raw_factors:
        raise ConfigError("factors", raw_factors, "a sweep needs [[factors]] tables (path and values or range)")
    factors = [_factor(f, i, design) for i, f in enumerate(raw_factors)]
    names = [f.name for f in factors]
    for f in factors:
        if names.count(f.name) > 1:
            raise ConfigError("factors.name", f.name, "two factors have this name; give each its own name")
    samples = None
    if design in ("lhs", "saltelli"):
        samples = _int_key(sw, "samples", None if "samples" not in sw else sw["samples"], 2)
    elif "samples" in sw:
        raise ConfigError("sweep.samples", sw["samples"], "only for the lhs and saltelli designs")
    replicates = _int_key(sw, "replicates", 1, 1)
    seed = _int_key(sw, "seed", 1, 0)
    seed_key = sw.get("seed_key", SEED_KEYS.get(protocol, ""))
    if not isinstance(seed_key, str):
        raise ConfigError("sweep.seed_key", seed_key, "must be a dotted path (\"\" for none)")
    if replicates > 1 and not seed_key:
        raise ConfigError("sweep.replicates", replicates, f"replicates need seed_key: the dotted path of the "
                          f"{protocol} config's random seed")
    if any(f.path == seed_key for f in factors) and seed_key:
        raise ConfigError("sweep.seed_key", seed_key, "is also a factor's path; set seed_key = \"\"")
    base_rel = sw.get("base")
    if base_rel is not None and not isinstance(base_rel, str):
        raise ConfigError("sweep.base", base_rel, "must be a file name (TOML)")
    base_path = None if base_rel is None else os.path.normpath(os.path.join(base_dir, base_rel))
    base = base_loader(protocol, base_path)
    responses = sw.get("responses", [])
    if not isinstance(responses, list) or not all(isinstance(r, str) and r for r in responses):
        raise ConfigError("sweep.responses", responses, "must be a list of figure names (dotted paths)")
    inter = sw.get("interaction", names[:2] if len(names) > 1 else [])
    if "interaction" in sw and (not isinstance(inter, list) or len(inter) != 2 or any(n not in names for n in inter)
                                or len(set(inter)) < 2):
        raise ConfigError("sweep.interaction", inter, "must name two different factors: " + ", ".join(names))
    for f in factors:               # a path through a value (not a table) is wrong in any design
        _check_reachable(base, f.path)
    points = _design_points(design, factors, samples, seed)
    seeds = [seed + k for k in range(replicates)] if seed_key else [None]
    return Sweep(protocol, base, os.path.dirname(base_path) if base_path else base_dir, factors, design, points,
                 seeds, seed_key, responses, inter, samples, base_path, doc)


def _check_reachable(doc: dict, path: str) -> None:
    """The tables on the way to ``path`` exist or can be made (not a value on the way)."""
    node = doc
    for part in path.split(".")[:-1]:
        if isinstance(node, dict) and part not in node:
            return
        node = _step(node, part, path, create=False)
    if not isinstance(node, (dict, list)):
        raise ConfigError(path, path.split(".")[-1], f"goes into a value ({node!r}), not a table")
    if isinstance(node, list):
        _step(node, path.split(".")[-1], path, create=False)


def load_sweep(path: str, protocols: dict, base_loader) -> Sweep:
    """``sweep_from_dict`` of the sweep config file ``path``."""
    from dem.scenefile import load_toml
    if not os.path.isfile(path):
        raise ConfigError("config", path, ("is a folder" if os.path.isdir(path) else "no such file")
                          + "; expected a sweep config (TOML)")
    return sweep_from_dict(load_toml(path), os.path.dirname(os.path.abspath(path)), protocols, base_loader)
