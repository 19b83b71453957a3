"""The eight Chung & Ooi (2011) verification tests as protocols (``protocols.base``).

Each case builds its impacts with the engine's public API (the paper's materials are
``dem.materials.Material``s from ``chung_ooi.MATERIALS``), runs until every contact has
ended, and compares with the reference solution of ``chung_ooi``: Hertz theory for tests
1–2, the input restitution for test 3, rigid-body impact theory for tests 4–8. A sweep runs
all its impacts side by side in one scene (each ball far from the others). The result's
summary holds the measured and reference figures and their largest relative error; tables
hold the curves, figures plot them.

``CASES`` maps ``chung_ooi_<n>`` to its protocol class; ``CASES["chung_ooi_4"](material=
"al_alloy").run().write("out")`` writes a run directory.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from dem.errors import ConfigError
from protocols.base import ContactsEnded, Key, Protocol, Steps, Table, line_plot

from . import chung_ooi as co


def _simulation(materials, balls, plane: str | None = None, safety: float = 0.05, record=()):
    """No-gravity scene: ``balls`` (radius m, position m, velocity m/s, spin rad/s, material)
    and optionally the plane z = 0 of material ``plane``."""
    from dem import SceneBuilder, Settings, Simulation
    b = SceneBuilder()
    for m in {m.name: m for m in materials}.values():
        b.add_material(m)
    for r, pos, v, w, mat in balls:
        b.add_ball(r, pos, v, w, mat)
    if plane is not None:
        b.add_plane([0, 0, 0], [0, 0, 1], plane, name="plane")
    return Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=safety), record=list(record))


def _common_keys(number: int) -> dict:
    """The keys of every case: the paper's material, time-step safety and a step bound."""
    spec = co.TESTS[number]
    return {
        "material": Key("str", spec.materials[0], "-", "the paper's sphere material", spec.materials),
        "safety": Key("float", 0.05, "-", "fraction of the critical time step", min=0.0, max=1.0, min_open=True),
        "max_steps": Key("int", 400_000, "-", "steps after which a run ends even if a contact is left", min=1),
    }


def _sweep_keys(number: int) -> dict:
    """The keys of an oblique sweep (tests 4–8): the common ones, the swept input and ζt."""
    spec = co.TESTS[number]
    return {**_common_keys(number),
            "sweep": Key("list[float]", [float(x) for x in spec.sweep], "m/s" if number == 5 else "deg",
                         spec.sweep_name),
            "shear_damping_ratio": Key("float", None, "-", "critical damping ratio ζt of the shear dashpot "
                                       "(default: as the normal one)", min=0.0)}


class ChungOoiCase(Protocol):
    """Running and comparing a Chung & Ooi test: ``class ChungOoiN(Family, number=N)`` names
    the case ``chung_ooi_N`` and declares its keys (``case_keys``)."""
    number = 0
    chunk_steps = 5

    def __init_subclass__(cls, number: int | None = None, **kwargs):
        super().__init_subclass__(**kwargs)
        if number is not None:
            cls.number, cls.name = number, f"chung_ooi_{number}"
            cls.keys = cls.case_keys(number)

    @classmethod
    def case_keys(cls, number: int) -> dict:
        return _common_keys(number)

    @property
    def spec(self) -> co.ChungOoiTest:
        return co.TESTS[self.number]

    def describe(self) -> str:
        return f"Chung & Ooi test {self.number} ({self.config['material']}): {self.spec.title}"

    def ball_material(self, name: str = "ball", **changes):
        """The configured paper material with the test's friction and restitution."""
        spec = self.spec
        m = co.MATERIALS[self.config["material"]]
        mu = 0.0 if math.isnan(spec.mu) else spec.mu
        e = 1.0 if math.isnan(spec.e) else spec.e
        return dataclasses.replace(m, **{"name": name, "friction": mu, "restitution": e, **changes})

    def stop_criteria(self):
        return [ContactsEnded(), Steps(self.config["max_steps"])]

    def check_separated(self):
        if self.stopped_by != ContactsEnded.description:
            raise RuntimeError(f"{self.name}: a contact did not end within {self.config['max_steps']} steps")


