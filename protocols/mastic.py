"""Mastic between the stones of a specimen: film thickness, links and their laws (PFC practice).

A DEM specimen cut at d_c models the stones above d_c as particles; the fine aggregate and
the binder are the mastic, V_m = (1 − coarse − VV/100) of the specimen's volume
(volumetrics.md). Here the mastic lives in the contacts ("links") between stones close
enough for their mastic films to meet:

* **film thickness** t = V_m / S, S the stones' total surface area (m), unless given;
* **compaction film** t_c = min(t, the coat at which the coated stones (radius + t_c) fill
  ``coated_fraction`` of the specimen): the film the stones are compacted with, so that
  the skeleton is held apart by mastic (``protocols.specimen``); after compaction the true
  radii are restored;
* **links** between every pair of stones whose surface gap is at most
  ``link_gap_factor`` · t_c (two films meet: 2);
* **link law** per link, a mastic bridge of radius R̄ = λ·min(R1, R2), area A = πR̄² and
  length L = R1 + R2 (PFC's k̄n = Ē/(R1 + R2), Potyondy & Cundall 2004; Liu, Dai & You
  2009 scale each Burgers element by the contact's size in the same way: K = E·A/L):
  ``"burgers"``: Km = Em·A/L, Cm = ηm·A/L, Kk = Ek·A/L, Ck = ηk·A/L in the normal direction
  and the same with G = E/(2(1 + ν)) in shear (Abbas et al. 2007; Collop et al. 2006 used
  Burgers contacts in PFC3D triaxial tests of an idealised mix), breaking at
  σt·A (tension, N) or τ·A (shear, N); ``"parallel"``: PFC linearpbond with k̄n = Em/L,
  k̄s = G/L (Pa/m), σ̄c = σt and τ̄c = τ (Pa).

No Taichi here: the specimen and the tests that load it call these functions.
"""
from __future__ import annotations

import math

import numpy as np

from dem.errors import ConfigError
from dem.scenefile import Key

__all__ = ["MASTIC_KEYS", "MODELS", "film_thickness", "coat_thickness", "link_pairs", "link_rules"]

#: mastic models of a specimen: no mastic, Burgers links, parallel bonds
MODELS = ("none", "burgers", "parallel")

_SOURCES = ("Abbas, Masad, Papagiannakis & Harman 2007, Int. J. Geomech. 7(2); Liu, Dai & You 2009, "
            "J. Eng. Mech. 135(4); Collop, McDowell & Lee 2006, Granular Matter 8")

#: the [mastic] section of a specimen config
MASTIC_KEYS: dict[str, Key] = {
    "model": Key("str", "none", "-", 'mastic between the stones: "burgers" (viscoelastic links), "parallel" '
                 '(PFC parallel bonds) or "none" (a dry skeleton)', MODELS),
    "film_thickness": Key("float", None, "m", "mastic film on each stone (default: the mix's mastic volume "
                          "over the stones' surface area, volumetrics.md)", min=0.0, min_open=True),
    "link_gap_factor": Key("float", 2.0, "-", "links join stones whose surface gap is at most this multiple of "
                           "the compaction film (2: two films meet)", min=0.0, min_open=True),
    "coated_compaction": Key("bool", True, "-", "compact the stones as if coated (radius + compaction film), "
                             "then restore the true radii"),
    "coated_fraction": Key("float", 0.45, "-", "the coated stones fill at most this fraction of the specimen: "
                           "the compaction film is min(film_thickness, the coat that fills it)",
                           min=0.0, max=0.64, min_open=True),
    "radius_multiplier": Key("float", 1.0, "-", "link (mastic bridge) radius λ·min(R1, R2) (PFC: 1)", min=0.0,
                             min_open=True, max=1.0),
    "modulus": Key("float", 1.0e8, "Pa", "mastic's instantaneous (Maxwell) Young's modulus Em; a parallel bond's "
                   "Ē (order of asphalt mastic Burgers fits: " + _SOURCES + ")", min=0.0, min_open=True),
    "maxwell_viscosity": Key("float", 1.0e9, "Pa·s", "Burgers: Maxwell viscosity ηm of the mastic", min=0.0,
                             min_open=True),
    "kelvin_modulus": Key("float", 5.0e7, "Pa", "Burgers: Kelvin modulus Ek of the mastic", min=0.0, min_open=True),
    "kelvin_viscosity": Key("float", 1.0e8, "Pa·s", "Burgers: Kelvin viscosity ηk of the mastic", min=0.0,
                            min_open=True),
    "poisson_ratio": Key("float", 0.35, "-", "mastic's Poisson's ratio: shear moduli G = E/(2(1 + ν))", min=0.0,
                         max=0.5),
    "tensile_strength": Key("float", 5.0e5, "Pa", "link tensile strength σt (asphalt mixes at 40–60 °C: "
                            "indirect tensile strength ≈ 0.2–1 MPa)", min=0.0, min_open=True),
    "shear_strength": Key("float", 5.0e5, "Pa", "link shear strength τ (PFC's cohesion τ̄c)", min=0.0,
                          min_open=True),
}


