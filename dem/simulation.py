"""Simulation: drives an ``Engine`` — time step, run loop, recorders, health checks,
measurements and checkpoints. This is the Python API that scene files map onto.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import time as _time
from typing import Callable

import numpy as np

from . import atomic, runtime
from .engine import Engine, grown
from .errors import CapacityError, ConfigError, NumericalError
from .history import History, parse
from .measure import Region, coordination_number, porosity, stress
from .model import Model
from .settings import Settings   # lives in a Taichi-free module so scene files validate without the engine
from .timestep import critical_step
from .walls.handle import WallSet

CHECKPOINT_VERSION = 1
# arrays looked for before the engine reads the rest (a file without them is not a checkpoint)
CHECKPOINT_KEYS = ("meta_version", "meta_step", "meta_time", "meta_dt", "meta_energy0", "meta_fingerprint",
                   "meta_history", "meta_history_columns", "n_pairs", "n_wall_entries")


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
        self._reads: dict = {}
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
        n = self.model.n_balls
        state = np.concatenate([e.pos.to_numpy()[:n], e.vel.to_numpy()[:n], e.omega.to_numpy()[:n]], axis=1)
        finite = np.isfinite(state).all(axis=1)
        if not finite.all():
            bad = int(e.ball_id.to_numpy()[int(np.flatnonzero(~finite)[0])])
            b = self.engine.ball_arrays()
            self._fail(f"ball {bad} has a non-finite state (position {b['position'][bad].tolist()}, "
                       f"velocity {b['velocity'][bad].tolist()})", worst_contact=True)
        if self.model.n_clumps:
            c = e.clump_arrays()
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
                speed = float(np.linalg.norm(self.engine.ball_arrays()["velocity"][i]))
                self._fail(f"ball {i} moved {pk['step_travel'][i]:.2f} of its radius in one step {when}, now at "
                           f"{speed:.4g} m/s ({limit}; a contact met at that speed overlaps beyond it)")
        self.engine.reset_peaks()
        self._checked = self.step_count

    def _fail(self, what: str, worst_contact: bool = False) -> None:
        msg = f"step {self.step_count} (t = {self.time:.6g} s, dt = {self.dt:.4g} s): {what}"
        if worst_contact:
            c = self.engine.contacts()
            if len(c["i"]):
                b = self.engine.ball_arrays()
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
    def ball_vector(self, i: int, what: str) -> np.ndarray:
        """Position (m), velocity (m/s), angular velocity (rad/s), force (N) or contact force
        (N) of scene ball ``i``. ``force`` is what its last kick used: contacts and bonds,
        gravity and any body force, and the local-damping force (a clump member: its
        contacts and bonds only, its clump carries the rest); ``contact_force`` is the sum
        of its contacts' and bonds' forces alone, summed from them when read."""
        if what == "contact_force":
            c = self._read("contacts", self.engine.contacts)
            f = c["force"]
            on_j = c["j"] == i   # pairs list the force on ball i; its partner j takes −F
            return f[c["i"] == i].sum(axis=0) - f[on_j].sum(axis=0) if len(f) else np.zeros(3)
        f = {"position": self.engine.pos, "velocity": self.engine.vel, "angular_velocity": self.engine.omega,
             "force": self.engine.force}[what]
        return np.array(f[self.engine.slot(i)], float)

    def clump_vector(self, k: int, what: str) -> np.ndarray:
        """Centroid position (m), velocity (m/s), angular velocity (rad/s) or orientation
        (w, x, y, z) of clump ``k``."""
        e = self.engine
        f = {"position": e.clump_pos, "velocity": e.clump_vel, "angular_velocity": e.clump_omega,
             "orientation": e.clump_quat}[what]
        return np.array(f[k], float)

    def wall_vector(self, g: int, what: str) -> np.ndarray:
        """Force (N), moment (N·m, about its reference point), velocity (m/s) or reference
        point (m: ``position``) of wall ``g`` now."""
        e = self.engine
        if what in ("force", "moment"):
            self._read("wall_totals", e.compute_wall_totals)
        if what == "force":
            return np.array(e.walls.wall_force[g], float)
        if what == "moment":
            return np.array(e.walls.wall_moment[g], float)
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
        """PFC's mean unbalanced-force ratio (-): the mean over free balls of the magnitude of
        their net force (contacts, gravity and body forces, N) over the mean magnitude of the
        contact forces (N), as of the last force pass. Near 0 at equilibrium (PFC's usual
        limit is 1e-2 to 1e-3); 0 with no contact."""
        b = self.engine.ball_arrays()
        free = self.model.clumps.ball_clump < 0 if self.model.n_clumps else np.ones(len(b["mass"]), bool)
        net = b["force"][free] + b["mass"][free, None] * self.gravity[None, :]
        f = np.linalg.norm(self.engine.contacts()["force"], axis=1)
        if not f.size or not f.mean() > 0 or not free.any():
            return 0.0
        return float(np.linalg.norm(net, axis=1).mean() / f.mean())

    def measure(self, region: str | Region, samples: int = 400_000) -> dict:
        """Porosity (-), coordination number (-) and Love–Weber stress (Pa, tension +) in a region.

        Porosity counts the space outside all balls and clumps (a clump by its true shape
        when its template has one); the coordination number and the stress treat each
        clump as one particle."""
        reg = self.regions[region] if isinstance(region, str) else region
        b = self.engine.ball_arrays()
        c = self.engine.contacts()
        body_pos, c = b["position"], dict(c)
        if self.model.n_clumps:
            # particles are free balls and whole clumps: a contact joins two particles, a
            # clump's branch vectors start at its centroid, and several member contacts
            # between the same two particles count once for the coordination number
            n = self.model.n_balls
            owner = self.model.clumps.ball_clump
            body = np.where(owner >= 0, n + owner, np.arange(n))
            ca = self.engine.clump_arrays()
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
        want = "expected a checkpoint.npz written by `mastic run` or Simulation.save_checkpoint"
        if not os.path.isfile(path):
            raise ConfigError("checkpoint", str(path), ("is a folder" if os.path.isdir(path) else "no such file")
                              + f"; {want}")
        try:
            # never unpickle (a file could run code); our handle, as np.load leaks its own
            # when the file is not a zip
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except OSError as exc:
            raise ConfigError("checkpoint", str(path), f"cannot be read ({exc.strerror or exc})") from None
        except Exception:      # a pickle, a bare .npy, a broken zip, an object array inside
            raise ConfigError("checkpoint", str(path), f"not a Mastic checkpoint; {want}") from None
        missing = [k for k in CHECKPOINT_KEYS if k not in data]
        if missing:
            raise ConfigError("checkpoint", str(path), f"not a Mastic checkpoint (no {missing[0]}); {want}")
        if int(data["meta_version"]) != CHECKPOINT_VERSION:
            raise ConfigError("checkpoint", str(path), f"checkpoint version must be {CHECKPOINT_VERSION}")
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
            raise ConfigError("checkpoint", str(path), f"incomplete Mastic checkpoint (no {exc}); {want}") from None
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
