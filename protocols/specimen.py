"""Virtual specimens: a particle cloud in a mould, compacted by a servo-controlled platen.

``Specimen`` is a protocol (``protocols.base``): its config is a TOML document of sections
(``seed``, ``[mould]``, ``[gradation]``, ``[mix]``, ``[particles]``, ``[mastic]``,
``[compaction]``; ``Specimen.reference()`` lists every key with its unit), and a run

1. samples the stones above the cut size from the gradation by mass
   (``protocols.gradation``) or takes the diameters given (``particles.diameters``);
2. places them without overlap, largest first, in the mould extended upwards until they
   fill ``compaction.cloud_fraction`` of it (random sequential addition, ``dem.generate``);
3. lets them settle under gravity with the platen parked at the top of the extension;
4. drives the top platen down with the wall servo (PFC's rule, ``dem.walls.servo``) at the
   compaction stress until it reaches the height h = V_s / (A φ) that gives the target
   coarse-particle volume fraction φ (``target_coarse_fraction``, volumetrics.md), then
   holds it there;
5. ends when the platen holds that height and both the mean unbalanced-force ratio and the
   specific kinetic energy are below their limits.

With mastic (``[mastic] model`` "burgers" or "parallel", ``protocols.mastic``) the stones
are compacted as if coated (radius + the compaction film); the specimen file then holds
the true radii and the links: the pairs of stones whose films meet.

Affordability: density scaling. Every stone's density is multiplied by
``compaction.density_scaling`` (f), gravity is left as it is. The critical time step grows
by √f; a quasi-static packing does not depend on the stones' mass (free fall, restitution
and friction are mass-independent), only the self-weight stress grows f-fold, which for
stiff stones is a relative overlap of (f ρ g h / E)^(2/3) (1e-4 at f = 100). The test
(tests/test_specimen.py) measures that the result is the same with and without it.

Volumetrics are computed from exact solid volumes (a sphere's 4/3 π r³), the DEM porosity by
``Simulation.measure`` (a jittered lattice, overlaps counted once). Particles that end outside
the mould are a failure (``SpecimenError``), never deleted.

Units: SI throughout (m, kg, s, Pa, J); sieve sizes in mm and passing in percent where the
standards state them so (``sieves_mm``, ``passing_percent``).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from dem.errors import ConfigError, MasticError
from dem.npzfile import read_npz
from dem.scenefile import Key, key_lines, validate_table
from protocols.base import Protocol, ProtocolResult, Steps, Table, When, line_plot

__all__ = ["Specimen", "SpecimenError", "Mould", "SECTIONS", "MOULD_PRESETS", "FORMAT", "FORMAT_VERSION",
           "place_cloud", "sphere_volumes", "load_specimen", "specimen_into_builder",
           "report"]

FORMAT = "mastic-specimen"
#: arrays of a clump template in a specimen file (``template<k>_<field>``)
TEMPLATE_FIELDS = ("centres", "radii", "volume", "principal_moments", "vertices", "faces")
FORMAT_VERSION = 1

#: mould presets: diameter × height (m) of the usual laboratory cylinders
MOULD_PRESETS = {
    "d100h150": (0.100, 0.150),        # triaxial / uniaxial penetration (Ø100 × 150 mm)
    "d150h150": (0.150, 0.150),        # Superpave gyratory (Ø150 × 150 mm)
    "marshall": (0.1016, 0.0635),      # Marshall (Ø101.6 × 63.5 mm)
}

def _sections() -> dict:
    from protocols.gradation import GRADATION_KEYS
    from protocols.volumetrics import MIX_KEYS
    return {**SECTIONS, "gradation": GRADATION_KEYS, "mix": MIX_KEYS}


#: the specimen's own sections; [gradation] and [mix] are those of protocols.gradation and
#: protocols.volumetrics (``_sections()`` has them all)
SECTIONS: dict[str, dict[str, Key]] = {
    "": {
        "seed": Key("int", 1, "-", "random seed of the sampling and the cloud", min=0),
        "deterministic": Key("bool", False, "-", "one CPU thread: the same seed gives a bit-identical specimen"),
    },
    "mould": {
        "shape": Key("str", "cylinder", "-", "mould shape", ("cylinder", "prism")),
        "preset": Key("str", "", "-", "a standard cylinder (overrides diameter and height): "
                      + ", ".join(f"{k} (Ø{d * 1e3:g} × {h * 1e3:g} mm)" for k, (d, h) in MOULD_PRESETS.items()),
                      ("",) + tuple(MOULD_PRESETS)),
        "diameter": Key("float", 0.100, "m", "inner diameter of a cylinder mould", min=0.0, min_open=True),
        "height": Key("float", 0.150, "m", "height of the compacted specimen", min=0.0, min_open=True),
        "length": Key("float", 0.300, "m", "inner length of a prism mould (x)", min=0.0, min_open=True),
        "width": Key("float", 0.100, "m", "inner width of a prism mould (y)", min=0.0, min_open=True),
    },
    "particles": {
        "shape": Key("str", "sphere", "-", "stone shape: spheres, or rigid clumps of random convex polyhedra or "
                     "ellipsoids (shapes), sized by the sieve criterion of shapes.sieve", ("sphere", "polyhedron",
                                                                                           "ellipsoid")),
        "templates": Key("int", 3, "-", "number of different clump shapes, drawn from the seed", min=1),
        "n_vertices": Key("int", 14, "-", "vertices of a random polyhedron", min=4),
        "elongation": Key("float", 0.7, "-", "Zingg ratio I/L of the clump shapes", min=0.0, max=1.0, min_open=True),
        "flatness": Key("float", 0.7, "-", "Zingg ratio S/I of the clump shapes", min=0.0, max=1.0, min_open=True),
        "spheres_per_clump": Key("int", 8, "-", "member spheres filling each clump shape", min=1),
        "route": Key("str", "direct", "-", "direct: clumps placed in the cloud; replace: a compacted sphere specimen "
                     "whose balls are then replaced by clumps (protocols.replacement)", ("direct", "replace")),
        "replace_by": Key("str", "volume", "-", "route replace: each clump gets its ball's volume (the default: "
                          "keeps the compacted coarse fraction and volumetrics; sieve sizes shift finer) or its "
                          "sieve size (keeps the gradation)", ("volume", "sieve_size")),
        "youngs_modulus": Key("float", 5.5e10, "Pa", "Young's modulus of the stones (limestone ≈ 50–70 GPa)",
                              min=0.0, min_open=True),
        "poisson_ratio": Key("float", 0.25, "-", "Poisson's ratio of the stones", min=-1.0, max=0.5, min_open=True),
        "friction": Key("float", 0.5, "-", "stone–stone friction coefficient", min=0.0),
        "restitution": Key("float", 0.5, "-", "coefficient of restitution of stone impacts", min=0.0, max=1.0,
                           min_open=True),
        "wall_friction": Key("float", 0.3, "-", "stone–mould friction coefficient", min=0.0),
        "rolling_friction": Key("float", 0.2, "-", "rolling resistance μr of the stones: spheres that stand "
                                "for angular stones do not roll freely (PFC rrlinear)", min=0.0),
    },
    "mastic": None,                   # protocols.mastic.MASTIC_KEYS (filled in below)
    "compaction": {
        "target_coarse_fraction": Key("float", None, "-", "coarse-particle volume fraction to compact to "
                                      "(default: from the mix, volumetrics.md)", min=0.0, max=1.0, min_open=True),
        "max_coarse_fraction": Key("float", 0.64, "-", "the densest fraction a target may ask for (random close "
                                   "packing of spheres)", min=0.0, max=1.0, min_open=True),
        "stress": Key("float", 6.0e5, "Pa", "platen stress of the servo (600 kPa: the Superpave gyratory "
                      "compactor)", min=0.0, min_open=True),
        "gain": Key("float", 0.5, "-", "servo gain α (PFC: 0.5–0.8)", min=0.0, max=1.0, min_open=True),
        "max_speed": Key("float", 0.2, "m/s", "fastest platen speed", min=0.0, min_open=True),
        "servo_every": Key("int", 10, "-", "steps between servo updates and checks", min=1),
        "cloud_fraction": Key("float", 0.25, "-", "solid fraction of the extended mould the cloud fills",
                              min=0.0, max=0.35, min_open=True),
        "density_scaling": Key("float", 100.0, "-", "factor on the stones' density (mass scaling for "
                               "quasi-static compaction; 1: none)", min=1.0),
        "local_damping": Key("float", 0.3, "-", "PFC local damping α", min=0.0, max=0.95),
        "safety": Key("float", 0.2, "-", "fraction of the critical time step", min=0.0, max=1.0, min_open=True),
        "height_tolerance": Key("float", 1.0e-4, "-", "platen height error allowed, relative to the target", min=0.0,
                                min_open=True),
        "unbalanced_ratio_limit": Key("float", 1.0e-2, "-", "mean unbalanced force over mean contact force",
                                      min=0.0, min_open=True),
        "kinetic_energy_limit": Key("float", 1.0e-5, "J/kg", "kinetic energy per kilogram of stone",
                                    min=0.0, min_open=True),
        "settle_time": Key("float", 1.0, "s", "longest gravity settle before the platen moves", min=0.0),
        "max_steps": Key("int", 2_000_000, "-", "steps after which the run ends unfinished (a failure)", min=1),
    },
}


from protocols.mastic import MASTIC_KEYS  # noqa: E402  (no Taichi: a light import)

SECTIONS["mastic"] = MASTIC_KEYS


class SpecimenError(MasticError):
    """A specimen could not be made as asked (stones outside the mould, target not reached)."""


# ---------------------------------------------------------------------------------------
# Mould and volumetrics
# ---------------------------------------------------------------------------------------

@dataclass
class Mould:
    """A mould: ``shape`` "cylinder" (``diameter``) or "prism" (``length`` × ``width``), the
    compacted ``height``; base at z = 0, axis z, centred on x = y = 0. Lengths in m."""
    shape: str
    height: float
    diameter: float = 0.0
    length: float = 0.0
    width: float = 0.0

    @property
    def area(self) -> float:
        """Plan area (m²)."""
        return math.pi * self.diameter ** 2 / 4 if self.shape == "cylinder" else self.length * self.width

    @property
    def volume(self) -> float:
        """Volume up to ``height`` (m³)."""
        return self.area * self.height

    @property
    def narrowest(self) -> float:
        """The smallest plan dimension (m)."""
        return self.diameter if self.shape == "cylinder" else min(self.length, self.width)

    def penetration(self, centres: np.ndarray, radii: np.ndarray, height: float) -> np.ndarray:
        """How far (m) each sphere (centres m, radii m) reaches beyond the mould's walls up to
        ``height`` (m): its largest overlap with the base, the platen or the side (< 0: clear
        of them all)."""
        c = np.asarray(centres, float).reshape(-1, 3)
        r = np.asarray(radii, float)
        depth = np.maximum(r - c[:, 2], c[:, 2] + r - height)
        if self.shape == "cylinder":
            return np.maximum(depth, np.hypot(c[:, 0], c[:, 1]) + r - 0.5 * self.diameter)
        return np.maximum(depth, np.maximum(np.abs(c[:, 0]) + r - 0.5 * self.length,
                                            np.abs(c[:, 1]) + r - 0.5 * self.width))

    def describe(self) -> str:
        if self.shape == "cylinder":
            return f"Ø{self.diameter * 1e3:g} × {self.height * 1e3:g} mm cylinder"
        return f"{self.length * 1e3:g} × {self.width * 1e3:g} × {self.height * 1e3:g} mm prism"


def mould_of(cfg: dict) -> Mould:
    """The mould of a resolved ``[mould]`` section (a preset fixes diameter and height)."""
    if cfg["preset"]:
        if cfg["shape"] != "cylinder":
            raise ConfigError("mould.preset", cfg["preset"], 'presets are cylinders; use shape = "cylinder"')
        d, h = MOULD_PRESETS[cfg["preset"]]
        return Mould("cylinder", h, diameter=d)
    if cfg["shape"] == "cylinder":
        return Mould("cylinder", cfg["height"], diameter=cfg["diameter"])
    return Mould("prism", cfg["height"], length=cfg["length"], width=cfg["width"])


def sphere_volumes(diameters) -> np.ndarray:
    """Solid volume (m³) of spheres of ``diameters`` (m)."""
    d = np.asarray(diameters, float)
    return math.pi / 6.0 * d ** 3


def place_cloud(radii, mould: Mould, height: float, seed: int) -> np.ndarray:
    """Centres (m) of spheres of ``radii`` (m, placed largest first) without overlap in the
    mould extended to ``height`` (m), by random sequential addition (``dem.generate``)."""
    from dem import generate
    radii = np.asarray(radii, float)
    order = np.argsort(-radii, kind="stable")
    where = "compaction.cloud_fraction"
    try:
        if mould.shape == "cylinder":
            c = {"count": len(radii), "radius_min": float(radii.min()), "radius_max": float(radii.max()),
                 "seed": int(seed), "shape": "cylinder", "center": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
                 "radius": 0.5 * mould.diameter, "length": height}
            _, placed = generate.cloud(c, where, radii=radii[order], max_attempts=2000)
        else:
            lo = [-0.5 * mould.length, -0.5 * mould.width, 0.0]
            hi = [0.5 * mould.length, 0.5 * mould.width, height]
            placed = generate.scatter_in_box(radii[order], lo, hi, np.random.default_rng(seed))
    except ConfigError as err:
        raise ConfigError(where, None, f"the cloud does not fit in the extended mould ({err.allowed}); "
                          "lower compaction.cloud_fraction") from None
    out = np.empty((len(radii), 3))
    out[order] = placed
    return out


# ---------------------------------------------------------------------------------------
# Config
# ---------------------------------------------------------------------------------------

def validate_config(raw: dict, base_dir: str | None = None) -> tuple[dict, object, object]:
    """A specimen config (the TOML document) checked section by section, defaults filled
    in: (config, the ``Gradation``, the ``Mix``). A bad key is a one-line ``ConfigError``
    naming ``<section>.<key>``; a gradation file named relatively is looked for in
    ``base_dir``."""
    from protocols.gradation import gradation_from_config
    from protocols.volumetrics import mix_from_config
    if not isinstance(raw, dict):
        raise ConfigError("specimen", raw, "must be a TOML document")
    sections = _sections()
    for k, v in raw.items():
        if isinstance(v, dict) and k not in sections:
            raise ConfigError(k, "…", "unknown table; allowed: " + ", ".join(f"[{s}]" for s in sections if s))
        if not isinstance(v, dict) and k not in SECTIONS[""]:
            raise ConfigError(k, v, "unknown key; allowed: " + ", ".join(SECTIONS[""])
                              + " and the tables " + ", ".join(f"[{s}]" for s in sections if s))
    out = validate_table(SECTIONS[""], {k: v for k, v in raw.items() if not isinstance(v, dict)}, "specimen")
    for sec in ("mould", "particles", "mastic", "compaction"):
        out[sec] = validate_table(SECTIONS[sec], raw.get(sec, {}), sec)
    grad, out["gradation"] = gradation_from_config(raw.get("gradation", {"name": "AC-13"}), base_dir=base_dir)
    mix, out["mix"] = mix_from_config(raw.get("mix", {}))
    return out, grad, mix


# ---------------------------------------------------------------------------------------
# The protocol
# ---------------------------------------------------------------------------------------

class Specimen(Protocol):
    """Make a compacted specimen (see the module doc). ``Specimen(config)``: the config
    document as a dict (sections as sub-dicts), ``Specimen.from_toml(path)`` from a file."""

    name = "specimen"
    keys: dict = {}                  # sectioned: see SECTIONS
    chunk_steps = 2000

    def __init__(self, config: dict | None = None, **overrides):
        super().__init__(config, **overrides)
        self.phase = "settle"
        self.failure = ""
        self.servo = None
        self._stalls = 0

    # ---- config ------------------------------------------------------------------------
    base_dir: str | None = None      # the config file's folder (gradation files named relatively)

    def validate(self, raw: dict) -> dict:
        cfg, self.gradation, self.mix = validate_config(raw, self.base_dir)
        self.check(cfg)
        return cfg

    def configure(self, values: dict) -> None:
        merged = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.config.items()}
        for k, v in values.items():
            if isinstance(v, dict):
                merged.setdefault(k, {}).update(v)
            else:
                merged[k] = v
        self.config = self.validate(merged)

    @classmethod
    def from_toml(cls, path: str, **kwargs) -> "Specimen":
        """A specimen config file (the sections at the top level, or under ``[specimen]`` as a
        run directory's config.toml writes them)."""
        from dem.scenefile import load_toml
        doc = load_toml(path)
        if set(doc) == {cls.name}:
            doc = doc[cls.name]
        proto = cls.__new__(cls)
        proto.base_dir = os.path.dirname(os.path.abspath(path))
        proto.__init__(doc, **kwargs)
        return proto

    @classmethod
    def reference(cls) -> str:
        lines = []
        for sec, schema in _sections().items():
            if sec:
                lines.append(f"[{sec}]")
            lines += key_lines(schema)
        return "\n".join(lines)

    def check(self, cfg: dict) -> None:
        """Everything that can be known before the dynamics: the stones' sizes, the mould
        against the largest stone, the target fraction. Sets ``self.plan``."""
        from protocols.replacement import prepare
        self.plan = plan(cfg, self.gradation, self.mix)
        self.plan["replacement"] = prepare(cfg, self.plan)

    # ---- scene -------------------------------------------------------------------------
    def build(self):
        from dem import Material, SceneBuilder, Settings, Simulation
        from dem.history import History, Recorder
        c, p = self.config, self.plan
        comp, part = c["compaction"], c["particles"]
        mould = p["mould"]
        b = SceneBuilder()
        b.add_material(Material("stone", model="hertz", density=c["mix"]["aggregate_density"] * comp["density_scaling"],
                                youngs_modulus=part["youngs_modulus"], poisson_ratio=part["poisson_ratio"],
                                friction=part["friction"], restitution=part["restitution"],
                                rolling_friction=part["rolling_friction"]))
        # the mould is steel; its friction with the stones is the pair's own
        b.add_material(Material("steel", model="hertz", youngs_modulus=2.0e11, poisson_ratio=0.3,
                                friction=part["wall_friction"], restitution=part["restitution"]))
        b.set_pair("stone", "steel", friction=part["wall_friction"])
        cl = p["clumps"]
        if cl is None:
            b.add_balls(0.5 * p["diameters"] + p["mastic"]["compaction_film"], p["centres"], material="stone")
        else:
            from dem.clumps import random_quaternions
            quats = cl.get("orientation", random_quaternions(len(p["centres"]), np.random.default_rng([c["seed"], 3])))
            for x, q, w, sc in zip(p["centres"], quats, cl["which"], cl["scale"]):
                b.add_clump(cl["templates"][w], x, q, material="stone", scale=float(sc))
        top = p.get("platen_height", p["cloud_height"])     # a replacement's scene: the compacted height
        b.add_plane([0, 0, 0], [0, 0, 1], "steel", name="base")
        b.add_plane([0, 0, top], [0, 0, -1], "steel", name="platen")
        if mould.shape == "cylinder":
            # one radius of margin above the platen's start: the rim edge never meets a stone
            b.add_cylinder([0, 0, 0], [0, 0, 1], 0.5 * mould.diameter, "steel", inside=True,
                           length=top * 1.05, name="mould")
        else:
            hl, hw = 0.5 * mould.length, 0.5 * mould.width
            for name, pt, n in (("x-", [-hl, 0, 0], [1, 0, 0]), ("x+", [hl, 0, 0], [-1, 0, 0]),
                                ("y-", [0, -hw, 0], [0, 1, 0]), ("y+", [0, hw, 0], [0, -1, 0])):
                b.add_plane(pt, n, "steel", name=f"mould{name}")
        settings = Settings(dt="auto", safety=comp["safety"], gravity=(0.0, 0.0, -9.81),
                            local_damping=comp["local_damping"], deterministic=c["deterministic"],
                            **p.get("settings", {}))     # a replacement's scene starts overlapped
        sim = Simulation(b.finalize(), settings)
        self.mass = p["solid_volume"] * c["mix"]["aggregate_density"] * comp["density_scaling"]     # kg
        self._figures = {}
        recs = [Recorder("compaction:height", ["compaction:height"], lambda s: [self.height(s)]),
                Recorder("compaction:platen_stress", ["compaction:platen_stress"], lambda s: [self.platen_stress(s)]),
                Recorder("compaction:coarse_fraction", ["compaction:coarse_fraction"],
                         lambda s: [p["solid_volume"] / (mould.area * self.height(s))]),
                Recorder("compaction:unbalanced_ratio", ["compaction:unbalanced_ratio"],
                         lambda s: [self.unbalanced_ratio(s)]),
                Recorder("compaction:kinetic_energy", ["compaction:kinetic_energy"],
                         lambda s: [self.specific_kinetic_energy(s)])]
        sim.history = History(recs, max(1, comp["servo_every"] * 20))
        sim.history.take(sim)
        self.phase, self.failure, self.servo = "settle", "", None
        return sim

    # ---- readings ----------------------------------------------------------------------
    def height(self, sim) -> float:
        """Platen height above the base (m)."""
        return float(sim.walls["platen"].position[2])

    def platen_stress(self, sim) -> float:
        """Stress the stones press the platen with (Pa, compression positive)."""
        return float(sim.walls["platen"].force[2]) / self.plan["mould"].area

    def unbalanced_ratio(self, sim) -> float:
        """Mean unbalanced force (contacts and gravity) on a stone over the mean contact
        force (-); inf with no contact. A clump is one stone (``Simulation.unbalanced_force_ratio``)."""
        return sim.unbalanced_force_ratio()

    def stone_centres(self, sim) -> np.ndarray:
        """Centres (m) of the stones: balls, or clumps' centroids."""
        if sim.model.n_clumps:
            return sim.snapshot(what=("clumps",))["clumps"]["position"]
        return sim.snapshot(what=("balls",))["balls"]["position"]

    def specific_kinetic_energy(self, sim) -> float:
        """Kinetic energy of the stones per kilogram (J/kg)."""
        return float(sim._read("ke", sim.engine.kinetic_energy)) / self.mass

    # ---- driving -----------------------------------------------------------------------
    def settled(self, sim) -> bool:
        comp = self.config["compaction"]
        return (self.specific_kinetic_energy(sim) < comp["kinetic_energy_limit"]
                and self.unbalanced_ratio(sim) < comp["unbalanced_ratio_limit"])

    def advance(self, sim, steps: int, callback=None, callback_every: int = 100) -> None:
        """Up to ``steps`` steps of the current phase: settle (gravity, platen parked) →
        approach (the platen, touching nothing, moved to one skin above the bed) → press
        (the servo at the compaction stress) → land (the last move onto the target height)
        → hold (platen fixed until the stones are at rest)."""
        comp, target = self.config["compaction"], self.plan["target_height"]
        platen = sim.walls["platen"]
        every = comp["servo_every"]
        if self.phase == "settle":
            sim.run(steps=min(steps, 10 * every))
            if self.settled(sim) or sim.time >= comp["settle_time"]:
                self.phase = "approach"
        elif self.phase == "approach":
            # nothing touches the platen above the bed: it travels there at a quarter skin a
            # step (a rebuild follows each skin of travel), far faster than a servo may
            b = sim.snapshot(what=("balls",))["balls"]
            stop = max(target, float(np.max(b["position"][:, 2] + b["radius"])) + sim.skin)
            gap = self.height(sim) - stop
            if gap > 0:
                n = int(math.ceil(gap / (0.25 * sim.skin)))
                sim.set_wall_velocity("platen", [0.0, 0.0, -gap / (n * sim.dt)])
                sim.run(steps=n)
                sim.set_wall_velocity("platen", [0.0, 0.0, 0.0])
            self.phase = "press"
            self.servo = platen.servo(stress=comp["stress"], area=self.plan["mould"].area, gain=comp["gain"],
                                      max_speed=comp["max_speed"], every=every)
            self._stalls = 0
        elif self.phase == "press":
            h = self.height(sim)
            # steps the platen cannot reach the target in, even at its top speed
            safe = int((h - target) / (comp["max_speed"] * sim.dt)) // every * every - every
            if safe >= every:
                sim.run(steps=min(steps, safe))
                return
            sim.run(steps=every)
            h = self.height(sim)
            reach = abs(self.servo.speed) * every * sim.dt
            if h - target <= reach:
                # the last move lands the platen on the target height in one servo period
                self.servo.stop()
                self.servo = None
                sim.set_wall_velocity("platen", [0.0, 0.0, -(h - target) / (every * sim.dt)])
                sim.run(steps=every)
                sim.set_wall_velocity("platen", [0.0, 0.0, 0.0])
                self.phase = "hold"
            elif abs(self.servo.error) < 1e-2 and abs(self.servo.speed) < 1e-3 * comp["max_speed"]:
                self._stalls += 1
                if self._stalls > 50:
                    frac = self.plan["solid_volume"] / (self.plan["mould"].area * h)
                    self.failure = (f"the platen stalled at {h * 1e3:.2f} mm under {comp['stress']:g} Pa: the "
                                    f"stones pack to a coarse fraction of {frac:.4f} at most, below the target "
                                    f"{self.plan['target_coarse_fraction']:.4f} (compaction.target_coarse_fraction"
                                    " or a higher compaction.stress)")
            else:
                self._stalls = 0
        else:
            sim.run(steps=min(steps, 10 * every))

    def finished(self, sim) -> bool:
        if self.failure:
            return True
        tol = self.config["compaction"]["height_tolerance"] * self.plan["target_height"]
        return (self.phase == "hold" and abs(self.height(sim) - self.plan["target_height"]) <= tol
                and self.settled(sim))

    def stop_criteria(self):
        return [When(self.finished, "platen at the target height, stones at rest"),
                Steps(self.config["compaction"]["max_steps"])]

    def run(self, progress=None, stop=None, chunk=None) -> "ProtocolResult":
        res = super().run(progress, stop, chunk)
        if self.failure:
            raise SpecimenError(f"specimen: {self.failure}")
        if not self.finished(self.sim):
            raise SpecimenError(f"specimen: not compacted within compaction.max_steps = "
                                f"{self.config['compaction']['max_steps']} (phase {self.phase}, platen at "
                                f"{self.height(self.sim) * 1e3:.3f} mm of {self.plan['target_height'] * 1e3:.3f} mm); "
                                "raise max_steps or the limits")
        if self.plan["replacement"] is not None and not self.sim.model.n_clumps:
            from protocols.replacement import replace_and_relax
            res = replace_and_relax(self, progress, stop, chunk)
        x = self.stone_centres(self.sim)
        mould = self.plan["mould"]
        # a stone pressed into a wall touches it; one whose centre is beyond a wall has left
        out = mould.penetration(x, np.zeros(len(x)), self.height(self.sim)) > 0
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise SpecimenError(f"specimen: {int(out.sum())} stones ended outside the mould (stone {i}'s centre at "
                                f"{np.round(x[i] * 1e3, 2).tolist()} mm); they are not deleted: "
                                "lower compaction.max_speed or raise max_steps")
        return res

    # ---- results -----------------------------------------------------------------------
    def specimen_data(self, sim) -> dict:
        """Arrays and header of the finished specimen (see ``write_specimen``)."""
        if not sim.model.n_clumps:
            b = sim.snapshot(what=("balls",))["balls"]
            # the true radii (the compaction film was a coat) and the links between them
            r = 0.5 * self.plan["diameters"]
            out = {"header": self.header(sim), "position": b["position"], "radius": r}
            if self.plan["mastic"]["model"] != "none":
                out["link_pairs"] = self.links(b["position"])
            return out
        cl, ca = self.plan["clumps"], sim.snapshot(what=("clumps",))["clumps"]
        out = {"header": self.header(sim), "position": ca["position"], "radius": 0.5 * self.plan["diameters"],
               # the plan's template of each stone (the builder numbers templates by first use)
               "orientation": ca["orientation"], "scale": ca["scale"], "template": cl["which"]}
        for k, t in enumerate(cl["templates"]):
            for f in TEMPLATE_FIELDS:
                out[f"template{k}_{f}"] = np.asarray(getattr(t, f), float if f != "faces" else np.int64)
        return out

    def links(self, position) -> np.ndarray:
        """(P, 2) stones joined by mastic: surface gap of the true spheres ≤ the link gap."""
        from protocols.mastic import link_pairs
        return link_pairs(position, 0.5 * self.plan["diameters"], self.plan["mastic"]["link_gap"])

    def mastic_figures(self, sim) -> dict:
        """The ``[mastic]`` figures of the specimen now: model, film thicknesses (m), mastic
        volume (m³), stones' surface (m²), link gap (m), links and links per stone."""
        m = dict(self.plan["mastic"])
        if m["model"] != "none" and not sim.model.n_clumps:
            n = len(self.links(sim.snapshot(what=("balls",))["balls"]["position"]))
            m.update({"links": n, "links_per_stone": 2.0 * n / len(self.plan["diameters"])})
        return m

    def volumetrics(self, sim) -> dict:
        """Volumetrics of the specimen now (``protocols.volumetrics.specimen_volumetrics``):
        the stones' exact solid volume over the mould volume below the platen, and the DEM
        porosity (``Simulation.measure``: a jittered lattice, overlaps counted once)."""
        from protocols.volumetrics import specimen_volumetrics
        mould, p = self.plan["mould"], self.plan
        h = self.height(sim)
        # rigid stones keep their volume: the spheres' 4/3 π r³, the clumps' true shapes
        vol = specimen_volumetrics(p["solid_volume"], mould.area * h, p["mix"], p["passing_at_cut"])
        m = sim.measure(mould_region(mould, h))
        if p["mastic"]["compaction_film"] > 0:
            # the scene's stones are coated: its porosity is the coated stones'; the true
            # spheres, a film apart, do not overlap, so theirs is exact
            vol["coated_porosity"] = float(m["porosity"])
            m = {**m, "porosity": 1.0 - vol["coarse_volume_fraction"]}
        vol.update({"target_coarse_volume_fraction": p["target_coarse_fraction"], "dem_porosity": float(m["porosity"]),
                    "coordination_number": float(m["coordination_number"]), "height": h})
        return vol

    def header(self, sim) -> dict:
        from dem.rundir import versions
        c, p = self.config, self.plan
        vol = self.volumetrics(sim)
        return {"format": FORMAT, "format_version": FORMAT_VERSION, "seed": c["seed"],
                "gradation": p["gradation"], "mix": c["mix"],
                "mould": {"shape": p["mould"].shape, "diameter": p["mould"].diameter, "length": p["mould"].length,
                          "width": p["mould"].width, "height": vol["height"]},
                "particles": {"shape": c["particles"]["shape"], "count": int(len(p["diameters"])),
                              "templates": [] if p["clumps"] is None else [
                                  {"n_spheres": int(t.n_spheres), "volume": float(t.volume), "sieve_size": float(sv),
                                   "source": t.source} for t, sv in zip(p["clumps"]["templates"], p["clumps"]["sieve"])]},
                "density_scaling": c["compaction"]["density_scaling"],
                "mastic": {"params": c["mastic"], **self.mastic_figures(sim)},
                "volumetrics": vol, "max_overlap_ratio": self.max_overlap_ratio(sim), "software": versions()}

    def summarize(self, sim) -> dict:
        p = self.plan
        vol = self.volumetrics(sim)
        c = sim.contact_figures()
        b = sim.snapshot(what=("balls",))["balls"]
        return {**figures(p["gradation"], vol, len(p["diameters"]), self.max_overlap_ratio(sim)),
                "target_coarse_volume_fraction": p["target_coarse_fraction"],
                "dem_porosity": vol["dem_porosity"], "coordination_number": vol["coordination_number"],
                "height": vol["height"],
                "target_height": p["target_height"], "bed_height": float(np.max(b["position"][:, 2] + b["radius"])),
                "platen_stress": self.platen_stress(sim), "unbalanced_ratio": self.unbalanced_ratio(sim),
                "kinetic_energy_per_kg": self.specific_kinetic_energy(sim), "contacts": c["count"],
                "scaling": {"kind": "density", "factor": self.config["compaction"]["density_scaling"]},
                "mastic": self.mastic_figures(sim),
                **(p["replacement"] or {}).get("figures", {})}

    def max_overlap_ratio(self, sim) -> float:
        """Largest overlap of two stones over the smaller radius, or of a stone with a wall
        over its radius (-)."""
        b = sim.snapshot(what=("balls",))["balls"]
        x, r = b["position"], b["radius"]
        worst = float(np.max(self.plan["mould"].penetration(x, r, self.height(sim)) / r))
        c = sim.snapshot(what=("contacts",))["contacts"]
        pair = c["j"] >= 0
        if pair.any():
            i, j = c["i"][pair], c["j"][pair]
            delta = r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)
            worst = max(worst, float(np.max(delta / np.minimum(r[i], r[j]))))
        return max(worst, 0.0)

    def figures(self, sim) -> dict:
        hist = Table.from_history(sim.history)
        return {"compaction": compaction_plot(hist), "sieve": sieve_plot(self.plan["gradation"])}

    def result(self) -> ProtocolResult:
        res = super().result()
        res.files = {"specimen.npz": lambda path: write_specimen(path, self.specimen_data(self.sim))}
        return res


