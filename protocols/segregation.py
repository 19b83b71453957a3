"""The segregation pile test (料堆试验): a loose mix dropped onto a floor, the pile sieved by zone.

``PileTest`` is a protocol (``protocols.base``) whose config is a TOML document of sections
(``seed``, ``[gradation]``, ``[feed]``, ``[floor]``, ``[binder]``, ``[materials.aggregate]``,
``[measure]``, ``[run]``; ``PileTest.reference()`` lists every key with its unit). A run

1. samples the stones above the cut size from the gradation by mass (``sample_by_mass``,
   spheres);
2. feeds them (``protocols.pile_feed``): from a conical hopper whose slide gate opens at
   ``feed.gate_open_time``, or at a mass rate from a spout (a conveyor's drop), the outlet
   at ``feed.drop_height`` above a square floor of side ``floor.size`` (a triangle mesh;
   a particle that rolls off its edge lands on a catch plane below and counts as off the
   floor);
3. ends when the feed is empty and the stones' kinetic energy is below
   ``run.kinetic_energy_limit`` (J/kg), or at ``run.max_time`` (then ``settled`` is false);
4. measures the pile (``protocols.pile_measure``): the surface profile in radial bins and
   sectors, the angle of repose fitted over the slope with its standard error, the pile
   radius R (the foot of the fitted cone, ``pile_measure.cone_foot``), the
   zones top, middle and toe (bands ``measure.zone_edges`` of r/R, optionally only a
   surface layer ``measure.zone_depth`` thick), each zone's sieve analysis, its coarse ratio
   (mass share above ``measure.coarse_size``) against the mix's, the sum of absolute
   per-sieve deviations, and Lacey's mixing index over the pile (cubic sample cells of
   side ``measure.lacey_cell``). The noise of the coarse ratios and of the Lacey index
   under no segregation is estimated by permutation (``pile_measure.label_noise``).
   The indices are sampled every ``measure.history_interval`` s as the pile grows
   (history.csv).

Mass accounting: every particle is in exactly one of feed (in the hopper or parked),
in flight (touching nothing), off the floor, on the floor outside the pile (r ≥ R·the last
zone edge) or in the pile (zones top/middle/toe and, with a surface layer, the pile's
interior); the masses add up to the total (``accounting``).

Binder (hot mix is sticky): short-range cohesion between stones (SJKR,
``dem.contact.cohesion``: a pull k_coh·π R* δ while they touch). Its strength follows the
binder content b (%) through the Bond number Bo of two d50 stones, their pull-off force over
one stone's weight: Bo = ``binder.bond_number_per_percent`` · b, and k_coh is the cohesion
energy density whose Hertz pull-off force π³ k³ R*² / (12 E*²) is Bo · m50 g (R* = d50/4,
E* = E / (2 (1 − ν²)), m50 the d50 stone's mass). So the binder's effect does not depend on
the (reduced) stone stiffness chosen for speed. ``binder.cohesion_energy_density`` sets
k_coh directly instead.

Stiffness: the stones' Young's modulus defaults to 5e7 Pa (real stone: 5e10 Pa), a common
reduction for granular flows: a Hertz impact at 2 m/s overlaps (ρv²/E)^(2/5) ≈ 3 % of a
radius and the critical step grows (1000)^(2/5) ≈ 16-fold. No local damping (it would slow
the free fall); dissipation comes from restitution (0.3 by default) and friction. The
floor is rough by default (friction 0.7, rolling resistance 0.5): spheres standing for
angular stones would otherwise roll off a smooth floor in a monolayer before a pile forms.

Feed: a small pile (below a few kg) from the hopper forms a flat mound (the outlet, at
least 3 × the largest stone wide, is wide against such a pile and the charge falls in one
burst); the rate feed's narrow stream builds a cone, and is the embedded default.

Units: SI (m, kg, s, J, Pa); angles in degrees, passing in percent, ratios as fractions.
"""
from __future__ import annotations

import math

import numpy as np

from dem.errors import ConfigError
from dem.scenefile import Key, key_lines, validate_table

from . import pile_feed, pile_measure as pm
from .base import Protocol, ProtocolResult, SimTime, Table, When, line_plot

__all__ = ["PileTest", "PileDocument", "SECTIONS", "DEFAULT_CONFIG", "cohesion_for_binder", "default_coarse_size"]

G = 9.81