def _relative_errors(measured: dict, theory: dict) -> dict:
    return {k: abs(measured[k] / theory[k] - 1.0) for k in theory}


class NormalImpact(ChungOoiCase):
    """Tests 1 and 2: an elastic normal impact; peak force (N), peak overlap (m) and contact
    duration (s) against Hertz theory."""

    def build(self):
        spec, r, v = self.spec, self.spec.radius, self.spec.v1
        ball = self.ball_material()
        rec = ["contacts:max_normal_force", "contacts:max_overlap"]
        s = self.config["safety"]
        if self.number == 1:           # two identical spheres along x, each at 10 m/s
            return _simulation([ball], [(r, [0.0, 0, 0], [v, 0, 0], [0, 0, 0], "ball"),
                                        (spec.radius2, [r + spec.radius2 + 1e-6, 0, 0], [-spec.v2, 0, 0],
                                         [0, 0, 0], "ball")], safety=s, record=rec)
        wall = co.wall_material(ball)
        return _simulation([ball, wall], [(r, [0, 0, r + 1e-7], [0, 0, -v], [0, 0, 0], "ball")], wall.name,
                           safety=s, record=rec)

    def measured(self, sim) -> dict:
        h = sim.history
        f, d, t = h.column("contacts:max_normal_force"), h.column("contacts:max_overlap"), h.column("time")
        on = f > 0
        # the first and last rows in contact bracket the contact; each end is known to ±dt/2
        return {"peak_force": float(f.max()), "peak_overlap": float(d.max()),
                "duration": float(t[on][-1] - t[on][0] + sim.dt)}

    def theory(self) -> dict:
        ref = (co.theory_test1 if self.number == 1 else co.theory_test2)(self.config["material"])
        return {k: float(ref[k]) for k in ("peak_force", "peak_overlap", "duration")}

    def summarize(self, sim):
        self.check_separated()
        got, ref = self.measured(sim), self.theory()
        return {"measured": got, "theory": ref, "relative_error": _relative_errors(got, ref),
                "rebound_velocity": sim.ball_vector(0, "velocity").tolist()}


class ChungOoi1(NormalImpact, number=1):
    pass


class ChungOoi2(NormalImpact, number=2):
    pass


class ChungOoi3(ChungOoiCase, number=3):
    """Test 3: one ball per input restitution e on one plane; rebound/impact speed = e."""

    @classmethod
    def case_keys(cls, number):
        return {**_common_keys(number),
                "restitution": Key("list[float]", [round(0.1 * k, 10) for k in range(1, 11)], "-",
                                   "input coefficients of restitution, one ball each", min=0.0, max=1.0,
                                   min_open=True)}

    def build(self):
        r, v = self.spec.radius, self.spec.v1
        mats = [self.ball_material(f"e{k}", restitution=e) for k, e in enumerate(self.config["restitution"])]
        # an elastic plane of the same material with e = 1: the pair takes the ball's e
        wall = self.ball_material("wall", restitution=1.0)
        balls = [(r, [4.0 * r * q, 0, r + 1e-7], [0, 0, -v], [0, 0, 0], m.name) for q, m in enumerate(mats)]
        return _simulation(mats + [wall], balls, "wall", safety=self.config["safety"])

    def measured_restitution(self, sim) -> np.ndarray:
        return sim.engine.ball_arrays()["velocity"][:, 2] / self.spec.v1

    def summarize(self, sim):
        self.check_separated()
        got, e = self.measured_restitution(sim), np.asarray(self.config["restitution"])
        return {"measured": got.tolist(), "theory": e.tolist(),
                "max_relative_error": float(np.max(np.abs(got / e - 1.0)))}

    def tables(self, sim):
        return {"restitution": Table.from_columns(input=np.asarray(self.config["restitution"]),
                                                  measured=self.measured_restitution(sim))}

    def figures(self, sim):
        return {"restitution": line_plot(self.tables(sim)["restitution"], "input", ["input", "measured"],
                                         "input e (-)", "rebound/impact speed (-)", self.spec.title,
                                         {"input": "k-", "measured": "o"})}


