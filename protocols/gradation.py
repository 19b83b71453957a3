"""Gradations: sieve curves, the cut size, particles sampled by mass, and sieve analysis.

A gradation is the percent of the aggregate mass passing each of a set of square-hole sieves.
The standard tables ship in ``assets/gradations/*.toml`` (JTG F40-2004 AC, SMA and OGFC
mixes and the Superpave 12.5 mm control points; ``shipped_gradations()`` lists them); a user
gives either one of those names, a gradation file of the same form, or a curve
(``sieves_mm``, ``passing_percent``). The design curve is the midpoint of the standard's
limits unless a curve is given.

Units: sizes are in m in the Python API (``Gradation.sieves``, ``cut_size``, particle sizes);
the TOML keys ending in ``_mm`` are in mm, as standards print sieves. Passing is percent by
mass of the whole aggregate; masses are kg, densities kg/m³, volumes m³.

Between two sieves the curve is interpolated linearly in passing against log size, as sieve
curves are drawn (on a log sieve axis); that is how the passing at a cut size between two
sieves is found.

DEM practice models only the aggregate above a cut size (commonly 2.36 or 4.75 mm) as
particles and puts the finer aggregate into the mastic. ``sample_by_mass`` draws the
particles of each sieve fraction above the cut until the fraction's mass is met;
``sieve_analysis`` sieves a set of particles back, the fines counting as passing every sieve
at or above the cut. A particle's size is its sieve size: the diameter of a sphere, and for a
clump the sieve size of ``shapes.sieve`` (the same criterion for sampling and analysis). A
particle passes an opening w when its size ≤ w (relative tolerance 1e-9, as ``shapes.sieve``).

This module imports neither Taichi nor matplotlib at load time (``gradation_figure`` loads
matplotlib when it draws).
"""
from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np

from dem.errors import ConfigError
from dem.scenefile import Key, validate_table

__all__ = ["Gradation", "Fraction", "Sample", "load_gradation", "shipped_gradations", "gradation_from_config",
           "sample_by_mass", "sieve_analysis", "sphere_volume", "scaled_volume", "gradation_figure",
           "read_toml", "GRADATION_KEYS", "SIZE_LAWS", "ASSET_DIR", "PASS_RTOL", "MAX_PARTICLES"]

#: the shipped tables: ``assets/gradations`` beside the packages (in a checkout and installed)
ASSET_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "assets", "gradations")
#: a particle passes an opening w when its size ≤ w (1 + PASS_RTOL): shapes.sieve's tolerance
PASS_RTOL = 1e-9

#: the most particles one sample may hold (a bound on memory: 40 bytes a particle)
MAX_PARTICLES = 50_000_000

SIZE_LAWS = ("uniform", "log-uniform", "curve")
_LAW_DOC = ("how particle sizes are drawn within a sieve fraction: uniform (as many particles of each size "
            "between the two sieves), log-uniform (uniform in log size), curve (mass spread uniformly over log "
            "size, as the sieve curve is drawn between two sieves)")

#: keys of a gradation file (assets/gradations/*.toml); all percent passing by mass, sieves in mm
FILE_KEYS = {
    "name": Key("str", None, "-", "the gradation's name, e.g. AC-13"),
    "source": Key("str", "", "-", "where the table comes from (standard, table number)"),
    "sieves_mm": Key("list[float]", None, "mm", "square-hole sieve openings, largest first", min=0.0, min_open=True),
    "passing_percent": Key("list[float]", None, "%", "design curve: percent passing each sieve (default: the "
                           "midpoint of the limits)", min=0.0, max=100.0),
    "min_passing_percent": Key("list[float]", None, "%", "lower limit of the standard at each sieve",
                               min=0.0, max=100.0),
    "max_passing_percent": Key("list[float]", None, "%", "upper limit of the standard at each sieve",
                               min=0.0, max=100.0),
}

#: the ``[gradation]`` table of a specimen config
GRADATION_KEYS = {
    "name": Key("str", None, "-", "a shipped gradation (AC-13, AC-16, AC-20, AC-25, SMA-13, SMA-16, OGFC-13, "
                "Superpave-12.5) or a gradation file (.toml); or give sieves_mm and passing_percent instead"),
    "sieves_mm": FILE_KEYS["sieves_mm"],
    "passing_percent": Key("list[float]", None, "%", "a user curve: percent passing each of sieves_mm",
                           min=0.0, max=100.0),
    "min_passing_percent": FILE_KEYS["min_passing_percent"],
    "max_passing_percent": FILE_KEYS["max_passing_percent"],
    "cut_size": Key("float", 0.00236, "m", "aggregate finer than this becomes mastic, coarser becomes particles; "
                    "one of the sieves or between two", min=0.0, min_open=True),
    "size_law": Key("str", "uniform", "-", _LAW_DOC, SIZE_LAWS),
}