SECTIONS: dict[str, dict[str, Key]] = {
    "": {"seed": Key("int", 1, "-", "random seed of the sampling, the fill and the release order", min=0)},
    "feed": {
        "kind": Key("str", "hopper", "-", "hopper: a hopper whose gate opens at gate_open_time; rate: a stream at "
                    "mass_rate from a spout (a conveyor's drop)", ("hopper", "rate")),
        "mass": Key("float", 2.0, "kg", "mass of the particles fed (the aggregate above the cut)", min=0.0,
                    min_open=True),
        "drop_height": Key("float", 0.3, "m", "height of the outlet (hopper) or spout (rate) above the floor",
                           min=0.0, min_open=True),
        "outlet_width": Key("float", None, "m", "hopper outlet diameter (default: 5 × the largest particle)",
                            min=0.0, min_open=True),
        "hopper_diameter": Key("float", None, "m", "diameter of the hopper's bin (default: 2 × the outlet, at least "
                               "6 × the largest particle)", min=0.0, min_open=True),
        "wall_angle": Key("float", 30.0, "deg", "the hopper cone's wall angle from the vertical", min=5.0, max=75.0),
        "capacity": Key("float", None, "m³", "hopper volume, cone and bin (default: what holds the fill at "
                        "fill_fraction in the bin)", min=0.0, min_open=True),
        "fill_fraction": Key("float", 0.3, "-", "solid fraction of the loose fill placed in the bin", min=0.05,
                             max=0.4),
        "gate_open_time": Key("float", 0.3, "s", "when the hopper's gate opens (the fill settles on it before)",
                              min=0.0),
        "gate_speed": Key("float", 1.0, "m/s", "speed of the slide gate as it opens", min=0.0, min_open=True),
        "hopper_friction": Key("float", 0.3, "-", "stone–hopper friction coefficient (the gate is frictionless)",
                               min=0.0),
        "mass_rate": Key("float", 0.5, "kg/s", "rate feed: mass rate of the stream", min=0.0, min_open=True),
        "spout_width": Key("float", None, "m", "rate feed: spout diameter (default: 3 × the largest particle)",
                           min=0.0, min_open=True),
        "exit_speed": Key("float", 0.5, "m/s", "rate feed: downward speed of the particles leaving the spout",
                          min=0.0),
        "release_interval": Key("float", 0.01, "s", "rate feed: time between released batches", min=0.0,
                                min_open=True),
    },
    "floor": {
        "size": Key("float", None, "m", "side of the square floor (default: 4 × the drop height, at least "
                    "0.3 m)", min=0.0, min_open=True),
        "friction": Key("float", 0.7, "-", "stone–floor friction coefficient (a rough floor)", min=0.0),
        "rolling_friction": Key("float", 0.5, "-", "stone–floor rolling resistance (a rough floor: the first "
                                "stones stay where they land, as angular stones do)", min=0.0),
    },
    "binder": {
        "binder_content_percent": Key("float", 0.0, "%", "binder content by mass of mix (0: dry aggregate)",
                                      min=0.0, max=20.0),
        "bond_number_per_percent": Key("float", 1.0, "-", "Bond number (pull-off force of two d50 stones over "
                                       "one's weight) per percent of binder", min=0.0),
        "cohesion_energy_density": Key("float", None, "J/m³", "k_coh of the stones' cohesion directly (overrides "
                                       "the binder law)", min=0.0),
    },
    "materials.aggregate": {
        "density": Key("float", 2700.0, "kg/m³", "density of the stones", min=0.0, min_open=True),
        "youngs_modulus": Key("float", 5.0e7, "Pa", "Young's modulus (reduced for the flow; real stone 5e10)",
                              min=0.0, min_open=True),
        "poisson_ratio": Key("float", 0.25, "-", "Poisson's ratio", min=-1.0, max=0.5, min_open=True),
        "friction": Key("float", 0.5, "-", "stone–stone friction coefficient", min=0.0),
        "rolling_friction": Key("float", 0.1, "-", "stone–stone rolling resistance μr (PFC rrlinear): spheres "
                                "standing for angular stones", min=0.0),
        "restitution": Key("float", 0.3, "-", "coefficient of restitution (coated stones: lower than clean rock's "
                           "0.5–0.8)", min=0.0, max=1.0, min_open=True),
    },
    "measure": {
        "bin_width": Key("float", None, "m", "width of the profile's radial bins (default: the largest particle)",
                         min=0.0, min_open=True),
        "sectors": Key("int", 8, "-", "angular sectors of the profile", min=1),
        "fit_range": Key("list[float]", [0.25, 0.75], "-", "the slope fitted between these fractions of the pile "
                         "radius R", min=0.0, max=1.5),
        "pile_mass_share": Key("float", 0.95, "-", "the first estimate of the pile radius holds this share of the "
                               "mass on the floor (the radius R is then the fitted cone's foot)", min=0.5, max=1.0),
        "zone_edges": Key("list[float]", [0.0, 0.35, 0.7, 1.5], "-", "top, middle, toe: bands of r/R between "
                          "these 4 increasing fractions (the toe takes in the stones that rolled past the foot)",
                          min=0.0),
        "zone_depth": Key("float", 0.0, "m", "only particles whose top is within this depth of the surface count "
                          "in a zone (0: the whole column)", min=0.0),
        "coarse_size": Key("float", None, "m", "coarse = retained on this opening (default: 4.75 mm, or the sieve "
                           "above the cut when the cut is at or above 4.75 mm)", min=0.0, min_open=True),
        "lacey_cell": Key("float", None, "m", "side of the Lacey index's cubic sample cells (default: 3 × the "
                          "largest particle)", min=0.0, min_open=True),
        "lacey_min_particles": Key("int", 10, "-", "the Lacey index counts only sample cells of at least this many "
                                   "particles", min=1),
        "history_interval": Key("float", 0.05, "s", "simulated time between rows of the segregation history",
                                min=0.0, min_open=True),
        "noise_draws": Key("int", 200, "-", "permutations of the sampling-noise estimate", min=2),
    },
    "run": {
        "kinetic_energy_limit": Key("float", 1.0e-3, "J/kg", "the run ends once the feed is empty and the stones' "
                                    "kinetic energy per kg is below this", min=0.0, min_open=True),
        "max_time": Key("float", 10.0, "s", "simulated time after which the run ends unsettled", min=0.0,
                        min_open=True),
        "safety": Key("float", 0.4, "-", "fraction of the critical time step (the a-priori step of the stiffest "
                      "mode at the impact speed; 2 is the stability limit)", min=0.0, max=1.0, min_open=True),
        "chunk_steps": Key("int", 500, "-", "steps between checks of the feed and the stop", min=1),
    },
}