def mould_region(mould: Mould, height: float):
    """The mould up to ``height`` (m) as a measurement region."""
    from dem.measure import Region
    if mould.shape == "cylinder":
        return Region.cylinder([0, 0, 0], [0, 0, 1], 0.5 * mould.diameter, height, name="mould")
    return Region.box([-0.5 * mould.length, -0.5 * mould.width, 0.0], [0.5 * mould.length, 0.5 * mould.width, height],
                      name="mould")


def figures(gradation: dict, vol: dict, particles: int, max_overlap: float) -> dict:
    """The contract keys of result.json and ``report --json`` (issue 15)."""
    return {"sieves_mm": gradation["sieves_mm"], "passing_percent": gradation["passing_percent"],
            "target_passing_percent": gradation["target_passing_percent"],
            "coarse_volume_fraction": vol["coarse_volume_fraction"],
            "target_coarse_volume_fraction": vol.get("target_coarse_volume_fraction"),
            "air_voids_percent": vol["air_voids_percent"], "vma_percent": vol["vma_percent"],
            "vfa_percent": vol["vfa_percent"], "particles": int(particles), "max_overlap_ratio": float(max_overlap)}


def compaction_plot(hist: Table):
    """Height (mm), platen stress (kPa) and coarse fraction against time."""
    def make():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(6.5, 6.5))
        t = hist.column("time")
        axes = fig.subplots(3, 1, sharex=True)
        for ax, col, scale, label in ((axes[0], "compaction:height", 1e3, "platen height (mm)"),
                                      (axes[1], "compaction:platen_stress", 1e-3, "platen stress (kPa)"),
                                      (axes[2], "compaction:coarse_fraction", 1.0, "coarse fraction (-)")):
            ax.plot(t, hist.column(col) * scale, "-")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[2].set_xlabel("t (s)")
        fig.tight_layout()
        return fig
    return make


