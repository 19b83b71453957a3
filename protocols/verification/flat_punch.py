"""The flat-punch check of the penetration test: an elastic bonded packing's initial
penetration stiffness against the rigid flat punch solution on its own measured E and ν.

``punch_check(count)`` makes a packing of ``count`` spheres (radii uniform in [r0, 1.5 r0],
r0 = 2 mm (500/count)^⅓, so that every count fills the same Ø≈32 × 74 mm specimen), compacted
frictionless to 0.1 MPa (``Packing.compacted``); bonds every pair within a gap of 0.1 r0 by
unbreakable parallel bonds (k̄n A = 2 kn, in parallel with the linear contacts), removes the
particles held by fewer than three bonds (rattlers, which a punch would only push about);
measures E and ν in a small-strain unconfined compression (``elastic_constants``), and
presses a Ø12 mm punch into it at an inertial number below 1e-3. The continuum answer is
K = 2aE/(1 − ν²) (Boussinesq; Sneddon 1965) times the leading-order stiffening of the rigid
base at depth h (``layer_factor``: 1.07 here, a/h ≈ 0.08); the free side (a/R ≈ 0.38)
softens it by an amount not corrected for. The DEM adds an interface the continuum lacks:
the punch touches n particles through n contact springs kn in series with the packing, so
``stiffness_with_contact_springs`` = 1/(1/K + 1/(n kn)) is given beside K.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from dem.materials import Material

STONE = Material(name="stone", model="linear", density=2700.0, normal_stiffness=1e6, shear_stiffness=5e5,
                 friction=0.5, restitution=0.5)
MOULD_RADIUS, MOULD_HEIGHT = 0.025, 0.08       # m: the loose cloud's mould
PUNCH_DIAMETER = 0.012                          # m


def _bond_counts(pk, gap: float) -> np.ndarray:
    from scipy.spatial import cKDTree
    tree = cKDTree(pk.position)
    pairs = tree.query_pairs(2.0 * pk.radius.max() + gap, output_type="ndarray")
    d = np.linalg.norm(pk.position[pairs[:, 0]] - pk.position[pairs[:, 1]], axis=1)
    pairs = pairs[d - pk.radius[pairs[:, 0]] - pk.radius[pairs[:, 1]] <= gap]
    return np.bincount(pairs.ravel(), minlength=len(pk.radius))


def bonded_packing(count: int, seed: int = 1):
    """The elastic specimen of ``count`` spheres (see the module doc) and its r0 (m)."""
    from protocols.triaxial import Packing
    r0 = 0.002 * (500.0 / count) ** (1.0 / 3.0)
    loose = Packing.cloud(count, r0, 1.5 * r0, MOULD_RADIUS, MOULD_HEIGHT, STONE, seed=seed)
    dense = loose.compacted(1e5, friction=0.0, servo_max_speed=0.5, safety=0.5, consolidation_tolerance=0.02)
    gap = 0.1 * r0
    for _ in range(3):
        keep = _bond_counts(dense, gap) >= 3
        dense = dataclasses.replace(dense, position=dense.position[keep], radius=dense.radius[keep])
    area = math.pi * r0 ** 2
    bonds = {"kind": "parallel", "gap": gap, "bond_normal_stiffness": 2.0 * STONE.normal_stiffness / area,
             "bond_shear_stiffness": 2.0 * STONE.shear_stiffness / area}
    return dataclasses.replace(dense, bonds=bonds), r0


def punch_check(count: int, seed: int = 1, speed: float = 0.01, travel: float = 2.0e-4) -> dict:
    """Run the check (see the module doc); returns the figures (SI) and wall times (s)."""
    from protocols.penetration import (PenetrationTest, _specimen_geometry, elastic_constants,
                                       flat_punch_stiffness, layer_factor)
    t0 = time.perf_counter()
    pk, r0 = bonded_packing(count, seed)
    t1 = time.perf_counter()
    el = elastic_constants(pk)
    t2 = time.perf_counter()
    test = PenetrationTest({"indenter_diameter": PUNCH_DIAMETER, "penetration_speed": speed,
                            "max_penetration": travel, "record_penetration": travel / 80.0,
                            "equilibrium_ratio": 1e-4}, packing=pk)
    res = test.run()
    t3 = time.perf_counter()
    R, h = _specimen_geometry(pk)
    a = 0.5 * PUNCH_DIAMETER
    E, nu = el["youngs_modulus"], el["poisson_ratio"]
    k_half = flat_punch_stiffness(a, E, nu)
    k_layer = k_half * layer_factor(a, h, nu)
    k = res.summary["initial_stiffness"]
    tb = res.tables["test"]
    # the punch touches n particles through n linear springs (the pair of a particle and the
    # rigid punch has the particle's kn), in series with the continuum: the DEM's own interface
    load, contacts = tb.column("load"), tb.column("indenter_contacts")
    window = (load >= 0.1 * load.max()) & (load <= 0.4 * load.max())
    n_c = float(np.mean(contacts[window])) if window.any() else float(contacts[-1])
    k_springs = n_c * STONE.normal_stiffness
    k_series = 1.0 / (1.0 / k_layer + 1.0 / k_springs)
    return {"count": count, "particles": int(pk.radius.size), "r0": r0, "a_over_d": a / (2.5 * r0),
            "specimen_radius": R, "specimen_height": h, "youngs_modulus": E, "poisson_ratio": nu,
            "E_platens": el["E_platens"], "stiffness": k, "stiffness_half_space": k_half,
            "stiffness_layer": k_layer, "error": k / k_layer - 1.0, "error_half_space": k / k_half - 1.0,
            "indenter_contacts": n_c, "stiffness_with_contact_springs": k_series, "error_with_contact_springs":
            k / k_series - 1.0,
            "inertial_number_max": res.summary["inertial_number_max"],
            "indenter_contacts_final": int(tb.column("indenter_contacts")[-1]),
            "curve": {"penetration": tb.column("penetration").tolist(), "load": load.tolist(),
                      "contacts": contacts.tolist()},
            "wall_time": {"specimen": t1 - t0, "elastic": t2 - t1, "punch": t3 - t2}}