def film_thickness(mastic_volume: float, radii) -> float:
    """The mastic film (m): ``mastic_volume`` (m³) spread over the surface of spheres of
    ``radii`` (m)."""
    r = np.asarray(radii, float)
    return float(mastic_volume) / float(np.sum(4.0 * math.pi * r * r))


def coat_thickness(radii, volume: float, fraction: float) -> float:
    """The coat t (m) at which spheres of ``radii`` + t fill ``fraction`` of ``volume`` (m³);
    0 when the bare spheres already do."""
    r = np.asarray(radii, float)

    def filled(t):
        return float(np.sum(4.0 / 3.0 * math.pi * (r + t) ** 3)) / volume - fraction

    if filled(0.0) >= 0.0:
        return 0.0
    lo, hi = 0.0, float(r.max())
    while filled(hi) < 0.0:
        hi *= 2.0
    for _ in range(200):            # bisection to round-off: the fill is monotone in t
        mid = 0.5 * (lo + hi)
        if filled(mid) < 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)


def link_pairs(position, radius, max_gap: float) -> np.ndarray:
    """(P, 2) stone index pairs i < j (sorted) whose surface gap |xi − xj| − ri − rj is at
    most ``max_gap`` (m; overlapping pairs included)."""
    from scipy.spatial import cKDTree
    x = np.asarray(position, float).reshape(-1, 3)
    r = np.asarray(radius, float)
    if len(r) < 2:
        return np.zeros((0, 2), np.int64)
    cand = cKDTree(x).query_pairs(2.0 * float(r.max()) + max_gap, output_type="ndarray").reshape(-1, 2)
    cand = np.sort(cand, axis=1)
    gap = np.linalg.norm(x[cand[:, 1]] - x[cand[:, 0]], axis=1) - r[cand[:, 0]] - r[cand[:, 1]]
    out = cand[gap <= max_gap].astype(np.int64)
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def link_rules(model: str, params: dict, pairs, radius, where: str = "specimen.mastic") -> list[dict]:
    """``SceneBuilder.add_bonds`` keywords, one rule per link (each link's stiffness and
    strength scale with its size, see the module doc), for ``model`` with the ``[mastic]``
    ``params`` over ``pairs`` (P, 2) of stones of ``radius`` (m); [] for no links."""
    if model not in MODELS:
        raise ConfigError(f"{where}.model", model, "allowed: " + ", ".join(f'"{m}"' for m in MODELS))
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    if model == "none" or not len(pairs):
        return []
    r = np.asarray(radius, float)
    ra, rb = r[pairs[:, 0]], r[pairs[:, 1]]
    lam = params["radius_multiplier"]
    area = math.pi * (lam * np.minimum(ra, rb)) ** 2
    length = ra + rb
    shear = 1.0 / (2.0 * (1.0 + params["poisson_ratio"]))        # G/E
    rules = []
    for k, (p, a, ln) in enumerate(zip(pairs, area, length)):
        w = f"{where}.links[{k}]"
        if model == "parallel":
            kn = params["modulus"] / ln
            rules.append({"kind": "parallel", "pairs": [p.tolist()], "where": w, "radius_multiplier": lam,
                          "bond_normal_stiffness": kn, "bond_shear_stiffness": kn * shear,
                          "tensile_strength": params["tensile_strength"], "cohesion": params["shear_strength"]})
        else:
            f = a / ln                                            # m: K = E·A/L, C = η·A/L
            rule = {"kind": "burgers", "pairs": [p.tolist()], "where": w,
                    "normal_strength": params["tensile_strength"] * a, "shear_strength": params["shear_strength"] * a}
            for d, s in (("normal", 1.0), ("shear", shear)):
                rule.update({f"{d}_maxwell_stiffness": params["modulus"] * s * f,
                             f"{d}_maxwell_viscosity": params["maxwell_viscosity"] * s * f,
                             f"{d}_kelvin_stiffness": params["kelvin_modulus"] * s * f,
                             f"{d}_kelvin_viscosity": params["kelvin_viscosity"] * s * f})
            rules.append(rule)
    return rules