def sieve_plot(gradation: dict):
    """Passing (%) of the specimen and the target against the sieve size (log mm)."""
    table = Table.from_columns(sieve_mm=gradation["sieves_mm"], specimen=gradation["passing_percent"],
                               target=gradation["target_passing_percent"])

    def make():
        fig = line_plot(table, "sieve_mm", ["target", "specimen"], "sieve (mm)", "passing (%)", "sieve analysis",
                        {"target": "o--", "specimen": "s-"})()
        fig.axes[0].set_xscale("log")
        return fig
    return make


# ---------------------------------------------------------------------------------------
# Planning: sizes, mould check, target
# ---------------------------------------------------------------------------------------

def plan(cfg: dict, grad, mix) -> dict:
    """What a config asks for, before any dynamics: the mould, the target coarse fraction and
    height, the stones (diameters m, sampled by mass from the gradation ``grad`` for the
    ``mix``), their sieve analysis and their places in the cloud. Bad or infeasible input
    is a one-line ``ConfigError`` naming the key, the value and what is feasible."""
    from protocols.gradation import sample_by_mass, scaled_volume, sieve_analysis
    mould = mould_of(cfg["mould"])
    comp, cut = cfg["compaction"], cfg["gradation"]["cut_size"]
    largest = grad.fractions(cut)[0].upper             # m: no stone is bigger
    if not largest < mould.narrowest:
        key = "mould.diameter" if mould.shape == "cylinder" else ("mould.length" if mould.length <= mould.width
                                                                  else "mould.width")
        raise ConfigError(key, mould.narrowest, f"the mould is too small for the largest stone ({largest * 1e3:g} mm "
                          f"of {grad.name}); nearest feasible: more than {largest:g} m")
    if not largest < mould.height:
        raise ConfigError("mould.height", mould.height, f"the mould is too low for the largest stone "
                          f"({largest * 1e3:g} mm of {grad.name}); nearest feasible: more than {largest:g} m")
    p_cut = grad.passing_at(cut)
    fractions = mix.volume_fractions(p_cut, comp["max_coarse_fraction"])   # refuses an air-void target too low
    target = comp["target_coarse_fraction"] or fractions.coarse
    if target > comp["max_coarse_fraction"]:
        raise ConfigError("compaction.target_coarse_fraction", target, "is above what the stones can pack; nearest "
                          f"feasible: {comp['max_coarse_fraction']:g} (compaction.max_coarse_fraction)")
    part = cfg["particles"]
    clumps = None
    law = None
    if part["shape"] != "sphere" and part["route"] == "direct":
        clumps = clump_templates(part, cfg["seed"])
        # one volume law for the sampling: the templates' mean volume per sieve size cubed
        law = scaled_volume(float(np.mean(clumps["k"])), 1.0)
    sample = sample_by_mass(grad, cut, target * mould.volume * mix.aggregate_density, mix.aggregate_density,
                            **({} if law is None else {"volume": law}), law=cfg["gradation"]["size_law"],
                            seed=cfg["seed"])
    d = np.asarray(sample.sizes, float)                # sieve sizes (m): a sphere's is its diameter
    if clumps is None:
        volumes, reach = sphere_volumes(d), 0.5 * d
    else:
        which = np.random.default_rng([cfg["seed"], 1]).integers(len(clumps["templates"]), size=len(d))
        scale = d / clumps["sieve"][which]
        volumes = clumps["k"][which] * d ** 3
        reach = clumps["reach"][which] * scale
        clumps.update(which=which, scale=scale)
    solid = float(volumes.sum())
    target_height = solid / (mould.area * target)
    mastic = mastic_plan(cfg, clumps, 0.5 * d, mould.area * target_height, target, mix)
    reach = reach + mastic["compaction_film"]          # the coated stones are what the cloud places
    # the cloud places bounding spheres: their volume sets the extension
    cloud_height = max(float(sphere_volumes(2 * reach).sum()) / (mould.area * comp["cloud_fraction"]),
                       target_height * 1.05, 2.2 * float(reach.max()))
    centres = place_cloud(reach, mould, cloud_height, cfg["seed"])
    above = grad.sieves >= cut * (1.0 - 1e-9)          # below the cut the fines are mastic, not sieved
    passing = sieve_analysis(d, volumes * mix.aggregate_density, grad.sieves, sample.fines_mass, cut)
    gradation = {"name": grad.name, "source": grad.source, "cut_size": cut, "size_law": sample.law,
                 "criterion": "sphere diameter" if clumps is None else "shapes.sieve (ellipse)",
                 "passing_at_cut_percent": p_cut, "sieves_mm": [round(float(x) * 1e3, 9) for x in grad.sieves[above]],
                 "passing_percent": [float(x) for x in passing[above]],
                 "target_passing_percent": [float(x) for x in grad.passing[above]],
                 "fines_mass": sample.fines_mass}
    return {"mould": mould, "diameters": d, "centres": centres, "gradation": gradation, "mix": mix,
            "passing_at_cut": p_cut, "target_coarse_fraction": target, "solid_volume": solid,
            "target_height": target_height, "cloud_height": cloud_height, "clumps": clumps, "mastic": mastic}


