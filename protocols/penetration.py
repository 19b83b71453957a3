"""The uniaxial penetration test (单轴贯入试验): a flat steel indenter pressed into a bonded specimen.

One test (``PenetrationTest``) takes a specimen (``protocols.triaxial.Packing``) out of its
mould: it stands unconfined on a rigid base plate (a plane at z = 0) and a rigid cylindrical
indenter with a flat face, coaxial with the specimen, is pressed into the centre of its top
face at a constant speed. A dry (unbonded) unconfined specimen has no strength and
collapses, so the packing must be bonded (``Packing.bonds``: ``SceneBuilder.add_bonds``
keywords, mastic as bonds).

The indenter is a mesh wall (``dem/walls/mesh.py``): a closed cylinder made by trimesh, with a
flat face of exactly the nominal area πa² (the polygon's vertex radius is scaled so) and a
sharp rim. A plane would have no edge and a cylinder wall has no end face; a mesh has both,
its force is the handle's ``force`` and it moves by its ``velocity``.

It runs in two stages:

1. **settle**: without the mould the specimen relaxes against its bonds (the particles'
   locked-in contact forces) until the mean unbalanced-force ratio is below
   ``equilibrium_ratio``; the indenter waits just above the highest particle under it;
2. **penetration**: the indenter moves down at the constant speed v; the load P(δ) (N) is
   the force of the particles on it, the penetration δ (m) its travel since the first
   contact. It stops at ``max_penetration`` or once the load has fallen ``post_peak_drop``
   below its peak.

Figures: peak load P (N), penetration strength Rτ = fτ·P/A (Pa; A = πa², fτ the geometry
coefficient ``coefficient``), the initial stiffness (the least-squares slope of P(δ) between
10 % and 40 % of the peak, N/m) and the failure mode: the bonds broken in tension and in
shear, where they broke (radial bins in r/R, height bins in z/h; zones: the 45° cone under
the face, r ≤ a − depth, the rest of the column under the indenter r ≤ a, a ring
a < r ≤ (a + R)/2 and the sides beyond).

Quasi-static control: the inertial number I = (v/D) d50 √(ρ/p) (D the indenter diameter, p the
indenter pressure P/A, at least ``reference_pressure``) is recorded; by default v is the speed
that gives I = ``inertial_number`` at ``reference_pressure``. The laboratory's 1 mm/min would
take 10⁵–10⁶ times more steps; the result states the rate scaling v / ``lab_speed``. Bonds and
stones without viscosity are rate-independent once quasi-static; with Burgers (viscous)
links the scaling changes the response and is the modeller's choice.

``PenetrationSeries`` runs the test for several indenter diameters (the indenter-size study);
``PenetrationDocument`` is the config of ``mastic run penetration``; ``elastic_constants``
measures E and ν of a packing in a small-strain uniaxial compression (for the flat-punch
check, ``flat_punch_stiffness``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from dem.errors import ConfigError

from .base import Key, Protocol, ProtocolResult, Series, StageDone, Table
from .triaxial import Packing, SpecimenDocument

__all__ = ["PenetrationTest", "PenetrationSeries", "PenetrationDocument", "TEST_KEYS", "SERIES_KEYS",
           "DEFAULT_CONFIG", "penetration_strength", "flat_punch_stiffness", "elastic_constants",
           "indenter_mesh", "initial_stiffness"]

#: laboratory rate of the test (asphalt_tests.md): 1 mm/min (m/s)
LAB_SPEED = 1.0e-3 / 60.0


def penetration_strength(peak_load: float, indenter_diameter: float, coefficient: float) -> float:
    """Rτ = fτ·P/A (Pa): peak load P (N), indenter diameter D (m, A = πD²/4), fτ (-)."""
    return float(coefficient) * float(peak_load) / (math.pi * 0.25 * float(indenter_diameter) ** 2)


def flat_punch_stiffness(radius: float, youngs_modulus: float, poisson_ratio: float) -> float:
    """Stiffness (N/m) of a rigid flat circular punch of ``radius`` a (m) on an elastic
    half-space (Boussinesq 1885; Sneddon 1965): K = 2 a E / (1 − ν²)."""
    return 2.0 * radius * youngs_modulus / (1.0 - poisson_ratio ** 2)


def layer_factor(radius: float, height: float, poisson_ratio: float) -> float:
    """Leading-order stiffening of the flat punch by a rigid base at depth h (-): the base
    removes the half-space's settlement below it, which far from the punch is Boussinesq's
    point-load settlement on the axis, u(h) = P (1 + ν)(3 − 2ν) / (2π E h); relative to the
    punch's δ = P (1 − ν²)/(2 a E) that is β a/h with β = (3 − 2ν) / (π (1 − ν)), so
    K_layer ≈ K / (1 − β a/h). Valid for a/h ≪ 1 (β a/h = 0.26 at a/h = 0.25, ν = 0.2)."""
    beta = (3.0 - 2.0 * poisson_ratio) / (math.pi * (1.0 - poisson_ratio))
    x = beta * radius / height
    if x >= 1.0:
        raise ConfigError("penetration.layer_factor", radius / height, "a/h far too large for the leading-order "
                          "layer correction")
    return 1.0 / (1.0 - x)


def indenter_mesh(diameter: float, length: float, sections: int = 64) -> np.ndarray:
    """Triangles (T, 3, 3) of a closed cylinder along z, its flat face at z = 0 and its top at
    z = ``length`` (m), a regular polygon of ``sections`` sides whose area is exactly πD²/4."""
    import trimesh
    a = 0.5 * diameter
    # the polygon of vertex radius a' has area (n/2) a'² sin(2π/n): scale a' so that it is πa²
    scale = math.sqrt(2.0 * math.pi / (sections * math.sin(2.0 * math.pi / sections)))
    m = trimesh.creation.cylinder(radius=a * scale, height=length, sections=sections)
    m.apply_translation([0.0, 0.0, 0.5 * length])
    return np.asarray(m.triangles, float)


def initial_stiffness(penetration, load, lo: float = 0.1, hi: float = 0.4) -> float:
    """Least-squares slope (N/m) of load against penetration over the loading branch between
    ``lo`` and ``hi`` of the peak load; nan with fewer than three points there."""
    d, f = np.asarray(penetration, float), np.asarray(load, float)
    if d.size < 3:
        return math.nan
    k = int(np.argmax(f))
    d, f = d[: k + 1], f[: k + 1]
    sel = (f >= lo * f[-1]) & (f <= hi * f[-1])
    if np.count_nonzero(sel) < 3:
        return math.nan
    return float(np.polyfit(d[sel], f[sel], 1)[0])


# ---------------------------------------------------------------------------------------
# One test
# ---------------------------------------------------------------------------------------

class _TestEnds(StageDone):
    """Reached when the test has finished; its step bound: the settle limit plus the
    penetration stage at the current step (exact once penetrating)."""

    def remaining_steps(self, sim) -> int:
        t, cfg = self.test, self.test.config
        m = cfg["max_penetration"]
        if t.stage == "settle":
            travel = 2.0 * m + t.clearance
        elif t.contact_at is None:     # at most clearance + m to the first contact (else an error), then m
            travel = m + max(0.0, t.clearance + m - (t.z_start - t.indenter_z()))
        else:
            travel = max(0.0, m - (t.contact_at - t.indenter_z()))
        pen = int(math.ceil(travel / (t.speed * sim.dt))) + 1
        if t.stage == "settle":
            return max(1, cfg["max_settle_steps"] - sim.step_count) + pen
        return pen


TEST_KEYS = {
    "indenter_diameter": Key("float", 0.0285, "m", "diameter D of the flat steel indenter (Ø28.5 mm for Ø100 mm "
                             "specimens, Ø42 mm for Ø150 mm)", min=0.0, min_open=True),
    "coefficient": Key("float", 0.339, "-", "geometry coefficient fτ of Rτ = fτ·P/A (0.339: Ø100 mm specimen, "
                       "Ø28.5 mm indenter)", min=0.0, min_open=True),
    "penetration_speed": Key("float", None, "m/s", "indenter speed v; default: the speed that gives the target "
                             "inertial number at reference_pressure", min=0.0, min_open=True),
    "inertial_number": Key("float", 1.0e-3, "-", "target inertial number I = (v/D) d50 √(ρ/p) when "
                           "penetration_speed is not given", min=0.0, min_open=True, max=1.0e-1),
    "reference_pressure": Key("float", 1.0e6, "Pa", "indenter pressure p that sets the default speed and floors "
                              "the recorded inertial number", min=0.0, min_open=True),
    "max_inertial_number": Key("float", 1.0e-2, "-", "inertial number above which the result is flagged not "
                               "quasi-static", min=0.0, min_open=True),
    "lab_speed": Key("float", LAB_SPEED, "m/s", "the laboratory's rate (1 mm/min), for the rate scaling reported",
                     min=0.0, min_open=True),
    "max_penetration": Key("float", 0.004, "m", "stop at this penetration", min=0.0, min_open=True),
    "post_peak_drop": Key("float", 0.3, "-", "stop once the load has fallen this fraction below its peak",
                          min=0.0, min_open=True, max=1.0),
    "post_peak_travel": Key("float", None, "m", "the drop must also come this far past the peak's penetration "
                            "(default: d50/4; seating on one loose stone is no peak)", min=0.0),
    "record_penetration": Key("float", 2.0e-5, "m", "penetration between rows of the test's table", min=0.0,
                              min_open=True),
    "indenter_friction": Key("float", None, "-", "friction coefficient particle–indenter (default: the stones')",
                             min=0.0),
    "base_friction": Key("float", None, "-", "friction coefficient particle–base plate (default: the stones')",
                         min=0.0),
    "equilibrium_ratio": Key("float", 0.01, "-", "mean unbalanced-force ratio that ends the settle stage",
                             min=0.0, min_open=True),
    "max_settle_steps": Key("int", 200_000, "-", "a specimen not in equilibrium by then is an error", min=1),
    "radial_bins": Key("int", 4, "-", "radial bins (uniform in r/R) of the broken bonds' table", min=1),
    "height_bins": Key("int", 4, "-", "height bins (uniform in z/h) of the broken bonds' table", min=1),
    "local_damping": Key("float", 0.7, "-", "PFC local damping α for the quasi-static test (0 ≤ α < 1)",
                         min=0.0, max=0.99),
    "gravity": Key("bool", False, "-", "gravity on the specimen (its self-weight is small against the load)"),
    "safety": Key("float", 0.2, "-", "fraction of the critical time step used (0 < safety ≤ 1)",
                  min=0.0, min_open=True, max=1.0),
}


def rigid(material, name: str, friction: float):
    """The walls' material: ``material`` made rigid (infinite springs or Young's modulus, so
    that a particle–wall pair has the particle's own stiffness), with ``friction`` (-) and no
    rolling resistance: steel against the stones is far stiffer than they are."""
    return dataclasses.replace(material, name=name, friction=float(friction), rolling_friction=0.0,
                               normal_stiffness=math.inf, shear_stiffness=math.inf, youngs_modulus=math.inf)


def _specimen_geometry(pk: Packing) -> tuple[float, float]:
    """The specimen's radius R (m, its outermost particle's extent from the axis) and height h
    (m, its highest particle's top above the base at z = 0)."""
    cx, cy = pk.axis_xy
    rho = np.hypot(pk.position[:, 0] - cx, pk.position[:, 1] - cy)
    return float(np.max(rho + pk.radius)), float(np.max(pk.position[:, 2] + pk.radius))


class PenetrationTest(Protocol):
    """One penetration test with one indenter (see the module doc); ``packing``: the bonded
    specimen (``Packing`` with its base at z = 0). Summary units: N, m, Pa, N/m, −."""

    name = "penetration"
    keys = TEST_KEYS
    chunk_steps = 100

    def __init__(self, config: dict | None = None, packing: Packing | None = None, **overrides):
        super().__init__(config, **overrides)
        if packing is None:
            raise ConfigError("penetration.specimen", None, "a penetration test needs a specimen (Packing)")
        check_specimen(self.config, packing)
        self.packing = packing
        self.stage = "settle"
        self.rows: list[list[float]] = []
        self.peak = (-math.inf, -1)            # (load N, row index)
        self.settle_steps = 0
        self.contact_at = None                 # indenter z (m) at first contact
        self._settled = 0

    # ---- scene ------------------------------------------------------------------------
    @property
    def indenter_radius(self) -> float:
        return 0.5 * self.config["indenter_diameter"]

    @property
    def indenter_area(self) -> float:
        """Nominal face area A = πD²/4 (m²), the mesh face's exact area."""
        return math.pi * self.indenter_radius ** 2

    def build(self):
        from dem.builder import SceneBuilder
        from dem.simulation import Settings, Simulation
        cfg, pk = self.config, self.packing
        b = SceneBuilder()
        mat = b.add_material(pk.material)
        fi = pk.material.friction if cfg["indenter_friction"] is None else cfg["indenter_friction"]
        fb = pk.material.friction if cfg["base_friction"] is None else cfg["base_friction"]
        steel = b.add_material(rigid(pk.material, f"{mat.name}-indenter", fi))
        base = b.add_material(rigid(pk.material, f"{mat.name}-base", fb))
        b.add_balls(pk.radius, pk.position, material=mat.name)
        cx, cy = pk.axis_xy
        self.R, self.h = _specimen_geometry(pk)
        a = self.indenter_radius
        rho = np.hypot(pk.position[:, 0] - cx, pk.position[:, 1] - cy)
        under = rho < a + pk.radius
        top = float(np.max((pk.position[:, 2] + pk.radius)[under])) if np.any(under) else self.h
        d50 = pk.d50
        self.clearance = 0.02 * d50
        self.z_start = top + self.clearance
        length = max(a, 2.0 * d50)
        tris = indenter_mesh(cfg["indenter_diameter"], length) + np.array([cx, cy, self.z_start])
        b.add_plane([cx, cy, 0.0], [0, 0, 1], material=base.name, name="base")
        b.add_mesh(tris, material=steel.name, name="indenter")
        for rule in pk.bond_rules():
            b.add_bonds(**rule)
        model = b.finalize(energy=False, local_damping=cfg["local_damping"])
        g = (0.0, 0.0, -9.81) if cfg["gravity"] else (0.0, 0.0, 0.0)
        sim = Simulation(model, Settings(gravity=g, local_damping=cfg["local_damping"], safety=cfg["safety"]))
        self.speed = cfg["penetration_speed"] or cfg["inertial_number"] * cfg["indenter_diameter"] / (
            d50 * math.sqrt(pk.material.density / cfg["reference_pressure"]))
        self.indenter = sim.walls["indenter"]
        self.base = sim.walls["base"]
        self.bonds_installed = int(sim.snapshot(what=("bonds",))["bonds"]["i"].size)
        return sim

    # ---- readings ---------------------------------------------------------------------
    def load(self) -> float:
        """The load P (N): the particles' push on the indenter, upwards (+z)."""
        return float(self.indenter.force[2])

    def indenter_z(self) -> float:
        """Height of the indenter's face (m)."""
        return self.z_start + float(self.indenter.position[2] - self._z_ref)

    # ---- stages -----------------------------------------------------------------------
    def stop_criteria(self):
        return [_TestEnds(self)]

    def advance(self, sim, steps: int, callback=None, callback_every: int = 100) -> None:
        sim.run(steps=int(steps))
        if self.stage == "settle":
            self._check_settled(sim)
        elif self.stage == "penetrate":
            self._penetrate(sim)

    def _check_settled(self, sim) -> None:
        cfg = self.config
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = sim.unbalanced_force_ratio()
        # nan: no force anywhere (a lattice of touching balls), which is equilibrium
        ok = ratio < cfg["equilibrium_ratio"] or math.isnan(ratio)
        self._settled = self._settled + 1 if ok else 0
        if self._settled >= 3:
            self._start(sim)
        elif sim.step_count >= cfg["max_settle_steps"]:
            raise ConfigError("penetration.max_settle_steps", cfg["max_settle_steps"],
                              f"the specimen out of its mould did not settle (unbalanced-force ratio {ratio:.3g}); "
                              "raise it, or bond the specimen (an unbonded one collapses)")

    def _start(self, sim) -> None:
        self.settle_steps = sim.step_count
        self._z_ref = float(self.indenter.position[2])
        self.indenter.velocity = [0.0, 0.0, -self.speed]
        self.stage = "penetrate"
        snap = sim.snapshot(what=("bonds",))["bonds"]
        self.broken_before = int(np.count_nonzero(snap["state"] != 0))

    def _penetrate(self, sim) -> None:
        cfg = self.config
        f = self.load()
        z = self.indenter_z()
        if self.contact_at is None:
            if f <= 0.0:
                if self.z_start - z > self.clearance + cfg["max_penetration"]:
                    raise ConfigError("penetration.indenter_diameter", cfg["indenter_diameter"],
                                      "the indenter met no particle; is the specimen under it?")
                return
            self.contact_at = z + self.speed * sim.dt * self.chunk_steps   # the chunk that touched
            self.contact_at = min(self.contact_at, self.z_start)
            self._record(sim, f)
            return
        delta = self.contact_at - z
        if delta >= self.rows[-1][1] + cfg["record_penetration"] or delta >= cfg["max_penetration"]:
            self._record(sim, f)
        if delta >= cfg["max_penetration"]:
            self.stage = "done"
            return
        p, k = self.peak
        travel = 0.25 * self.packing.d50 if cfg["post_peak_travel"] is None else cfg["post_peak_travel"]
        if (p > 0 and delta >= self.rows[k][1] + travel
                and self.rows[-1][2] < (1.0 - cfg["post_peak_drop"]) * p):
            self.stage = "done"

    COLUMNS = ["time", "penetration", "load", "pressure", "inertial_number", "bonds_broken", "broken_tension",
               "broken_shear", "indenter_contacts"]

    def _record(self, sim, f: float) -> None:
        from .stress_strain import inertial_number
        delta = max(0.0, self.contact_at - self.indenter_z())
        p = f / self.indenter_area
        inertial = inertial_number(self.speed / self.config["indenter_diameter"], self.packing.d50,
                                   self.packing.material.density, max(p, self.config["reference_pressure"]))
        c = sim.bond_figures() if self.bonds_installed else {"broken_tension": 0, "broken_shear": 0}
        bt, bs = int(c.get("broken_tension", 0)), int(c.get("broken_shear", 0))
        self.rows.append([sim.time, delta, f, p, inertial, bt + bs, bt, bs, self.indenter.contact_count])
        if f > self.peak[0]:
            self.peak = (f, len(self.rows) - 1)

    # ---- results ----------------------------------------------------------------------
    def table(self) -> Table:
        """The test's rows (units: s, m, N, Pa, −, −, −, −, −)."""
        return Table(list(self.COLUMNS), [list(r) for r in self.rows])

    def failure(self, sim) -> tuple[dict, Table]:
        """Where and how the bonds broke during penetration: figures and the (radial × height)
        bin table of bonds installed / broken in tension / in shear."""
        cfg, pk = self.config, self.packing
        snap = sim.snapshot(what=("bonds",))["bonds"]
        st, pos = snap["state"], snap["position"]
        cx, cy = pk.axis_xy
        r = np.hypot(pos[:, 0] - cx, pos[:, 1] - cy)
        z = pos[:, 2]
        nr, nz = cfg["radial_bins"], cfg["height_bins"]
        ir = np.clip((r / self.R * nr).astype(int), 0, nr - 1)
        iz = np.clip((z / self.h * nz).astype(int), 0, nz - 1)
        rows = []
        for a in range(nr):
            for b in range(nz):
                m = (ir == a) & (iz == b)
                rows.append([a / nr * self.R, (a + 1) / nr * self.R, b / nz * self.h, (b + 1) / nz * self.h,
                             int(m.sum()), int(np.count_nonzero(m & (st == 1))), int(np.count_nonzero(m & (st == 2)))])
        table = Table(["r_min", "r_max", "z_min", "z_max", "bonds", "broken_tension", "broken_shear"], rows)
        a = self.indenter_radius
        depth = self.h - z
        cone = r <= a - depth                    # the 45° cone under the face (the dead zone of a punch)
        zones = {"cone": cone, "under_indenter": (r <= a) & ~cone, "ring": (r > a) & (r <= 0.5 * (a + self.R)),
                 "sides": r > 0.5 * (a + self.R)}
        n = int(st.size)
        bt, bs = int(np.count_nonzero(st == 1)), int(np.count_nonzero(st == 2))
        broken = bt + bs
        out = {"bonds": n, "bonds_broken": broken, "bonds_broken_fraction": broken / n if n else 0.0,
               "broken_tension": bt, "broken_shear": bs,
               "shear_share": bs / broken if broken else 0.0, "tension_share": bt / broken if broken else 0.0,
               "failure_mode": "none" if not broken else ("shear" if bs >= bt else "tension"),
               "zones": {k: {"bonds": int(m.sum()), "broken_tension": int(np.count_nonzero(m & (st == 1))),
                             "broken_shear": int(np.count_nonzero(m & (st == 2))),
                             "broken_share": (int(np.count_nonzero(m & (st != 0))) / broken) if broken else 0.0}
                         for k, m in zones.items()}}
        if broken:
            zb = z[st != 0]
            out["broken_mean_depth"] = float(np.mean(self.h - zb))
            out["broken_mean_radius"] = float(np.mean(r[st != 0]))
        return out, table

    def summarize(self, sim) -> dict:
        cfg = self.config
        if len(self.rows) < 3:
            raise ConfigError("penetration.record_penetration", cfg["record_penetration"],
                              "the test recorded fewer than three rows; lower record_penetration")
        t = self.table()
        P, k = self.peak
        inertial = t.column("inertial_number")
        fail, _ = self.failure(sim)
        return {
            "peak_load": P,
            "penetration_strength": penetration_strength(P, cfg["indenter_diameter"], cfg["coefficient"]),
            "indenter_diameter": cfg["indenter_diameter"],
            "coefficient": cfg["coefficient"],
            "indenter_area": self.indenter_area,
            "penetration_at_peak": self.rows[k][1],
            "initial_stiffness": initial_stiffness(t.column("penetration"), t.column("load")),
            "inertial_number_max": float(inertial.max()), "inertial_number_at_peak": float(inertial[k]),
            "quasi_static": bool(inertial.max() <= cfg["max_inertial_number"]),
            "penetration_speed": self.speed, "lab_speed": cfg["lab_speed"],
            "rate_scaling": self.speed / cfg["lab_speed"],
            "time_scaling": "none: the indenter moves at penetration_speed, rate_scaling times the laboratory's; "
                            "no density or time scaling",
            "settle_steps": self.settle_steps, "particles": int(self.packing.radius.size),
            "specimen_diameter": 2.0 * self.R, "specimen_height": self.h, "d50": self.packing.d50,
            "bonds_broken_settling": self.broken_before,
            **fail,
        }

    def tables(self, sim) -> dict[str, Table]:
        return {"test": self.table(), "failure": self.failure(sim)[1]}

    def figures(self, sim) -> dict[str, object]:
        return {"load_penetration": _curve_plot([self])}


def check_specimen(cfg: dict, pk: Packing, where: str = "penetration.indenter_diameter") -> None:
    """The indenter must fit on the specimen's top face: D < the specimen's diameter."""
    if pk.material is None:
        return
    R, _ = _specimen_geometry(pk)
    for d in cfg.get("indenter_diameters") or [cfg["indenter_diameter"]]:
        if d >= 2.0 * R:
            raise ConfigError("penetration.indenter_diameters" if cfg.get("indenter_diameters") else where, d,
                              f"the indenter must be narrower than the specimen (diameter {2.0 * R:.4g} m)")


def _curve_plot(tests: list[PenetrationTest]):
    """Load (kN) against penetration (mm) of each test, its peak marked."""
    def make():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(6.0, 4.0))
        ax = fig.add_subplot()
        for t in tests:
            tb = t.table()
            d, f = 1e3 * tb.column("penetration"), 1e-3 * tb.column("load")
            line, = ax.plot(d, f, label=f"D = {1e3 * t.config['indenter_diameter']:.3g} mm")
            k = int(np.argmax(f))
            ax.plot([d[k]], [f[k]], "o", color=line.get_color())
        ax.set_xlabel("penetration δ (mm)")
        ax.set_ylabel("load P (kN)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        return fig
    return make


def _study_plot(summaries: list[dict]):
    """Rτ (MPa) and the shear share of broken bonds against the indenter diameter (mm)."""
    def make():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(6.0, 4.0))
        ax = fig.add_subplot()
        d = [1e3 * s["indenter_diameter"] for s in summaries]
        ax.plot(d, [1e-6 * s["penetration_strength"] for s in summaries], "o-", label="Rτ")
        ax.set_xlabel("indenter diameter D (mm)")
        ax.set_ylabel("penetration strength Rτ (MPa)")
        ax.grid(True, alpha=0.3)
        ax2 = ax.twinx()
        ax2.plot(d, [100 * s["shear_share"] for s in summaries], "s--", color="tab:red",
                 label="bonds broken in shear")
        ax2.plot(d, [100 * (s["zones"]["cone"]["broken_share"] + s["zones"]["under_indenter"]["broken_share"])
                     for s in summaries], "^:",
                 color="tab:green", label="broken under the indenter")
        ax2.set_ylabel("share of broken bonds (%)")
        ax2.set_ylim(0, 100)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize="small")
        fig.tight_layout()
        return fig
    return make


