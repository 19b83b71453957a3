"""Scene files (TOML, DESIGN.md contract 1): schema, validation and loading.

The schema below is the single source of truth: it validates files (unknown keys, types,
ranges), fills defaults into the resolved config written to a run directory, and renders
the key reference printed by ``mastic run --help``. All values are SI.
"""
from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field

import numpy as np

from .builder import SceneBuilder
from .errors import ConfigError
from .contact import registry
from .contact.law import range_text
from .materials import Material, foreign_keys
from .measure import Region, region_from_config
from .settings import PRECISIONS, Settings

from .keys import REQUIRED, Key  # noqa: F401  (re-exported: protocols declare keys with it)


SIM = {
    "dt": Key("dt", "auto", "s", 'time step, or "auto" for safety × the critical step'),
    "safety": Key("float", 0.2, "-", "fraction of the critical time step used when dt = \"auto\" (0 < safety ≤ 1)"),
    "duration": Key("float", None, "s", "simulated time to run (give duration or steps)"),
    "steps": Key("int", None, "-", "number of time steps to run (give duration or steps)"),
    "gravity": Key("vec3", [0.0, 0.0, -9.81], "m/s²", "gravitational acceleration"),
    "local_damping": Key("float", 0.0, "-", "PFC local damping coefficient α, 0 ≤ α < 1 (PFC default 0.7)"),
    "precision": Key("str", "f64", "-", "floating-point precision of the engine (mixed: f64 positions, f32 contact arithmetic)", PRECISIONS),
    "arch": Key("str", "cpu", "-", "where kernels run; cuda falls back to the CPU without a GPU", ("cpu", "cuda")),
    "deterministic": Key("bool", False, "-", "one CPU thread: bit-identical reruns and resumes"),
    "skin": Key("float", None, "m", "Verlet-list skin (default 0.2 × mean ball radius)"),
    "energy": Key("bool", False, "-", "track energies (switched on by any energy:* recorder)"),
    "check_every": Key("int", 200, "-", "steps between health checks (NaN, overlap, energy)"),
    "max_overlap_ratio": Key("float", 0.5, "-", "health limit on an overlap over the ball radius, and on a "
                             "ball's travel in one step over its radius; a scene starting above it is refused"),
    "body_forces": Key("bool", False, "-", "compile in body forces for the Python API (on when a ball has one)"),
    "threads": Key("str", "auto", "-", "kernel loops on all CPU threads or one (auto: all from 15 000 balls)",
                   ("auto", "parallel", "serial")),
}
def _law_key(unit: str, doc: str, default=None, inf: bool = False) -> Key:
    return Key("float|inf" if inf else "float", default, unit, doc)


# the material and pair keys are those the contact laws declare (dem/contact/registry.py)
MATERIAL = {
    "name": Key("str", REQUIRED, "-", "material name, referenced by balls, walls and pairs"),
    "model": Key("str", "hertz", "-", "contact model", tuple(registry.MODELS)),
    "density": Key("float", 2650.0, "kg/m³", "solid density (balls)"),
    **{p.name: _law_key(p.unit, p.doc, p.default, p.inf) for p in registry.PARAMS.values()},
}
PAIR = {
    "materials": Key("pair", REQUIRED, "-", "the two material names"),
    "model": Key("str", None, "-", "contact model of the pair", tuple(registry.MODELS)),
    **{key: _law_key(c.unit, c.doc) for key, c in registry.pair_keys().items()},
}
BALL = {
    "material": Key("str", None, "-", "material name (may be omitted when only one is defined)"),
    "radius": Key("float", REQUIRED, "m", "ball radius > 0"),
    "position": Key("vec3", REQUIRED, "m", "centre position"),
    "velocity": Key("vec3", [0.0, 0.0, 0.0], "m/s", "initial velocity"),
    "angular_velocity": Key("vec3", [0.0, 0.0, 0.0], "rad/s", "initial angular velocity"),
    "force": Key("vec3", [0.0, 0.0, 0.0], "N", "constant body force besides gravity"),
}
def _cloud_region(what: str) -> dict:
    """Keys of the region a cloud of ``what`` (balls, clumps) is drawn in."""
    return {
        "shape": Key("str", "box", "-", "region the centres are drawn in", ("box", "cylinder")),
        "lo": Key("vec3", None, "m", "box: lower corner"),
        "hi": Key("vec3", None, "m", "box: upper corner"),
        "center": Key("vec3", None, "m", "cylinder: centre of the base"),
        "axis": Key("vec3", [0.0, 0.0, 1.0], "-", "cylinder: axis direction"),
        "radius": Key("float", None, "m", f"cylinder: radius ({what} stay inside it)"),
        "length": Key("float", None, "m", "cylinder: length along the axis"),
        "velocity": Key("vec3", [0.0, 0.0, 0.0], "m/s", f"initial velocity of all {what}"),
    }


