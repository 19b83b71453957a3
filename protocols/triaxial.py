"""The virtual triaxial test: servo confinement, constant axial strain rate, c and φ.

One test (``TriaxialTest``) takes a specimen in a cylindrical mould: a rigid base and top
platen (planes) and a rigid lateral cylinder whose radius follows a servo (PFC's wall servo,
``dem.walls.servo``). It runs in two stages:

1. **consolidation**: the top platen and the lateral wall are both servo-controlled to the
   consolidation pressure (σ3, or ``seating_pressure`` for an unconfined test) until both
   stresses are within ``consolidation_tolerance`` and the mean unbalanced-force ratio is
   below ``equilibrium_ratio``;
2. **shearing**: the two platens approach each other at the constant axial strain rate ε̇
   (each at ε̇ h0 / 2, so the specimen's centre stays put) while the lateral servo holds σ3
   (an unconfined test moves the lateral wall away). It stops at ``max_axial_strain`` or
   once the deviator stress has fallen ``post_peak_drop`` below its peak, but not before
   ``min_axial_strain`` (a loose skeleton's first peak may give way to hardening).

Stresses are read from the walls (σ1: the platens' mean force over πR², σ3: the lateral
wall's radial force over 2πRh) and, independently, as the Love–Weber average over the
specimen. Strains: εa = 1 − h/h0, εv = 1 − R²h/(R0² h0) (compression positive).

Quasi-static control: the inertial number I = ε̇ d50 √(ρ/p) is recorded throughout and
reported; by default ε̇ is chosen so that I = ``inertial_number`` at the consolidation
pressure. ``TriaxialSeries`` runs the test at several confining pressures and fits the
Mohr–Coulomb envelope (``protocols.mohr_coulomb``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem.errors import ConfigError

from . import mohr_coulomb, stress_strain
from .base import Key, Protocol, ProtocolResult, Series, StageDone, Table, chunk_done

__all__ = ["Packing", "TriaxialTest", "TriaxialSeries", "TEST_KEYS", "SERIES_KEYS"]


# ---------------------------------------------------------------------------------------
# The specimen a test starts from
# ---------------------------------------------------------------------------------------

@dataclass
class Packing:
    """Spheres of a specimen in a cylindrical mould with its base at z = 0, axis along z.

    position (N, 3) m, radius (N,) m; mould_radius (m) and height (m, the top platen's
    starting height); axis_xy: the mould axis's (x, y) (m); material: a ``dem.Material``
    (its density in kg/m³ sets the particles' mass); bonds: the links of a bonded specimen
    (mastic as bonds): a list of ``SceneBuilder.add_bonds`` keyword dicts, one per rule
    (``packing_from_specimen`` gives one per link, each with explicit ``pairs`` of ball
    indices = the specimen's stone order), a single such dict, or None."""
    position: np.ndarray
    radius: np.ndarray
    mould_radius: float
    height: float
    material: object
    axis_xy: tuple = (0.0, 0.0)
    bonds: list[dict] | dict | None = None

    def bond_rules(self) -> list[dict]:
        """``bonds`` as a list of ``SceneBuilder.add_bonds`` keyword dicts ([] for none)."""
        if not self.bonds:
            return []
        return [self.bonds] if isinstance(self.bonds, dict) else list(self.bonds)

    @property
    def d50(self) -> float:
        """Mass-median particle diameter (m)."""
        r = np.sort(self.radius)
        m = np.cumsum(r ** 3)
        return float(2.0 * r[np.searchsorted(m, 0.5 * m[-1])])

    @classmethod
    def cloud(cls, count: int, radius_min: float, radius_max: float, mould_radius: float, height: float,
              material, seed: int = 1, bonds: dict | None = None) -> "Packing":
        """``count`` spheres with radii uniform in [radius_min, radius_max] (m) placed without
        overlap in a mould of radius ``mould_radius`` and ``height`` (m), largest first
        (a loose cloud: the test's consolidation compacts it)."""
        from dem.generate import cloud
        c = {"count": int(count), "radius_min": float(radius_min), "radius_max": float(radius_max),
             "seed": int(seed), "shape": "cylinder", "center": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
             "radius": float(mould_radius), "length": float(height)}
        r, p = cloud(c, "specimen")
        return cls(np.asarray(p, float), np.asarray(r, float), float(mould_radius), float(height), material,
                   bonds=bonds)


    def compacted(self, pressure: float, friction: float = 0.0, **config) -> "Packing":
        """This packing compressed isotropically to ``pressure`` (Pa) by the servo-controlled
        platen and lateral wall, with the interparticle friction set to ``friction`` (-) while
        it is compressed (0: the densest packing, the classical frictionless preparation),
        returned with its new positions, mould radius and height and its own material.
        ``config``: further ``TEST_KEYS`` of the consolidation."""
        import dataclasses
        loose = dataclasses.replace(self, material=dataclasses.replace(self.material, friction=float(friction)))
        # a preparation: one rigid cylinder whatever boundary the tests will use
        test = TriaxialTest({**config, "confining_pressure": float(pressure), "boundary": "cylinder"}, packing=loose)
        test.consolidate()
        sim = test.sim
        pos = sim.snapshot(what=("balls",))["balls"]["position"]
        z0 = float(test.bottom.position[2])
        pos = pos - np.array([0.0, 0.0, z0])
        return dataclasses.replace(self, position=pos, mould_radius=test.side.radius, height=test._height())


# ---------------------------------------------------------------------------------------
# One test
# ---------------------------------------------------------------------------------------

def passed_peak(strain: float, q0: float, q: float, q_peak: float, strain_at_peak: float, drop: float,
                min_strain: float) -> bool:
    """Whether a test at axial strain ``strain`` (-) with deviator ``q`` (Pa; ``q0`` at the
    start of shearing) is past its peak ``q_peak`` (Pa, at ``strain_at_peak``): at least
    0.5 % axial strain beyond the peak and ``min_strain`` in all, and the rise of the
    deviator since the start fallen by the fraction ``drop``."""
    return (q_peak > q0 and strain >= max(strain_at_peak + 0.005, min_strain)
            and q - q0 < (1.0 - drop) * (q_peak - q0))


class _TestEnds(StageDone):
    """Reached when the test has finished shearing; its step bound is the consolidation's
    limit plus the shearing stage's length at the current time step (an upper bound, exact
    once shearing has started)."""

    def remaining_steps(self, sim) -> int:
        t, cfg = self.test, self.test.config
        shear = int(math.ceil(cfg["max_axial_strain"] / (t.rate * sim.dt))) + 1
        if t.stage == "consolidate":
            return max(1, cfg["max_consolidation_steps"] - sim.step_count) + shear
        return max(1, t.consolidation_steps + shear - sim.step_count)


class _RingFollower:
    """A controller (``Simulation.controllers``) that keeps a stack of rings spanning the
    specimen: ring i of N spans [z_b + i (z_t − z_b)/N, z_b + (i + 1)(z_t − z_b)/N] between
    the bottom (z_b) and top (z_t) platens, so the rings shorten with the specimen as a
    membrane's hoops do, end to end, never apart. Every ``every`` steps (after the top
    platen's servo has set its speed) each ring's axis point gets the velocity of its
    place in the stack and its length the rate (v_t − v_b)/N, plus what closes any drift
    from that place within the next ``every`` steps; between updates the platens move at
    constant speed, so the stack follows them exactly (to rounding)."""

    def __init__(self, test, every: int):
        self.test = test
        self.every = int(every)

    def update(self, sim) -> None:
        t = self.test
        n = len(t.rings)
        zb, zt = float(t.bottom.position[2]), float(t.top.position[2])
        vb, vt = float(t.bottom.velocity[2]), float(t.top.velocity[2])
        span = self.every * sim.dt
        for i, ring in enumerate(t.rings):
            p = ring.position
            z = zb + (zt - zb) * i / n
            length = (zt - zb) / n
            v = vb + (vt - vb) * i / n + (z - float(p[2])) / span
            ring.velocity = [0.0, 0.0, v]
            ring.length_rate = (vt - vb) / n + (length - ring.length) / span


TEST_KEYS = {
    "confining_pressure": Key("float", 1.0e5, "Pa", "confining pressure σ3 held by the lateral servo", min=0.0),
    "axial_strain_rate": Key("float", None, "1/s",
                             "axial strain rate ε̇; default: the rate that gives the target inertial number",
                             min=0.0, min_open=True),
    "inertial_number": Key("float", 2.0e-4, "-", "target inertial number I = ε̇ d50 √(ρ/p) when axial_strain_rate "
                           "is not given", min=0.0, min_open=True, max=1.0e-2),
    "max_inertial_number": Key("float", 1.0e-3, "-", "inertial number above which the result is flagged "
                               "not quasi-static", min=0.0, min_open=True),
    "max_axial_strain": Key("float", 0.08, "-", "stop at this axial strain", min=0.0, min_open=True, max=0.5),
    "post_peak_drop": Key("float", 0.2, "-", "stop once σ1−σ3 has fallen this fraction below its peak",
                          min=0.0, min_open=True, max=1.0),
    "min_axial_strain": Key("float", 0.02, "-", "no stop past a peak before this axial strain: a loose "
                            "skeleton's first peak at a few tenths of a percent may give way to hardening", min=0.0),
    "seating_pressure": Key("float", 2.0e4, "Pa", "consolidation pressure of an unconfined test (σ3 = 0)",
                            min=0.0, min_open=True),
    "consolidation_tolerance": Key("float", 0.01, "-", "relative stress error of both servos (averaged "
                                   "over a chunk's servo updates) that ends consolidation", min=0.0, min_open=True, max=0.5),
    "equilibrium_ratio": Key("float", 0.01, "-", "mean unbalanced-force ratio below which the consolidated "
                             "specimen is in equilibrium", min=0.0, min_open=True),
    "max_consolidation_steps": Key("int", 400_000, "-", "consolidation that has not converged by then is an "
                                   "error", min=1),
    "servo_gain": Key("float", 0.5, "-", "PFC servo gain α (0 < α < 2)", min=0.0, min_open=True, max=2.0),
    "servo_max_speed": Key("float", 0.05, "m/s", "speed limit of the servo-controlled walls", min=0.0,
                           min_open=True),
    "servo_every": Key("int", 10, "-", "steps between servo updates", min=1),
    "boundary": Key("str", "cylinder", "-", "lateral boundary: one rigid cylinder, or a stack of rings (independent "
                    "frictionless cylinder segments, each with its own servo: the specimen can bulge)",
                    choices=("cylinder", "rings")),
    "rings": Key("int", 8, "-", "boundary = \"rings\": number of rings in the stack (8 on a Ø100 × 150 mm "
                 "specimen: rings about 19 mm high, two coarse stones, enough contacts per ring for its servo "
                 "and enough rings to resolve a barrel)", min=1, max=64),
    "platen_friction": Key("float", 0.0, "-", "friction coefficient between the particles and the platens "
                           "(0: lubricated ends; the lateral wall is always frictionless, as a membrane)", min=0.0),
    "local_damping": Key("float", 0.7, "-", "PFC local damping α for the quasi-static test (0 ≤ α < 1)",
                         min=0.0, max=0.99),
    "record_strain": Key("float", 5.0e-4, "-", "axial strain between rows of the test's table", min=0.0,
                         min_open=True),
    "safety": Key("float", 0.2, "-", "fraction of the critical time step used (0 < safety ≤ 1)",
                  min=0.0, min_open=True, max=1.0),
}


class TriaxialTest(Protocol):
    """One triaxial test at one confining pressure (see the module doc); ``packing`` is the
    specimen (``Packing``). Summary units: Pa, −, degrees."""

    name = "triaxial"
    keys = TEST_KEYS
    chunk_steps = 100

    def __init__(self, config: dict | None = None, packing: Packing | None = None, **overrides):
        super().__init__(config, **overrides)
        if packing is None:
            raise ConfigError("triaxial.specimen", None, "a triaxial test needs a specimen (Packing)")
        self.packing = packing
        self.stage = "consolidate"
        self.rows: list[list[float]] = []
        self.peak = (-math.inf, -1)          # (deviator Pa, row index)
        self.consolidation_steps = 0
        self._settled = 0

    # ---- scene ------------------------------------------------------------------------
    @property
    def consolidation_pressure(self) -> float:
        """Pressure the specimen is consolidated to (Pa)."""
        s3 = self.config["confining_pressure"]
        return s3 if s3 > 0 else self.config["seating_pressure"]

    def build(self):
        from dem.builder import SceneBuilder
        from dem.simulation import Settings, Simulation
        cfg, pk = self.config, self.packing
        import dataclasses
        b = SceneBuilder()
        mat = b.add_material(pk.material)
        # the lateral wall stands for the membrane, which carries no shear: frictionless, so
        # that the platens carry the whole axial load (a rough wall would take part of it)
        side = b.add_material(dataclasses.replace(pk.material, name=f"{mat.name}-membrane", friction=0.0,
                                                  rolling_friction=0.0))
        ends = b.add_material(dataclasses.replace(pk.material, name=f"{mat.name}-platen",
                                                  friction=cfg["platen_friction"], rolling_friction=0.0))
        b.add_balls(pk.radius, pk.position, material=mat.name)
        cx, cy = pk.axis_xy
        b.add_plane([cx, cy, 0.0], [0, 0, 1], material=ends.name, name="bottom")
        b.add_plane([cx, cy, pk.height], [0, 0, -1], material=ends.name, name="top")
        rings = cfg["boundary"] == "rings"
        if rings:
            # a stack of finite cylinders end to end over the specimen's height: ring i spans
            # [i h/N, (i + 1) h/N] (the same product for one ring's end and the next's start)
            n, hr = cfg["rings"], pk.height / cfg["rings"]
            for i in range(n):
                b.add_cylinder([cx, cy, i * hr], [0, 0, 1], pk.mould_radius, material=side.name, inside=True,
                               length=hr, name=f"ring{i}")
        else:
            b.add_cylinder([cx, cy, 0.0], [0, 0, 1], pk.mould_radius, material=side.name, inside=True, name="side")
        for rule in pk.bond_rules():
            b.add_bonds(**rule)
        model = b.finalize(energy=False, local_damping=cfg["local_damping"])
        sim = Simulation(model, Settings(gravity=(0.0, 0.0, 0.0), local_damping=cfg["local_damping"],
                                         safety=cfg["safety"]))
        p = self.consolidation_pressure
        self.rate = cfg["axial_strain_rate"] or cfg["inertial_number"] / (
            self.packing.d50 * math.sqrt(self.packing.material.density / p))
        self.top = sim.walls["top"]
        self.bottom = sim.walls["bottom"]
        kw = dict(gain=cfg["servo_gain"], max_speed=cfg["servo_max_speed"], every=cfg["servo_every"])
        if rings:
            self.rings = [sim.walls[f"ring{i}"] for i in range(cfg["rings"])]
            self.side = None
            self.top_servo = self.top.servo(stress=p, area=self._area(), **kw)
            # each ring holds the pressure on its own lateral area 2π r_i h_i (its servo
            # reads the ring's live radius and length)
            self.lateral_servos = [r.servo(radial_stress=p, **kw) for r in self.rings]
            self.side_servo = None
            # after the top servo in the controllers: the rings take its new speed at once
            self.follower = _RingFollower(self, every=cfg["servo_every"])
            sim.controllers.append(self.follower)
            self.follower.update(sim)
        else:
            self.rings = None
            self.side = sim.walls["side"]
            self.top_servo = self.top.servo(stress=p, area=self._area(), **kw)
            self.side_servo = self.side.servo(radial_stress=p, area=self._lateral_area(), **kw)
            self.lateral_servos = [self.side_servo]
        # a linked specimen's table adds the links broken so far (-)
        self.linked = bool(pk.bond_rules())
        self.COLUMNS = TriaxialTest.COLUMNS + [f"ring{i}_{q}" for i in range(len(self.rings or ()))
                                               for q in ("radius", "sigma3")] + (["broken_links"] if self.linked else [])
        return sim

    def _height(self) -> float:
        return float(self.top.position[2] - self.bottom.position[2])

    def _ring_shape(self) -> tuple[np.ndarray, np.ndarray]:
        """Radii (m) and lengths (m) of the rings now."""
        return (np.array([r.radius for r in self.rings]), np.array([r.length for r in self.rings]))

    def _area(self) -> float:
        """Cross-section the platens load (m²): πR², or with rings the stack's volume over its
        height, Σ π r_i² h_i / Σ h_i (the mean section of the bulging specimen)."""
        if self.rings is None:
            return math.pi * self.side.radius ** 2
        r, h = self._ring_shape()
        return float(np.sum(math.pi * r * r * h) / np.sum(h))

    def _lateral_area(self) -> float:
        """Area the lateral pressure acts on (m²): 2πRh, or the rings' Σ 2π r_i h_i."""
        if self.rings is None:
            return 2.0 * math.pi * self.side.radius * self._height()
        r, h = self._ring_shape()
        return float(np.sum(2.0 * math.pi * r * h))

    def _volume(self) -> float:
        """The specimen's volume inside the boundary (m³): πR²h, or Σ π r_i² h_i."""
        if self.rings is None:
            return math.pi * self.side.radius ** 2 * self._height()
        r, h = self._ring_shape()
        return float(np.sum(math.pi * r * r * h))

    def _radius(self) -> float:
        """The lateral boundary's radius (m): the cylinder's, or the rings' equivalent radius
        √(A/π) of the mean section."""
        return self.side.radius if self.rings is None else math.sqrt(self._area() / math.pi)

    def ring_stresses(self) -> list[float]:
        """Each ring's radial force over its own lateral area 2π r_i h_i (Pa); [] for the
        single cylinder."""
        if self.rings is None:
            return []
        return [r.radial_force / r.lateral_area for r in self.rings]

    # ---- readings ---------------------------------------------------------------------
    def wall_stresses(self) -> tuple[float, float]:
        """σ1 (Pa): the platens' mean axial force over πR²; σ3 (Pa): the lateral wall's radial
        force over 2πRh (compression positive). With rings: over the mean section
        Σ π r_i² h_i / Σ h_i, and the rings' total radial force over their total lateral area
        Σ 2π r_i h_i."""
        f_axial = 0.5 * (float(self.top.force[2]) - float(self.bottom.force[2]))
        if self.rings is None:
            return f_axial / self._area(), self.side.radial_force / self._lateral_area()
        return f_axial / self._area(), sum(r.radial_force for r in self.rings) / self._lateral_area()

    def internal_stresses(self, sim) -> tuple[float, float, float]:
        """Love–Weber average over the specimen: σ1, σ3 (Pa, compression positive; σ3 the
        mean of the two horizontal normal stresses) and the coordination number (-)."""
        from dem.measure import Region
        z0 = float(self.bottom.position[2])
        if self.rings is None:
            c = self.side.position
            reg = Region.cylinder([c[0], c[1], z0], [0, 0, 1], self.side.radius, self._height())
            m = sim.measure(reg, samples=1000)
            s = -np.asarray(m["stress"])
        else:
            # every ball of the bulging stack lies within its widest ring; the sum over them
            # is divided by the stack's own volume
            c = self.rings[0].position
            reg = Region.cylinder([c[0], c[1], z0], [0, 0, 1], max(r.radius for r in self.rings), self._height())
            m = sim.measure(reg, samples=1000)
            s = -np.asarray(m["stress"]) * (reg.volume / self._volume())
        return float(s[2, 2]), float(0.5 * (s[0, 0] + s[1, 1])), float(m["coordination_number"])

    # ---- stages -----------------------------------------------------------------------
    def stop_criteria(self):
        return [_TestEnds(self)]

    def consolidate(self, progress=None) -> None:
        """Build the test and run its consolidation stage only (the specimen is then at the
        consolidation pressure, in equilibrium, ready to shear)."""
        if self.sim is None:
            self.sim = self.build()
        start = self.sim.step_count
        chunk_done(self, self.sim)
        while self.stage == "consolidate":
            self.advance(self.sim, self.chunk_steps)
            chunk_done(self, self.sim)
            if progress is not None:
                done = self.sim.step_count - start
                progress(done, None, f"{self.name}: consolidating, t = {self.sim.time:.4g} s")

    def advance(self, sim, steps: int, callback=None, callback_every: int = 100) -> None:
        if self.side_servo is not None:
            self.side_servo.area = self._lateral_area()
        if self.stage == "consolidate":
            self.top_servo.area = self._area()
        sim.run(steps=int(steps))
        if self.stage == "consolidate":
            self._check_consolidated(sim)
        elif self.stage == "shear":
            self._shear(sim)

    def _check_consolidated(self, sim) -> None:
        cfg = self.config
        tol = cfg["consolidation_tolerance"]
        # the servos' errors averaged over this chunk's updates: a stiff packing's wall
        # forces ring between updates (Servo.mean_error)
        n = max(1, self.chunk_steps // cfg["servo_every"])
        ok = abs(self.top_servo.mean_error(n)) < tol and max(abs(s.mean_error(n)) for s in self.lateral_servos) < tol
        ok = ok and sim.unbalanced_force_ratio() < cfg["equilibrium_ratio"]
        self._settled = self._settled + 1 if ok else 0
        if self._settled >= 3:
            self._start_shear(sim)
        elif sim.step_count >= cfg["max_consolidation_steps"]:
            raise ConfigError("triaxial.max_consolidation_steps", cfg["max_consolidation_steps"],
                              f"consolidation to {self.consolidation_pressure:g} Pa did not converge (servo errors "
                              f"{self.top_servo.mean_error(n):+.3f} top, "
                              f"{max((s.mean_error(n) for s in self.lateral_servos), key=abs):+.3f} side); "
                              "raise it or loosen consolidation_tolerance")

    def _start_shear(self, sim) -> None:
        cfg, pk = self.config, self.packing
        self.consolidation_steps = sim.step_count
        self.h0, self.r0 = self._height(), self._radius()
        self.v0 = self._volume()
        self.s1_0, self.s3_0 = self.wall_stresses()
        if self.rings is None:
            self.porosity_consolidated = 1.0 - float(np.sum(4.0 / 3.0 * np.pi * pk.radius ** 3)) / (
                math.pi * self.r0 ** 2 * self.h0)
        else:
            self.porosity_consolidated = 1.0 - float(np.sum(4.0 / 3.0 * np.pi * pk.radius ** 3)) / self.v0
            self.ring_r0 = self._ring_shape()[0]
        self.top_servo.stop()
        v = 0.5 * self.rate * self.h0
        self.top.velocity = [0.0, 0.0, -v]
        self.bottom.velocity = [0.0, 0.0, v]
        if self.rings is not None:
            # the platens' speeds are constant from now: the rings need setting once a chunk
            self.follower.every = self.chunk_steps
            self.follower.update(sim)
        if cfg["confining_pressure"] > 0:
            if self.side_servo is not None:
                self.side_servo.area = self._lateral_area()
        else:   # unconfined: the lateral wall steps back out of the way
            for s, w in zip(self.lateral_servos, self.rings or [self.side]):
                s.stop()
                w.radial_velocity = 10.0 * v
        self.stage = "shear"
        self._record(sim)

    def _shear(self, sim) -> None:
        cfg = self.config
        if cfg["confining_pressure"] <= 0:
            for w in self.rings or [self.side]:
                if w.radius > 1.3 * self.r0:
                    w.radial_velocity = 0.0
        ea = 1.0 - self._height() / self.h0
        if ea >= self.rows[-1][1] + cfg["record_strain"] or ea >= cfg["max_axial_strain"]:
            self._record(sim)
        if ea >= cfg["max_axial_strain"]:
            self.stage = "done"
            return
        q_peak, k = self.peak
        if passed_peak(ea, self.rows[0][5], self.rows[-1][5], q_peak, self.rows[k][1], cfg["post_peak_drop"],
                       cfg["min_axial_strain"]):
            self.stage = "done"

    COLUMNS = ["time", "axial_strain", "volumetric_strain", "sigma1", "sigma3", "deviator", "confining_error",
               "inertial_number", "coordination_number", "lw_sigma1", "lw_sigma3", "height", "radius"]

    def _record(self, sim) -> None:
        s1, s3 = self.wall_stresses()
        lw1, lw3, cn = self.internal_stresses(sim)
        h, r = self._height(), self._radius()
        ea = 1.0 - h / self.h0
        if self.rings is None:
            ev = 1.0 - (r * r * h) / (self.r0 ** 2 * self.h0)
        else:
            ev = 1.0 - self._volume() / self.v0
        s3_target = self.config["confining_pressure"]
        err = (s3 - s3_target) / s3_target if s3_target > 0 else 0.0
        # an unconfined test's mean stress falls to 0 where I means nothing: at least the
        # consolidation pressure (the seating pressure) is used there
        p = max((s1 + 2.0 * s3) / 3.0, self.consolidation_pressure if self.config["confining_pressure"] <= 0 else 0.0,
                1e-9 * self.consolidation_pressure)
        inertial = stress_strain.inertial_number(self.rate, self.packing.d50, self.packing.material.density, p)
        q = s1 - s3
        rings = []
        for radius, s3_ring in zip([w.radius for w in self.rings or ()], self.ring_stresses()):
            rings += [radius, s3_ring]
        broken = [sim.bond_figures()["broken"]] if self.linked else []
        self.rows.append([sim.time, ea, ev, s1, s3, q, err, inertial, cn, lw1, lw3, h, r] + rings + broken)
        if q > self.peak[0]:
            self.peak = (q, len(self.rows) - 1)

    # ---- results ----------------------------------------------------------------------
    def table(self) -> Table:
        """The test's rows (units: s, −, −, Pa, Pa, Pa, −, −, −, Pa, Pa, m, m)."""
        return Table(list(self.COLUMNS), [list(r) for r in self.rows])

    def summarize(self, sim) -> dict:
        t = self.table()
        # links (mastic) at the end of the test: installed, intact, broken in tension / shear
        bonds = sim.bond_figures() if sim.model.features.bonds else {}
        if len(t.rows) < 3:
            raise ConfigError("triaxial.record_strain", self.config["record_strain"],
                              "the test recorded fewer than three rows; lower record_strain")
        fig = stress_strain.analyse(t.column("axial_strain"), t.column("deviator"), t.column("volumetric_strain"))
        k = self.peak[1]
        row = self.rows[k]
        col = self.COLUMNS.index
        lw_q = row[col("lw_sigma1")] - row[col("lw_sigma3")]
        err = np.abs(t.column("confining_error"))
        inertial = t.column("inertial_number")
        out = {
            "confining_pressure": self.config["confining_pressure"],
            "peak_deviator_stress": row[col("deviator")],
            "axial_strain_at_peak": row[col("axial_strain")],
            "e50": fig.e50, "poisson_ratio": fig.poisson_ratio, "dilatancy_angle_deg": fig.dilatancy_angle,
            "sigma1_at_peak": row[col("sigma1")], "sigma3_at_peak": row[col("sigma3")],
            "love_weber_deviator_at_peak": lw_q,
            "confining_error_max": float(err.max()), "confining_error_rms": float(np.sqrt(np.mean(err ** 2))),
            "inertial_number_max": float(inertial.max()),
            "quasi_static": bool(inertial.max() <= self.config["max_inertial_number"]),
            "axial_strain_rate": self.rate, "consolidation_steps": self.consolidation_steps,
            "porosity_consolidated": self.porosity_consolidated, "particles": int(self.packing.radius.size),
            "specimen_height": self.h0, "specimen_diameter": 2.0 * self.r0,
            "links": bonds.get("count", 0), "broken_links": bonds.get("broken", 0),
            "broken_links_tension": bonds.get("broken_tension", 0), "broken_links_shear": bonds.get("broken_shear", 0),
        }
        if self.rings is not None:
            out["rings"] = self.ring_figures(t, k)
        return out

    def ring_figures(self, t: Table, k: int) -> list[dict]:
        """Per ring, bottom first: its radius (m) and radial strain r/r0 − 1 (-, > 0 bulging)
        at the peak (table row ``k``), its σ3 there (Pa) and its largest relative σ3 error
        over the shearing (-)."""
        s3 = self.config["confining_pressure"]
        out = []
        for i, r0 in enumerate(self.ring_r0):
            radius, sigma3 = t.column(f"ring{i}_radius"), t.column(f"ring{i}_sigma3")
            err = np.abs(sigma3 - s3) / s3 if s3 > 0 else np.zeros_like(sigma3)
            out.append({"ring": i, "radius_at_peak": float(radius[k]), "radial_strain_at_peak": float(radius[k] / r0 - 1.0),
                        "sigma3_at_peak": float(sigma3[k]), "sigma3_error_max": float(err.max())})
        return out

    def tables(self, sim) -> dict[str, Table]:
        return {"test": self.table()}

    def figures(self, sim) -> dict[str, object]:
        return {"stress_strain": _curve_plot([self]), "volumetric": _volumetric_plot([self])}


def _series_plot(tests: list["TriaxialTest"], column: str, scale: float, ylabel: str):
    """A figure maker: ``column`` of each test's table (times ``scale``) against axial strain (%)."""
    def make():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(6.0, 4.0))
        ax = fig.add_subplot()
        for t in tests:
            tb = t.table()
            ax.plot(100 * tb.column("axial_strain"), scale * tb.column(column),
                    label=f"σ3 = {t.config['confining_pressure'] / 1e6:.3g} MPa")
        ax.set_xlabel("axial strain εa (%)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        return fig
    return make


def _curve_plot(tests):
    return _series_plot(tests, "deviator", 1e-6, "deviator stress σ1 − σ3 (MPa)")


def _volumetric_plot(tests):
    return _series_plot(tests, "volumetric_strain", 100.0, "volumetric strain εv (%, contraction +)")


# ---------------------------------------------------------------------------------------
# A series over confining pressures
# ---------------------------------------------------------------------------------------

SERIES_KEYS = {
    "confining_pressures": Key("list[float]", [0.0, 1.0e5, 2.0e5, 4.0e5], "Pa",
                               "confining pressures σ3 of the series (at least two different ones)"),
    **{k: v for k, v in TEST_KEYS.items() if k != "confining_pressure"},
}


class TriaxialSeries(Series):
    """Triaxial tests of one specimen at several confining pressures, and the Mohr–Coulomb
    envelope of their peaks (c in Pa, φ in degrees). ``packing``: the specimen (``Packing``);
    every test starts from it afresh."""

    name = "triaxial"
    keys = SERIES_KEYS
    test_class = TriaxialTest

    def check(self, config: dict) -> None:
        ps = config["confining_pressures"]
        if len(ps) < 2 or len(set(ps)) < 2 or min(ps) < 0:
            raise ConfigError("triaxial.confining_pressures", ps,
                              "needs at least two different confining pressures ≥ 0 (Pa)")

    def variants(self) -> list[tuple[dict, str]]:
        base = {k: v for k, v in self.config.items() if k != "confining_pressures"}
        return [({**base, "confining_pressure": s3}, f"σ3 = {s3 / 1e6:.3g} MPa") for s3 in self.config["confining_pressures"]]

    def result(self) -> ProtocolResult:
        tests = [r.summary for r in self.results]
        s3 = [t["sigma3_at_peak"] if t["confining_pressure"] > 0 else 0.0 for t in tests]
        s1 = [t["sigma1_at_peak"] for t in tests]
        env = mohr_coulomb.fit([t["confining_pressure"] for t in tests],
                               [t["confining_pressure"] + t["peak_deviator_stress"] for t in tests])
        summary = {"cohesion": env.cohesion, "cohesion_MPa": env.cohesion / 1e6,
                   "friction_angle_deg": env.friction_angle, "r2": env.r_squared,
                   "cohesion_se": env.cohesion_se, "friction_angle_se_deg": env.friction_angle_se,
                   "tests": tests, "measured_sigma3_at_peak": s3, "measured_sigma1_at_peak": s1}
        tables = {f"test-{n + 1}": t.table() for n, t in enumerate(self.tests)}
        figures = {"stress_strain": _curve_plot(self.tests), "volumetric": _volumetric_plot(self.tests),
                   "mohr_circles": mohr_coulomb.mohr_circles_figure(
                       [t["confining_pressure"] for t in tests],
                       [t["confining_pressure"] + t["peak_deviator_stress"] for t in tests], env)}
        self.envelope = env
        return ProtocolResult(self.name, dict(self.config), summary, None, tables, figures, self.run_figures(),
                              "every confining pressure tested")


# ---------------------------------------------------------------------------------------
# The config document of `mastic run triaxial`: [specimen], [triaxial], [materials.aggregate]
# ---------------------------------------------------------------------------------------

#: the stones' contact parameters a triaxial config may override ([materials.aggregate]);
#: defaults are those the specimen was made with
AGGREGATE_KEYS = ("youngs_modulus", "poisson_ratio", "friction", "restitution", "rolling_friction")

#: the embedded default of `mastic run triaxial` (no CONFIG): a small AC-13 specimen of
#: spheres above 4.75 mm and the usual four confining pressures; a few minutes on two cores
DEFAULT_CONFIG = """\
[specimen]
seed = 1
[specimen.mould]
diameter = 0.060          # m
height = 0.060            # m
[specimen.gradation]
name = "AC-13"
cut_size = 0.00475        # m: finer aggregate is mastic

[triaxial]
confining_pressures = [0.0, 1.0e5, 2.0e5, 4.0e5]   # Pa
max_axial_strain = 0.04
inertial_number = 8.0e-4
"""


def _aggregate_keys() -> dict:
    from protocols.specimen import SECTIONS
    return {k: SECTIONS["particles"][k] for k in AGGREGATE_KEYS}


def stone_material(particles: dict, density: float, overrides: dict | None = None):
    """The stones' ``dem.Material`` (Hertz–Mindlin) from a specimen's ``[particles]`` keys,
    its aggregate density (kg/m³) and the overrides of ``[materials.aggregate]``."""
    from dem.materials import Material
    from dem.scenefile import validate_table
    keys = _aggregate_keys()
    base = validate_table(keys, {k: particles[k] for k in keys if k in particles}, "specimen.particles")
    over = validate_table(keys, overrides or {}, "materials.aggregate")
    given = {k: over[k] for k in (overrides or {})}
    p = {**base, **given}
    return Material(name="stone", model="hertz", density=float(density), youngs_modulus=p["youngs_modulus"],
                    poisson_ratio=p["poisson_ratio"], friction=p["friction"], restitution=p["restitution"],
                    rolling_friction=p["rolling_friction"])


def packing_from_specimen(data: dict, material) -> Packing:
    """A ``Packing`` of a specimen (``protocols.specimen.load_specimen``'s dict or a
    finished ``Specimen``'s ``specimen_data``): a cylinder mould only. A specimen with
    mastic links (header ``mastic``, array ``link_pairs``) gets them as ``bonds``: one
    ``SceneBuilder.add_bonds`` rule per link (``protocols.mastic.link_rules``)."""
    from protocols.mastic import link_rules
    m = data["header"]["mould"]
    if m.get("shape") != "cylinder":
        raise ConfigError("specimen.mould.shape", m.get("shape"), 'a triaxial specimen is a cylinder (shape = "cylinder")')
    radius = np.asarray(data["radius"], float)
    mastic = data["header"].get("mastic", {"model": "none"})
    bonds = None
    if mastic["model"] != "none":
        bonds = link_rules(mastic["model"], mastic["params"], data["link_pairs"], radius) or None
    position = np.asarray(data["position"], float)
    # the top platen is seated on the highest stone, as a laboratory seats it on the
    # specimen: the mould's height is the whole mix's, and above a specimen's top stones
    # lies mastic only (the AC-13 specimens' stones end 10 % (Ø60 × 60 mm) and 16 % (Ø100 × 150 mm) below it,
    # and a platen started there spent most of the consolidation's step budget reaching them)
    top = float(np.max(position[:, 2] + radius)) if len(radius) else float(m["height"])
    return Packing(position, radius, 0.5 * float(m["diameter"]), min(float(m["height"]), top), material, bonds=bonds)


class SpecimenDocument:
    """What the config documents of the tests on a specimen share: ``[specimen]``
    (``file = "specimen.npz"``, or the sections of `mastic specimen make` inline) and
    ``[materials.aggregate]`` (``AGGREGATE_KEYS``), validated by ``read_specimen`` before
    Taichi starts; ``make_specimen(progress)`` makes or loads it."""

    test = "test"                    # the test's name, in messages

    def read_specimen(self, doc: dict, tables: tuple, base_dir: str | None) -> dict:
        """Check the document's tables (``tables`` allowed), ``[materials.aggregate]`` and
        ``[specimen]``; returns the ``[specimen]`` table."""
        import os
        from dem.scenefile import validate_table
        from protocols.specimen import Specimen, load_specimen
        for k in doc:
            if k not in tables:
                raise ConfigError(k, "…", "unknown table; allowed: " + ", ".join(
                    "[materials.aggregate]" if t == "materials" else f"[{t}]" for t in tables))
        mats = doc.get("materials", {})
        if not isinstance(mats, dict) or any(k != "aggregate" for k in mats):
            raise ConfigError("materials", list(mats) if isinstance(mats, dict) else mats,
                              "allowed: [materials.aggregate]")
        self.overrides = dict(mats.get("aggregate", {}))
        validate_table(_aggregate_keys(), self.overrides, "materials.aggregate")
        spec = doc.get("specimen")
        if not isinstance(spec, dict):
            raise ConfigError("specimen", spec, f'a {self.test} test needs [specimen] (file = "specimen.npz", or its '
                              "sections inline as in `mastic specimen make`)")
        self.specimen_file, self.specimen = None, None
        if "file" in spec:
            if len(spec) > 1:
                raise ConfigError("specimen.file", spec["file"], "give either file or the specimen's sections, not both")
            path = spec["file"]
            if base_dir and not os.path.isabs(path):
                path = os.path.join(base_dir, path)
            self.specimen_file = load_specimen(path)
        else:
            self.specimen = Specimen(spec)
        return spec

    def mould_diameter(self) -> float:
        """The specimen's mould diameter (m; inf for a prism)."""
        if self.specimen_file is not None:
            return float(self.specimen_file["header"]["mould"].get("diameter", math.inf))
        mould = self.specimen.plan["mould"]
        return mould.diameter if mould.shape == "cylinder" else math.inf

    def make_specimen(self, progress=None) -> tuple[dict, object, dict, dict]:
        """Make the specimen (inline) or take the file's: its data (``load_specimen``'s dict),
        the stones' material, its figures for the summary and the files to write with the
        result (specimen.npz when made here)."""
        files = {}
        if self.specimen is not None:
            res = self.specimen.run(progress=None if progress is None else
                                    (lambda d, t, m: progress(d, t, f"specimen: {m}")))
            data = self.specimen.specimen_data(self.specimen.sim)
            particles, density = self.specimen.config["particles"], self.specimen.config["mix"]["aggregate_density"]
            spec_fig = {**res.summary, **_mastic_figures(res.summary.get("mastic", {}))}
            from protocols.specimen import write_specimen
            files["specimen.npz"] = lambda path, data=data: write_specimen(path, data)
        else:
            data = self.specimen_file
            h = data["header"]
            particles, density = h.get("stone", {}), h["mix"]["aggregate_density"]
            spec_fig = {**{k: h["volumetrics"].get(k) for k in ("coarse_volume_fraction", "air_voids_percent",
                                                                 "vma_percent", "vfa_percent")},
                        **_mastic_figures(h.get("mastic", {}))}
        figures = {k: v for k, v in spec_fig.items() if isinstance(v, (int, float, str))}
        return data, stone_material(particles, density, self.overrides), figures, files


class TriaxialDocument(SpecimenDocument):
    """A whole `mastic run triaxial` config: ``[specimen]`` (``file = "specimen.npz"``, or the
    sections of `mastic specimen make` inline), ``[triaxial]`` (``SERIES_KEYS``) and
    ``[materials.aggregate]`` (``AGGREGATE_KEYS``). Validated on construction, before Taichi
    starts; ``run(progress)`` makes the specimen if needed and runs the series."""

    test = "triaxial"

    def __init__(self, doc: dict, base_dir: str | None = None):
        spec = self.read_specimen(doc, ("specimen", "triaxial", "materials"), base_dir)
        # the series' keys, checked now with a placeholder specimen
        self.series_config = TriaxialSeries(doc.get("triaxial", {}), packing=_PLACEHOLDER).config
        self.config = {"specimen": spec, "triaxial": self.series_config, "materials": {"aggregate": self.overrides}}

    def run(self, progress=None) -> ProtocolResult:
        """Make the specimen (inline) or take the file's, run the series; the result carries
        the specimen's figures and, when made here, its specimen.npz."""
        data, material, spec_fig, files = self.make_specimen(progress)
        series = TriaxialSeries(self.series_config, packing=packing_from_specimen(data, material))
        out = series.run(progress=progress)
        out.summary["specimen"] = spec_fig
        out.document = self.config
        out.files.update(files)
        return out


def _mastic_figures(m: dict) -> dict:
    """The specimen's mastic figures a triaxial result.json reports (m, counts)."""
    return {"mastic_model": m.get("model", "none"), "film_thickness": m.get("film_thickness"),
            "compaction_film": m.get("compaction_film"), "link_gap": m.get("link_gap"), "links": m.get("links", 0)}


_PLACEHOLDER = Packing(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, None)


def document_packing(document: "TriaxialDocument", progress=None) -> Packing:
    """The specimen of a triaxial config as a ``Packing``: made here when ``[specimen]`` is
    inline, else read from its file (what ``TriaxialDocument.run`` tests; the viewer runs
    the tests one by one on it)."""
    data, material, _, _ = document.make_specimen(progress)
    return packing_from_specimen(data, material)