# ---------------------------------------------------------------------------------------
# The indenter-size study
# ---------------------------------------------------------------------------------------

SERIES_KEYS = {
    "indenter_diameters": Key("list[float]", None, "m", "indenter diameters of the size study (default: one "
                              "test with indenter_diameter)"),
    **TEST_KEYS,
}

#: what result.json gives per test (the rest is in each test's own figures)
_HEADLINE = ("peak_load", "penetration_strength", "indenter_diameter")


class PenetrationSeries(Series):
    """Penetration tests of one specimen with each indenter of ``indenter_diameters`` (or the
    one ``indenter_diameter``), each on a fresh copy of it. The summary's ``peak_load``,
    ``penetration_strength`` and ``indenter_diameter`` are the test with ``indenter_diameter``
    (the first of the list when it is not in it); ``tests`` holds each test's figures."""

    name = "penetration"
    keys = SERIES_KEYS
    test_class = PenetrationTest

    def __init__(self, config: dict | None = None, packing: Packing | None = None, **overrides):
        super().__init__(config, packing=packing, **overrides)
        check_specimen(self.config, packing)

    def check(self, config: dict) -> None:
        ds = config["indenter_diameters"] or []
        if any(not (d > 0 and math.isfinite(d)) for d in ds) or len(set(ds)) != len(ds):
            raise ConfigError("penetration.indenter_diameters", ds, "must be different diameters > 0 (m)")

    @property
    def diameters(self) -> list[float]:
        return list(self.config["indenter_diameters"] or [self.config["indenter_diameter"]])

    def variants(self) -> list[tuple[dict, str]]:
        base = {k: v for k, v in self.config.items() if k != "indenter_diameters"}
        return [({**base, "indenter_diameter": d}, f"D = {1e3 * d:.3g} mm") for d in self.diameters]

    def result(self) -> ProtocolResult:
        tests = [r.summary for r in self.results]
        d0 = self.config["indenter_diameter"]
        head = next((t for t in tests if t["indenter_diameter"] == d0), tests[0])
        summary = {k: head[k] for k in _HEADLINE}
        summary.update({k: head[k] for k in ("coefficient", "initial_stiffness", "penetration_at_peak",
                                             "failure_mode", "shear_share", "quasi_static", "rate_scaling",
                                             "penetration_speed", "inertial_number_max", "time_scaling")})
        if self.config["indenter_diameters"]:
            summary["tests"] = tests
        tables = {}
        for n, t in enumerate(self.tests):
            tables[f"test-{n + 1}"] = t.table()
            tables[f"failure-{n + 1}"] = t.failure(t.sim)[1]
        figures = {"load_penetration": _curve_plot(self.tests)}
        if len(tests) > 1:
            figures["strength_diameter"] = _study_plot(tests)
        return ProtocolResult(self.name, dict(self.config), summary, None, tables, figures, self.run_figures(),
                              "every indenter tested")