def _mm(size_m: float) -> str:
    return f"{size_m * 1000.0:g} mm"


class Fraction(NamedTuple):
    """A sieve fraction above the cut: particles passing ``upper`` and retained on ``lower``
    (m), holding ``mass_percent`` of the whole aggregate's mass (design curve)."""
    lower: float
    upper: float
    mass_percent: float


@dataclass(frozen=True, eq=False)
class Gradation:
    """A sieve curve with optional limits.

    name: its name; sieves: openings (m), strictly decreasing, the largest passed by all the
    aggregate (100 %); passing: the design curve (percent passing by mass, non-increasing as
    the sieves get smaller, within 0–100); min_passing, max_passing: the standard's limits at
    the same sieves (None for a user curve without limits); source: where it comes from.
    ``Gradation.create`` builds one from lists (sieves in mm) with the design defaulting to
    the midpoint of the limits; the constructor checks everything either way.
    """
    name: str
    sieves: np.ndarray
    passing: np.ndarray
    min_passing: np.ndarray | None = None
    max_passing: np.ndarray | None = None
    source: str = ""

    def __post_init__(self):
        _check(self, self.name or "gradation")

    @classmethod
    def create(cls, name: str, sieves_mm: Sequence[float], passing_percent: Sequence[float] | None = None,
               min_passing_percent: Sequence[float] | None = None, max_passing_percent: Sequence[float] | None = None,
               source: str = "", where: str = "gradation") -> "Gradation":
        """A gradation from lists: sieves in mm (largest first), percent passing; without
        ``passing_percent`` the design curve is the midpoint of the two limits. Errors are
        one-line ``ConfigError``s naming ``<where>.<key>``."""
        if sieves_mm is None:
            raise ConfigError(f"{where}.sieves_mm", None, "give the sieve openings in mm, largest first")
        sieves = _floats(sieves_mm, f"{where}.sieves_mm") / 1000.0
        lims = [None if v is None else _floats(v, f"{where}.{k}")
                for k, v in (("min_passing_percent", min_passing_percent), ("max_passing_percent", max_passing_percent))]
        if (lims[0] is None) != (lims[1] is None):
            missing = "min_passing_percent" if lims[0] is None else "max_passing_percent"
            raise ConfigError(f"{where}.{missing}", None, "limits come in pairs: give both min_passing_percent and "
                              "max_passing_percent, or neither")
        if passing_percent is None:
            if lims[0] is None:
                raise ConfigError(f"{where}.passing_percent", None, "give the design curve (percent passing each "
                                  "sieve) or the limits min_passing_percent and max_passing_percent")
            for k, v in zip(("min_passing_percent", "max_passing_percent"), lims):
                _same_length(v, sieves, f"{where}.{k}")
            passing = 0.5 * (lims[0] + lims[1])
        else:
            passing = _floats(passing_percent, f"{where}.passing_percent")
        g = object.__new__(cls)
        for k, v in (("name", name), ("sieves", sieves), ("passing", passing), ("min_passing", lims[0]),
                     ("max_passing", lims[1]), ("source", source)):
            object.__setattr__(g, k, v)
        _check(g, where)
        return g

    # ---- the curve ---------------------------------------------------------------------
    @property
    def sieves_mm(self) -> np.ndarray:
        """The sieve openings in mm (largest first)."""
        return self.sieves * 1000.0

    @property
    def has_limits(self) -> bool:
        return self.min_passing is not None

    def passing_at(self, size: float, curve: np.ndarray | None = None) -> float:
        """Percent passing (by mass) at an opening ``size`` (m) on the design curve (or on
        ``curve``, one value per sieve: a limit), interpolated linearly against log size;
        100 above the largest sieve. ``size`` must not be below the smallest sieve."""
        p = self.passing if curve is None else curve
        s = self.sieves
        if not (size > 0.0 and math.isfinite(size)) or size < s[-1] * (1.0 - PASS_RTOL):
            raise ConfigError("size", size, f"must lie at or above the smallest sieve, {_mm(s[-1])} (m)")
        if size >= s[0]:
            return 100.0
        # np.interp wants increasing x: the log sizes reversed
        return float(np.interp(math.log(size), np.log(s[::-1]), p[::-1]))

    def check_cut(self, cut_size: float, where: str = "gradation.cut_size") -> float:
        """``cut_size`` (m) checked: one of the sieves or between two, from the smallest sieve
        up to, not including, the smallest one that passes 100 % (at or above it nothing would
        be a particle). Returns it as a float."""
        s = self.sieves
        if isinstance(cut_size, bool) or not isinstance(cut_size, (int, float)) or not math.isfinite(cut_size):
            raise ConfigError(where, cut_size, "must be a finite size in m")
        full = int(np.flatnonzero(self.passing >= 100.0)[-1])     # the smallest sieve all passes
        if full == s.size - 1:
            raise ConfigError(where, cut_size, f"{self.name} passes 100 % at every sieve: nothing is retained to "
                              "become particles")
        lo, hi = s[-1], s[full]
        if cut_size < lo * (1.0 - PASS_RTOL) or cut_size >= hi * (1.0 - PASS_RTOL):
            nearest = lo if cut_size < lo else s[full + 1]
            raise ConfigError(where, cut_size, f"must be one of the sieves of {self.name} or between two, from "
                              f"{lo:g} m up to below {hi:g} m (the smallest sieve that all the aggregate passes); "
                              f"nearest feasible sieve: {nearest:g} m")
        return float(cut_size)

    def coarse_share(self, cut_size: float) -> float:
        """Pc: the fraction (0–1) of the aggregate mass retained above ``cut_size`` (m)."""
        return 1.0 - self.passing_at(self.check_cut(cut_size)) / 100.0

    def fractions(self, cut_size: float) -> list[Fraction]:
        """The sieve fractions above ``cut_size`` (m), coarsest first: between consecutive
        sieves, and between the cut and the sieve above it when the cut lies between two.
        Fractions holding no mass (both sieves at 100 %) are left out."""
        cut = self.check_cut(cut_size)
        bounds = [float(v) for v in self.sieves if v > cut * (1.0 + PASS_RTOL)] + [cut]
        out = []
        for upper, lower in zip(bounds[:-1], bounds[1:]):
            share = self.passing_at(upper) - self.passing_at(lower)
            if share > 0.0:
                out.append(Fraction(lower, upper, share))
        return out

    def fraction_masses(self, coarse_mass: float, cut_size: float) -> np.ndarray:
        """Mass (kg) of each of ``fractions(cut_size)`` in ``coarse_mass`` kg of aggregate
        above the cut: each fraction's share of the retained mass."""
        if not (coarse_mass > 0.0 and math.isfinite(coarse_mass)):
            raise ConfigError("coarse_mass", coarse_mass, "must be a positive mass (kg)")
        fr = self.fractions(cut_size)
        retained = sum(f.mass_percent for f in fr)
        return np.array([coarse_mass * f.mass_percent / retained for f in fr])

    def to_dict(self) -> dict:
        """The gradation as a gradation file's keys (sieves in mm): JSON and TOML ready."""
        d = {"name": self.name, "source": self.source, "sieves_mm": _rounded(self.sieves_mm),
             "passing_percent": _rounded(self.passing)}
        if self.has_limits:
            d["min_passing_percent"] = _rounded(self.min_passing)
            d["max_passing_percent"] = _rounded(self.max_passing)
        return d


