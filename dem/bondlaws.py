"""Bonds between balls (numpy side): law parameters, validation and installation rules.

Three kinds of bond, each a row of the bond table the engine advances (``dem.bonds``):

* ``contact`` — PFC linearcbond. While intact it replaces the ordinary contact of its
  pair with the pair's linear springs extended into tension: normal force kn·δ (δ the
  overlap, negative in tension) and a shear spring ks·ξ without slip. It breaks when the
  tensile force reaches ``normal_strength`` (N) or the shear force ``shear_strength`` (N);
  the ordinary (frictional, slip) contact then takes over, with the bond's shear spring
  handed to it (Coulomb-limited by the contact on its next step).
* ``parallel`` — PFC linearpbond, in parallel with the ordinary contact. A cemented disc
  of radius R̄ = λ·min(R₁, R₂), area A = πR̄², I = πR̄⁴/4, J = πR̄⁴/2 carries a normal force
  F̄n (tension positive here; PFC takes tension negative), a shear force F̄s, a twisting
  moment M̄n and a bending moment M̄s, built incrementally from zero at installation:
  ΔF̄n = k̄n A Δ(opening), ΔF̄s = −k̄s A Δus, ΔM̄n = −k̄s J Δθn, ΔM̄s = −k̄n I Δθs. It breaks
  when σmax = F̄n/A + |M̄s| R̄/I ≥ σ̄c (tension) or τmax = |F̄s|/A + |M̄n| R̄/J ≥ τ̄c (shear).
* ``burgers`` — a viscoelastic (mastic) link that replaces the ordinary contact: a Kelvin
  element (Kk ∥ Ck) in series with a Maxwell element (Km, Cm), separately in the normal
  and the shear direction, with an optional friction slider (|Fs| ≤ μ·Fn), an optional
  tension cut-off and optional strengths (N) at which it breaks.

Bonds are installed by rules (``SceneBuilder.add_bonds``): between balls whose surface gap
is at most ``gap`` (m), optionally only for a material pair and inside a region (the bond
centre), or between explicit pairs of ball indices. A pair gets at most one bond: the
first rule that reaches it wins.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .contact import burgers, contact_bond, parallel_bond
from .errors import ConfigError

# the bond laws, each declared in its module in dem/contact/ (keys, units, defaults, ranges)
BOND_KINDS = {law.name: law for law in (contact_bond.LAW, parallel_bond.LAW, burgers.LAW)}
KINDS = {name: law.code for name, law in BOND_KINDS.items()}
KIND_CONTACT, KIND_PARALLEL, KIND_BURGERS = KINDS["contact"], KINDS["parallel"], KINDS["burgers"]
# every bond key, the first declaration of a name shared by two kinds (the strengths) kept
BOND_PARAMS = {}
for _law in BOND_KINDS.values():
    for _p in _law.params:
        BOND_PARAMS.setdefault(_p.name, _p)
INTACT, BROKEN_TENSION, BROKEN_SHEAR = 0, 1, 2

# stand-in for "never" in the engine's tables (fits f32; fast-math kernels avoid inf)
BIG = 1e30

# columns of a bond-group row (engine field ``bond_par``)
P_KIND = 0
P_NSTR, P_SSTR = 1, 2                      # contact, burgers: strengths (N)
P_PKN, P_PKS, P_PTEN, P_PCOH = 3, 4, 5, 6  # parallel: k̄n, k̄s (Pa/m), σ̄c, τ̄c (Pa)
# burgers, normal then shear: 1/Km (m/N), 1/Kk (m/N), Kk (N/m), Kk/Ck (1/s), 1/Cm (m/(N·s))
P_BN = 7
P_BS = 12
P_MU = 17                                   # slider friction coefficient (BIG: none)
P_TENSION = 18                              # 1: tension allowed, 0: cut-off
N_PAR = 19


def _validate(self, where: str) -> None:
    """Raise ConfigError naming ``where.key`` for a bad or missing value."""
    if self.kind not in KINDS:
        raise ConfigError(f"{where}.kind", self.kind, "allowed: " + ", ".join(f'"{k}"' for k in KINDS))
    for p in BOND_KINDS[self.kind].params:
        p.check(getattr(self, p.name), f"{where}.{p.name}", f" for {self.kind} bonds")


def _code(self) -> int:
    return KINDS[self.kind]


def _row(self) -> list[float]:
    """The group row uploaded to the engine (``N_PAR`` columns)."""
    r = [0.0] * N_PAR
    r[P_KIND] = float(self.code)
    big = lambda v: BIG if (v is None or not math.isfinite(v)) else float(v)   # noqa: E731
    r[P_NSTR], r[P_SSTR] = big(self.normal_strength), big(self.shear_strength)
    if self.code == KIND_PARALLEL:
        r[P_PKN], r[P_PKS] = float(self.bond_normal_stiffness), float(self.bond_shear_stiffness)
        r[P_PTEN], r[P_PCOH] = big(self.tensile_strength), big(self.cohesion)
    if self.code == KIND_BURGERS:
        for base, d in ((P_BN, "normal"), (P_BS, "shear")):
            kk, ck = getattr(self, f"{d}_kelvin_stiffness"), getattr(self, f"{d}_kelvin_viscosity")
            km, cm = getattr(self, f"{d}_maxwell_stiffness"), getattr(self, f"{d}_maxwell_viscosity")
            r[base + 0] = 1.0 / km
            r[base + 1] = 0.0 if math.isinf(kk) else 1.0 / kk
            r[base + 2] = 0.0 if math.isinf(kk) else kk
            r[base + 3] = BIG if math.isinf(kk) else (0.0 if math.isinf(ck) else kk / ck)
            r[base + 4] = 0.0 if math.isinf(cm) else 1.0 / cm
        r[P_MU] = big(self.friction)
        r[P_TENSION] = 1.0 if self.tension else 0.0
    return r


BondLaw = dataclasses.make_dataclass(
    "BondLaw", [("kind", str)] + [(p.name, object, field(default=p.default)) for p in BOND_PARAMS.values()],
    namespace={"validate": _validate, "code": property(_code), "row": _row, "__module__": __name__,
               "KEYS": {law.code: tuple(p.name for p in law.params) for law in BOND_KINDS.values()},
               "__doc__": "Parameters of one bond rule (SI); which keys apply depends on ``kind``: those its "
                          "law declares (dem/contact/contact_bond.py, parallel_bond.py, burgers.py)."})


@dataclass
class BondRule:
    """Where a law is installed: gap (m) and optional material pair, region, explicit pairs."""
    law: BondLaw
    where: str
    gap: float | None = None
    materials: tuple[str, str] | None = None
    region: object | None = None          # a dem.measure.Region (bond centre inside)
    pairs: np.ndarray | None = None       # (P,2) scene ball indices


@dataclass
class Bonds:
    """The installed bonds of a model (scene ball indices, one group per rule)."""
    a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    group: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    rbar: np.ndarray = field(default_factory=lambda: np.zeros(0))       # parallel-bond radius (m)
    params: np.ndarray = field(default_factory=lambda: np.zeros((0, N_PAR)))
    laws: list = field(default_factory=list)

    @property
    def count(self) -> int:
        return int(len(self.a))


def make_law(kind: str, where: str, **params) -> BondLaw:
    """A validated ``BondLaw``; unknown keys, or keys of another kind, name the key."""
    if kind not in KINDS:
        raise ConfigError(f"{where}.kind", kind, 'allowed: "contact", "parallel" or "burgers"')
    allowed = BondLaw.KEYS[KINDS[kind]]
    for k, v in params.items():
        if k not in allowed:
            raise ConfigError(f"{where}.{k}", v, f"not a {kind}-bond key; allowed: " + ", ".join(allowed))
    law = BondLaw(kind=kind, **params)
    law.validate(where)
    return law


def install(rules: list[BondRule], position: np.ndarray, radius: np.ndarray, material: np.ndarray,
            material_index, pair_law, body: np.ndarray | None = None) -> Bonds:
    """Resolve the rules into a bond table.

    material_index(name, key) → material index; pair_law(ma, mb) → the PairLaw of two
    material indices (contact bonds need a linear one); body: the clump of each ball (−1
    for a free ball) — members of one clump are rigidly joined and never bonded.
    """
    from scipy.spatial import cKDTree

    from .materials import MODEL_LINEAR

    n = len(radius)
    out = {"a": [], "b": [], "group": []}
    taken: set[tuple[int, int]] = set()
    tree = cKDTree(position) if n > 1 else None
    rmax = float(radius.max()) if n else 0.0
    for g, rule in enumerate(rules):
        if rule.pairs is not None:
            cand = np.asarray(rule.pairs, np.int64).reshape(-1, 2)
            if cand.size and (cand.min() < 0 or cand.max() >= n):
                bad = cand[(cand < 0) | (cand >= n)][0]
                raise ConfigError(f"{rule.where}.pairs", int(bad), f"ball index must be 0 … {n - 1}")
            if np.any(cand[:, 0] == cand[:, 1]):
                raise ConfigError(f"{rule.where}.pairs", cand[cand[:, 0] == cand[:, 1]][0].tolist(),
                                  "a bond joins two different balls")
        else:
            if rule.gap is None:
                raise ConfigError(f"{rule.where}.gap", None, "give gap (m) or explicit pairs")
            if tree is None:
                cand = np.zeros((0, 2), np.int64)
            else:
                cand = tree.query_pairs(2.0 * rmax + rule.gap, output_type="ndarray").reshape(-1, 2)
        if len(cand):
            cand = np.sort(cand, axis=1)
            d = np.linalg.norm(position[cand[:, 1]] - position[cand[:, 0]], axis=1)
            gap = d - radius[cand[:, 0]] - radius[cand[:, 1]]
            if rule.pairs is None:
                tol = 1e-9 * float(np.min(radius))
                cand = cand[gap <= rule.gap + tol]
        if body is not None and len(cand):
            same = (body[cand[:, 0]] >= 0) & (body[cand[:, 0]] == body[cand[:, 1]])
            if rule.pairs is not None and same.any():
                raise ConfigError(f"{rule.where}.pairs", cand[same][0].tolist(),
                                  "both balls belong to one clump (rigid: it needs no bond)")
            cand = cand[~same]
        if rule.materials is not None and len(cand):
            ma = material_index(rule.materials[0], f"{rule.where}.materials")
            mb = material_index(rule.materials[1], f"{rule.where}.materials")
            m0, m1 = material[cand[:, 0]], material[cand[:, 1]]
            cand = cand[((m0 == ma) & (m1 == mb)) | ((m0 == mb) & (m1 == ma))]
        if rule.region is not None and len(cand):
            ra, rb = radius[cand[:, 0]], radius[cand[:, 1]]
            xa, xb = position[cand[:, 0]], position[cand[:, 1]]
            dist = np.linalg.norm(xb - xa, axis=1)
            u = (xb - xa) / np.maximum(dist, 1e-300)[:, None]
            centre = xa + (ra + 0.5 * (dist - ra - rb))[:, None] * u
            cand = cand[rule.region.contains(centre)]
        if rule.law.code == KIND_CONTACT:
            for ma, mb in {(int(material[p]), int(material[q])) for p, q in cand}:
                if pair_law(ma, mb).model != MODEL_LINEAR:
                    raise ConfigError(f"{rule.where}.kind", "contact",
                                      "contact bonds use the pair's linear springs; the pair law of materials "
                                      f"{ma} and {mb} is not linear")
        for p, q in cand:
            key = (int(p), int(q))
            if key in taken:
                continue
            taken.add(key)
            out["a"].append(key[0])
            out["b"].append(key[1])
            out["group"].append(g)
    a = np.array(out["a"], np.int32)
    b = np.array(out["b"], np.int32)
    group = np.array(out["group"], np.int32)
    laws = [r.law for r in rules]
    kind = np.array([laws[k].code for k in group], np.int32)
    lam = np.array([laws[k].radius_multiplier for k in group], float)
    rbar = lam * np.minimum(radius[a], radius[b]) if len(a) else np.zeros(0)
    params = np.array([law.row() for law in laws], float).reshape(-1, N_PAR)
    return Bonds(a=a, b=b, group=group, kind=kind, rbar=np.where(kind == KIND_PARALLEL, rbar, 0.0),
                 params=params, laws=laws)