def cohesion_for_binder(binder: dict, d50: float, density: float, youngs_modulus: float, poisson_ratio: float
                        ) -> float:
    """k_coh (J/m³) of the binder law (module doc): the cohesion energy density whose Hertz
    pull-off force between two stones of diameter ``d50`` (m) is Bo times one's weight,
    Bo = bond_number_per_percent × binder_content_percent."""
    if binder["cohesion_energy_density"] is not None:
        return float(binder["cohesion_energy_density"])
    bo = binder["bond_number_per_percent"] * binder["binder_content_percent"]
    if bo <= 0.0:
        return 0.0
    r_eff = 0.25 * d50
    e_star = youngs_modulus / (2.0 * (1.0 - poisson_ratio ** 2))
    weight = density * math.pi / 6.0 * d50 ** 3 * G
    return (12.0 * e_star ** 2 * bo * weight / (math.pi ** 3 * r_eff ** 2)) ** (1.0 / 3.0)


def default_coarse_size(gradation, cut: float) -> float:
    """4.75 mm, or the first sieve above the cut when the cut is at or above 4.75 mm (m)."""
    if cut < 0.00475 * (1 - 1e-9):
        return 0.00475
    above = [float(s) for s in gradation.sieves if s > cut * (1 + 1e-9)]
    return above[-1] if above else cut


def validate_config(raw: dict, base_dir: str | None = None) -> tuple[dict, object]:
    """The config document checked section by section, defaults filled in: (config, the
    ``Gradation``). A bad key is a one-line ``ConfigError`` naming ``<section>.<key>``."""
    from protocols.gradation import gradation_from_config
    if not isinstance(raw, dict):
        raise ConfigError("pile", raw, "must be a TOML document")
    tables = ["gradation", "feed", "floor", "binder", "materials", "measure", "run"]
    for k, v in raw.items():
        if isinstance(v, dict) and k not in tables:
            raise ConfigError(k, "…", "unknown table; allowed: " + ", ".join(
                "[materials.aggregate]" if t == "materials" else f"[{t}]" for t in tables))
        if not isinstance(v, dict) and k not in SECTIONS[""]:
            raise ConfigError(k, v, "unknown key; allowed: seed and the tables " + ", ".join(f"[{t}]" for t in tables))
    out = validate_table(SECTIONS[""], {k: v for k, v in raw.items() if not isinstance(v, dict)}, "pile")
    for sec in ("feed", "floor", "binder", "measure", "run"):
        out[sec] = validate_table(SECTIONS[sec], raw.get(sec, {}), sec)
    mats = raw.get("materials", {})
    if any(k != "aggregate" for k in mats):
        raise ConfigError("materials", list(mats), "allowed: [materials.aggregate]")
    out["materials"] = {"aggregate": validate_table(SECTIONS["materials.aggregate"], mats.get("aggregate", {}),
                                                    "materials.aggregate")}
    grad, out["gradation"] = gradation_from_config(raw.get("gradation", {"name": "SMA-13", "cut_size": 0.00475}),
                                                   base_dir=base_dir)
    ms = out["measure"]
    e = ms["zone_edges"]
    if len(e) != 4 or any(b <= a for a, b in zip(e, e[1:])):
        raise ConfigError("measure.zone_edges", e, "must be 4 increasing fractions of the pile radius (top, middle, "
                          "toe between them)")
    f = ms["fit_range"]
    if len(f) != 2 or not f[0] < f[1]:
        raise ConfigError("measure.fit_range", f, "must be 2 increasing fractions of the pile radius [from, to]")
    cut = out["gradation"]["cut_size"]
    coarse = ms["coarse_size"] if ms["coarse_size"] is not None else default_coarse_size(grad, cut)
    top = float(grad.sieves[np.flatnonzero(grad.passing >= 100.0)[-1]])
    if not cut < coarse < top:
        raise ConfigError("measure.coarse_size", coarse, f"must lie between the cut size ({cut:g} m) and the largest "
                          f"particle size ({top:g} m): coarse and fine particles must both exist")
    return out, grad


