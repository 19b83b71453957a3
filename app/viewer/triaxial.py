"""The virtual triaxial test in the viewer: ``mastic view triaxial [CONFIG]``.

``TriaxialProtocol`` adapts ``protocols.triaxial`` (the protocol never imports the viewer):
it makes or loads the config's specimen once, then runs its series (or one of its tests)
test after test, each in a simulation of its own. The run control shows the particles,
the force chains, the platens and the lateral boundary (the cylinder or each ring at its
live radius and length); the plot panel draws the test's own table as it grows: σ1 − σ3
and σ3 against the axial strain εa (one row per ``record_strain``, the rows of the test's
``table()``).
"""
from __future__ import annotations

import os

from protocols.base import StopCriterion

from .protocol import Param, Protocol

#: history columns of the live plot, filled from the current test's table
COLUMNS = {"triaxial:axial_strain": "axial_strain", "triaxial:deviator": "deviator", "triaxial:sigma3": "sigma3",
           "triaxial:sigma1": "sigma1", "triaxial:volumetric_strain": "volumetric_strain"}
PLOT = "σ1 − σ3 and σ3 (Pa) against εa (-)"


class _SeriesEnds(StopCriterion):
    description = "every test of the series finished"

    def __init__(self, proto):
        self.proto = proto

    def reached(self, sim) -> bool:
        return self.proto.remaining_steps(sim) == 0

    def remaining_steps(self, sim) -> int:
        return self.proto.remaining_steps(sim)


class TriaxialProtocol(Protocol):
    """A triaxial config (``protocols.triaxial.TriaxialDocument``: the embedded default
    without ``path``) run live. Parameters: which test (0: the whole series), the lateral
    boundary's rings (0: the rigid cylinder), the platens' friction, the axial strain limit."""

    name = "triaxial"

    def __init__(self, path: str | None = None, packing=None, **overrides):
        import tomllib
        from protocols.triaxial import DEFAULT_CONFIG, TriaxialDocument
        self.path = os.path.abspath(path) if path else None
        if self.path:
            with open(self.path, "rb") as fh:
                doc = tomllib.load(fh)
        else:
            doc = tomllib.loads(DEFAULT_CONFIG)
        self.document = TriaxialDocument(doc, os.path.dirname(self.path) if self.path else None)
        self._packing = packing          # the specimen (protocols.triaxial.Packing), made on first build
        self.test = None
        self.queue: list[float] = []
        self.done: list = []             # finished tests
        super().__init__(**overrides)

    # ---- parameters ------------------------------------------------------------------
    def default_params(self):
        c = self.document.series_config
        n = len(c["confining_pressures"])
        rings = c["rings"] if c["boundary"] == "rings" else 0
        return [Param("test", 0, "-", f"which confining pressure to test (1 … {n}; 0: the whole series)", "int", 0, n, 1),
                Param("rings", rings, "-", "rings in the lateral boundary (0: one rigid cylinder)", "int", 0, 64, 1),
                Param("platen_friction", c["platen_friction"], "-", "friction between the particles and the platens",
                      "float", 0.0, 5.0, 0.05),
                Param("max_axial_strain", c["max_axial_strain"], "-", "stop each test at this axial strain", "float",
                      1e-4, 0.5, 0.005)]

    def test_config(self, s3: float) -> dict:
        """The ``TEST_KEYS`` of the test at confining pressure ``s3`` (Pa)."""
        c = {k: v for k, v in self.document.series_config.items() if k != "confining_pressures"}
        p = self.config
        c.update(confining_pressure=float(s3), platen_friction=float(p["platen_friction"]),
                 max_axial_strain=float(p["max_axial_strain"]),
                 boundary="rings" if p["rings"] > 0 else "cylinder", rings=max(1, int(p["rings"])))
        return c

    # ---- running (simulation thread) -------------------------------------------------
    def build(self):
        from protocols.triaxial import document_packing
        if self._packing is None:
            self._packing = document_packing(self.document)
        pressures = list(self.document.series_config["confining_pressures"])
        k = int(self.config["test"])
        self.queue = pressures if k == 0 else [pressures[k - 1]]
        self.done = []
        return self._next()

    def _next(self):
        from dem.history import History
        from protocols.triaxial import TriaxialTest
        s3 = self.queue.pop(0)
        self.test = TriaxialTest(self.test_config(s3), packing=self._packing)
        sim = self.test.sim = self.test.build()
        # the plot's history: the test's table rows as they are recorded (no recorder runs)
        sim.history = History([], every=10 ** 15)
        sim.history.columns = ["step", "time"] + list(COLUMNS)
        self._rows = 0
        self.sim = sim
        return sim

    def _push_rows(self) -> None:
        t = self.test
        cols = [t.COLUMNS.index(c) for c in COLUMNS.values()]
        for row in t.rows[self._rows:]:
            t.sim.history.rows.append([t.sim.step_count, row[0]] + [row[c] for c in cols])
        self._rows = len(t.rows)

    def advance(self, sim, steps: int, callback=None, callback_every: int = 100) -> None:
        """Advance the current test by up to ``steps`` steps in its own chunks; when it
        finishes and the series has more, build the next test (``self.sim`` then names
        the new simulation, which the run control switches to)."""
        t = self.test
        done = 0
        while done < steps and t.stage != "done":
            k = min(t.chunk_steps, steps - done)
            t.advance(t.sim, k)
            done += k
            self._push_rows()
            if callback is not None and callback(t.sim):
                break
        if t.stage == "done":
            if not self.done or self.done[-1] is not t:
                self.done.append(t)
            if self.queue:
                self._next()

    def stop_criteria(self):
        return [_SeriesEnds(self)]

    def remaining_steps(self, sim, criteria=None) -> int | None:
        from protocols.triaxial import _TestEnds
        t = self.test
        if t is None or t.sim is None:
            return None
        left = 0 if t.stage == "done" else _TestEnds(t).remaining_steps(t.sim)
        if self.queue:
            # each test to come: at least its shearing at the current test's step
            shear = _TestEnds(t).remaining_steps(t.sim) if t.stage == "consolidate" else left
            left += len(self.queue) * max(1, shear)
        return left

    def progress(self, sim) -> float:
        n = len(self.done) + len(self.queue) + (0 if self.test in self.done else 1)
        if self.test is None or n == 0:
            return float("nan")
        own = super().progress(self.test.sim) if self.test.stage != "done" else 1.0
        return min(1.0, (len(self.done) + (0.0 if self.test in self.done else own)) / n)

    def curves(self, sim):
        return {PLOT: ["triaxial:deviator", "triaxial:sigma3"]}

    def curve_axes(self, sim):
        return {PLOT: "triaxial:axial_strain"}

    def describe(self) -> str:
        src = os.path.basename(self.path) if self.path else "default config"
        if self.test is None:
            return f"triaxial ({src})"
        c = self.test.config
        total = len(self.done) + len(self.queue) + (0 if self.test in self.done else 1)
        where = f"test {len(self.done) + (0 if self.test in self.done else 1)}/{total}"
        bound = f"{c['rings']} rings" if c["boundary"] == "rings" else "rigid cylinder"
        return (f"triaxial ({src}), {where}: σ3 = {c['confining_pressure'] / 1e6:.3g} MPa, {bound}, "
                f"{self.test.stage}")