# ---------------------------------------------------------------------------------------
# E and ν of a packing: small-strain unconfined compression (for the flat-punch check)
# ---------------------------------------------------------------------------------------

def _relax(sim, ratio: float, max_steps: int, chunk: int = 500, min_steps: int = 3000) -> None:
    """Run until the mean unbalanced-force ratio has stayed below ``ratio`` for three checks
    in a row, ``min_steps`` at least (a packing let out of its mould first moves freely)."""
    n, ok = 0, 0
    while n < max_steps:
        sim.run(steps=chunk)
        n += chunk
        with np.errstate(invalid="ignore", divide="ignore"):
            r = sim.unbalanced_force_ratio()
        ok = ok + 1 if (r < ratio or math.isnan(r)) else 0
        if ok >= 3 and n >= min_steps:
            return
    raise ConfigError("elastic_constants.max_steps", max_steps, f"the packing did not reach equilibrium "
                      f"(unbalanced-force ratio {r:.3g} ≥ {ratio:g})")


def elastic_constants(packing: Packing, strain: float = 2e-4, ratio: float = 1e-4, max_steps: int = 200_000,
                      local_damping: float = 0.7, safety: float = 0.3) -> dict:
    """Young's modulus E (Pa) and Poisson's ratio ν (-) of a bonded ``packing`` in unconfined
    uniaxial compression between two frictionless platens: from equilibrium (mean
    unbalanced-force ratio below ``ratio``) the top platen is lowered by ``strain``·h and the
    packing brought to equilibrium again. σ is the platens' mean force change over πR²
    (R the specimen's radius); the axial and radial strains are the least-squares slopes of
    the particles' displacements (u_z against z, u_r against r), so the platens' contact
    layers do not count; ``E_platens`` uses the platens' travel instead."""
    from dem.builder import SceneBuilder
    from dem.simulation import Settings, Simulation
    pk = packing
    R, h = _specimen_geometry(pk)
    b = SceneBuilder()
    mat = b.add_material(pk.material)
    smooth = b.add_material(rigid(pk.material, f"{mat.name}-platen", 0.0))
    b.add_balls(pk.radius, pk.position, material=mat.name)
    cx, cy = pk.axis_xy
    b.add_plane([cx, cy, 0.0], [0, 0, 1], material=smooth.name, name="bottom")
    b.add_plane([cx, cy, h], [0, 0, -1], material=smooth.name, name="top")
    for rule in pk.bond_rules():
        b.add_bonds(**rule)
    sim = Simulation(b.finalize(energy=False, local_damping=local_damping),
                     Settings(gravity=(0.0, 0.0, 0.0), local_damping=local_damping, safety=safety))
    top, bottom = sim.walls["top"], sim.walls["bottom"]
    _relax(sim, ratio, max_steps)

    def state():
        x = sim.snapshot(what=("balls",))["balls"]["position"].copy()
        return x, 0.5 * (float(top.force[2]) - float(bottom.force[2])), float(top.position[2])
    x0, f0, z0 = state()
    steps = 2000
    top.velocity = [0.0, 0.0, -strain * h / (steps * sim.dt)]
    sim.run(steps=steps)
    top.velocity = [0.0, 0.0, 0.0]
    _relax(sim, ratio, max_steps)
    x1, f1, z1 = state()
    u = x1 - x0
    rel = x0[:, :2] - np.array([cx, cy])
    rr = np.linalg.norm(rel, axis=1)
    ur = np.einsum("ij,ij->i", u[:, :2], rel) / np.maximum(rr, 1e-300)
    zz = x0[:, 2] - np.mean(x0[:, 2])
    ez = float(np.polyfit(zz, u[:, 2], 1)[0])            # du_z/dz (negative: shortening)
    er = float(rr @ ur / (rr @ rr))                       # u_r = ε_r r through the axis
    sigma = (f1 - f0) / (math.pi * R * R)
    e_plat = (z0 - z1) / h
    return {"youngs_modulus": sigma / -ez, "poisson_ratio": er / -ez, "E_platens": sigma / e_plat,
            "axial_strain": -ez, "radial_strain": er, "stress": sigma, "radius": R, "height": h}


