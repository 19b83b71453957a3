"""Base balls replaced by clumps: the book's route to an angular-stone specimen.

``[particles] route = "replace"`` (shape "polyhedron" or "ellipsoid") makes a sphere
specimen first, the base balls: the same sampling, cloud and compaction as
``shape = "sphere"``, one ball per stone of the stone's sieve size. Once the balls are
compacted and at rest, each is replaced by a clump (``protocols.specimen.clump_templates``)
with its centroid at the ball's centre and a random orientation (seeded), scaled by
``particles.replace_by``:

* ``"volume"`` (the default): the clump's true-shape volume is the ball's, π d³/6. The
  solid volume, so the coarse fraction, the mass and VV/VMA/VFA the compaction reached,
  are kept exactly; the clump's sieve size (``shapes.sieve``) is then d (π / 6k)^(1/3),
  k = template volume / sieve size³, so the sieve analysis shifts finer (k > π/6 for the
  shapes here: 0.6–0.8).
* ``"sieve_size"``: the clump's sieve size is the ball's d: the gradation is kept, the
  volume grows to k d³. The balls are then compacted only to the height at which the
  clumps' volume fills the target coarse fraction, so the clumps fit.

The clumps reach beyond their balls, so the scene starts with overlaps; a relaxation run
(the platen held at its height, local damping, gravity) ends once the mean unbalanced-force
ratio and the specific kinetic energy are below the compaction's limits. The largest
overlap (over the smaller member's radius, or a member's penetration of a wall over its
radius) is reported before (``max_overlap_ratio_before_relaxation``) and after
(``max_overlap_ratio``) the relaxation. The new scene is a fresh ``Simulation`` built by
the specimen's own ``build()`` with the clumps in place of the balls (one kernel compile;
``remove_balls`` + ``add_clumps`` would compile twice).

The placements and the volume bookkeeping are numpy (``placements``, ``member_spheres``,
``max_overlap_ratio``); ``replace_and_relax`` drives the specimen. SI units (m, m³).
"""
from __future__ import annotations

import functools
import math

import numpy as np

from dem.errors import ConfigError

__all__ = ["REPLACE_BY", "prepare", "placements", "member_spheres", "max_overlap_ratio", "replace", "relax",
           "replace_and_relax"]

REPLACE_BY = ("volume", "sieve_size")
#: the relaxation's first stage ends once the largest overlap is below RELIEVED (-) of the
#: smaller member's radius, or after RELIEF_STEPS steps
RELIEVED = 0.1
RELIEF_STEPS = 20_000
#: the keys of [particles] that make the clump templates
SHAPE_KEYS = ("shape", "templates", "n_vertices", "elongation", "flatness", "spheres_per_clump")


def prepare(cfg: dict, plan: dict) -> dict | None:
    """The replacement part of a specimen's plan (None for the direct route): the clump
    templates of ``[particles]`` and, for ``replace_by = "sieve_size"``, the compaction
    height raised so that the clumps' volume fills the target. A sphere shape with
    ``route = "replace"`` is a one-line ``ConfigError`` naming ``particles.route``."""
    part = cfg["particles"]
    if part["route"] != "replace":
        return None
    if part["shape"] == "sphere":
        raise ConfigError("particles.route", "replace", 'replaces balls by clumps: needs particles.shape = '
                          '"polyhedron" or "ellipsoid" (spheres take route = "direct")')
    tpl = _templates(tuple((k, part[k]) for k in SHAPE_KEYS), cfg["seed"])
    out = {"templates": tpl, "replace_by": part["replace_by"], "figures": {}}
    if part["replace_by"] == "sieve_size":
        d = plan["diameters"]
        which = _which(len(d), len(tpl["templates"]), cfg["seed"])
        solid = float(np.sum(tpl["k"][which] * d ** 3))
        plan["target_height"] = solid / (plan["mould"].area * plan["target_coarse_fraction"])
        plan["cloud_height"] = max(plan["cloud_height"], 1.05 * plan["target_height"])
    return out


@functools.lru_cache(maxsize=4)
def _templates(part: tuple, seed: int) -> dict:
    """``clump_templates`` of a ``[particles]`` section (its ``SHAPE_KEYS`` items), kept for the next
    plan of the same shapes: filling them with spheres takes seconds, and a plan is made
    for each config a protocol is given (``configure``)."""
    from protocols.specimen import clump_templates
    return clump_templates(dict(part), seed)


