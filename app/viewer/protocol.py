"""Run protocols for the viewer: what its run control starts, steps and plots.

A viewer protocol is a ``protocols.base.Protocol`` (validated config, ``build()``, stop
criteria, ``run()`` and a result that writes a run directory) with the adapters the run
control needs: its config keys as editable ``Param``s (``default_params``, ``params``,
``configure``), how far it has to go (``remaining_steps``, ``progress``, from its stop
criteria), ``advance`` and which history curves to plot (``curves``, ``extras``). The
built-in demo and any scene file are the two protocols here; the virtual tests plug into
the viewer by subclassing ``Protocol``. Protocols never import the viewer: it adapts them.

Everything but ``params``/``configure`` runs on the simulation thread (it calls Taichi).
"""
from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass

from dem.errors import ConfigError
from protocols import base
from protocols.base import Key, SimTime, Steps

from .snapshot import default_curves, read_extras


@dataclass
class Param:
    """One editable parameter: name, value, unit, short doc, kind (float|int|bool), range
    (inclusive) and the GUI's step; ``key()`` is the config key it declares."""
    name: str
    value: object
    unit: str = "-"
    doc: str = ""
    kind: str = "float"
    min: float | None = None
    max: float | None = None
    step: float | None = None

    def key(self) -> Key:
        return Key(self.kind, self.value, self.unit, self.doc, min=self.min, max=self.max)


class Protocol(base.Protocol):
    """Base class of everything the viewer can run: ``protocols.base.Protocol`` whose keys
    are the ``Param``s of ``default_params()``."""

    name = "protocol"

    def __init__(self, **overrides):
        self._declared: list[Param] = self.default_params()
        super().__init__(None, **overrides)

    # ---- parameters (any thread) ---------------------------------------------------------
    def default_params(self) -> list[Param]:
        return []

    @property
    def keys(self) -> dict[str, Key]:
        return {p.name: p.key() for p in self._declared}

    @property
    def params(self) -> list[Param]:
        """The parameters with their current values (what the GUI shows)."""
        return [dataclasses.replace(p, value=self.config[p.name]) for p in self._declared]

    def validate(self, raw: dict) -> dict:
        # number widgets send floats: an integral float is a valid value of an int parameter
        kinds = {p.name: p.kind for p in self._declared}
        raw = {k: int(v) if kinds.get(k) == "int" and isinstance(v, float) and v.is_integer() else v
               for k, v in raw.items()}
        return super().validate(raw)

    # ---- running (simulation thread) -----------------------------------------------------
    def progress(self, sim) -> float:
        """Fraction done, 0 … 1 (NaN when open-ended)."""
        left = self.remaining_steps(sim)
        if left is None:
            return float("nan")
        total = sim.step_count + left
        return 1.0 if total <= 0 else min(1.0, sim.step_count / total)

    def curves(self, sim) -> dict[str, list[str]]:
        """Plot title → history columns (the default groups every recorder)."""
        return default_curves(list(sim.history.columns))

    def curve_axes(self, sim) -> dict[str, str]:
        """Plot title → the history column on its x axis (default: time)."""
        return {}

    def extras(self, sim) -> dict:
        """Clump templates/state and bonds for the viewer (see ``snapshot`` module)."""
        return read_extras(sim)


class DurationProtocol(Protocol):
    """A protocol that runs for a simulated ``duration`` (s) or a number of ``steps``."""

    def stop_criteria(self):
        cfg = self.config
        return [Steps(int(cfg["steps"]))] if cfg.get("steps") is not None else [SimTime(float(cfg["duration"]))]


def _build_config(config: dict, base_dir: str = "."):
    from dem import scenefile
    from dem.simulation import Simulation
    scene = scenefile.build(scenefile.resolve(config), base_dir)
    return Simulation(scene.model, scene.settings, scene.regions, scene.record, scene.every)