def mastic_plan(cfg: dict, clumps, radii, volume: float, target: float, mix) -> dict:
    """The ``[mastic]`` of a plan: the mastic volume V_m = (1 − coarse − VV/100)·V (m³) of
    the specimen's ``volume`` V (m³) at the coarse fraction ``target``, the stones' surface
    S (m²), the film thickness t = V_m/S unless given (m), and the compaction film t_c
    (m, 0 without mastic or coated compaction; see ``protocols.mastic``)."""
    from protocols.mastic import coat_thickness, film_thickness
    m = cfg["mastic"]
    out = {"model": m["model"], "compaction_film": 0.0}
    if m["model"] == "none":
        return out
    if clumps is not None:
        raise ConfigError("mastic.model", m["model"], 'mastic links are made between sphere stones for now; use '
                          'particles.shape = "sphere" or mastic.model = "none"')
    fraction = 1.0 - target - mix.air_voids_percent / 100.0
    if fraction <= 0.0:
        raise ConfigError("mastic.model", m["model"], f"the specimen leaves no room for mastic (coarse fraction "
                          f"{target:.4g} + air voids {mix.air_voids_percent:g} % ≥ 1); lower "
                          "compaction.target_coarse_fraction or mix.air_voids_percent")
    out["mastic_volume"] = fraction * volume
    out["stone_surface"] = float(np.sum(4.0 * math.pi * np.asarray(radii, float) ** 2))
    out["volumetric_film_thickness"] = film_thickness(out["mastic_volume"], radii)
    out["film_thickness"] = m["film_thickness"] or out["volumetric_film_thickness"]
    if m["coated_compaction"]:
        out["compaction_film"] = min(out["film_thickness"], coat_thickness(radii, volume, m["coated_fraction"]))
    out["link_gap"] = m["link_gap_factor"] * (out["compaction_film"] if m["coated_compaction"]
                                              else out["film_thickness"])
    return out