def _which(n: int, n_templates: int, seed: int) -> np.ndarray:
    """The template of each stone (the direct route's draw)."""
    return np.random.default_rng([seed, 1]).integers(n_templates, size=n)


def placements(centres, diameters, templates: dict, replace_by: str, seed: int) -> dict:
    """Clumps in place of balls of ``diameters`` (m) at ``centres`` (m): per stone its
    ``template`` index, ``position`` (the ball's centre, m), ``orientation`` (w, x, y, z;
    uniform random from ``seed``), ``scale`` (factor on the template's lengths),
    true-shape ``volume`` (m³) and ``sieve_size`` (m). ``templates`` is
    ``clump_templates``' dict (templates, sieve sizes m, k = volume / sieve³)."""
    from dem.clumps import random_quaternions
    if replace_by not in REPLACE_BY:
        raise ConfigError("particles.replace_by", replace_by, "allowed: " + ", ".join(f'"{v}"' for v in REPLACE_BY))
    x = np.asarray(centres, float).reshape(-1, 3)
    d = np.asarray(diameters, float).reshape(-1)
    which = _which(len(d), len(templates["templates"]), seed)
    sieve, k = templates["sieve"][which], templates["k"][which]
    size = d * (math.pi / (6.0 * k)) ** (1.0 / 3.0) if replace_by == "volume" else d.copy()
    scale = size / sieve
    volume = np.array([templates["templates"][w].volume for w in which]) * scale ** 3
    quats = random_quaternions(len(d), np.random.default_rng([seed, 3]))
    return {"template": which, "position": x.copy(), "orientation": quats, "scale": scale, "volume": volume,
            "sieve_size": size}


