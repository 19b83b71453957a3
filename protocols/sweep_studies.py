"""The built-in factor studies of `mastic sweep --study NAME` (the book's chapter 5).

Each study is a sweep config (``[sweep]`` and ``[[factors]]``) and its base config, in two
sizes: ``full`` (the chapter's study: AC-13 triaxial specimens of the embedded default's
size, several levels, mostly two replicate seeds) and ``small`` (the same factors at two levels on a
cheap specimen: a Ø40 × 40 mm AC-13 specimen of about 60 soft stones above 4.75 mm, tested
at two confining pressures to 2 % axial strain; what CI runs end to end).
"""
from __future__ import annotations

import copy
import tomllib

from dem.errors import ConfigError

__all__ = ["STUDIES", "study"]

#: a cheap triaxial: ~60 stones (E = 0.5 GPa: a larger time step), σ3 = 50 and 200 kPa
SMALL_TRIAXIAL = """
[specimen]
seed = 1
[specimen.mould]
diameter = 0.040
height = 0.040
[specimen.gradation]
name = "AC-13"
cut_size = 0.00475
[specimen.particles]
youngs_modulus = 5.0e8
[triaxial]
confining_pressures = [5.0e4, 2.0e5]
max_axial_strain = 0.02
inertial_number = 2.0e-3
"""

#: the chapter's triaxial: the embedded default of `mastic run triaxial` (Ø60 × 60 mm AC-13,
#: σ3 = 0, 0.1, 0.2, 0.4 MPa, to 4 % axial strain)
FULL_TRIAXIAL = """
[specimen]
seed = 1
[specimen.mould]
diameter = 0.060
height = 0.060
[specimen.gradation]
name = "AC-13"
cut_size = 0.00475
[triaxial]
confining_pressures = [0.0, 1.0e5, 2.0e5, 4.0e5]
max_axial_strain = 0.04
inertial_number = 8.0e-4
"""

BURGERS = {"model": "burgers"}

SHAPES = [{"shape": "sphere"}, {"shape": "ellipsoid", "elongation": 0.7, "flatness": 0.7},
          {"shape": "polyhedron", "n_vertices": 20}, {"shape": "polyhedron", "n_vertices": 8}]
SHAPE_LABELS = ["sphere", "ellipsoid", "polyhedron-20", "polyhedron-8"]


def _indenters(mm: list[int]) -> list[dict]:
    """[penetration] tables of one indenter each, of diameters ``mm`` (mm)."""
    return [{"indenter_diameter": d / 1000.0, "indenter_diameters": [d / 1000.0]} for d in mm]


def _factor(path: str, name: str, small: list, full: list, labels: tuple[list, list] | None = None) -> dict:
    return {"path": path, "name": name, "values": {"small": small, "full": full},
            **({"labels": {"small": labels[0], "full": labels[1]}} if labels else {})}