def _rounded(a: np.ndarray) -> list[float]:
    # mm from m: 16.0 rather than 16.000000000000004
    return [float(round(v, 9)) for v in a]


def _floats(values, where: str) -> np.ndarray:
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
        raise ConfigError(where, values, "must be a list of numbers")
    try:
        a = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(where, values, "must be a list of numbers") from None
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ConfigError(where, values, "must be a non-empty list of finite numbers")
    return a


def _same_length(a: np.ndarray, sieves: np.ndarray, where: str) -> None:
    if a.shape != sieves.shape:
        raise ConfigError(where, a.tolist(), f"needs one value per sieve ({sieves.size} sieves, {a.size} values)")


def _check_curve(p: np.ndarray, sieves: np.ndarray, where: str) -> None:
    _same_length(p, sieves, where)
    bad = np.flatnonzero((p < 0.0) | (p > 100.0))
    if bad.size:
        raise ConfigError(where, p.tolist(), f"percent passing must lie within 0–100 ({p[bad[0]]:g} at "
                          f"{_mm(sieves[bad[0]])})")
    rise = np.flatnonzero(np.diff(p) > 0.0)
    if rise.size:
        i = rise[0]
        raise ConfigError(where, p.tolist(), f"must not increase as the sieves get smaller ({p[i + 1]:g} at "
                          f"{_mm(sieves[i + 1])} after {p[i]:g} at {_mm(sieves[i])}); nearest feasible: "
                          f"{p[i]:g} at {_mm(sieves[i + 1])}")