class DemoProtocol(DurationProtocol):
    """The built-in pour (``app.demo``): spheres rain into a steel cylinder under gravity."""

    name = "demo"

    def default_params(self):
        return [Param("balls", 2000, "-", "number of spheres", "int", 10, 200_000, 100),
                Param("duration", 0.5, "s", "simulated time", "float", 0.0, 100.0, 0.05),
                Param("friction", 0.5, "-", "Coulomb friction of the aggregate", "float", 0.0, 5.0, 0.05),
                Param("restitution", 0.3, "-", "coefficient of restitution", "float", 0.01, 1.0, 0.05),
                Param("youngs_modulus", 5.0e7, "Pa", "Young's modulus of the aggregate", "float", 1e5, 1e12, None),
                Param("local_damping", 0.0, "-", "PFC local damping α", "float", 0.0, 0.99, 0.05),
                Param("safety", 0.3, "-", "fraction of the critical time step", "float", 0.01, 1.0, 0.05)]

    def scene_config(self) -> dict:
        """The resolved-ready scene dict of the pour with this protocol's parameters."""
        from app.demo import demo_config
        c = self.config
        cfg = demo_config(int(c["balls"]), float(c["duration"]))
        agg = cfg["materials"][0]
        agg.update(friction=c["friction"], restitution=c["restitution"], youngs_modulus=c["youngs_modulus"])
        cfg["simulation"].update(local_damping=c["local_damping"], safety=c["safety"])
        return cfg

    def build(self):
        cfg = self.scene_config()
        # random sequential addition cannot always reach the demo's cloud density: make the
        # cloud taller (the pour then falls a little further) until every ball fits
        for _ in range(6):
            try:
                return _build_config(copy.deepcopy(cfg))
            except ConfigError as exc:
                if "fit without overlap" not in str(exc):
                    raise
                cfg["ball_clouds"][0]["length"] *= 1.5
        return _build_config(cfg)

    def describe(self) -> str:
        c = self.config
        return f"demo: {c['balls']} spheres poured into a cylinder for {c['duration']:g} s"


class SceneFileProtocol(DurationProtocol):
    """A TOML scene file; its duration (or steps), time-step safety, local damping and
    vertical gravity can be edited before a start."""

    name = "scene"

    def __init__(self, path: str, **overrides):
        from dem import scenefile
        self.path = os.path.abspath(path)
        self.raw = scenefile.load_toml(self.path)
        self.resolved = scenefile.resolve(copy.deepcopy(self.raw))
        super().__init__(**overrides)

    def default_params(self):
        sim = self.resolved["simulation"]
        ps = []
        if sim["steps"] is not None:
            ps.append(Param("steps", int(sim["steps"]), "-", "time steps to run", "int", 0, 10**10, 100))
        else:
            ps.append(Param("duration", float(sim["duration"]), "s", "simulated time", "float", 0.0, 1e6, None))
        if sim["dt"] == "auto":
            ps.append(Param("safety", float(sim["safety"]), "-", "fraction of the critical time step",
                            "float", 1e-4, 1.0, 0.05))
        ps.append(Param("local_damping", float(sim["local_damping"]), "-", "PFC local damping α", "float", 0.0, 0.99, 0.05))
        ps.append(Param("gravity_z", float(sim["gravity"][2]), "m/s²", "vertical gravity", "float", -1e4, 1e4, None))
        return ps

    def build(self):
        raw = copy.deepcopy(self.raw)
        s = raw.setdefault("simulation", {})
        c = self.config
        if "steps" in c:
            s["steps"] = int(c["steps"])
            s.pop("duration", None)
        else:
            s["duration"] = float(c["duration"])
            s.pop("steps", None)
        if "safety" in c:
            s["safety"] = float(c["safety"])
        s["local_damping"] = float(c["local_damping"])
        g = list(self.resolved["simulation"]["gravity"])
        g[2] = float(c["gravity_z"])
        s["gravity"] = g
        return _build_config(raw, os.path.dirname(self.path))

    def describe(self) -> str:
        return os.path.basename(self.path)


def sources(scene: str | None = None, scene_dirs=None) -> dict:
    """Name → protocol factory: the demo, ``scene`` if given, and the shipped scenes."""
    out = {"demo": DemoProtocol}
    paths = []
    if scene:
        paths.append(os.path.abspath(scene))
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    for d in scene_dirs if scene_dirs is not None else [os.path.join(here, "assets", "scenes")]:
        if os.path.isdir(d):
            paths += [os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".toml")]
    for p in paths:
        name = os.path.basename(p)
        if name not in out:
            out[name] = (lambda q: (lambda: SceneFileProtocol(q)))(p)
    return out