# ---------------------------------------------------------------------------------------
# The config document of `mastic run penetration`: [specimen], [penetration],
# [materials.aggregate], [bonds]
# ---------------------------------------------------------------------------------------

#: the embedded default of `mastic run penetration` (no CONFIG): a small AC-13 specimen of
#: spheres above 4.75 mm bonded by parallel bonds (mastic) and a study of three indenters
#: scaled to it (Ø28.5/Ø100 of its diameter and one either side); a few minutes on two cores
DEFAULT_CONFIG = """\
[specimen]
seed = 1
[specimen.mould]
diameter = 0.060          # m
height = 0.040            # m
[specimen.gradation]
name = "AC-13"
cut_size = 0.00475        # m: finer aggregate is mastic
[specimen.particles]
youngs_modulus = 5.0e8    # Pa: soft stones, a larger time step (a small, quick demonstration)

[bonds]                   # the mastic as parallel bonds between stones within 0.5 mm
kind = "parallel"
gap = 5.0e-4              # m
radius_multiplier = 0.5
bond_normal_stiffness = 2.0e11   # Pa/m
bond_shear_stiffness = 1.0e11    # Pa/m
tensile_strength = 2.0e6  # Pa
cohesion = 2.0e6          # Pa

[penetration]
indenter_diameter = 0.0171            # m: 28.5/100 of the Ø60 mm specimen
indenter_diameters = [0.012, 0.0171, 0.024]
max_penetration = 0.003               # m
"""