CLOUD = {
    "material": Key("str", None, "-", "material name"),
    "count": Key("int", REQUIRED, "-", "number of balls to place without overlap"),
    "radius_min": Key("float", REQUIRED, "m", "smallest radius (uniform distribution)"),
    "radius_max": Key("float", REQUIRED, "m", "largest radius"),
    **_cloud_region("balls"),
    "seed": Key("int", 0, "-", "random seed"),
}
SERVO = {
    "stress": Key("float", None, "Pa", "target stress on area, pushed along direction (give one of stress, force, radial_stress)"),
    "force": Key("float", None, "N", "target force along direction"),
    "radial_stress": Key("float", None, "Pa", "cylinder: target radial stress on 2πRL (or area)"),
    "area": Key("float", None, "m²", "area the stress acts on"),
    "direction": Key("vec3", None, "-", "direction the wall pushes the balls (plane: its normal)"),
    "gain": Key("float", 0.5, "-", "PFC gain factor α, 0 < α < 2"),
    "max_speed": Key("float", 0.1, "m/s", "speed limit of the wall"),
    "every": Key("int", 10, "-", "steps between servo updates"),
}
# [[walls]]: the common keys, then each registered kind's own (dem.walls); a key that
# several kinds declare is listed once, its doc naming each kind's meaning
WALL: dict = {}


def _wall_schema() -> None:
    """Fill ``WALL`` from the registered wall kinds (again whenever one registers)."""
    from .walls import registry
    kinds = registry.kinds()
    own: dict = {}
    for kind in kinds:
        for key, k in kind.keys.items():
            if key in own:
                first = own[key]
                own[key] = Key(first.kind, first.default, first.unit, f"{first.doc}; {kind.name}: {k.doc}",
                               first.choices, first.min, first.max, first.min_open)
            else:
                own[key] = Key(k.kind, k.default, k.unit, f"{kind.name}: {k.doc}", k.choices, k.min, k.max, k.min_open)
    WALL.clear()
    WALL.update({
        "type": Key("str", REQUIRED, "-", "wall type", tuple(k.name for k in kinds)),
        "name": Key("str", None, "-", "name used by recorders (wall:<name>:force); default its index"),
        "material": Key("str", None, "-", "material name"),
        **own,
        "velocity": Key("vec3", [0.0, 0.0, 0.0], "m/s", "prescribed translational velocity"),
        "servo": Key("servo", None, "-", "servo control, a table of: " + "; ".join(
            f"{k} [{v.unit}] {v.doc}" for k, v in SERVO.items())),
    })


def _watch_wall_kinds() -> None:
    from .walls import registry
    _wall_schema()
    registry.on_change(_wall_schema)


_watch_wall_kinds()
MEASURE = {
    "name": Key("str", REQUIRED, "-", "region name used by recorders (measure:<name>:porosity)"),
    "shape": Key("str", REQUIRED, "-", "region shape", ("sphere", "cylinder", "box")),
    "center": Key("vec3", None, "m", "sphere: centre; cylinder: centre of the base"),
    "radius": Key("float", None, "m", "sphere or cylinder radius"),
    "axis": Key("vec3", [0.0, 0.0, 1.0], "-", "cylinder axis"),
    "length": Key("float", None, "m", "cylinder length"),
    "lo": Key("vec3", None, "m", "box: lower corner"),
    "hi": Key("vec3", None, "m", "box: upper corner"),
}
HISTORY = {
    "every": Key("int", 1, "-", "steps between history rows"),
    "record": Key("list[str]", [], "-", "recorder names (see below)"),
}
def _bond_keys() -> dict:
    """The [[bonds]] keys: the installation rule's, then those the bond laws declare
    (dem/contact/contact_bond.py, parallel_bond.py, burgers.py), each once, its doc naming
    the kinds that read it."""
    from .bondlaws import BOND_KINDS, BOND_PARAMS
    keys = {
        "kind": Key("str", REQUIRED, "-", "bond law: contact (PFC linearcbond), parallel (linearpbond) or burgers "
                    "(viscoelastic link)", tuple(BOND_KINDS)),
        "gap": Key("float", None, "m", "bond every pair whose surface gap is at most this (overlaps included)"),
        "materials": Key("pair", None, "-", "only between these two materials (default: any)"),
        "region": Key("str", None, "-", "only bonds whose centre lies in this [[measurements]] region"),
        "pairs": Key("list[pair_int]", None, "-", "explicit [i, j] ball index pairs instead of gap"),
    }
    for name, p in BOND_PARAMS.items():
        kinds = "/".join(k for k, law in BOND_KINDS.items() if any(q.name == name for q in law.params))
        kind = "bool" if p.kind == "bool" else ("float|inf" if p.inf else "float")
        keys[name] = Key(kind, p.default, p.unit, f"{kinds}: {p.doc}")
    return keys


