"""Simulation: drives an ``Engine`` — time step, run loop, recorders, health checks,
measurements and checkpoints. This is the Python API that scene files map onto.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import time as _time
from typing import Callable

import numpy as np

from . import atomic, particles, readout, runtime
from .engine import Engine, grown
from .errors import CapacityError, ConfigError, NumericalError
from .history import History, parse
from .measure import Region, coordination_number, porosity, stress
from .model import Model
from .checkpoint import CHECKPOINT_KEYS, CHECKPOINT_VERSION, CHECKPOINT_WANT, read_checkpoint  # noqa: F401
from .settings import Settings   # lives in a Taichi-free module so scene files validate without the engine
from .timestep import critical_step
from .walls.handle import WallSet

# what ``Simulation.snapshot`` can read
READS = ("balls", "contacts", "clumps", "walls", "bonds")


class Simulation:
    """A scene in motion. ``run(steps=…)`` or ``run(duration=…)`` advances it.

    regions: named measurement regions; record: recorder names; every: steps between rows.
    """

    def __init__(self, model: Model, settings: Settings | None = None, regions: dict[str, Region] | None = None,
                 record: list[str] | None = None, every: int = 1):
        self.settings = s = settings or Settings()
        s.validate()
        record = list(record or [])
        energy = s.energy or any(r.startswith("energy:") for r in record)
        feats = dataclasses.replace(model.features, energy=bool(energy), local_damping=s.local_damping > 0,
                                    body_forces=model.features.body_forces or bool(s.body_forces))
        self.model = dataclasses.replace(model, features=feats)
        self.regions = dict(regions or {})
        self.backend = runtime.ensure(runtime.RuntimeConfig(arch=s.arch, precision=s.precision,
                                                            deterministic=s.deterministic))
        self._generation = runtime.generation()
        self.skin = float(s.skin) if s.skin is not None else 0.2 * float(np.mean(model.radius) if model.n_balls else 1.0)
        self.gravity = np.asarray(s.gravity, float)
        self.engine = self._new_engine(None)
        self._reads: dict = {}   # readings of the current step (``_read``)
        self.step_count = 0
        self.time = 0.0
        self.rebuild()
        self.engine.prime_forces()
        self.critical_dt = min(critical_step(self.model, self.gravity), self.engine.contact_critical_step())
        if s.dt == "auto":
            self.dt = s.safety * self.critical_dt
            self.auto_dt = True
        else:
            self.dt = float(s.dt)
            self.auto_dt = False
            if self.dt > self.critical_dt:
                raise ConfigError("simulation.dt", self.dt,
                                  f"exceeds the critical time step {self.critical_dt:.4g} s; use a smaller step or \"auto\"")
        if not math.isfinite(self.dt):
            self.dt = 1e-4 if s.dt == "auto" else self.dt
        # the first force pass noted the starting overlaps: refuse a scene that begins as
        # a blow-up (it would fly apart within a few steps, long before the first check)
        self._checked = 0
        self._check_peaks()
        self._energy0 = None
        self._inside = None
        # walls: handles by name or index; controllers: objects with ``every`` (steps) and
        # ``update(sim)``, called between steps (a servo from the scene starts here)
        self._fitted_wall_speed = 0.0    # the largest wall speed (m/s) the time step was fitted to
        self.walls = WallSet(self)
        self.controllers: list = []
        for g, keys in self.model.walls.servos.items():
            self.walls[g].servo(**keys)
        self.history = History([parse(r, self) for r in record], every)
        if not (int(every) >= 1):
            raise ConfigError("history.every", every, "must be an integer ≥ 1 (steps)")
        self._energy0 = self._energy_sum()
        self.wall_time = 0.0
        self.history.take(self)

    # ---- engine lifecycle ----------------------------------------------------------------
    def _new_engine(self, caps):
        real = runtime.real_type(self.settings.precision)
        engine = Engine(self.model, real, self.gravity, self.skin, caps, self.settings.parallel,
                        self.settings.grid_levels, position_real=runtime.position_type(self.settings.precision),
                        lanes=self.settings.lanes)
        runtime.hold(engine)     # its fields stay while it lives (runtime.ensure)
        return engine

    def rebuild(self) -> None:
        """Rebuild the neighbour lists, growing any table that is too small."""
        while True:
            try:
                self.engine.rebuild()
                return
            except CapacityError as err:
                snap = self.engine.snapshot()
                caps = grown(self.engine.caps, err)
                self.engine = self._new_engine(caps)
                self.engine.restore(snap)

    def _check_alive(self):
        if runtime.generation() != self._generation:
            raise RuntimeError("Taichi was re-initialised by another simulation; this one is no longer valid")

    # ---- running -----------------------------------------------------------------------
    def run(self, steps: int | None = None, duration: float | None = None,
            callback: Callable[["Simulation"], bool | None] | None = None, callback_every: int = 100,
            progress: Callable[[int, int], None] | None = None) -> None:
        """Advance by ``steps`` steps or ``duration`` seconds (one of them).

        callback(sim) is called every ``callback_every`` steps; returning True stops the run.
        progress(done, total) is called about every 1 % of the run. The ``controllers``
        (a wall's servo) are updated every ``every`` steps of theirs, before the history row
        and the callback of that step.
        """
        self._check_alive()
        if (steps is None) == (duration is None):
            raise ConfigError("simulation.steps", steps, "give exactly one of steps or duration")
        if duration is not None:
            if not (float(duration) >= 0):
                raise ConfigError("simulation.duration", duration, "must be ≥ 0 (s)")
            t_end = self.time + float(duration)
            steps = int(math.ceil(float(duration) / self.dt - 1e-9))
        else:
            steps = int(steps)
            if steps < 0:
                raise ConfigError("simulation.steps", steps, "must be ≥ 0")
            t_end = None
        e = self.engine
        alpha = float(self.settings.local_damping)
        every = self.history.every
        recording = bool(self.history.recorders)
        check = int(self.settings.check_every)
        tick = max(1, steps // 100)
        t0 = _time.perf_counter()
        k = 0
        # kicked: the last pass also took this step's first half kick and drift, of
        # dt_kicked (s), fused into its final kick because nobody read the state in between;
        # that step keeps dt_kicked even if a rebuild has shrunk self.dt since
        kicked = False
        dt_kicked = self.dt
        ctl = self.controllers

        def more(k):
            if t_end is None:
                return k < steps
            return self.time < t_end - 0.5 * (dt_kicked if kicked else self.dt)

        while more(k):
            dt = dt_kicked if kicked else self.dt
            n = self.step_count + 1
            # fuse this step's final kick with the next step's first half unless the state
            # after it is read (end of run, history, health check, callback, progress)
            ends = (k + 1 >= steps) if t_end is None else not (self.time + dt < t_end - 0.5 * self.dt)
            read = (ends or (recording and n % every == 0) or n % check == 0
                    or (callback is not None and n % callback_every == 0)
                    or (progress is not None and (k + 1) % tick == 0)
                    or (ctl and any(n % c.every == 0 for c in ctl)))
            fuse = e.can_fuse and not read
            dt_next = self.dt
            if not kicked:
                e.kick_drift(dt)
            if e.advance(dt, alpha, int(fuse), dt_next):
                self.rebuild()
                e = self.engine
                self._after_rebuild()
                if t_end is not None:
                    # a fused pass took the next step's first half with dt_next already
                    ahead = dt_next if fuse else 0.0
                    steps = k + 1 + int(fuse) + max(0, int(math.ceil((t_end - self.time - dt - ahead) / self.dt - 1e-9)))
            kicked, dt_kicked = fuse, dt_next
            self.step_count += 1
            self.time += dt
            self._reads.clear()
            k += 1
            last = not more(k)
            if ctl:
                for c in list(ctl):
                    if self.step_count % c.every == 0:
                        c.update(self)
            if self.step_count % every == 0:
                self.history.take(self)
            if self.step_count % check == 0 or last:
                self.check_health()
            if callback is not None and self.step_count % callback_every == 0:
                if callback(self):
                    break
            if progress is not None and (k % tick == 0 or last):
                # a duration's step count is an estimate (dt may shrink): the last call
                # says the run is complete
                if last:
                    progress(k, k)
                else:
                    progress(min(k, steps), steps)
        self.wall_time += _time.perf_counter() - t0

    def finish_history(self) -> None:
        """Record a history row at the current step unless the last row is already there,
        so a written history ends where the run does. Called once when a run's results are
        taken (``dem.rundir.summary``, a protocol's result), not at the end of every
        ``run()``: a protocol advances in many short runs and would get a row after each."""
        if not self.history.rows or self.history.rows[-1][0] != self.step_count:
            self.history.take(self)

    def _after_rebuild(self) -> None:
        crit = self.engine.contact_critical_step()
        if crit >= 1e299:
            return
        if self.auto_dt and self.settings.safety * crit < self.dt:
            self.dt = self.settings.safety * crit
        elif not self.auto_dt and self.dt > crit:
            self._fail(f"time step {self.dt:.4g} s exceeds the critical step {crit:.4g} s of the current contacts",
                       worst_contact=True)

    # ---- health ------------------------------------------------------------------------
    def check_health(self) -> None:
        """Raise ``NumericalError`` on non-finite state, runaway overlap or runaway energy."""
        e = self.engine
        b = self.snapshot(("balls",))["balls"]
        state = np.concatenate([b["position"], b["velocity"], b["angular_velocity"]], axis=1)
        finite = np.isfinite(state).all(axis=1)
        if not finite.all():
            bad = int(np.flatnonzero(~finite)[0])
            self._fail(f"ball {bad} has a non-finite state (position {b['position'][bad].tolist()}, "
                       f"velocity {b['velocity'][bad].tolist()})", worst_contact=True)
        if self.model.n_clumps:
            c = self.snapshot(("clumps",))["clumps"]
            ok = np.isfinite(np.concatenate([c["position"], c["velocity"], c["angular_momentum"]], axis=1)).all(axis=1)
            if not ok.all():
                k = int(np.flatnonzero(~ok)[0])
                self._fail(f"clump {k} has a non-finite state (position {c['position'][k].tolist()}, "
                           f"velocity {c['velocity'][k].tolist()})", worst_contact=True)
        if self.model.features.bonds:
            bad = [k for k in ("pb_fn", "pb_fs", "pb_mn", "pb_ms", "cb_xi", "bu_fn", "bu_ukn", "bu_fs", "bu_uks")
                   if not np.all(np.isfinite(getattr(e, k).to_numpy()))]
            if bad:
                self._fail(f"a bond has a non-finite state ({', '.join(bad)})")
        self._check_peaks()
        if self.model.features.energy:
            en = self.energies()
            scale = (abs(en["kinetic"]) + abs(en["strain"]) + abs(en["body"]) + abs(en["boundary"])
                     + abs(en["damping"]) + abs(en["friction"]) + abs(en["burgers"]) + abs(en["bond_break"])
                     + abs(self._energy0) + 1e-300)
            if abs(en["total"]) > 0.5 * scale and abs(en["total"]) > 1e-12:
                self._fail(f"energy balance broken: error {en['total']:.4g} J of {scale:.4g} J moved",
                           worst_contact=True)

    def _check_peaks(self) -> None:
        """Raise ``NumericalError`` when, since the last check (or at the start), a contact
        overlapped by more than ``max_overlap_ratio`` of the ball's radius or a ball moved
        more than that fraction of its radius in one step; then start the peaks afresh.

        The displacement bound: a ball that moves |v|·dt in a step of dt ≤ the critical
        step √(m*/k) meets any contact at a speed that overlaps it by v·√(m*/k) ≥ |v|·dt
        (linear spring; Hertz: 1.4 × v √(m*/k) at the peak), so beyond the overlap limit
        too, and the step no longer resolves the impact. A stable step moves a ball a
        small fraction of that (a settled pour: below 1 % of its radius)."""
        lim = float(self.settings.max_overlap_ratio)
        pk = self.engine.peaks()
        when = (f"in steps {self._checked}–{self.step_count}" if self.step_count > self._checked
                else "before the first step" if self.step_count == 0 else f"at step {self.step_count}")
        limit = f"limit: simulation.max_overlap_ratio = {lim:g}"
        if len(pk["overlap_ratio"]):
            i = int(np.argmax(pk["overlap_ratio"]))
            if pk["overlap_ratio"][i] > lim:
                j = int(pk["partner"][i])
                other = f"ball {j}" if j >= 0 else f"wall {self.model.walls.names[-1 - j]}"
                verb = "is" if self.step_count == 0 else "reached"
                self._fail(f"overlap of ball {i} with {other} {verb} {pk['overlap_ratio'][i]:.2f} of its radius "
                           f"{when} ({limit})")
            i = int(np.argmax(pk["step_travel"]))
            if pk["step_travel"][i] > lim:
                speed = float(np.linalg.norm(self.snapshot(("balls",))["balls"]["velocity"][i]))
                self._fail(f"ball {i} moved {pk['step_travel'][i]:.2f} of its radius in one step {when}, now at "
                           f"{speed:.4g} m/s ({limit}; a contact met at that speed overlaps beyond it)")
        self.engine.reset_peaks()
        self._checked = self.step_count

    def _fail(self, what: str, worst_contact: bool = False) -> None:
        msg = f"step {self.step_count} (t = {self.time:.6g} s, dt = {self.dt:.4g} s): {what}"
        if worst_contact:
            got = self.snapshot(("balls", "contacts"))
            c, b = got["contacts"], got["balls"]
            if len(c["i"]):
                r = b["radius"]
                with np.errstate(invalid="ignore"):
                    pen = np.linalg.norm(c["point"] - b["position"][c["i"]], axis=1)
                    ratio = 1.0 - pen / r[c["i"]]
                k = int(np.nanargmax(np.nan_to_num(ratio, nan=np.inf)))
                other = (f"ball {c['j'][k]}" if c["j"][k] >= 0
                         else f"wall {self.model.walls.names[-1 - c['j'][k]]}")
                msg += (f"; worst contact: ball {c['i'][k]} – {other}, normal force "
                        f"{float(np.dot(-c['force'][k], c['normal'][k])):.4g} N")
        raise NumericalError(msg)

    # ---- readings ----------------------------------------------------------------------
    # ---- the one read API ---------------------------------------------------------------
    def snapshot(self, what=READS, lazy: bool = False) -> dict:
        """The state now as numpy arrays, in scene order, SI units; ``what``: any of
        ``READS``. Also ``step`` and ``time`` (s).

        balls: position (m), velocity (m/s), angular_velocity (rad/s), radius (m), mass (kg),
          force (N; what the last kick used), each (N, …) by scene ball;
        contacts: i, j (scene balls; j = −1 − wall index for a wall contact), force on i
          (N), point (m), normal (unit, i → j); intact bonds are listed as contacts too;
        clumps: template, position (m), orientation (w, x, y, z), velocity (m/s),
          angular_velocity (rad/s), angular_momentum (kg·m²/s), material, scale, and
          ball_clump (N,) (−1: a free ball);
        walls: position (m, the reference point), velocity (m/s), force on the wall (N),
          moment (N·m), each (W, 3) by wall index;
        bonds: i, j, state (0 intact, 1 broken in tension, 2 in shear), kind, position (m),
          force (N) and moment (N·m) on ball i.
        ``lazy``: contacts as a ``dem.readout.LazyContacts``, which copies the engine's
        tables now and does the arithmetic on first access (the viewer's thread).
        Readings are shared until the next step: do not write into the arrays."""
        unknown = [w for w in what if w not in READS]
        if unknown:
            raise ConfigError("snapshot.what", unknown[0], f"allowed: {', '.join(READS)}")
        self._check_alive()
        e = self.engine
        out: dict = {"step": self.step_count, "time": self.time}
        for w in what:
            if w == "contacts" and lazy:
                out[w] = readout.LazyContacts(e.tables())
            elif w == "walls":
                out[w] = {k: np.array([self.wall_vector(g, k) for g in range(self.model.walls.count)],
                                      float).reshape(-1, 3) for k in ("position", "velocity", "force", "moment")}
            else:
                out[w] = self._read("read:" + w, {"balls": e.ball_arrays, "contacts": e.contacts, "clumps": e.clump_arrays,
                                        "bonds": e.bond_arrays}[w])
        return out

    def ball_vector(self, i: int, what: str) -> np.ndarray:
        """Position (m), velocity (m/s), angular velocity (rad/s), force (N) or contact force
        (N) of scene ball ``i``. ``force`` is what its last kick used: contacts and bonds,
        gravity and any body force, and the local-damping force (a clump member: its
        contacts and bonds only, its clump carries the rest); ``contact_force`` is the sum
        of its contacts' and bonds' forces alone, summed from them when read."""
        if what == "contact_force":
            c = self.snapshot(("contacts",))["contacts"]
            f = c["force"]
            on_j = c["j"] == i   # pairs list the force on ball i; its partner j takes −F
            return f[c["i"] == i].sum(axis=0) - f[on_j].sum(axis=0) if len(f) else np.zeros(3)
        return np.array(self.snapshot(("balls",))["balls"][what][i], float)

    def clump_vector(self, k: int, what: str) -> np.ndarray:
        """Centroid position (m), velocity (m/s), angular velocity (rad/s) or orientation
        (w, x, y, z) of clump ``k``."""
        return np.array(self.snapshot(("clumps",))["clumps"][what][k], float)

    def wall_vector(self, g: int, what: str) -> np.ndarray:
        """Force (N), moment (N·m, about its reference point), velocity (m/s) or reference
        point (m: ``position``) of wall ``g`` now."""
        e = self.engine
        if what in ("force", "moment"):
            from .walls.handle import read_walls
            return np.array(read_walls(self)[what][g], float)
        grp, k = e.walls.group(g)
        return grp.velocity(k) if what == "velocity" else grp.position(k)

    def set_body_force(self, ball: int, force) -> None:
        """Set the constant body force (N) on scene ball ``ball`` (besides gravity)."""
        if not self.model.features.body_forces:
            raise ConfigError("simulation.body_forces", False,
                              "set body_forces = true (or give a ball a force) to apply body forces")
        owner = self.model.clumps.ball_clump
        if len(owner) > ball and owner[ball] >= 0:
            raise ConfigError("simulation.body_force", ball,
                              f"ball {ball} is a member of clump {int(owner[ball])}; body forces act on free balls")
        k = self.engine.slot(ball)
        new = np.array([float(v) for v in force])
        old = np.array(self.engine.body_force[k], float)
        self.engine.body_force[k] = new.tolist()
        # the force of the current step already holds the old body force: swap it in, so
        # the next half kick sees the new one (velocity Verlet uses the force at time t)
        self.engine.force[k] = (np.array(self.engine.force[k], float) + new - old).tolist()
        self._reads.clear()

    def set_wall_velocity(self, wall, velocity) -> None:
        """Prescribe the translational velocity (m/s) of wall ``wall`` (name or index); an
        automatic time step shrinks to what an impact at the new speed needs."""
        from .builder import _vec3
        g = self.model.walls.find(wall)
        v = _vec3(velocity, f"walls.{self.model.walls.names[g]}.velocity", "m/s")
        self.fit_step_to_wall_speed(float(np.linalg.norm(v)))
        grp, k = self.engine.walls.group(g)
        grp.set_velocity(k, v)

    def fit_step_to_wall_speed(self, speed: float) -> None:
        """Shrink an automatic time step to safety × the critical step of contacts hit at
        the scene's reference speed plus ``speed`` (m/s) of a wall: the step chosen at the
        start only knew the walls' initial speeds. Every path that sets a wall's speed
        (``set_wall_velocity``, the wall handles, the servo) comes through here."""
        if self.auto_dt and speed > self._fitted_wall_speed:
            from .timestep import reference_speed
            self._fitted_wall_speed = speed
            crit = critical_step(self.model, self.gravity, reference_speed(self.model, self.gravity) + speed)
            self.dt = min(self.dt, self.settings.safety * crit)

    def energies(self) -> dict[str, float]:
        """Energy terms (J): kinetic, strain (stored in contacts and bonds; ``bond_strain`` is
        the bonds' part), body and boundary work done on the balls, viscous and local damping,
        friction, Burgers dashpots and sliders (``burgers``) and the strain released by bonds
        that broke (``bond_break``); total = kinetic + strain + dissipated − work done, minus
        its initial value (zero when conserved)."""
        acc = self._read("acc", lambda: self.engine.energy_acc.to_numpy().sum(axis=0))
        ke = float(self._read("ke", self.engine.kinetic_energy))
        strain = float(self._stats()["strain"])
        out = {"kinetic": ke, "strain": strain, "body": float(acc[0]), "boundary": float(acc[1]),
               "damping": float(acc[2] + acc[3]), "local_damping": float(acc[3]), "friction": float(acc[4]),
               "bond_strain": 0.0, "burgers": 0.0, "bond_break": 0.0}
        if self.model.features.bonds:
            bacc = self._read("bacc", lambda: self.engine.bond_energy_acc.to_numpy().sum(axis=0))
            out["bond_strain"] = float(self._read("bstrain", self.engine.bond_strain_energy))
            out["strain"] += out["bond_strain"]
            out["burgers"], out["bond_break"] = float(bacc[0]), float(bacc[1])
        total = self._books(out)
        out["total"] = total - (self._energy0 if self._energy0 is not None else total)
        return out

    @staticmethod
    def _books(en: dict) -> float:
        return (en["kinetic"] + en["strain"] + en["damping"] + en["friction"] + en["burgers"] + en["bond_break"]
                - en["body"] - en["boundary"])

    def _energy_sum(self) -> float:
        return self._books(self.energies())

    def bond_figures(self) -> dict[str, int]:
        """Bonds installed (count), intact, broken, broken in tension and in shear."""
        return self._read("bonds", self.engine.bond_counts)

    def _read(self, key, fn):
        """Value of ``fn()`` cached until the next step (several recorders share a reading)."""
        if key not in self._reads:
            self._reads[key] = fn()
        return self._reads[key]

    def _stats(self) -> dict:
        return self._read("stats", self.engine.contact_stats)

    def contact_figures(self) -> dict[str, float]:
        """Contact counts (-), largest normal force (N) and overlap (m) of the last step."""
        st = self._stats()
        return {"count": st["ball_contacts"] + st["wall_contacts"], "ball_count": st["ball_contacts"],
                "wall_count": st["wall_contacts"], "max_normal_force": st["max_normal_force"],
                "max_overlap": st["max_overlap"]}

    def unbalanced_force_ratio(self) -> float:
        """PFC's mean unbalanced-force ratio (-): the mean over particles (free balls and
        whole clumps) of the magnitude of their net force (their contacts' and bonds' forces
        plus gravity, N; damping and body forces left out) over the mean magnitude of the
        contact forces (N), as of the last force pass. Near 0 at equilibrium (PFC's usual
        limit is 1e-2 to 1e-3); inf with no contact (nothing is held)."""
        def read():
            got = self.snapshot(what=("balls", "contacts"))
            b, c = got["balls"], got["contacts"]
            if not len(c["i"]):
                return math.inf
            n, m, cs = len(b["mass"]), self.model.n_clumps, self.model.clumps
            owner = cs.ball_clump if m else -np.ones(n, int)
            body = np.where(owner >= 0, n + owner, np.arange(n))      # a clump's members are one body
            mass = np.concatenate([np.where(owner >= 0, 0.0, b["mass"]), cs.mass[:m] if m else np.zeros(0)])
            net = mass[:, None] * self.gravity[None, :]
            np.add.at(net, body[c["i"]], c["force"])
            other = c["j"] >= 0
            np.add.at(net, body[c["j"][other]], -c["force"][other])
            particle = np.concatenate([owner < 0, np.ones(m, bool)])
            return float(np.linalg.norm(net[particle], axis=1).mean() / np.linalg.norm(c["force"], axis=1).mean())
        return self._read("unbalanced_force_ratio", read)

    def measure(self, region: str | Region, samples: int = 400_000) -> dict:
        """Porosity (-), coordination number (-) and Love–Weber stress (Pa, tension +) in a region.

        Porosity counts the space outside all balls and clumps (a clump by its true shape
        when its template has one); the coordination number and the stress treat each
        clump as one particle."""
        reg = self.regions[region] if isinstance(region, str) else region
        got = self.snapshot(("balls", "contacts", "clumps"))
        b, c = got["balls"], got["contacts"]
        body_pos, c = b["position"], dict(c)
        if self.model.n_clumps:
            # particles are free balls and whole clumps: a contact joins two particles, a
            # clump's branch vectors start at its centroid, and several member contacts
            # between the same two particles count once for the coordination number
            n = self.model.n_balls
            owner = self.model.clumps.ball_clump
            body = np.where(owner >= 0, n + owner, np.arange(n))
            ca = got["clumps"]
            body_pos = np.concatenate([b["position"], ca["position"]])
            c["i"] = body[c["i"]]
            c["j"] = np.where(c["j"] >= 0, body[np.maximum(c["j"], 0)], c["j"])
            free_or_clump = np.concatenate([owner < 0, np.ones(self.model.n_clumps, bool)])
            pairs = np.unique(np.stack([c["i"], c["j"]], axis=1), axis=0) if len(c["i"]) else np.zeros((0, 2), int)
            cn = coordination_number(reg, body_pos, {"i": pairs[:, 0], "j": pairs[:, 1]}, free_or_clump)
        else:
            cn = coordination_number(reg, body_pos, c)
        return {"porosity": self._porosity(reg, b, samples, ca if self.model.n_clumps else None),
                "coordination_number": cn, "stress": stress(reg, body_pos, c)}

    def _porosity(self, reg: Region, b: dict, samples: int, ca: dict | None) -> float:
        """Void fraction of a region: clumps whose template has a true shape count by that
        shape, other clumps by their member spheres, free balls as spheres."""
        cs = self.model.clumps
        true = [t.true_shape for t in cs.templates]
        if not cs.count or not any(true):
            return porosity(reg, b["position"], b["radius"], samples)
        from .clumps import inside_function, quaternion_matrix
        if self._inside is None:       # built on first use: a mesh depth function per template
            self._inside = {k: inside_function(t) for k, t in enumerate(cs.templates) if true[k]}
        shaped = np.array([true[t] for t in cs.template])
        keep = ~((cs.ball_clump >= 0) & shaped[np.maximum(cs.ball_clump, 0)])
        solids = []
        for k in np.flatnonzero(shaped):
            R, x, s = quaternion_matrix(ca["orientation"][k]), ca["position"][k], float(cs.scale[k])
            inside = self._inside[int(cs.template[k])]
            solids.append((x, cs.templates[cs.template[k]].shape_radius * s,
                           lambda p, R=R, x=x, s=s, inside=inside: inside(((p - x) @ R) / s)))
        return porosity(reg, b["position"][keep], b["radius"][keep], samples, solids=solids)

    # ---- adding and removing balls and clumps --------------------------------------------
    # Scene indices: an addition keeps every index except the clump members' (free balls
    # come first in a scene, then members: new free balls follow the free balls, moving the
    # members up by their count; new clumps and their members come last); a removal
    # renumbers (what follows a removed ball or clump moves down, in order). Recorders follow
    # the ball or clump they were made for (their column names stay) and record NaN once it
    # is gone. Each change builds the engine anew for the new counts (a recompile, or a hit
    # in Taichi's offline cache when a scene of those sizes was compiled before).
    def add_balls(self, radius, position, velocity=None, material: str | None = None) -> np.ndarray:
        """Add spheres between runs: radius (m; one or (K,)), position (K,3) m, velocity
        (K,3) m/s, of a material of the scene (by name; may be left out in a one-material
        scene). A new ball overlapping a ball or wall by more than
        ``simulation.max_overlap_ratio`` of its radius is refused (ConfigError, nothing
        changes). Every other contact keeps its history. Returns the new scene indices."""
        b = self._builder()
        b.add_balls(radius, np.asarray(position, float).reshape(-1, 3), velocity, material)
        return self._add(b.finalize(energy=False), "add_balls.position")[0]

    def add_clumps(self, template, positions, orientation="random", velocity=None, material: str | None = None,
                   scale=1.0, seed: int = 0) -> np.ndarray:
        """Add rigid clumps between runs, as ``SceneBuilder.add_clumps``: template, centroid
        positions (M,3) m, orientation (one quaternion w, x, y, z, or "random" from
        ``seed``), velocity (M,3) m/s, material, scale (factor on the template's lengths).
        Refused like ``add_balls`` when a member would overlap too deeply. Returns the new
        clump indices (their members: ``snapshot(("clumps",))["clumps"]["ball_clump"]``)."""
        b = self._builder()
        b.add_clumps(template, positions, orientation, velocity, material, scale, seed)
        return self._add(b.finalize(energy=False), "add_clumps.positions")[1]

    def remove_balls(self, balls) -> None:
        """Remove free balls (scene indices) with their contacts, wall contacts and bonds;
        the balls after them are renumbered. A clump member goes with its clump only
        (``remove_clumps``)."""
        ids = particles.ids(balls, self.model.n_balls, "balls")
        owner = self.model.clumps.ball_clump
        if len(ids) and len(owner) and (owner[ids] >= 0).any():
            i = int(ids[owner[ids] >= 0][0])
            raise ConfigError("remove_balls", i, f"ball {i} is a member of clump {int(owner[i])}; "
                              "remove the clump (remove_clumps)")
        self._remove(ids, np.zeros(0, np.int64))

    def remove_clumps(self, clumps) -> None:
        """Remove clumps (indices) with their member balls and the members' contacts and
        bonds; the clumps and balls after them are renumbered."""
        self._remove(np.zeros(0, np.int64), particles.ids(clumps, self.model.n_clumps, "clumps"))

    def move_balls(self, balls, position, velocity=None) -> None:
        """Move free balls (scene indices, K of them) between runs to ``position`` (K,3) m,
        with ``velocity`` (K,3) m/s (default: at rest) and no spin: a feed releasing
        particles parked from the start (no engine rebuild, unlike ``add_balls``). A ball
        must touch nothing where it is and would touch no other ball where it goes (its
        contact history would be meaningless); either is a ConfigError and nothing moves.
        The neighbour lists are rebuilt."""
        ids = particles.ids(balls, self.model.n_balls, "balls")
        x = np.asarray(position, float).reshape(-1, 3)
        v = np.zeros_like(x) if velocity is None else np.asarray(velocity, float).reshape(-1, 3)
        order = np.argsort(np.atleast_1d(np.asarray(balls)).astype(np.int64), kind="stable")
        x, v = x[order], v[order]
        if x.shape[0] != ids.size or v.shape != x.shape or not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise ConfigError("move_balls.position", x.shape, f"needs one finite position and velocity per ball "
                              f"({ids.size} distinct balls)")
        owner = self.model.clumps.ball_clump
        if len(owner) and (owner[ids] >= 0).any():
            raise ConfigError("move_balls", int(ids[owner[ids] >= 0][0]), "is a clump member; only free balls move")
        self._check_alive()
        got = self.snapshot(("balls", "contacts"))
        b, c = got["balls"], got["contacts"]
        moving = np.zeros(self.model.n_balls, bool)
        moving[ids] = True
        touching = moving[c["i"]] | (c["j"] >= 0) & moving[np.maximum(c["j"], 0)]
        if touching.any():
            k = int(c["i"][touching][0]) if moving[c["i"][touching][0]] else int(c["j"][touching][0])
            raise ConfigError("move_balls", k, "ball touches another body; only a free-flying or parked ball moves")
        particles.overlaps(x, b["radius"][ids], b["position"][~moving], b["radius"][~moving], 0.0,
                           "move_balls.position")
        e = self.engine
        slots = np.asarray(e.slot_of.to_numpy())[ids]
        for s, xi, vi in zip(slots, x, v):
            e.pos[int(s)] = xi.tolist()
            e.vel[int(s)] = vi.tolist()
            e.omega[int(s)] = [0.0, 0.0, 0.0]
        self._reads.clear()
        self.rebuild()

    def _builder(self):
        from .builder import SceneBuilder
        b = SceneBuilder()
        for m in self.model.materials.materials:
            b.add_material(m)
        return b

    def _remove(self, balls: np.ndarray, clumps: np.ndarray) -> None:
        if not len(balls) and not len(clumps):
            return
        self._check_alive()
        self.engine.resolve_peak_partners()
        snap = self.engine.snapshot()
        model, edited, new_ball, new_clump = particles.remove(self.model, snap, balls, clumps)
        # the balls that were touching or bonded to a removed one: their force loses its part
        touched = new_ball[particles.partners(self.model, snap, new_ball < 0)]
        self._switch(model, edited, np.zeros(0, np.int64), touched[touched >= 0], "remove")
        self.history.renumber(new_ball, new_clump)

    def _add(self, extra: Model, where: str) -> tuple[np.ndarray, np.ndarray]:
        self._check_alive()
        lim = float(self.settings.max_overlap_ratio)
        b = self.snapshot(("balls",))["balls"]
        own = extra.clumps.ball_clump if len(extra.clumps.ball_clump) == extra.n_balls else None
        particles.overlaps(extra.position, extra.radius, b["position"], b["radius"], lim, where, own)
        self.engine.resolve_peak_partners()
        n_clumps = self.model.n_clumps
        model, snap, new_ball = particles.add(self.model, self.engine.snapshot(), extra)
        fresh = np.setdiff1d(np.arange(model.n_balls), new_ball)
        self._switch(model, snap, fresh, np.zeros(0, np.int64), where)
        self.history.renumber(new_ball, np.arange(n_clumps))
        return fresh[model.clumps.ball_clump[fresh] < 0] if model.n_clumps else fresh, \
            np.arange(n_clumps, model.n_clumps)

    def _switch(self, model: Model, snap: dict, fresh: np.ndarray, touched: np.ndarray, where: str) -> None:
        """Go on with ``model``: a new engine holding ``snap``, its lists rebuilt (history
        carried), the forces of the ``fresh`` balls and of the ``touched`` ones (balls that
        lost a contact or bond) evaluated anew; the energy books shifted by
        what came or went, so the balance still reads zero; dt checked against the new
        critical step. On a refusal the old engine and model stay."""
        from .engine import default_capacities, grid_levels
        old = (self.model, self.engine, self.critical_dt, self.dt)
        before = self._energy_sum()
        caps = self.engine.caps
        room = default_capacities(model, self.skin, self.settings.grid_levels) if model.n_balls else caps
        caps = dataclasses.replace(caps, pairs=max(caps.pairs, room.pairs),
                                   wall_entries=max(caps.wall_entries, room.wall_entries),
                                   cells=max(caps.cells, sum(g["cells"] for g in grid_levels(model, self.skin,
                                                                                            self.settings.grid_levels))))
        try:
            self.model = model
            self.engine = self._new_engine(caps)
            self.engine.restore(snap)
            self._reads.clear()
            self.rebuild()
            if len(fresh) or len(touched):
                self._prime(fresh, touched, where)
            crit = min(critical_step(model, self.gravity), self.engine.contact_critical_step())
            if not self.auto_dt and self.dt > crit:
                raise ConfigError("simulation.dt", self.dt, f"exceeds the critical time step {crit:.4g} s of the "
                                  "scene after the change; use a smaller step or \"auto\"")
        except ConfigError:
            self.model, self.engine, self.critical_dt, self.dt = old
            self._reads.clear()
            raise
        self.critical_dt = crit
        if self.auto_dt and math.isfinite(crit) and self.settings.safety * crit < self.dt:
            self.dt = self.settings.safety * crit
        self._inside = None
        self._reads.clear()
        if self._energy0 is not None:
            self._energy0 += self._energy_sum() - before

    def _prime(self, fresh: np.ndarray, others: np.ndarray, where: str) -> None:
        """Forces on the new balls ``fresh``, on ``others`` and on the balls and clumps the
        new ones touch, at the current state, as a run's first step has them; the new
        balls' contacts as that pass found them; every other record stays as it was."""
        e = self.engine
        s1 = e.snapshot()
        e.prime_forces()
        s2 = e.snapshot()
        n = self.model.n_balls
        slot_of = np.asarray(s1["slot_of"])[:n]
        new = np.zeros(n, bool)
        new[slot_of[fresh]] = True
        k = int(s1["n_pairs"])
        rows = np.repeat(np.arange(n), np.diff(np.asarray(s1["row_start"])[: n + 1]))[:k]
        nbr = np.asarray(s1["nbr"])[:k]
        with_new = new[rows] | new[nbr]
        touched = new.copy()
        touched[slot_of[others]] = True
        hit = with_new & np.any(np.asarray(s2["pair_force"])[:k] != 0, axis=1)
        touched[rows[hit]] = touched[nbr[hit]] = True
        for name in ("pair_xi", "pair_force") + (("pair_mr",) if self.model.features.rolling else ()):
            s1[name][with_new] = s2[name][with_new]
        kw = int(s1["n_wall_entries"])
        if kw:
            wrows = np.repeat(np.arange(n), np.diff(np.asarray(s1["wrow_start"])[: n + 1]))[:kw]
            mine = new[wrows]
            for name in ("went_xi", "went_force", "went_branch") + (("went_mr",) if self.model.features.rolling else ()):
                s1[name][:kw][mine] = s2[name][:kw][mine]
        for name in ("force", "torque", "peak"):
            s1[name][:n][touched] = s2[name][:n][touched]
        if self.model.n_clumps:
            owner = np.asarray(s1["ball_clump"])[:n][touched]
            hit_clumps = np.unique(owner[owner >= 0])
            for name in ("clump_force", "clump_torque"):
                s1[name][hit_clumps] = s2[name][hit_clumps]
        e.restore(s1)
        # the first pass noted the new contacts' overlaps: refuse an insertion that starts
        # as a blow-up (as a scene that starts overlapped is refused)
        e.resolve_peak_partners()
        pk = e.peaks()
        ratio = pk["overlap_ratio"][fresh]
        lim = float(self.settings.max_overlap_ratio)
        if len(ratio) and ratio.max() > lim:
            a = int(np.argmax(ratio))
            j = int(pk["partner"][fresh[a]])
            other = f"ball {j}" if j >= 0 else f"wall {self.model.walls.names[-1 - j]}"
            raise ConfigError(where, self.model.position[fresh[a]].tolist(),
                              f"new ball {a} would overlap {other} by {ratio[a]:.2f} of its radius "
                              f"(limit: simulation.max_overlap_ratio = {lim:g})")

    # ---- checkpoints -------------------------------------------------------------------
    def fingerprint(self) -> str:
        h = hashlib.sha256()
        for a in (self.model.radius, self.model.mass, self.model.material):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr(self.model.walls.names).encode())
        if self.model.bonds is not None and self.model.bonds.count:
            for a in (self.model.bonds.a, self.model.bonds.b, self.model.bonds.group):
                h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]

    def save_checkpoint(self, path: str) -> None:
        """Write the full state (contact history included) to ``path`` (.npz), atomically."""
        snap = self.engine.snapshot()
        snap.update({
            "meta_version": np.array(CHECKPOINT_VERSION), "meta_step": np.array(self.step_count),
            "meta_time": np.array(self.time), "meta_dt": np.array(self.dt),
            "meta_energy0": np.array(self._energy0 if self._energy0 is not None else 0.0),
            "meta_fingerprint": np.array(self.fingerprint()),
            "meta_history": self.history.array(), "meta_history_columns": np.array(self.history.columns),
        })
        write_npz_atomic(path, snap)

    def load_checkpoint(self, path: str) -> None:
        """Resume from a checkpoint written by ``save_checkpoint`` for the same scene.
        Anything else (a folder, a pickle, not a zip, other arrays) is a one-line ConfigError."""
        data = read_checkpoint(path)
        if str(data["meta_fingerprint"]) != self.fingerprint():
            raise ConfigError("checkpoint", str(path), "was written for a different scene (balls, materials or walls differ)")
        need = int(data["n_pairs"]), int(data["n_wall_entries"])
        caps = self.engine.caps
        # a scene with mesh walls saves each ball's candidate triangles (and one without
        # them did until the wall kinds had their own fields)
        tri = int(data["tri_cand"].shape[1]) if "tri_cand" in data and data["tri_cand"].ndim == 2 else 0
        if need[0] > caps.pairs or need[1] > caps.wall_entries or (self.model.walls.tables.get("mesh") and tri > caps.triangles):
            caps = dataclasses.replace(caps, pairs=max(caps.pairs, need[0]), wall_entries=max(caps.wall_entries, need[1]),
                                       triangles=max(caps.triangles, tri))
            self.engine = self._new_engine(caps)
        try:
            self.engine.restore(data)
        except KeyError as exc:
            raise ConfigError("checkpoint", str(path), f"incomplete Mastic checkpoint (no {exc}); {CHECKPOINT_WANT}") from None
        self._reads.clear()
        self.step_count = int(data["meta_step"])
        self.time = float(data["meta_time"])
        self.dt = float(data["meta_dt"])
        self._energy0 = float(data["meta_energy0"])
        cols = [str(c) for c in data["meta_history_columns"]]
        if cols == self.history.columns:
            self.history.rows = [list(r) for r in data["meta_history"]]


def write_npz_atomic(path: str, arrays: dict) -> None:
    """Write arrays to ``path`` (.npz) via a temporary file and rename (umask mode)."""
    with atomic.replacing(path) as fh:
        np.savez(fh, **arrays)