def member_spheres(place: dict, templates: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (m), radii (m) and owning stone of every member sphere of ``placements``'
    clumps (templates: their ``centres``, ``radii`` in the principal frame)."""
    from dem.clumps import quaternion_matrix
    R = quaternion_matrix(place["orientation"])
    xs, rs, owner = [], [], []
    for s, (w, x, sc) in enumerate(zip(place["template"], place["position"], place["scale"])):
        t = templates[int(w)]
        xs.append(x + (np.asarray(t.centres) * sc) @ R[s].T)
        rs.append(np.asarray(t.radii) * sc)
        owner.append(np.full(len(t.radii), s))
    return np.concatenate(xs), np.concatenate(rs), np.concatenate(owner)


def max_overlap_ratio(centres, radii, owner, mould, height: float) -> float:
    """Largest overlap of two spheres of different stones over the smaller radius, or of a
    sphere with a mould wall (up to ``height``, m) over its radius (-); 0 when none."""
    from scipy.spatial import cKDTree
    x, r, o = np.asarray(centres, float), np.asarray(radii, float), np.asarray(owner)
    worst = float(np.max(mould.penetration(x, r, height) / r))
    pairs = cKDTree(x).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        other = o[i] != o[j]
        i, j = i[other], j[other]
        delta = r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)
        if len(delta):
            worst = max(worst, float(np.max(delta / np.minimum(r[i], r[j]))))
    return max(worst, 0.0)


def replace_and_relax(spec, progress=None, stop=None, chunk=None):
    """Replace the compacted balls of specimen protocol ``spec`` by clumps (``replace``) and
    relax the overlaps (``relax``); returns the run's result."""
    replace(spec)
    return relax(spec, progress, stop, chunk)


def replace(spec):
    """The compacted balls of specimen protocol ``spec`` replaced by clumps (``placements``)
    in a new scene, built by ``spec.build()``, with the platen at its height: ``spec.sim``
    is the new simulation, not yet stepped, in the hold phase, the compaction's step count,
    time and history carried on. Updates the plan (clumps, solid volume, sieve analysis)
    and the replacement's figures (the largest overlap before relaxation). Returns the
    new simulation."""
    import time
    from protocols.gradation import sieve_analysis
    t0 = time.perf_counter()
    p, c, rp = spec.plan, spec.config, spec.plan["replacement"]
    old = spec.sim
    b = old.snapshot(what=("balls",))["balls"]
    if not np.allclose(2.0 * b["radius"], p["diameters"], rtol=1e-12, atol=0.0):
        raise RuntimeError("replacement: the base balls are not the plan's stones")
    h = spec.height(old)
    tpl = rp["templates"]
    place = placements(b["position"], p["diameters"], tpl, rp["replace_by"], c["seed"])
    xs, rs, owner = member_spheres(place, tpl["templates"])
    before = max_overlap_ratio(xs, rs, owner, p["mould"], h)
    rp["figures"] = {"route": "replace", "replace_by": rp["replace_by"],
                     "base_ball_volume": float(p["solid_volume"]), "clump_volume": float(place["volume"].sum()),
                     "max_overlap_ratio_before_relaxation": before, "compaction_steps": int(old.step_count)}
    rp["placements"] = place
    # the clumps are the stones now: build() makes them, specimen_data and the volumetrics read them
    g = p["gradation"]
    above = spec.gradation.sieves >= g["cut_size"] * (1.0 - 1e-9)
    passing = sieve_analysis(place["sieve_size"], place["volume"] * c["mix"]["aggregate_density"],
                             spec.gradation.sieves, g["fines_mass"], g["cut_size"])
    g.update(criterion="shapes.sieve (ellipse)", passing_percent=[float(v) for v in passing[above]],
             base_ball_passing_percent=g["passing_percent"])
    p["clumps"] = {**tpl, "which": place["template"], "scale": place["scale"], "orientation": place["orientation"]}
    p["centres"], p["solid_volume"], p["platen_height"] = place["position"], float(place["volume"].sum()), h
    # the health check refuses a scene that starts overlapped beyond its limit: this one
    # does by design, and the relaxation brings it down
    p["settings"] = {"max_overlap_ratio": max(0.5, 1.25 * before)}
    sim = spec.build()
    # one history and one step count through compaction and relaxation
    sim.step_count, sim.time, sim.wall_time = old.step_count, old.time, old.wall_time
    sim.history.rows = old.history.rows + [[old.step_count, old.time] + sim.history.rows[-1][2:]]
    spec.sim, spec.phase = sim, "hold"
    rp["figures"]["replacement_time"] = time.perf_counter() - t0
    return sim


def relax(spec, progress=None, stop=None, chunk=None):
    """Run the replaced specimen ``spec`` in its hold phase (the platen fixed, local
    damping, gravity) until the stones are at rest (``spec.finished``); returns the
    result. Not at rest within ``compaction.max_steps``: a ``SpecimenError``."""
    from protocols.base import Protocol
    from protocols.specimen import SpecimenError
    from dem import Settings
    from dem.timestep import critical_step
    sim, c, fig = spec.sim, spec.config, spec.plan["replacement"]["figures"]
    start = sim.step_count
    # the starting overlaps stiffen the contacts and the automatic step shrinks to suit
    # them; once they are down to ordinary contact overlaps (a tenth of a member's radius),
    # the health limit is the usual one again (or above what is left) and the step is
    # refitted to the contacts now
    limit = c["compaction"]["max_steps"] - sim.step_count
    while sim.step_count - start < min(RELIEF_STEPS, limit) and spec.max_overlap_ratio(sim) > RELIEVED:
        sim.run(steps=200)
    sim.settings.max_overlap_ratio = max(Settings().max_overlap_ratio, 1.25 * spec.max_overlap_ratio(sim))
    if sim.auto_dt:
        sim.dt = sim.settings.safety * min(critical_step(sim.model, sim.gravity), sim.engine.contact_critical_step())
    fig["relief_steps"] = int(sim.step_count - start)
    res = Protocol.run(spec, progress, stop, chunk)
    if spec.failure or not spec.finished(sim):
        raise SpecimenError(f"specimen: the clumps that replaced the base balls did not come to rest within "
                            f"compaction.max_steps = {c['compaction']['max_steps']} (unbalanced-force ratio "
                            f"{spec.unbalanced_ratio(sim):.3g}, kinetic energy {spec.specific_kinetic_energy(sim):.3g}"
                            " J/kg); raise max_steps or the limits")
    fig["relaxation_steps"] = int(sim.step_count - start)
    res.summary["relaxation_steps"] = fig["relaxation_steps"]
    return res