#: study name → protocol, base config texts (small, full), factors, [sweep] keys (small, full), what it asks
STUDIES = {
    "mastic-parameters": {
        "protocol": "triaxial", "base": (SMALL_TRIAXIAL, FULL_TRIAXIAL), "mastic": True,
        "factors": [_factor("specimen.mastic.modulus", "maxwell_modulus", [5.0e7, 2.0e8], [2.5e7, 5.0e7, 1.0e8, 2.0e8]),
                    _factor("specimen.mastic.maxwell_viscosity", "maxwell_viscosity", [1.0e8, 1.0e9],
                            [1.0e8, 1.0e9, 1.0e10])],
        "sweep": ({}, {"replicates": 2}),
        "doc": "Burgers mastic: Maxwell stiffness Em and viscosity ηm against c and φ",
    },
    "friction": {
        "protocol": "triaxial", "base": (SMALL_TRIAXIAL, FULL_TRIAXIAL),
        # full: one seed (five series of four tests, about an hour on two shared cores); add
        # replicates in a config of your own for the scatter between specimens
        # small: 0.1 and 0.5, the levels between which φ of the small specimen rises well
        # beyond its scatter between seeds (above 0.5 the scatter is as large as the rise)
        "factors": [_factor("materials.aggregate.friction", "friction", [0.1, 0.5], [0.1, 0.3, 0.5, 0.7, 0.9])],
        "sweep": ({}, {}),
        "doc": "stone–stone friction coefficient μ against c and φ",
    },
    "confinement": {
        "protocol": "triaxial", "base": (SMALL_TRIAXIAL, FULL_TRIAXIAL),
        "factors": [_factor("triaxial.confining_pressures", "confining_pressure_MPa",
                            [[0.0, 5.0e4], [0.0, 2.0e5]], [[0.0, 1.0e5], [0.0, 2.0e5], [0.0, 4.0e5], [0.0, 8.0e5]],
                            (["0.05", "0.2"], ["0.1", "0.2", "0.4", "0.8"]))],
        "sweep": ({"responses": ["tests.1.peak_deviator_stress", "tests.1.axial_strain_at_peak"]},
                  {"replicates": 2, "responses": ["tests.1.peak_deviator_stress", "tests.1.axial_strain_at_peak"]}),
        "doc": "confining pressure σ3 against the peak deviator stress (each run: σ3 = 0 and the level)",
    },
    "shape": {
        # the triaxial test takes a clump specimen's stones as spheres of their sieve size at
        # the clumps' centres, which overlap: its non-sphere runs fail ("overlap ... before the
        # first step") until the triaxial protocol tests clump specimens
        "protocol": "triaxial", "base": (SMALL_TRIAXIAL, FULL_TRIAXIAL),
        "factors": [_factor("specimen.particles", "shape", SHAPES[::3], SHAPES, (SHAPE_LABELS[::3], SHAPE_LABELS))],
        "sweep": ({}, {"replicates": 2}),
        "doc": "stone shape (sphere, ellipsoid, polyhedra of 20 and 8 vertices: rounder to more angular) against c and φ",
    },
    "gradation": {
        "protocol": "triaxial", "base": (SMALL_TRIAXIAL, FULL_TRIAXIAL),
        # small: not SMA-13, whose gap-graded skeleton did not compact in the Ø40 × 40 mm mould
        # within 2 million steps (16 min); on the full Ø60 × 60 mm specimen it is not run yet
        "factors": [_factor("specimen.gradation.name", "gradation", ["AC-13", "AC-16"], ["AC-13", "AC-16", "SMA-13"])],
        "sweep": ({}, {"replicates": 2}),
        "doc": "skeleton gradation (AC-13, AC-16, SMA-13) against c and φ",
    },
    "indenter": {
        "protocol": "penetration", "base": (None, None),
        # the embedded default tests three indenters: each run tests the one of its level
        "factors": [_factor("penetration", "indenter_diameter_mm", _indenters([15, 25]),
                            _indenters([10, 15, 20, 25, 30]), (["15", "25"], ["10", "15", "20", "25", "30"]))],
        "sweep": ({}, {"replicates": 2}),
        "doc": "indenter diameter D of the penetration test against Rτ and the peak load",
    },
    "binder-segregation": {
        "protocol": "pile", "base": (None, None),
        # the pile's embedded default (1 kg of SMA-13, rate feed); 5 % binder lowered the
        # segregation index of a bimodal mix from 0.41 to −0.01 (tests/test_pile.py)
        "factors": [_factor("binder.binder_content_percent", "binder_content_percent", [0.0, 5.0],
                            [0.0, 2.0, 4.0, 6.0])],
        "sweep": ({"seed_key": "seed", "responses": ["segregation_index", "angle_of_repose_deg"]},
                  {"seed_key": "seed", "replicates": 2, "responses": ["segregation_index", "angle_of_repose_deg"]}),
        "doc": "binder content of the segregation pile test against its segregation index",
    },
}

SIZES = ("small", "full")


def study(name: str, size: str, available) -> tuple[dict, dict | None]:
    """The sweep config (a dict) of study ``name`` at ``size`` and its base config (a dict;
    None: the protocol's embedded default). ``available``: the protocols a sweep can run."""
    if name not in STUDIES:
        raise ConfigError("--study", name, "allowed: " + ", ".join(STUDIES))
    if size not in SIZES:
        raise ConfigError("--size", size, "allowed: " + ", ".join(SIZES))
    s = STUDIES[name]
    if s["protocol"] not in available:
        raise ConfigError("--study", name, f"not available: it needs the {s['protocol']} protocol, which this "
                          "version of Mastic does not have")
    k = SIZES.index(size)
    text = s["base"][k]
    base = None if text is None else tomllib.loads(text)
    if base is not None and s.get("mastic"):
        base["specimen"]["mastic"] = copy.deepcopy(BURGERS)
    factors = []
    for f in s["factors"]:
        out = {"path": f["path"], "name": f["name"], "values": copy.deepcopy(f["values"][size])}
        if "labels" in f:
            out["labels"] = list(f["labels"][size])
        factors.append(out)
    return {"sweep": {"protocol": s["protocol"], "design": "grid", **copy.deepcopy(s["sweep"][k])},
            "factors": factors}, base