def _check(g: Gradation, where: str) -> None:
    """Every rule of a gradation; a ConfigError names ``<where>.<key>``."""
    sieves = np.asarray(g.sieves, dtype=float)
    if sieves.ndim != 1 or sieves.size < 2 or not np.all(np.isfinite(sieves)) or np.any(sieves <= 0.0):
        raise ConfigError(f"{where}.sieves_mm", np.asarray(g.sieves).tolist(),
                          "must be at least two positive, finite sieve openings (mm), largest first")
    drop = np.flatnonzero(np.diff(sieves) >= 0.0)
    if drop.size:
        i = drop[0]
        raise ConfigError(f"{where}.sieves_mm", _rounded(sieves * 1000.0), f"must decrease strictly, largest first "
                          f"({_mm(sieves[i + 1])} follows {_mm(sieves[i])})")
    key = "passing_percent"
    p = np.asarray(g.passing, dtype=float)
    _check_curve(p, sieves, f"{where}.{key}")
    if p[0] != 100.0:
        raise ConfigError(f"{where}.{key}", p.tolist(), f"all the aggregate must pass the largest sieve "
                          f"({_mm(sieves[0])}): 100 there, or add a larger sieve that passes 100; nearest feasible: 100")
    if (g.min_passing is None) != (g.max_passing is None):
        raise ConfigError(f"{where}.min_passing_percent", None if g.min_passing is None else "…",
                          "limits come in pairs: give both min_passing_percent and max_passing_percent, or neither")
    if g.min_passing is not None:
        lo, hi = np.asarray(g.min_passing, dtype=float), np.asarray(g.max_passing, dtype=float)
        _check_curve(lo, sieves, f"{where}.min_passing_percent")
        _check_curve(hi, sieves, f"{where}.max_passing_percent")
        wrong = np.flatnonzero(lo > hi)
        if wrong.size:
            i = wrong[0]
            raise ConfigError(f"{where}.min_passing_percent", lo.tolist(), f"must not exceed max_passing_percent "
                              f"({lo[i]:g} > {hi[i]:g} at {_mm(sieves[i])})")
        out = np.flatnonzero((p < lo) | (p > hi))
        if out.size:
            i = out[0]
            raise ConfigError(f"{where}.{key}", p.tolist(), f"must lie within the limits ({p[i]:g} at "
                              f"{_mm(sieves[i])}, allowed {lo[i]:g}–{hi[i]:g}); nearest feasible: "
                              f"{min(max(p[i], lo[i]), hi[i]):g}")
    for k, v in (("sieves", sieves), ("passing", p), ("min_passing", g.min_passing), ("max_passing", g.max_passing)):
        if v is not None:
            v = np.array(v, dtype=float)
            v.flags.writeable = False     # a Gradation is a value: its arrays stay as checked
            object.__setattr__(g, k, v)


# ---------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------

def shipped_gradations() -> list[str]:
    """Names of the gradations shipped in ``assets/gradations`` (sorted)."""
    try:
        names = [f[:-5] for f in os.listdir(ASSET_DIR) if f.endswith(".toml")]
    except FileNotFoundError:
        return []
    return sorted(names)