BOND = _bond_keys()
OUTPUT = {
    "checkpoint": Key("bool", True, "-", "write checkpoint.npz (full state) at the end"),
}
CLUMP = {
    "template": Key("str", REQUIRED, "-", "clump template file (.npz from `mastic shape fill`; relative to the scene file)"),
    "material": Key("str", None, "-", "material name (its density gives the mass of the true shape)"),
    "position": Key("vec3", REQUIRED, "m", "centroid position"),
    "orientation": Key("quat", "random", "-", 'unit quaternion [w, x, y, z] (body → world) or "random"'),
    "scale": Key("float", 1.0, "-", "factor on the template's lengths (> 0)"),
    "velocity": Key("vec3", [0.0, 0.0, 0.0], "m/s", "initial velocity of the centroid"),
    "angular_velocity": Key("vec3", [0.0, 0.0, 0.0], "rad/s", "initial angular velocity (world frame)"),
    "seed": Key("int", 0, "-", "random seed of a random orientation"),
}
CLUMP_CLOUD = {
    "templates": Key("list[str]", REQUIRED, "-", "template files (.npz); each clump picks one at random"),
    "material": Key("str", None, "-", "material name"),
    "count": Key("int", REQUIRED, "-", "number of clumps placed without overlap, randomly oriented"),
    "scale_min": Key("float", 1.0, "-", "smallest factor on the template's lengths (uniform distribution)"),
    "scale_max": Key("float", 1.0, "-", "largest factor on the template's lengths"),
    **_cloud_region("clumps"),
    "seed": Key("int", 0, "-", "random seed (placement, templates, sizes, orientations)"),
}
SECTIONS = {"simulation": (SIM, False), "materials": (MATERIAL, True), "pairs": (PAIR, True),
            "balls": (BALL, True), "ball_clouds": (CLOUD, True), "clumps": (CLUMP, True),
            "clump_clouds": (CLUMP_CLOUD, True), "walls": (WALL, True),
            "measurements": (MEASURE, True), "bonds": (BOND, True), "history": (HISTORY, False),
            "output": (OUTPUT, False)}


def _coerce(k: Key, value, where: str):
    """``value`` checked against ``k`` (kind, choices, range); a ConfigError names ``where``."""
    out = _coerce_kind(k, value, where)
    if (k.min is not None or k.max is not None) and out is not None:
        for v in (out if isinstance(out, list) else [out]):
            if isinstance(v, (int, float)) and not k.in_range(v):
                raise ConfigError(where, value, "must be " + k.allowed())
    return out