class ObliqueSweep(ChungOoiCase):
    """Tests 4–8: a sweep of oblique impacts against rigid-body theory (exact where the
    contact slides throughout; ``compared`` keys on sliding points, all points for test 7
    whose contact never slips)."""
    chunk_steps = 2
    compared: tuple = ()

    @classmethod
    def case_keys(cls, number):
        return _sweep_keys(number)

    # what a subclass supplies: the pre-impact state, the scene, the measured post-impact state
    def pre(self) -> dict:
        return getattr(co, f"pre_state_test{self.number}")(np.asarray(self.config["sweep"]))

    def theory(self) -> dict:
        return getattr(co, f"theory_test{self.number}")(np.asarray(self.config["sweep"]),
                                                        material=self.config["material"])

    def measure(self, pre: dict, post: dict) -> dict:
        return getattr(co, f"measure_test{self.number}")(pre, post)

    def ball_material(self, name: str = "ball", **changes):
        return super().ball_material(name, shear_damping_ratio=self.config["shear_damping_ratio"], **changes)

    def outcome(self) -> dict:
        """pre, post (states), measured and theory (dicts of arrays), balls (ball arrays)."""
        if getattr(self, "_outcome", None) is None or self._outcome[0] != self.sim.step_count:
            self.check_separated()
            pre = self.pre()
            balls = self.sim.engine.ball_arrays()
            post = self.post(balls)
            self._outcome = (self.sim.step_count, {"pre": pre, "post": post, "balls": balls,
                                                   "measured": self.measure(pre, post), "theory": self.theory()})
        return self._outcome[1]

    def points(self, theory) -> np.ndarray:
        return np.asarray(theory["sliding"], bool)

    def summarize(self, sim):
        o = self.outcome()
        mask = self.points(o["theory"])
        err = {}
        for k in self.compared:
            a, b = np.asarray(o["measured"][k], float)[mask], np.asarray(o["theory"][k], float)[mask]
            scale = np.where(b != 0.0, np.abs(b), 1.0)
            err[k] = float(np.max(np.abs(a - b) / scale)) if a.size else 0.0
        return {"compared_points": int(mask.sum()), "points": int(mask.size), "max_relative_error": err,
                **self.conservation(o)}

    def tables(self, sim):
        o = self.outcome()
        cols = {"sweep": np.asarray(self.config["sweep"]), "sliding": np.asarray(o["theory"]["sliding"], int)}
        for k in self.compared:
            cols[f"measured_{k}"] = np.asarray(o["measured"][k], float)
            cols[f"theory_{k}"] = np.asarray(o["theory"][k], float)
        return {"sweep": Table.from_columns(**cols)}

    def figures(self, sim):
        k = self.compared[0]
        return {"sweep": line_plot(self.tables(sim)["sweep"], "sweep", [f"theory_{k}", f"measured_{k}"],
                                   self.spec.sweep_name.split(";")[0], k, self.spec.title,
                                   {f"theory_{k}": "k-", f"measured_{k}": "o"})}


class PlaneSweep(ObliqueSweep):
    """Tests 4–6: each pre-impact state on its own ball against a rigid plane."""

    def build(self):
        R, pre = self.spec.radius, self.pre()
        ball = self.ball_material()
        wall = dataclasses.replace(co.wall_material(ball), name="rigid")
        balls = [(R, [4.0 * R * q, 0, R + 1e-9 * R], v, w, "ball")
                 for q, (v, w) in enumerate(zip(pre["v"], pre["omega"]))]
        return _simulation([ball, wall], balls, "rigid", safety=self.config["safety"])

    def post(self, balls):
        return {"v": balls["velocity"], "omega": balls["angular_velocity"]}

    def conservation(self, o) -> dict:
        """Angular momentum about the contact point, I ω_y + m R v_x, is conserved: its
        largest change per unit m R against the impact speed (-)."""
        pre, post, R = o["pre"], o["post"], self.spec.radius
        d = 0.4 * R * (post["omega"][:, 1] - pre["omega"][:, 1]) + (post["v"][:, 0] - pre["v"][:, 0])
        scale = np.linalg.norm(pre["v"], axis=1) + R * np.linalg.norm(pre["omega"], axis=1)
        return {"contact_point_momentum_change": float(np.max(np.abs(d / scale)))}