def clump_templates(part: dict, seed: int) -> dict:
    """The clump shapes of ``[particles]``: ``templates`` random convex polyhedra or
    ellipsoids (Zingg ratios ``elongation``, ``flatness``), each filled with
    ``spheres_per_clump`` spheres (``shapes.fill_spheres``; mass properties of the true
    shape). Returns the templates, their sieve sizes (m, ``shapes.sieve_size``), volume per
    sieve size cubed k (-) and bounding radii (m)."""
    import shapes
    from dem.clumps import as_template
    rng = np.random.default_rng([seed, 2])
    out = {"templates": [], "sieve": [], "k": [], "reach": []}
    for t in range(part["templates"]):
        if part["shape"] == "polyhedron":
            mesh = shapes.random_polyhedron(part["n_vertices"], part["elongation"], part["flatness"], size=0.01,
                                            size_measure="sieve", rng=rng)
        else:
            b = part["elongation"]
            mesh = shapes.ellipsoid_mesh(1.0, b, b * part["flatness"], subdivisions=3)
            mesh.apply_scale(0.01 / shapes.sieve_size(mesh))
        tpl = shapes.fill_spheres(mesh, part["spheres_per_clump"], seed=int(rng.integers(2 ** 31)),
                                  source=f"specimen {part['shape']} {t}")
        sieve = shapes.sieve_size(tpl.mesh())
        out["templates"].append(tpl)
        out["sieve"].append(sieve)
        out["k"].append(tpl.volume / sieve ** 3)
        out["reach"].append(as_template(tpl).bounding_radius)
    for k in ("sieve", "k", "reach"):
        out[k] = np.asarray(out[k], float)
    return out