def _coerce_kind(k: Key, value, where: str):
    def fail(what):
        raise ConfigError(where, value, what)
    if value is None:
        return None
    if k.kind == "dt":
        if value == "auto":
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0 and math.isfinite(value):
            return float(value)
        fail('must be "auto" or a time step in seconds > 0')
    if k.kind in ("float", "float|inf"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(f"must be a number ({k.unit})")
        if not math.isfinite(value) and not (k.kind == "float|inf" and value == math.inf):
            fail(f"must be a finite number ({k.unit})")
        return float(value)
    if k.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            fail("must be an integer")
        return int(value)
    if k.kind == "bool":
        if not isinstance(value, bool):
            fail("must be true or false")
        return value
    if k.kind == "str":
        if not isinstance(value, str):
            fail("must be a string")
        if k.choices and value not in k.choices:
            fail("allowed: " + ", ".join(f'"{c}"' for c in k.choices))
        return value
    if k.kind == "vec3":
        if (not isinstance(value, list) or len(value) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
            fail(f"must be a list of 3 finite numbers ({k.unit})")
        return [float(v) for v in value]
    if k.kind == "quat":
        if value == "random":
            return value
        if (not isinstance(value, list) or len(value) != 4
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
                or not any(v != 0 for v in value)):
            fail('must be "random" or a non-zero quaternion [w, x, y, z]')
        return [float(v) for v in value]
    if k.kind == "list[str]":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            fail("must be a list of strings")
        return list(value)
    if k.kind == "list[float]":
        if (not isinstance(value, list) or not value
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
            fail(f"must be a non-empty list of finite numbers ({k.unit})")
        return [float(v) for v in value]
    if k.kind == "list[pair_int]":
        if (not isinstance(value, list) or not all(isinstance(p, list) and len(p) == 2 and all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in p) for p in value)):
            fail("must be a list of [i, j] ball index pairs")
        return [list(p) for p in value]
    if k.kind == "servo":
        return validate_table(SERVO, value, where)
    if k.kind == "pair":
        if not isinstance(value, list) or len(value) != 2 or not all(isinstance(v, str) for v in value):
            fail('must be a list of two material names, e.g. ["glass", "steel"]')
        return list(value)
    raise AssertionError(k.kind)


def validate_table(schema: dict, data, where: str) -> dict:
    """``data`` (a TOML table) checked against ``schema`` (key → Key), defaults filled in;
    unknown keys and bad values are ConfigErrors naming ``where.key``."""
    if not isinstance(data, dict):
        raise ConfigError(where, data, "must be a table")
    for key in data:
        if key not in schema:
            raise ConfigError(f"{where}.{key}", data[key], "unknown key; allowed: " + ", ".join(schema))
    out = {}
    for key, k in schema.items():
        if key in data:
            out[key] = _coerce(k, data[key], f"{where}.{key}")
        elif k.default is REQUIRED:
            raise ConfigError(f"{where}.{key}", None, f"is required ({k.doc})")
        else:
            out[key] = k.default
    return out


def resolve(raw: dict) -> dict:
    """Validate a parsed TOML document; return it with every default filled in."""
    if not isinstance(raw, dict):
        raise ConfigError("scene", raw, "must be a TOML document")
    for sec in raw:
        if sec not in SECTIONS:
            raise ConfigError(sec, "…", "unknown section; allowed: " + ", ".join(SECTIONS))
    out = {}
    for sec, (schema, is_array) in SECTIONS.items():
        if is_array:
            items = raw.get(sec, [])
            if not isinstance(items, list):
                raise ConfigError(sec, "…", f"must be an array of tables ([[{sec}]])")
            out[sec] = [validate_table(schema, t, f"{sec}[{i}]") for i, t in enumerate(items)]
            if sec == "materials":
                # keep the resolved config to the keys of each chosen model: a Hertz material
                # filled with a spring stiffness would show a value nothing reads (keys the
                # file gives stay: a [[pairs]] model override may read them)
                for t, given in zip(out[sec], items):
                    for key in foreign_keys(t["model"]):
                        if key not in given:
                            del t[key]
        else:
            out[sec] = validate_table(schema, raw.get(sec, {}), sec)
    sim = out["simulation"]
    if (sim["duration"] is None) == (sim["steps"] is None):
        raise ConfigError("simulation.duration", sim["duration"], "give exactly one of duration (s) or steps")
    if sim["duration"] is not None and not sim["duration"] >= 0:
        raise ConfigError("simulation.duration", sim["duration"], "must be ≥ 0 (s)")
    if sim["steps"] is not None and sim["steps"] < 0:
        raise ConfigError("simulation.steps", sim["steps"], "must be ≥ 0")
    if not out["materials"]:
        raise ConfigError("materials", [], "at least one [[materials]] entry is required")
    if out["history"]["every"] < 1:
        raise ConfigError("history.every", out["history"]["every"], "must be an integer ≥ 1 (steps)")
    return out


def load_toml(path: str) -> dict:
    """Parse a scene file; a syntax error is a ConfigError naming the file and line."""
    want = "expected a scene file (TOML), e.g. scene.toml"
    if os.path.isdir(path):
        raise ConfigError("scene", path, f"is a folder; {want}")
    if not os.path.isfile(path):
        raise ConfigError("scene", path, f"file not found; {want}")
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("scene", path, f"not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ConfigError("scene", path, f"is not text (not UTF-8); {want}") from None
    except OSError as exc:
        raise ConfigError("scene", path, f"cannot be read ({exc.strerror or exc})") from None


@dataclass
class Scene:
    """A loaded scene: builder inputs resolved to a Model plus run settings."""
    config: dict
    model: object
    settings: Settings
    regions: dict[str, Region] = field(default_factory=dict)
    record: list[str] = field(default_factory=list)
    every: int = 1
    steps: int | None = None
    duration: float | None = None
    checkpoint: bool = True
    path: str | None = None     # the scene file it was loaded from, if any


def _template_path(name: str, base_dir: str, key: str) -> str:
    path = name if os.path.isabs(name) else os.path.join(base_dir, name)
    if not os.path.isfile(path):
        raise ConfigError(key, name, "clump template file not found (make one with `mastic shape fill`)")
    return path


def _add_clumps(b: SceneBuilder, config: dict, base_dir: str) -> None:
    """[[clumps]] and [[clump_clouds]]: explicit clumps, then random non-overlapping clouds."""
    from .clumps import as_template
    for i, c in enumerate(config["clumps"]):
        where = f"clumps[{i}]"
        path = _template_path(c["template"], base_dir, f"{where}.template")
        b.add_clump(path, c["position"], c["orientation"], c["velocity"], c["angular_velocity"], c["material"],
                    c["scale"], seed=c["seed"], where=where)
    for i, c in enumerate(config["clump_clouds"]):
        from .generate import cloud
        where = f"clump_clouds[{i}]"
        if not c["templates"]:
            raise ConfigError(f"{where}.templates", [], "list at least one template file")
        paths = [_template_path(t, base_dir, f"{where}.templates") for t in c["templates"]]
        if not (c["scale_min"] > 0 and c["scale_max"] >= c["scale_min"]):
            raise ConfigError(f"{where}.scale_max", c["scale_max"], "need 0 < scale_min ≤ scale_max")
        if c["count"] < 1:
            raise ConfigError(f"{where}.count", c["count"], "must be ≥ 1")
        rng = np.random.default_rng(c["seed"])
        pick = rng.integers(len(paths), size=c["count"])
        scale = rng.uniform(c["scale_min"], c["scale_max"], c["count"])
        reach = np.array([as_template(p, f"{where}.templates").bounding_radius for p in paths])
        radii = reach[pick] * scale
        order = np.argsort(-radii, kind="stable")
        spec = dict(c, radius_min=float(radii.min()), radius_max=float(radii.max()))
        avoid = [np.concatenate(a) for a in zip(b.ball_spheres(), b.clump_spheres())]
        _, centres = cloud(spec, where, avoid=tuple(avoid), radii=radii[order])
        for k, p in zip(order, centres):
            b.add_clump(paths[pick[k]], p, "random", c["velocity"], material=c["material"],
                        scale=float(scale[k]), seed=int(rng.integers(2**31)), where=where)


def build(config: dict, base_dir: str = ".") -> Scene:
    """Turn a resolved config into a ``Scene`` (Model, Settings, regions, recorders)."""
    b = SceneBuilder()
    for i, m in enumerate(config["materials"]):
        mat = Material(**m)
        mat.validate(f"materials[{i}]")
        b.add_material(mat)
    for i, p in enumerate(config["pairs"]):
        names = {m["name"] for m in config["materials"]}
        for n in p["materials"]:
            if n not in names:
                raise ConfigError(f"pairs[{i}].materials", n, "unknown material; defined: " + ", ".join(sorted(names)))
        b.set_pair(*p["materials"], **{k: v for k, v in p.items() if k != "materials" and v is not None})
    for i, ball in enumerate(config["balls"]):
        b.add_ball(ball["radius"], ball["position"], ball["velocity"], ball["angular_velocity"], ball["material"],
                   where=f"balls[{i}]", force=ball["force"])
    for i, c in enumerate(config["ball_clouds"]):
        from .generate import cloud
        radius, pos = cloud(c, f"ball_clouds[{i}]", avoid=b.ball_spheres())
        vel = np.tile(c["velocity"], (len(radius), 1))
        b.add_balls(radius, pos, vel, material=c["material"])
    _add_clumps(b, config, base_dir)
    from .walls import registry
    for i, w in enumerate(config["walls"]):
        where = f"walls[{i}]"
        kind = registry.get(w["type"], f"{where}.type")
        for key in WALL:
            if key not in kind.keys and key not in ("type", "name", "material", "velocity", "servo") \
                    and w.get(key) is not None and w[key] != WALL[key].default:
                raise ConfigError(f"{where}.{key}", w[key], f"not a {kind.name}-wall key; allowed: "
                                  + ", ".join(["type", "name", "material", "velocity", "servo", *kind.keys]))
        g = kind.add(b, w, where, base_dir)
        if w["servo"] is not None:
            b.add_servo(g, f"{where}.servo", **w["servo"])
    sim = config["simulation"]
    settings = Settings(dt=sim["dt"], safety=sim["safety"], gravity=tuple(sim["gravity"]),
                        local_damping=sim["local_damping"], precision=sim["precision"], arch=sim["arch"],
                        deterministic=sim["deterministic"], skin=sim["skin"], energy=sim["energy"],
                        check_every=sim["check_every"], max_overlap_ratio=sim["max_overlap_ratio"],
                        body_forces=sim["body_forces"],
                        parallel={"auto": None, "parallel": True, "serial": False}[sim["threads"]])
    settings.validate()
    regions = {}
    for i, m in enumerate(config["measurements"]):
        if m["name"] in regions:
            raise ConfigError(f"measurements[{i}].name", m["name"], "region names must be unique")
        regions[m["name"]] = region_from_config({k: v for k, v in m.items() if v is not None}, f"measurements[{i}]")
    for i, bd in enumerate(config["bonds"]):
        _add_bonds(b, bd, f"bonds[{i}]", regions)
    model = b.finalize()
    return Scene(config=config, model=model, settings=settings, regions=regions,
                 record=config["history"]["record"], every=config["history"]["every"],
                 steps=sim["steps"], duration=sim["duration"], checkpoint=config["output"]["checkpoint"])


def _add_bonds(b: SceneBuilder, bd: dict, where: str, regions: dict) -> None:
    """One [[bonds]] table → ``SceneBuilder.add_bonds`` (keys of the other kinds must be unset)."""
    from .bondlaws import BondLaw, KINDS
    rule = ("kind", "gap", "materials", "region", "pairs")
    own = BondLaw.KEYS[KINDS[bd["kind"]]]
    for key, val in bd.items():
        if key not in rule and key not in own and val != BOND[key].default:
            raise ConfigError(f"{where}.{key}", val, f"not a {bd['kind']}-bond key; allowed: " + ", ".join(own))
    region = None
    if bd["region"] is not None:
        if bd["region"] not in regions:
            raise ConfigError(f"{where}.region", bd["region"],
                              "unknown region; [[measurements]] names: " + (", ".join(regions) or "none"))
        region = regions[bd["region"]]
    b.add_bonds(bd["kind"], gap=bd["gap"], materials=bd["materials"], region=region, pairs=bd["pairs"], where=where,
                **{k: bd[k] for k in own})


def load(path: str) -> Scene:
    """Load and validate a scene file."""
    scene = build(resolve(load_toml(path)), os.path.dirname(os.path.abspath(path)))
    scene.path = os.path.abspath(path)
    return scene


def key_lines(schema: dict) -> list[str]:
    """One line per key: name, [unit], doc, choices or range, default."""
    lines = []
    for key, k in schema.items():
        ch = (" one of " + "/".join(k.choices)) if k.choices else ""
        if k.allowed():
            ch += " " + k.allowed().split(" (")[0]
        if k.default is REQUIRED:
            tail = " (required)"
        elif k.default is None:
            # a key without a fixed default may say in its doc what it falls back to
            tail = "" if "default" in k.doc else " (default: none)"
        else:
            tail = f" (default: {k.default!r})"
        lines.append(f"  {key:<18} [{k.unit}] {k.doc}{ch}{tail}")
    return lines


def reference() -> str:
    """Text reference of every key with its default and unit (for ``mastic run --help``)."""
    lines = ["Scene file keys (TOML, SI units):", ""]
    for sec, (schema, is_array) in SECTIONS.items():
        lines.append(f"[[{sec}]]" if is_array else f"[{sec}]")
        lines.extend(key_lines(schema))
        lines.append("")
    from . import history
    lines.append("Recorders ([history] record):")
    lines.extend("  " + l for l in history.__doc__.strip().splitlines()[1:])
    return "\n".join(lines)