def read_toml(path: str, where: str, what: str = "a gradation file (TOML)") -> dict:
    """A TOML file parsed; a missing, unreadable or malformed file is a one-line ConfigError
    naming ``where`` and saying it expected ``what``."""
    if os.path.isdir(path):
        raise ConfigError(where, path, f"is a folder; expected {what}")
    if not os.path.isfile(path):
        raise ConfigError(where, path, f"file not found; expected {what}")
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(where, path, f"not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(where, path, f"is not text (not UTF-8); expected {what}") from None
    except OSError as exc:
        raise ConfigError(where, path, f"cannot be read ({exc.strerror or exc})") from None


def _from_file(path: str, where: str) -> Gradation:
    t = validate_table(FILE_KEYS, read_toml(path, where), path)
    name = t["name"] or os.path.splitext(os.path.basename(path))[0]
    return Gradation.create(name, t["sieves_mm"], t["passing_percent"], t["min_passing_percent"],
                            t["max_passing_percent"], t["source"], where=path)


def load_gradation(name: str, where: str = "gradation.name") -> Gradation:
    """A shipped gradation by name (``AC-13``; case does not matter) or a gradation file
    (``.toml`` with ``name``, ``source``, ``sieves_mm``, ``min_passing_percent``,
    ``max_passing_percent`` and optionally ``passing_percent``, as in assets/gradations)."""
    if not isinstance(name, str) or not name:
        raise ConfigError(where, name, "must be a shipped gradation's name or a gradation file (.toml)")
    shipped = {n.lower(): n for n in shipped_gradations()}
    if name.lower() in shipped:
        return _from_file(os.path.join(ASSET_DIR, shipped[name.lower()] + ".toml"), where)
    if name.endswith(".toml") or os.sep in name:
        if not os.path.isfile(name):
            raise ConfigError(where, name, "file not found; expected a gradation file (.toml) or a shipped name: "
                              + ", ".join(shipped.values()))
        return _from_file(name, where)
    raise ConfigError(where, name, "unknown gradation; shipped: " + ", ".join(shipped.values())
                      + " (or a gradation file .toml)")


def gradation_from_config(table: dict, where: str = "gradation", base_dir: str | None = None
                          ) -> tuple[Gradation, dict]:
    """The ``[gradation]`` table of a specimen config (``GRADATION_KEYS``) → (the gradation,
    the resolved table with defaults filled in and the cut size checked). A gradation file
    named by a relative path is looked for in ``base_dir`` (the config's folder) when given."""
    cfg = validate_table(GRADATION_KEYS, table, where)
    curve = cfg["sieves_mm"] is not None or cfg["passing_percent"] is not None
    if cfg["name"] is not None and curve:
        key = "sieves_mm" if cfg["sieves_mm"] is not None else "passing_percent"
        raise ConfigError(f"{where}.{key}", cfg[key], "give either name (a shipped gradation or a file) or a curve "
                          "(sieves_mm with passing_percent), not both")
    if cfg["name"] is not None:
        for k in ("min_passing_percent", "max_passing_percent"):
            if cfg[k] is not None:
                raise ConfigError(f"{where}.{k}", cfg[k], "limits go with a user curve (sieves_mm); a named "
                                  "gradation brings its own")
        name = cfg["name"]
        if base_dir is not None and name.lower().endswith(".toml") and not os.path.isabs(name):
            name = os.path.join(base_dir, name)
        g = load_gradation(name, f"{where}.name")
    elif curve:
        if cfg["sieves_mm"] is None:
            raise ConfigError(f"{where}.sieves_mm", None, "a user curve needs the sieve openings (mm) with its "
                              "passing_percent")
        g = Gradation.create("user curve", cfg["sieves_mm"], cfg["passing_percent"], cfg["min_passing_percent"],
                             cfg["max_passing_percent"], "given in the config", where=where)
    else:
        raise ConfigError(f"{where}.name", None, "give a shipped gradation's name (" + ", ".join(shipped_gradations())
                          + ") or a curve (sieves_mm with passing_percent)")
    cfg["cut_size"] = g.check_cut(cfg["cut_size"], f"{where}.cut_size")
    return g, cfg


# ---------------------------------------------------------------------------------------
# Particle volume laws
# ---------------------------------------------------------------------------------------

def sphere_volume(size: np.ndarray) -> np.ndarray:
    """Volume (m³) of spheres of diameter ``size`` (m): π d³ / 6."""
    d = np.asarray(size, dtype=float)
    return (math.pi / 6.0) * d * d * d


def scaled_volume(volume: float, sieve_size: float) -> Callable[[np.ndarray], np.ndarray]:
    """The volume law (m³ from sieve size in m) of one shape scaled to every size: a template
    of ``volume`` m³ whose sieve size (``shapes.sieve_size``) is ``sieve_size`` m gives
    volume · (d / sieve_size)³ at sieve size d."""
    if not (volume > 0.0 and math.isfinite(volume)):
        raise ConfigError("volume", volume, "must be a positive volume (m³)")
    if not (sieve_size > 0.0 and math.isfinite(sieve_size)):
        raise ConfigError("sieve_size", sieve_size, "must be a positive size (m)")
    k = volume / sieve_size ** 3

    def law(size):
        d = np.asarray(size, dtype=float)
        return k * d * d * d
    return law


# ---------------------------------------------------------------------------------------
# Sampling by mass
# ---------------------------------------------------------------------------------------

@dataclass(eq=False)
class Sample:
    """Particles drawn by ``sample_by_mass``, coarsest fraction first.

    sizes: sieve size of each particle (m); volumes (m³); masses (kg); fraction: index of its
    fraction in ``fractions`` (those of ``gradation.fractions(cut_size)``); target_masses: the
    mass (kg) each fraction was to hold; fines_mass: the aggregate mass (kg) below the cut
    that goes into the mastic; density: aggregate density (kg/m³); law: the size law;
    seed: what the generator was seeded with (None when a Generator was passed).
    """
    gradation: Gradation
    cut_size: float
    sizes: np.ndarray
    volumes: np.ndarray
    masses: np.ndarray
    fraction: np.ndarray
    fractions: list[Fraction]
    target_masses: np.ndarray
    fines_mass: float
    density: float
    law: str
    seed: int | None

    def __len__(self) -> int:
        return int(self.sizes.size)

    @property
    def coarse_mass(self) -> float:
        """Mass of the particles (kg)."""
        return float(self.masses.sum())

    def fraction_masses(self) -> np.ndarray:
        """Mass (kg) drawn in each fraction."""
        return np.bincount(self.fraction, weights=self.masses, minlength=len(self.fractions))

    def passing_percent(self) -> np.ndarray:
        """Sieve analysis of the sample at the gradation's sieves (``sieve_analysis``): NaN
        at sieves below the cut, where the fines are mastic and not sieved."""
        return sieve_analysis(self.sizes, self.masses, self.gradation.sieves, self.fines_mass, self.cut_size)


def _draw(rng: np.random.Generator, n: int, lo: float, hi: float, law: str, curve_cdf) -> np.ndarray:
    """``n`` sizes in (lo, hi] (m) from the size law; 1 − u keeps the draw off the lower
    sieve, on which a particle is retained, not passed."""
    u = 1.0 - rng.random(n)              # (0, 1]
    if law == "uniform":
        return lo + u * (hi - lo)
    if law == "log-uniform":
        return lo * np.exp(u * math.log(hi / lo))
    grid, cdf = curve_cdf
    return np.interp(u, cdf, grid)


def _curve_cdf(lo: float, hi: float, volume) -> tuple[np.ndarray, np.ndarray]:
    """Tabulated CDF of the count density 1 / (d v(d)) on (lo, hi]: drawn by count, it puts
    equal mass in equal steps of log size (the "curve" law)."""
    grid = lo * np.exp(np.linspace(0.0, math.log(hi / lo), 513))
    dens = 1.0 / (grid * np.asarray(volume(grid), dtype=float))
    steps = 0.5 * (dens[1:] + dens[:-1]) * np.diff(grid)
    cdf = np.concatenate([[0.0], np.cumsum(steps)])
    return grid, cdf / cdf[-1]


def _size_of_mass(mass, lo: float, hi: float, mass_of) -> np.ndarray:
    """The sizes in [lo, hi] (m) whose particles have ``mass`` kg (an array; bisection, the
    volume law being increasing; 100 halvings take [lo, hi] below round-off)."""
    target = np.atleast_1d(np.asarray(mass, dtype=float))
    a, b = np.full(target.shape, lo), np.full(target.shape, hi)
    for _ in range(100):
        mid = 0.5 * (a + b)
        light = mass_of(mid) < target
        a, b = np.where(light, mid, a), np.where(light, b, mid)
    return 0.5 * (a + b)


def _fill(target: float, lo: float, hi: float, mass_of, rng, law: str, curve_cdf) -> np.ndarray:
    """Sizes (m) drawn in (lo, hi] until the next one would pass ``target`` kg; the last
    particle is then chosen to leave the smallest error (``sample_by_mass``)."""
    lo_in = lo * (1.0 + 4.0 * PASS_RTOL)           # the smallest size retained on the lower sieve
    m_min, m_max = (float(v) for v in mass_of(np.array([lo_in, hi])))
    # one batch of about the expected count (the mean of the extreme masses bounds it from
    # below), so a fraction usually takes one or two batches: the stream of draws, and so
    # the sample, depends on the seed only
    batch = int(min(1e7, max(16.0, 1.2 * target / (0.5 * (m_min + m_max)) + 16.0)))
    parts, total = [], 0.0
    while True:
        d = np.maximum(_draw(rng, batch, lo, hi, law, curve_cdf), lo_in)
        c = total + np.cumsum(mass_of(d))
        k = int(np.searchsorted(c, target, side="right"))    # draws whose running total ≤ target
        parts.append(d[:k])
        if k < batch:
            total = float(c[k - 1]) if k else total
            break
        total = float(c[-1])
    d = np.concatenate(parts)
    rest = target - total                 # < the mass of the draw that would have overshot ≤ m_max
    if rest >= m_min:                     # one particle of exactly the missing mass
        return np.append(d, _size_of_mass(rest, lo_in, hi, mass_of))
    # too little is missing for a particle of this fraction: the last particles drawn take it
    # up, an equal share each, as few as stay within the fraction's sizes
    m = mass_of(d[-64:])
    for k in range(1, m.size + 1):
        if m[-k:].max() + rest / k <= m_max:
            return np.concatenate([d[:-k], _size_of_mass(m[-k:] + rest / k, lo_in, hi, mass_of)])
    if m_min - rest < rest:               # a smallest particle overshoots by less than stopping falls short
        return np.append(d, lo_in)
    return d


def sample_by_mass(gradation: Gradation, cut_size: float, coarse_mass: float, density: float,
                   volume: Callable[[np.ndarray], np.ndarray] = sphere_volume, law: str = "uniform",
                   seed: int | np.random.Generator | None = None) -> Sample:
    """Particles for ``coarse_mass`` kg of aggregate above ``cut_size`` (m) on the design curve.

    Each fraction of ``gradation.fractions(cut_size)`` gets its share of the mass. Sizes are
    drawn in the fraction's (lower, upper] by ``law``: "uniform" (uniform in size: as many
    particles of each size), "log-uniform" (uniform in log size) or "curve" (mass uniform in
    log size: count density ∝ 1/(d v(d)), as the curve is drawn between two sieves), until
    the next draw would exceed the fraction's mass. The last particle is then chosen to leave
    the smallest error: one of exactly the missing mass when that lies within the fraction's
    sizes; when less is missing, the last particles drawn take it up, an equal share of mass
    each, as few as stay within the fraction's sizes (nearly always one). So each fraction's
    mass is met to round-off (failing that, when the last 64 particles drawn are all too near
    the upper size to take a share, one smallest particle is added or none, whichever is
    closer). ``volume`` gives a particle's volume (m³) from its sieve size (m),
    array in, array out (default: spheres of diameter d; ``scaled_volume`` for clumps of one
    shape), increasing with size; ``density`` is the aggregate density (kg/m³). The same
    ``seed`` (an int) gives the same sample, bit for bit; a ``numpy.random.Generator`` is
    used as it stands.
    """
    if law not in SIZE_LAWS:
        raise ConfigError("gradation.size_law", law, "allowed: " + ", ".join(f'"{x}"' for x in SIZE_LAWS))
    if isinstance(density, bool) or not isinstance(density, (int, float)) or not (density > 0 and math.isfinite(density)):
        raise ConfigError("mix.aggregate_density", density, "must be a positive density (kg/m³)")
    fractions = gradation.fractions(cut_size)
    targets = gradation.fraction_masses(coarse_mass, cut_size)
    expected = sum(m / (density * float(volume(np.array([f.upper]))[0])) for f, m in zip(fractions, targets))
    if expected > MAX_PARTICLES:
        raise ConfigError("coarse_mass", coarse_mass, f"would make more than {expected:.3g} particles (kg); the "
                          f"sampler draws at most {MAX_PARTICLES:.0e}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    def mass_of(d):
        return density * np.asarray(volume(d), dtype=float)

    sizes, which = [], []
    for i, (f, target) in enumerate(zip(fractions, targets)):
        v = mass_of(np.array([f.lower, 0.5 * (f.lower + f.upper), f.upper]))
        if v.shape != (3,) or not np.all(np.isfinite(v)) or v[0] <= 0.0 or not (v[0] < v[1] < v[2]):
            raise ConfigError("volume", getattr(volume, "__name__", volume), "must give positive particle volumes "
                              f"(m³) that grow with size; got {v.tolist()} kg at {_mm(f.lower)}…{_mm(f.upper)}")
        cdf = _curve_cdf(f.lower, f.upper, volume) if law == "curve" else None
        d = _fill(float(target), f.lower, f.upper, mass_of, rng, law, cdf)
        sizes.append(d)
        which.append(np.full(d.size, i, dtype=np.int64))
    sizes = np.concatenate(sizes) if sizes else np.zeros(0)
    volumes = np.asarray(volume(sizes), dtype=float)
    p_cut = gradation.passing_at(float(cut_size))
    return Sample(gradation, float(cut_size), sizes, volumes, density * volumes,
                  np.concatenate(which) if which else np.zeros(0, np.int64), fractions, targets,
                  coarse_mass * p_cut / (100.0 - p_cut), float(density), law,
                  None if isinstance(seed, np.random.Generator) else seed)


# ---------------------------------------------------------------------------------------
# Sieve analysis
# ---------------------------------------------------------------------------------------

def sieve_analysis(sizes: np.ndarray, masses: np.ndarray, sieves: Sequence[float], fines_mass: float = 0.0,
                   cut_size: float | None = None) -> np.ndarray:
    """Percent passing by mass at each of ``sieves`` (m) of particles of sieve size ``sizes``
    (m) and mass ``masses`` (kg), with ``fines_mass`` kg of aggregate below the cut.

    A particle passes an opening w when its size ≤ w (relative tolerance 1e-9). The fines
    count as passing every sieve at or above ``cut_size`` (m; None: every sieve); at a sieve
    below the cut the result is NaN, the fines not being sieved. Percentages are of the
    whole mass, particles and fines.
    """
    d = np.asarray(sizes, dtype=float).ravel()
    m = np.asarray(masses, dtype=float).ravel()
    w = np.asarray(sieves, dtype=float).ravel()
    if d.shape != m.shape:
        raise ConfigError("masses", f"{m.size} values", f"need one mass per particle ({d.size} sizes)")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(m)) and np.all(m >= 0.0)):
        raise ConfigError("masses", "…", "sizes and masses must be finite, masses ≥ 0 (kg)")
    if not (fines_mass >= 0.0 and math.isfinite(fines_mass)):
        raise ConfigError("fines_mass", fines_mass, "must be a mass ≥ 0 (kg)")
    total = float(m.sum()) + fines_mass
    if not total > 0.0:
        raise ConfigError("masses", total, "the particles and fines hold no mass; nothing to sieve")
    order = np.argsort(d, kind="stable")
    cum = np.concatenate([[0.0], np.cumsum(m[order])])
    passed = cum[np.searchsorted(d[order], w * (1.0 + PASS_RTOL), side="right")]
    with_fines = np.ones(w.shape, bool) if cut_size is None else w >= cut_size * (1.0 - PASS_RTOL)
    return np.where(with_fines, 100.0 * (passed + fines_mass) / total, np.nan)


