"""Materials and the material-pair contact table.

A material carries the parameters of one contact model; a pair of materials gets a
contact law by mixing rules (or an explicit ``[[pairs]]`` override):

* linear: normal and shear stiffness in series, ``k = k1 k2 / (k1 + k2)`` (N/m);
* hertz (Hertz–Mindlin, no-slip): ``1/E* = (1-ν1²)/E1 + (1-ν2²)/E2`` and
  ``1/G* = 2(2-ν1)(1+ν1)/E1 + 2(2-ν2)(1+ν2)/E2`` (Pa); an infinite modulus is rigid;
* friction, restitution and rolling friction: the smaller of the two.

Viscous damping is set from the coefficient of restitution ``e``: the dashpot force is
``η √(m* S)`` times the relative velocity, with ``S`` the tangent stiffness of the
spring (``kn`` or ``2E*√(R*δ)``; ``ks`` or ``8G*√(R*δ)`` in shear). ``η(e)`` is found by
integrating the dimensionless impact equation with the same tension cut-off the engine
uses, so the simulated restitution equals the input for both laws.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .errors import ConfigError

MODEL_LINEAR = 0
MODEL_HERTZ = 1
MODELS = {"linear": MODEL_LINEAR, "hertz": MODEL_HERTZ}
# the material keys that only one contact model reads
MODEL_KEYS = {"linear": ("normal_stiffness", "shear_stiffness"), "hertz": ("youngs_modulus", "poisson_ratio")}


def foreign_keys(model: str) -> tuple[str, ...]:
    """Material keys of the other contact models, which ``model`` does not read."""
    return tuple(k for m, keys in MODEL_KEYS.items() if m != model for k in keys)


@dataclass
class Material:
    """Parameters of one material (all SI).

    name: identifier used by balls, walls and pairs.
    model: "linear" or "hertz".
    density: kg/m³ (balls only).
    youngs_modulus: Pa (hertz); ``inf`` for a rigid body.
    poisson_ratio: - (hertz), -1 < ν < 0.5.
    normal_stiffness, shear_stiffness: N/m (linear); ``inf`` for a rigid body.
    friction: Coulomb sliding friction coefficient μ (-), ≥ 0.
    restitution: normal coefficient of restitution e (-), 0 < e ≤ 1 (sets viscous damping).
    rolling_friction: rolling resistance coefficient μr (-), ≥ 0 (PFC rrlinear).
    shear_damping_ratio: critical damping ratio ζt (-) of the shear dashpot, ηt = 2 ζt;
        None (default) uses the normal dashpot's coefficient, set from the restitution.
    """
    name: str
    model: str = "hertz"
    density: float = 2650.0
    youngs_modulus: float = 7.0e10
    poisson_ratio: float = 0.25
    normal_stiffness: float = 1.0e6
    shear_stiffness: float = 1.0e6
    friction: float = 0.5
    restitution: float = 1.0
    rolling_friction: float = 0.0
    shear_damping_ratio: float | None = None

    def validate(self, where: str | None = None) -> None:
        """Raise ConfigError naming ``where.key`` (default ``materials[<name>]``)."""
        k = where or f"materials[{self.name}]"
        if self.model not in MODELS:
            raise ConfigError(f"{k}.model", self.model, 'allowed: "linear" or "hertz"')
        if not self.density > 0 or not math.isfinite(self.density):
            raise ConfigError(f"{k}.density", self.density, "must be a finite number > 0 (kg/m³)")
        if self.model == "hertz":
            if not self.youngs_modulus > 0:
                raise ConfigError(f"{k}.youngs_modulus", self.youngs_modulus, "must be > 0 (Pa), inf for rigid")
            if not (-1.0 < self.poisson_ratio < 0.5):
                raise ConfigError(f"{k}.poisson_ratio", self.poisson_ratio, "must satisfy -1 < ν < 0.5")
        else:
            for name in ("normal_stiffness", "shear_stiffness"):
                if not getattr(self, name) > 0:
                    raise ConfigError(f"{k}.{name}", getattr(self, name), "must be > 0 (N/m), inf for rigid")
        if not (self.friction >= 0 and math.isfinite(self.friction)):
            raise ConfigError(f"{k}.friction", self.friction, "must be a finite number ≥ 0")
        if not (0.0 < self.restitution <= 1.0):
            raise ConfigError(f"{k}.restitution", self.restitution, "must satisfy 0 < e ≤ 1")
        if not (self.rolling_friction >= 0 and math.isfinite(self.rolling_friction)):
            raise ConfigError(f"{k}.rolling_friction", self.rolling_friction, "must be a finite number ≥ 0")
        if self.shear_damping_ratio is not None and not (0 <= self.shear_damping_ratio < math.inf):
            raise ConfigError(f"{k}.shear_damping_ratio", self.shear_damping_ratio, "must be a finite number ≥ 0")


@dataclass
class PairLaw:
    """Resolved contact law of one material pair (SI)."""
    model: int
    kn: float = 0.0          # N/m (linear)
    ks: float = 0.0          # N/m (linear)
    e_star: float = 0.0      # Pa (hertz)
    g_star: float = 0.0      # Pa (hertz)
    friction: float = 0.0
    restitution: float = 1.0
    rolling_friction: float = 0.0
    eta: float = 0.0         # dimensionless dashpot coefficient from restitution
    eta_t: float = 0.0       # dimensionless shear dashpot coefficient

    # column order of the table uploaded to the engine
    COLUMNS = ("model", "kn", "ks", "e_star", "g_star", "friction", "eta", "rolling_friction", "eta_t",
               "eta_t_normal")

    @property
    def eta_t_normal(self) -> float:
        """ηt √(kt/kn): the shear dashpot coefficient referred to √(m* kn), since the ratio
        of shear to normal stiffness is fixed by the law (Hertz–Mindlin 4G*/E*, linear
        ks/kn); the force pass then takes one square root for both dashpots."""
        if self.model == MODEL_HERTZ:
            num, den = 4.0 * self.g_star, self.e_star
        else:
            num, den = self.ks, self.kn
        if not (den > 0.0 and num >= 0.0):
            return 0.0
        return self.eta_t * math.sqrt(num / den)

    def row(self) -> list[float]:
        return [float(getattr(self, c)) for c in self.COLUMNS]


def _series(a: float, b: float) -> float:
    if math.isinf(a):
        return b
    if math.isinf(b):
        return a
    return a * b / (a + b)


def _inv(x: float) -> float:
    return 0.0 if math.isinf(x) else 1.0 / x


def mix(a: Material, b: Material, override: dict | None = None) -> PairLaw:
    """Contact law between materials ``a`` and ``b`` (mixing rules, then ``override`` keys)."""
    o = dict(override or {})
    model = o.get("model")
    if model is None:
        if a.model != b.model:
            raise ConfigError(f"pairs[{a.name},{b.name}].model", None,
                              f"materials use different models ({a.model}, {b.model}); "
                              "add a [[pairs]] entry with model and its parameters")
        model = a.model
    if model not in MODELS:
        raise ConfigError(f"pairs[{a.name},{b.name}].model", model, 'allowed: "linear" or "hertz"')
    law = PairLaw(model=MODELS[model])
    if model == "linear":
        law.kn = o.get("normal_stiffness", _series(a.normal_stiffness, b.normal_stiffness))
        law.ks = o.get("shear_stiffness", _series(a.shear_stiffness, b.shear_stiffness))
        for key in ("normal_stiffness", "shear_stiffness"):
            val = law.kn if key == "normal_stiffness" else law.ks
            if not (val > 0 and math.isfinite(val)):
                raise ConfigError(f"pairs[{a.name},{b.name}].{key}", val,
                                  "must be finite and > 0 (N/m): two rigid linear materials cannot touch")
    else:
        def e_term(m):
            return (1 - m.poisson_ratio ** 2) * _inv(m.youngs_modulus)

        def g_term(m):
            return 2 * (2 - m.poisson_ratio) * (1 + m.poisson_ratio) * _inv(m.youngs_modulus)
        se, sg = e_term(a) + e_term(b), g_term(a) + g_term(b)
        if se <= 0:
            raise ConfigError(f"pairs[{a.name},{b.name}].youngs_modulus", "inf",
                              "two rigid hertz materials cannot touch; give one a finite modulus")
        law.e_star = o.get("effective_modulus", 1.0 / se)
        law.g_star = o.get("effective_shear_modulus", 1.0 / sg)
    law.friction = o.get("friction", min(a.friction, b.friction))
    law.restitution = o.get("restitution", min(a.restitution, b.restitution))
    law.rolling_friction = o.get("rolling_friction", min(a.rolling_friction, b.rolling_friction))
    if not (0.0 < law.restitution <= 1.0):
        raise ConfigError(f"pairs[{a.name},{b.name}].restitution", law.restitution, "must satisfy 0 < e ≤ 1")
    law.eta = dashpot_coefficient(law.restitution, 1.0 if model == "linear" else 1.5)
    ratios = [m.shear_damping_ratio for m in (a, b) if m.shear_damping_ratio is not None]
    zt = o.get("shear_damping_ratio", min(ratios) if ratios else None)
    law.eta_t = law.eta if zt is None else 2.0 * float(zt)
    return law


def _restitution_of(eta: float, p: float) -> float:
    """Restitution of X'' = -max(0, X^p + η√p X^((p-1)/2) X'), X(0)=0, X'(0)=1."""
    from scipy.integrate import solve_ivp

    if eta == 0.0:
        return 1.0
    sp = math.sqrt(p)

    def rhs(_t, y):
        x = max(y[0], 0.0)
        f = x ** p + eta * sp * x ** ((p - 1) / 2) * y[1]
        return [y[1], -max(f, 0.0)]

    def back(_t, y):
        return y[0]
    back.terminal, back.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 200.0), [0.0, 1.0], events=back, rtol=1e-11, atol=1e-13,
                    max_step=0.02, first_step=1e-6)
    if sol.t_events[0].size == 0:
        return 0.0
    # the first sample leaves X = 0 going up; the event is the return
    return float(-sol.y_events[0][0][1])


@lru_cache(maxsize=256)
def dashpot_coefficient(restitution: float, exponent: float) -> float:
    """Dimensionless dashpot coefficient η giving restitution ``e`` for a spring F = Kδ^p.

    ``exponent`` p is 1 for the linear law and 1.5 for Hertz. The dashpot force is
    η √(m* S(δ)) δ̇ with S = dF/dδ, and the total normal force is never tensile.
    """
    from scipy.optimize import brentq

    e = float(restitution)
    if e >= 1.0:
        return 0.0
    hi = 1.0
    while _restitution_of(hi, exponent) > e:
        hi *= 2.0
        if hi > 1e6:
            raise ConfigError("restitution", e, "too small to reach with a viscous dashpot")
    return brentq(lambda h: _restitution_of(h, exponent) - e, 0.0, hi, xtol=1e-12, rtol=1e-12)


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
        """(M, M, ncol) float64 table in ``PairLaw.COLUMNS`` order."""
        m = len(self.materials)
        out = np.zeros((m, m, len(PairLaw.COLUMNS)))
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
                    law = PairLaw(model=MODELS[a.model], kn=1.0, ks=1.0, e_star=1.0, g_star=1.0)
                else:
                    raise
            t.laws[i][j] = t.laws[j][i] = law
    return t