class PileTest(Protocol):
    """The segregation pile test (see the module doc). ``PileTest(config)``: the document as
    a dict (sections as sub-dicts, ``materials = {"aggregate": {...}}``). Summary units:
    degrees, kg, fractions, percent, m, s."""

    name = "pile"
    keys: dict = {}                  # sectioned: see SECTIONS
    base_dir: str | None = None

    def __init__(self, config: dict | None = None, **overrides):
        super().__init__(config, **overrides)
        self.chunk_steps = self.config["run"]["chunk_steps"]
        self.rows: list[list[float]] = []

    # ---- config ------------------------------------------------------------------------
    def validate(self, raw: dict) -> dict:
        cfg, self.gradation = validate_config(raw, self.base_dir)
        self.check(cfg)
        return cfg

    @classmethod
    def reference(cls) -> str:
        lines = []
        for sec, schema in SECTIONS.items():
            if sec:
                lines.append(f"[{sec}]")
            lines += key_lines(schema)
        lines.append("[gradation]: as in `mastic specimen make` (name, cut_size, …; default SMA-13 cut at 4.75 mm)")
        return "\n".join(lines)

    def check(self, cfg: dict) -> None:
        """Sample the mix and lay out the feed (everything known before the dynamics)."""
        from protocols.gradation import sample_by_mass
        mat, feed = cfg["materials"]["aggregate"], cfg["feed"]
        g = cfg["gradation"]
        self.sample = sample_by_mass(self.gradation, g["cut_size"], feed["mass"], mat["density"],
                                     law=g["size_law"], seed=cfg["seed"])
        n = len(self.sample)
        if n > 200_000:
            raise ConfigError("feed.mass", feed["mass"], f"makes {n} particles; at most 200 000 (a smaller mass or a "
                              "larger cut size)")
        self.d_max = float(self.sample.sizes.max())
        self.d50 = _d50(self.sample.sizes, self.sample.masses)
        self.coarse_size = (cfg["measure"]["coarse_size"] if cfg["measure"]["coarse_size"] is not None
                            else default_coarse_size(self.gradation, g["cut_size"]))
        self.k_coh = cohesion_for_binder(cfg["binder"], self.d50, mat["density"], mat["youngs_modulus"],
                                         mat["poisson_ratio"])
        fl = cfg["floor"]
        self.floor_size = fl["size"] if fl["size"] is not None else max(0.3, 4.0 * feed["drop_height"])
        if self.floor_size < 10.0 * self.d_max:
            raise ConfigError("floor.size", self.floor_size, f"must be at least 10 × the largest particle "
                              f"({10 * self.d_max:.4g} m)")
        if feed["kind"] == "hopper":
            self.hopper = pile_feed.hopper_geometry(feed, feed["drop_height"], float(self.sample.volumes.sum()),
                                                    self.d_max)
            if 2.0 * self.hopper.r_bin >= self.floor_size:
                raise ConfigError("floor.size", self.floor_size, "must be wider than the hopper "
                                  f"({2 * self.hopper.r_bin:.4g} m)")
            self.spout_r = self.hopper.r_out
        else:
            self.hopper = None
            w = feed["spout_width"] if feed["spout_width"] is not None else 3.0 * self.d_max
            if w < 2.0 * self.d_max:
                raise ConfigError("feed.spout_width", w, f"must be at least 2 × the largest particle "
                                  f"({2 * self.d_max:.4g} m)")
            self.spout_r = 0.5 * w

    def describe(self) -> str:
        f = self.config["feed"]
        return (f"{self.gradation.name} pile: {f['mass']:g} kg, {len(self.sample)} spheres, {f['kind']} feed from "
                f"{f['drop_height']:g} m, binder {self.config['binder']['binder_content_percent']:g} %")

    # ---- scene -------------------------------------------------------------------------
    def build(self):
        from dem import Material, SceneBuilder, Settings, Simulation
        cfg = self.config
        mat, feed, fl = cfg["materials"]["aggregate"], cfg["feed"], cfg["floor"]
        radii = 0.5 * self.sample.sizes
        n = radii.size
        rng = np.random.default_rng([cfg["seed"], 7])
        stone = Material("stone", model="hertz", density=mat["density"], youngs_modulus=mat["youngs_modulus"],
                         poisson_ratio=mat["poisson_ratio"], friction=mat["friction"], restitution=mat["restitution"],
                         rolling_friction=mat["rolling_friction"], cohesion_energy_density=self.k_coh)
        # the walls are as stiff as the stones: a pair takes the stones' own stiffness scale
        steel = Material("steel", model="hertz", density=7800.0, youngs_modulus=mat["youngs_modulus"],
                         poisson_ratio=mat["poisson_ratio"], friction=feed["hopper_friction"],
                         restitution=mat["restitution"])
        b = SceneBuilder()
        for m in (stone, steel):
            b.add_material(m)
        b.add_material(Material("floor", model="hertz", density=7800.0, youngs_modulus=mat["youngs_modulus"],
                                poisson_ratio=mat["poisson_ratio"], friction=fl["friction"],
                                restitution=mat["restitution"]))
        b.add_material(Material("gate", model="hertz", density=7800.0, youngs_modulus=mat["youngs_modulus"],
                                poisson_ratio=mat["poisson_ratio"], friction=0.0, restitution=mat["restitution"]))
        rf = fl["rolling_friction"]
        b.set_pair("stone", "floor", friction=fl["friction"], rolling_friction=rf)
        b.set_pair("stone", "steel", friction=feed["hopper_friction"], rolling_friction=0.0)
        b.set_pair("stone", "gate", friction=0.0, rolling_friction=0.0)
        # the feed order: a random order of the sample (the sampler lists it coarsest first)
        self.order = rng.permutation(n)
        if self.hopper is not None:
            x = pile_feed.fill_hopper(self.hopper, radii, cfg["seed"])
            b.add_mesh(pile_feed.hopper_mesh(self.hopper), material="steel", name="hopper")
            b.add_mesh(pile_feed.gate_mesh(self.hopper, 2.0 * self.d_max), material="gate", name="gate")
            self.release_time = None
        else:
            # parked beside the floor, above it, one lattice pitch apart (no two touch)
            pitch = 1.5 * self.d_max
            corner = [0.5 * self.floor_size + 3.0 * self.d_max, -0.5 * self.floor_size, feed["drop_height"]]
            x = np.empty((n, 3))
            x[self.order] = pile_feed.parking_lattice(radii[self.order], corner, pitch)
            self.release_time = pile_feed.release_schedule(self.sample.masses[self.order], feed["mass_rate"],
                                                           feed["release_interval"])
        s = 0.5 * self.floor_size
        floor = np.array([[[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0]], [[-s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]]])
        b.add_mesh(floor, material="floor", name="floor")
        # what rolls off the floor's edge lands here and stays (off the floor)
        self.catch_z = -max(0.05, 3.0 * self.d_max)
        b.add_plane([0.0, 0.0, self.catch_z], [0, 0, 1], material="floor", name="catch")
        b.add_balls(radii, x, material="stone")
        rate = self.hopper is None
        sim = Simulation(b.finalize(energy=False), Settings(gravity=(0.0, 0.0, -G), safety=cfg["run"]["safety"],
                                                           body_forces=rate))
        self.mass_total = float(self.sample.masses.sum())
        self.chunk_steps = cfg["run"]["chunk_steps"]
        if rate:     # checks at least twice a release interval: the stream keeps to its rate
            self.chunk_steps = max(1, min(self.chunk_steps, int(0.5 * feed["release_interval"] / sim.dt)))
        self.parked = np.zeros(n, bool)
        if rate:
            m = sim.snapshot(("balls",))["balls"]["mass"]
            for i in range(n):
                sim.set_body_force(i, [0.0, 0.0, m[i] * G])    # hovering: the weight cancelled
            self.parked[:] = True
            self.next_release = 0
            self._rng = np.random.default_rng([cfg["seed"], 11])
        self.gate = sim.walls["gate"] if not rate else None
        self.gate_state = "closed" if not rate else None
        self._gate_x0 = 0.0
        self.feed_start = cfg["feed"]["gate_open_time"] if not rate else 0.0
        self.rows = []
        self._next_row = 0.0
        return sim

    # ---- feed and stop -----------------------------------------------------------------
    def _drive_feed(self, sim) -> None:
        if self.gate is not None:
            if self.gate_state == "closed" and sim.time >= self.feed_start - 0.5 * sim.dt:
                self._gate_x0 = float(self.gate.position[0])
                self.gate.velocity = [self.config["feed"]["gate_speed"], 0.0, 0.0]
                self.gate_state = "opening"
            elif self.gate_state == "opening" and (float(self.gate.position[0]) - self._gate_x0
                                                   > 2.0 * self.hopper.r_out + 3.0 * self.d_max):
                self.gate.velocity = [0.0, 0.0, 0.0]
                self.gate_state = "open"
            return
        self._release(sim)

    def _release(self, sim) -> None:
        """Move the particles due by now from their parking places to the spout."""
        k0 = self.next_release
        due = int(np.searchsorted(self.release_time, sim.time + 1e-12, side="right"))
        if due <= k0:
            return
        ids = self.order[k0:due]
        b = sim.snapshot(("balls",))["balls"]
        near = np.hypot(b["position"][:, 0], b["position"][:, 1]) < self.spout_r + 4.0 * self.d_max
        near &= ~self.parked
        x = pile_feed.spout_positions(b["radius"][ids], self.spout_r, self.config["feed"]["drop_height"], self._rng,
                                      (b["position"][near], b["radius"][near]))
        if not len(x):              # the spout is crowded: the batch waits for the next check
            return
        ids = ids[:len(x)]
        v = np.tile([0.0, 0.0, -self.config["feed"]["exit_speed"]], (len(ids), 1))
        for i in ids:
            sim.set_body_force(int(i), [0.0, 0.0, 0.0])
        sim.move_balls(ids, x, v)
        self.parked[ids] = False
        self.next_release = k0 + len(ids)

    def feed_empty(self, sim, balls=None) -> bool:
        """Whether no particle is left in the feed (hopper or parked)."""
        if self.hopper is None:
            return not self.parked.any()
        if self.gate_state == "closed":
            return False
        b = balls if balls is not None else sim.snapshot(("balls",))["balls"]
        return not self.hopper.inside(b["position"]).any()

    def kinetic_energy(self, sim) -> float:
        """Kinetic energy of the stones per kilogram (J/kg)."""
        return float(sim.energies()["kinetic"]) / self.mass_total

    def finished(self, sim) -> bool:
        return (sim.time > self.feed_start and self.kinetic_energy(sim) < self.config["run"]["kinetic_energy_limit"]
                and self.feed_empty(sim))

    def stop_criteria(self):
        return [When(self.finished, "feed empty and kinetic energy below the limit"),
                SimTime(self.config["run"]["max_time"])]

    def advance(self, sim, steps: int, callback=None, callback_every: int = 100) -> None:
        self._drive_feed(sim)
        sim.run(steps=int(steps), callback=callback, callback_every=max(1, int(callback_every)))
        if sim.time >= self._next_row - 0.5 * sim.dt:
            self.rows.append(self._history_row(sim))
            self._next_row += self.config["measure"]["history_interval"]

    # ---- measurement -------------------------------------------------------------------
    def state(self, sim) -> dict:
        """The particles now (scene order): position (m), radius (m), size (sieve size, m),
        mass (kg), whether each touches anything, the accounting class of each and the pile
        measurement (``measure``)."""
        got = sim.snapshot(("balls", "contacts"))
        b, c = got["balls"], got["contacts"]
        n = len(b["radius"])
        touching = np.zeros(n, bool)
        touching[c["i"]] = True
        touching[c["j"][c["j"] >= 0]] = True
        pos = b["position"]
        size = self.sample.sizes         # the model keeps scene order: ball i is sample particle i
        mass = self.sample.masses
        if self.hopper is not None:
            feed = self.hopper.inside(pos) | ((self.gate_state == "closed") & (pos[:, 2] > self.hopper.z_out))
        else:
            feed = self.parked.copy()
        off = ~feed & (pos[:, 2] < 0.0)
        flight = ~feed & ~off & ~touching
        floor = ~feed & ~off & ~flight
        return {"position": pos, "radius": b["radius"], "size": size, "mass": mass, "feed": feed, "off": off,
                "flight": flight, "floor": floor}

    def measure(self, st: dict) -> dict:
        """The pile's figures from a ``state``: profile, angle of repose, pile radius, zones,
        coarse ratios, deviations, Lacey index and the mass accounting."""
        cfg = self.config["measure"]
        on = st["floor"]
        pos, rad, size, mass = st["position"], st["radius"], st["size"], st["mass"]
        out = {"pile_radius": 0.0, "pile_height": 0.0}
        centre = (0.0, 0.0)
        width = cfg["bin_width"] or self.d_max
        bins = max(3, int(math.ceil(0.5 * self.floor_size / width)))
        rc, h = pm.surface_profile(pos[on], rad[on], centre, bins * width, bins, cfg["sectors"])
        out["profile"] = (rc, h)
        out["pile_height"] = float(np.nanmax(h)) if np.isfinite(h).any() else 0.0
        lo, hi = cfg["fit_range"]
        R0 = pm.pile_radius(pos[on], mass[on], centre, cfg["pile_mass_share"]) if on.any() else 0.0
        R, fit = pm.cone_foot(rc, h, R0, lo, hi)
        out["pile_radius"], out["mass_share_radius"], out["repose"] = R, R0, fit
        edges = cfg["zone_edges"]
        zone = np.full(pos.shape[0], -1, np.int64)
        if R > 0:
            prof1 = pm.surface_profile(pos[on], rad[on], centre, bins * width, bins, 1)
            zone[on] = pm.zone_of(pos[on], rad[on], centre, R, edges, cfg["zone_depth"],
                                  (prof1[0], prof1[1][0]))
        rho = np.hypot(pos[:, 0] - centre[0], pos[:, 1] - centre[1])
        outside = on & (rho >= edges[-1] * R)
        pile = on & ~outside
        sieves = self.gradation.sieves
        cut = self.config["gradation"]["cut_size"]
        mix_pass = pm.zone_passing(size, mass, sieves, cut)
        mix_coarse = pm.coarse_ratio(size, mass, self.coarse_size)
        zones = {}
        for k, name in enumerate(pm.ZONES):
            sel = zone == k
            p = pm.zone_passing(size[sel], mass[sel], sieves, cut)
            cr = pm.coarse_ratio(size[sel], mass[sel], self.coarse_size)
            zones[name] = {"mass": float(mass[sel].sum()), "particles": int(sel.sum()), "coarse_ratio": cr,
                           "coarse_ratio_relative": cr / mix_coarse if mix_coarse > 0 else math.nan,
                           "passing_percent": p.tolist(), "deviation_sum": pm.deviation_sum(p, mix_pass)}
        out["zones"], out["zone"] = zones, zone
        out["mix_passing_percent"], out["mix_coarse_ratio"] = mix_pass.tolist(), mix_coarse
        cell = cfg["lacey_cell"] or 3.0 * self.d_max
        coarse = size > self.coarse_size * (1 + 1e-9)
        cells = pm.lacey_cells(pos[pile], cell)
        out["lacey_index"] = (pm.lacey_index(coarse[pile], mass[pile], cells, cfg["lacey_min_particles"])
                              if pile.sum() > 1 else math.nan)
        out["pile_mask"] = pile
        acc = {"feed": float(mass[st["feed"]].sum()), "in_flight": float(mass[st["flight"]].sum()),
               "off_floor": float(mass[st["off"]].sum()), "floor_outside_pile": float(mass[outside].sum()),
               "pile": float(mass[pile].sum())}
        acc["zones"] = {n: zones[n]["mass"] for n in pm.ZONES}
        acc["pile_outside_zones"] = float(mass[pile & (zone < 0)].sum())
        acc["total"] = self.mass_total
        out["accounting"] = acc
        return out

    def noise(self, st: dict, m: dict) -> dict:
        """Sampling noise under no segregation (permutation of the pile's particles among
        their places, ``pile_measure.label_noise``): of each zone's coarse ratio and of the
        Lacey index."""
        cfg = self.config["measure"]
        pile = m["pile_mask"]
        if pile.sum() < 3:
            return {}
        size, mass, zone = st["size"][pile], st["mass"][pile], m["zone"][pile]
        cells = pm.lacey_cells(st["position"][pile], cfg["lacey_cell"] or 3.0 * self.d_max)
        cs = self.coarse_size * (1 + 1e-9)
        out = {"method": f"permutation of the pile's particles among their places, {cfg['noise_draws']} draws"}
        for k, name in enumerate(pm.ZONES):
            sel = zone == k
            out[f"{name}_coarse_ratio"] = pm.label_noise(lambda d, w, s=sel: pm.coarse_ratio(d[s], w[s], self.coarse_size),
                                                         size, mass, cfg["noise_draws"], self.config["seed"])
        out["lacey_index"] = pm.label_noise(lambda d, w: pm.lacey_index(d > cs, w, cells, cfg["lacey_min_particles"]),
                                            size, mass,
                                            cfg["noise_draws"], self.config["seed"])
        return out

    HISTORY = ["time", "mass_fed", "mass_in_pile", "mass_in_flight", "pile_height", "pile_radius",
               "angle_of_repose_deg", "lacey_index", "segregation_index", "coarse_ratio_top", "coarse_ratio_middle", "coarse_ratio_toe",
               "deviation_sum_top", "deviation_sum_middle", "deviation_sum_toe", "kinetic_energy"]

    def _history_row(self, sim) -> list[float]:
        st = self.state(sim)
        m = self.measure(st)
        a = m["accounting"]
        z = m["zones"]
        return [sim.time, a["total"] - a["feed"], a["pile"], a["in_flight"], m["pile_height"], m["pile_radius"],
                m["repose"]["angle_deg"], m["lacey_index"], segregation_index(m), z["top"]["coarse_ratio"], z["middle"]["coarse_ratio"],
                z["toe"]["coarse_ratio"], z["top"]["deviation_sum"], z["middle"]["deviation_sum"],
                z["toe"]["deviation_sum"], self.kinetic_energy(sim)]

    # ---- results -----------------------------------------------------------------------
    def summarize(self, sim) -> dict:
        st = self.state(sim)
        m = self.measure(st)
        self._final = (st, m)
        a, rep = m["accounting"], m["repose"]
        noise = self.noise(st, m)
        return {
            "angle_of_repose_deg": rep["angle_deg"], "angle_of_repose_stderr_deg": rep["stderr_deg"],
            "profile_points_fitted": rep["points"],
            "mass_in_pile": a["pile"], "mass_fed": a["total"] - a["feed"], "mass_total": a["total"],
            "lacey_index": m["lacey_index"], "segregation_index": segregation_index(m),
            "zones": m["zones"], "mix_passing_percent": m["mix_passing_percent"],
            "mix_coarse_ratio": m["mix_coarse_ratio"], "sieves_mm": [float(round(v, 9)) for v in
                                                                     self.gradation.sieves_mm],
            "coarse_size": self.coarse_size, "pile_radius": m["pile_radius"], "pile_height": m["pile_height"],
            "accounting": a, "noise": noise,
            "feed_empty": self.feed_empty(sim, {"position": st["position"]}),
            "kinetic_energy_per_kg": self.kinetic_energy(sim),
            "kinetic_energy_limit": self.config["run"]["kinetic_energy_limit"],
            "settled": self.stopped_by.startswith("feed empty"),
            "particles": int(len(self.sample)), "d50": self.d50, "d_max": self.d_max,
            "cohesion_energy_density": self.k_coh,
            "bond_number": self.config["binder"]["bond_number_per_percent"]
            * self.config["binder"]["binder_content_percent"],
            "feed_kind": self.config["feed"]["kind"], "gate_open_time": self.feed_start if self.hopper else None,
        }

    def history_table(self) -> Table:
        return Table(list(self.HISTORY), [list(r) for r in self.rows])

    def result(self) -> ProtocolResult:
        if self.sim is None:
            raise RuntimeError("pile: result() before run()")
        from dem.rundir import summary
        sim = self.sim
        if not self.rows or self.rows[-1][0] < sim.time:
            self.rows.append(self._history_row(sim))
        s = self.summarize(sim)
        st, m = self._final
        rc, h = m["profile"]
        prof = Table.from_columns(radius=rc, **{f"height_sector_{k}": np.nan_to_num(h[k], nan=0.0)
                                                 for k in range(h.shape[0])})
        zt = Table.from_columns(sieve_mm=self.gradation.sieves_mm,
                                mix=np.asarray(m["mix_passing_percent"], float),
                                **{n: np.asarray(m["zones"][n]["passing_percent"], float) for n in pm.ZONES})
        hist = self.history_table()
        figures = {"profile": _profile_plot(rc, h, m["repose"], m["pile_radius"], self.config["measure"]),
                   "zone_gradations": _zone_plot(self.gradation, self.config["gradation"]["cut_size"], m),
                   "segregation_history": _history_plot(hist)}
        document = {k: v for k, v in self.config.items()}
        return ProtocolResult(self.name, dict(self.config), s, hist, {"profile": prof, "zones": zt}, figures,
                              summary(sim), self.stopped_by, document=document)