class PairSweep(ObliqueSweep):
    """Tests 7–8: pairs of spheres, sphere 1 above sphere 2 along +z, pair k at y = 4 (R1 + R2) k."""

    def second_material(self):
        return self.ball_material("ball2")

    def build(self):
        R1, R2, pre = self.spec.radius, self.spec.radius2, self.pre()
        m1, m2 = self.ball_material("ball1"), self.second_material()
        balls = []
        for k in range(len(pre["v1"])):
            y = 4.0 * (R1 + R2) * k
            balls.append((R1, [0.0, y, R1 + R2 + 1e-9 * R1], pre["v1"][k], pre["omega1"][k], m1.name))
            balls.append((R2, [0.0, y, 0.0], pre["v2"][k], pre["omega2"][k], m2.name))
        return _simulation([m1, m2], balls, safety=self.config["safety"])

    def post(self, balls):
        return {"v1": balls["velocity"][0::2], "omega1": balls["angular_velocity"][0::2],
                "v2": balls["velocity"][1::2], "omega2": balls["angular_velocity"][1::2]}

    def conservation(self, o) -> dict:
        """Linear momentum of each pair is conserved: its largest change (kg·m/s) per unit
        m1 · 0.2 m/s (-)."""
        m = o["balls"]["mass"]
        m1, m2 = m[0], m[1]
        p0 = m1 * o["pre"]["v1"] + m2 * o["pre"]["v2"]
        p1 = m1 * o["post"]["v1"] + m2 * o["post"]["v2"]
        return {"momentum_change": float(np.max(np.abs(p1 - p0)) / (m1 * 0.2))}


class ChungOoi4(PlaneSweep, number=4):
    compared = ("e_t", "rebound_angle_deg", "omega_paper")


class ChungOoi5(PlaneSweep, number=5):
    compared = ("spin_norm_paper", "psi_recoil")


class ChungOoi6(PlaneSweep, number=6):
    compared = ("beta", "v_t_post", "omega_b_post")


class ChungOoi7(PairSweep, number=7):
    compared = ("omega1_post", "v_n1_post")

    def second_material(self):
        return self.ball_material("ball1")        # identical spheres

    def points(self, theory):
        return np.ones(len(self.config["sweep"]), bool)    # no slip anywhere: rigid theory holds throughout

    def summarize(self, sim):
        out = super().summarize(sim)
        o = self.outcome()
        w = np.abs(o["theory"]["omega_pre"])
        # zero slip stays zero: the tangential centre speed against the spin's surface speed
        ratio = np.abs(o["measured"]["v_t1_post"]) / (w * self.spec.radius)
        out["max_tangential_speed_ratio"] = float(np.max(ratio))
        return out


class ChungOoi8(PairSweep, number=8):
    compared = ("beta", "v_t_post", "omega_b_post")

    def second_material(self):
        m = co.MATERIALS[self.config["material"]]
        return self.ball_material("ball2", density=m.density * self.spec.density_ratio2)


CASES: dict[str, type[ChungOoiCase]] = {c.name: c for c in (ChungOoi1, ChungOoi2, ChungOoi3, ChungOoi4, ChungOoi5,
                                                             ChungOoi6, ChungOoi7, ChungOoi8)}


def case(number: int, **config) -> ChungOoiCase:
    """The protocol of Chung & Ooi test ``number`` (1–8) with ``config``."""
    name = f"chung_ooi_{number}"
    if name not in CASES:
        raise ConfigError("chung_ooi.test", number, "must be one of 1 … 8")
    return CASES[name](**config)