# ---------------------------------------------------------------------------------------
# The specimen file
# ---------------------------------------------------------------------------------------

def write_specimen(path: str, data: dict) -> None:
    """Write a specimen file (.npz, no pickles) atomically: ``header`` (a JSON text: format,
    format_version, seed, gradation, mix, mould, particles with templates, volumetrics,
    software), ``position`` (N,3) m and ``radius`` (N,) m of the stones (a clump's centroid
    and half its sieve size), and for clumps ``orientation`` (N,4) (w, x, y, z), ``scale``
    (N,), ``template`` (N,) and each template's arrays ``template<k>_<field>``."""
    from dem import atomic
    from dem.rundir import _plain
    header = json.dumps(_plain(data["header"]), allow_nan=True)
    arrays = {k: np.asarray(v) for k, v in data.items() if k != "header"}
    with atomic.replacing(path) as fh:
        np.savez(fh, header=np.array(header), **arrays)


def load_specimen(path: str) -> dict:
    """A specimen file read back: ``header`` (dict), ``position`` (N,3) m, ``radius`` (N,) m.
    Anything else (not a file, a pickle, another format or version) is a one-line
    ConfigError naming the file."""
    want = "expected a specimen.npz written by `mastic specimen make`"
    arrays = read_npz(path, "specimen", "specimen file", want)
    if "header" not in arrays or arrays["header"].dtype.kind != "U":
        raise ConfigError("specimen", str(path), f"not a Mastic specimen file (no header); {want}")
    try:
        header = json.loads(str(arrays["header"]))
    except ValueError:
        raise ConfigError("specimen", str(path), f"its header is not JSON; {want}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ConfigError("specimen", str(path), f"format is {header.get('format') if isinstance(header, dict) else None!r}, "
                          f"not {FORMAT!r}; {want}")
    if header.get("format_version") != FORMAT_VERSION:
        raise ConfigError("specimen", str(path), f"format_version is {header.get('format_version')!r}; this Mastic "
                          f"reads version {FORMAT_VERSION}")
    pos, rad = arrays.get("position"), arrays.get("radius")
    if (pos is None or rad is None or pos.ndim != 2 or pos.shape[1:] != (3,) or rad.shape != (len(pos),)
            or not np.all(np.isfinite(pos)) or not np.all(rad > 0)):
        raise ConfigError("specimen", str(path), f"its position (N,3) and radius (N,) arrays are missing or bad; {want}")
    out = {"header": header, "position": pos.astype(float), "radius": rad.astype(float)}
    model = header.get("mastic", {}).get("model", "none")
    if model != "none":
        links = arrays.get("link_pairs")
        if (links is None or links.dtype.kind not in "iu" or links.ndim != 2 or links.shape[1:] != (2,)
                or (links.size and (links.min() < 0 or links.max() >= len(rad) or np.any(links[:, 0] == links[:, 1])))):
            raise ConfigError("specimen", str(path), f"its mastic is {model!r} but its link_pairs (P,2) array of "
                              f"stone indices is missing or bad; {want}")
        out["link_pairs"] = links.astype(np.int64)
    templates = header.get("particles", {}).get("templates", [])
    if templates:
        from types import SimpleNamespace
        try:
            out.update({k: arrays[k] for k in ("orientation", "scale", "template")})
            out["templates"] = [SimpleNamespace(**{f: arrays[f"template{k}_{f}"] for f in TEMPLATE_FIELDS},
                                                source=t.get("source", "")) for k, t in enumerate(templates)]
        except KeyError as exc:
            raise ConfigError("specimen", str(path), f"its clump arrays are incomplete (no {exc}); {want}") from None
    return out