def segregation_index(m: dict) -> float:
    """(CR_toe − CR_top) / CR_mix (-): the coarse-ratio contrast between toe and top relative
    to the mix (0: none; > 0: coarse stones at the toe, fines at the top)."""
    z = m["zones"]
    return (z["toe"]["coarse_ratio"] - z["top"]["coarse_ratio"]) / m["mix_coarse_ratio"]


def _d50(sizes, masses) -> float:
    o = np.argsort(sizes)
    c = np.cumsum(np.asarray(masses)[o])
    return float(np.asarray(sizes)[o][np.searchsorted(c, 0.5 * c[-1])])


def _profile_plot(rc, h, fit, R, cfg):
    def make():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(6.4, 4.0))
        ax = fig.add_subplot()
        for k in range(h.shape[0]):
            ax.plot(1e3 * rc, 1e3 * h[k], ".", color="0.6", ms=3, label="sectors" if k == 0 else None)
        seen = np.isfinite(h).sum(axis=0)
        mean = np.where(seen > 0, np.nansum(h, axis=0) / np.maximum(seen, 1), np.nan)
        ax.plot(1e3 * rc, 1e3 * mean, "-", color="tab:blue", label="mean profile")
        if math.isfinite(fit["angle_deg"]):
            lo, hi = cfg["fit_range"]
            x = np.array([lo, hi]) * R
            ax.plot(1e3 * x, 1e3 * (fit["intercept"] + fit["slope"] * x), "-", color="tab:red", lw=2,
                    label=f"fit: {fit['angle_deg']:.1f}° ± {fit['stderr_deg']:.1f}°")
        ax.axvline(1e3 * R, color="0.4", ls="--", lw=1, label="pile radius R")
        ax.set_xlabel("radius r (mm)")
        ax.set_ylabel("surface height (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        return fig
    return make


def _zone_plot(gradation, cut, m):
    def make():
        from protocols.gradation import gradation_figure
        fig = gradation_figure(gradation, cut, title=f"{gradation.name}: the pile's zones (% of the particles' mass)")
        ax = fig.axes[0]
        x = gradation.sieves_mm
        for name, style in zip(("mix",) + pm.ZONES, ("k-", "^-", "s-", "o-")):
            p = np.asarray(m["mix_passing_percent"] if name == "mix" else m["zones"][name]["passing_percent"], float)
            ok = np.isfinite(p)
            ax.plot(x[ok], p[ok], style, ms=4, lw=1, label=name if name == "mix" else
                    f"{name} (coarse {100 * m['zones'][name]['coarse_ratio']:.0f} %)")
        ax.legend(fontsize="small", loc="upper left")
        return fig
    return make


def _history_plot(hist: Table):
    return line_plot(hist, "time", ["lacey_index", "coarse_ratio_top", "coarse_ratio_middle", "coarse_ratio_toe"],
                     "time (s)", "index (-)", "segregation as the pile grows")


# ---------------------------------------------------------------------------------------
# `mastic run pile`
# ---------------------------------------------------------------------------------------

#: the embedded default of `mastic run pile` (no CONFIG): 1 kg of SMA-13 above 4.75 mm fed
#: at 0.5 kg/s from 0.2 m, dry; a few minutes on two cores. A small pile: the hopper's burst
#: (kind = "hopper") flattens it (README), the stream builds a cone
DEFAULT_CONFIG = """\
seed = 1
[gradation]
name = "SMA-13"
cut_size = 0.00475        # m: finer aggregate is mastic
[feed]
kind = "rate"             # or "hopper"
mass = 1.0                # kg of particles
drop_height = 0.2         # m, spout above the floor
mass_rate = 0.5           # kg/s
[binder]
binder_content_percent = 0.0
[materials.aggregate]
friction = 0.5
rolling_friction = 0.3    # spheres standing for angular stones
"""


class PileDocument:
    """A whole `mastic run pile` config (the sections of ``PileTest``), validated on
    construction, before Taichi starts; ``run(progress)`` runs the test."""

    def __init__(self, doc: dict, base_dir: str | None = None):
        test = PileTest.__new__(PileTest)
        test.base_dir = base_dir
        test.__init__(doc)
        self.test = test
        self.config = test.config

    def run(self, progress=None) -> ProtocolResult:
        return self.test.run(progress=progress)