# ---------------------------------------------------------------------------------------
# The sieve curve
# ---------------------------------------------------------------------------------------

def gradation_figure(gradation: Gradation, cut_size: float | None = None,
                     measured: np.ndarray | None = None, title: str | None = None):
    """The sieve curve on a log sieve axis (mm): the standard's limits (shaded between), the
    design curve, the cut size, and a ``measured`` curve (percent passing at the same sieves,
    e.g. ``Sample.passing_percent()``) when given. Returns a matplotlib ``Figure`` on the Agg
    canvas (no pyplot, no GUI)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6.4, 4.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = gradation.sieves_mm
    if gradation.has_limits:
        ax.fill_between(x, gradation.min_passing, gradation.max_passing, color="tab:blue", alpha=0.12,
                        label="limits of the standard")
        ax.plot(x, gradation.min_passing, "--", color="tab:blue", lw=1)
        ax.plot(x, gradation.max_passing, "--", color="tab:blue", lw=1)
    ax.plot(x, gradation.passing, "o-", color="tab:blue", lw=1.5, ms=4, label="design curve")
    if measured is not None:
        ok = np.isfinite(np.asarray(measured, float))
        ax.plot(x[ok], np.asarray(measured, float)[ok], "s:", color="tab:red", ms=4, label="sieve analysis")
    if cut_size is not None:
        ax.axvline(cut_size * 1000.0, color="0.4", lw=1, ls="-.", label=f"cut size {cut_size * 1000:g} mm")
    ax.set_xscale("log")
    ax.set_xticks(x)
    ax.set_xticklabels([f"{v:g}" for v in x], rotation=90, fontsize="small")
    ax.minorticks_off()
    ax.set_xlim(x[-1] / 1.2, x[0] * 1.2)
    ax.set_ylim(0.0, 102.0)
    ax.set_xlabel("sieve opening (mm, log scale)")
    ax.set_ylabel("passing (% by mass)")
    # the standard's short name (before its first comma) is enough in a title
    short = gradation.source.split(",")[0]
    ax.set_title(title or gradation.name + (f" ({short})" if short else ""), fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="upper left")
    fig.tight_layout()
    return fig