def specimen_into_builder(specimen, builder=None, material: str | None = None):
    """Put the stones of a specimen (a path or ``load_specimen``'s dict) into a
    ``SceneBuilder`` (a new one unless ``builder`` is given) as balls of ``material``, with
    no walls: the test that uses the specimen adds its own. Returns the builder; the
    specimen's mould (m) is ``specimen["header"]["mould"]``."""
    from dem import SceneBuilder
    data = load_specimen(specimen) if isinstance(specimen, (str, os.PathLike)) else specimen
    b = builder if builder is not None else SceneBuilder()
    if "templates" not in data:
        b.add_balls(data["radius"], data["position"], material=material)
        return b
    from dem.clumps import as_template
    tpl = [as_template(t, "specimen.templates") for t in data["templates"]]
    for x, q, s, t in zip(data["position"], data["orientation"], data["scale"], data["template"]):
        b.add_clump(tpl[int(t)], x, q, material=material, scale=float(s))
    return b


def report(path: str) -> dict:
    """The result.json figures of a specimen file (issue 15's keys, the volumetrics and the
    mastic: model, film thicknesses, link count)."""
    data = load_specimen(path)
    h = data["header"]
    vol = h["volumetrics"]
    mastic = {k: v for k, v in h.get("mastic", {"model": "none"}).items() if k != "params"}
    return {**figures(h["gradation"], vol, len(data["radius"]), h.get("max_overlap_ratio", math.nan)),
            "mastic": mastic,
            "dem_porosity": vol.get("dem_porosity"), "height": vol.get("height"), "mould": h["mould"],
            "seed": h.get("seed"), "format_version": h["format_version"], "software": h.get("software", {})}