class PenetrationDocument(SpecimenDocument):
    """A whole `mastic run penetration` config: ``[specimen]`` (``file = "specimen.npz"``, or
    the sections of `mastic specimen make` inline, as ``TriaxialDocument`` takes them),
    ``[penetration]`` (``SERIES_KEYS``), ``[materials.aggregate]`` (the stones' overrides) and
    ``[bonds]`` (``kind`` "parallel", "contact" or "burgers", ``gap`` m, and that law's keys:
    the mastic as bonds of a specimen that has none of its own; a specimen whose packing
    already has bonds is used as it is, and [bonds] with it is an error). Validated on
    construction, before Taichi starts."""

    test = "penetration"

    def __init__(self, doc: dict, base_dir: str | None = None):
        from dem.bondlaws import make_law
        spec = self.read_specimen(doc, ("specimen", "penetration", "materials", "bonds"), base_dir)
        bonds = doc.get("bonds")
        self.bonds = None
        if bonds is not None:
            if not isinstance(bonds, dict):
                raise ConfigError("bonds", bonds, "must be a table: kind, gap (m) and the law's keys")
            bonds = dict(bonds)
            kind = bonds.pop("kind", "parallel")
            gap = bonds.pop("gap", None)
            if gap is None or isinstance(gap, bool) or not isinstance(gap, (int, float)) or not (
                    math.isfinite(gap) and gap >= 0):
                raise ConfigError("bonds.gap", gap, "required: a finite surface gap ≥ 0 (m) within which stones bond")
            make_law(kind, "bonds", **bonds)
            self.bonds = {"kind": kind, "gap": float(gap), **bonds}
        self.series_config = PenetrationSeries(doc.get("penetration", {}), packing=_PLACEHOLDER).config
        diameter = self.mould_diameter()
        listed = bool(self.series_config["indenter_diameters"])
        for d in self.series_config["indenter_diameters"] or [self.series_config["indenter_diameter"]]:
            if d >= diameter:
                raise ConfigError("penetration.indenter_diameters" if listed else "penetration.indenter_diameter", d,
                                  f"the indenter must be narrower than the specimen's mould (diameter {diameter:g} m)")
        self.config = {"specimen": spec, "penetration": self.series_config,
                       "materials": {"aggregate": self.overrides}}
        if self.bonds is not None:
            self.config["bonds"] = dict(self.bonds)

    def packing(self, data: dict, material) -> Packing:
        """The specimen's ``Packing`` with its bonds: the specimen's own if it has them, else
        [bonds]; neither is an error (an unbonded specimen collapses without its mould)."""
        from protocols.triaxial import packing_from_specimen
        pk = packing_from_specimen(data, material)
        if getattr(pk, "bonds", None):
            if self.bonds is not None:
                raise ConfigError("bonds", self.bonds.get("kind"), "the specimen has its mastic bonds already; "
                                  "remove [bonds]")
            return pk
        if self.bonds is None:
            raise ConfigError("bonds", None, "the specimen has no bonds: an unconfined dry specimen has no strength; "
                              'add [bonds] (kind = "parallel", gap = m, and its strengths)')
        return dataclasses.replace(pk, bonds=dict(self.bonds))

    def run(self, progress=None) -> ProtocolResult:
        """Make the specimen (inline) or take the file's, run the tests; the result carries
        the specimen's figures and, when made here, its specimen.npz."""
        data, material, spec_fig, files = self.make_specimen(progress)
        series = PenetrationSeries(self.series_config, packing=self.packing(data, material))
        out = series.run(progress=progress)
        out.summary["specimen"] = spec_fig
        out.document = self.config
        out.files.update(files)
        return out


_PLACEHOLDER = Packing(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, None)
