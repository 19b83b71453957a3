"""The segregation pile test in the viewer: ``mastic view pile [CONFIG]``.

``PileProtocol`` adapts ``protocols.segregation.PileTest`` (the protocol never imports the
viewer): the particles coloured by size fraction (the command line's default for the pile),
the hopper, its gate and the floor; the plot panel draws the segregation history as the
pile grows (the test's own rows, one per ``measure.history_interval``): the Lacey index and
the coarse ratio of each zone.
"""
from __future__ import annotations

import os

from protocols.base import StopCriterion

from .protocol import Param, Protocol

#: history columns of the live plot, filled from the test's rows
COLUMNS = ("lacey_index", "coarse_ratio_top", "coarse_ratio_middle", "coarse_ratio_toe", "mass_in_pile",
           "angle_of_repose_deg")
PLOT = "segregation: Lacey index and coarse ratio by zone (-)"
MASS_PLOT = "mass in the pile (kg)"


class _TestEnds(StopCriterion):
    description = "pile settled"

    def __init__(self, proto):
        self.proto = proto

    def reached(self, sim) -> bool:
        return any(c.reached(sim) for c in self.proto.test.stop_criteria())

    def remaining_steps(self, sim) -> int | None:
        return self.proto.test.remaining_steps(sim)


class PileProtocol(Protocol):
    """A pile config (``protocols.segregation.PileDocument``; the embedded default without
    ``path``) run live. Parameters: feed mass, drop height, binder content, the stones'
    friction and rolling resistance."""

    name = "pile"

    def __init__(self, path: str | None = None, **overrides):
        import tomllib
        from protocols.segregation import DEFAULT_CONFIG, PileDocument
        self.path = os.path.abspath(path) if path else None
        if self.path:
            with open(self.path, "rb") as fh:
                doc = tomllib.load(fh)
        else:
            doc = tomllib.loads(DEFAULT_CONFIG)
        self.document = PileDocument(doc, os.path.dirname(self.path) if self.path else None)
        self.test = None
        self._rows = 0
        super().__init__(**overrides)

    def default_params(self):
        c = self.document.config
        a = c["materials"]["aggregate"]
        return [Param("mass", c["feed"]["mass"], "kg", "mass of particles fed", "float", 0.01, 50.0, 0.1),
                Param("drop_height", c["feed"]["drop_height"], "m", "outlet above the floor", "float", 0.02, 3.0, 0.05),
                Param("binder_content_percent", c["binder"]["binder_content_percent"], "%", "binder content (0: dry)",
                      "float", 0.0, 20.0, 0.5),
                Param("friction", a["friction"], "-", "stone–stone friction", "float", 0.0, 2.0, 0.05),
                Param("rolling_friction", a["rolling_friction"], "-", "stone–stone rolling resistance", "float", 0.0,
                      2.0, 0.05)]

    def test_document(self) -> dict:
        """The pile document with the viewer's parameters in it."""
        import copy
        doc = copy.deepcopy(self.document.config)
        p = self.config
        doc["feed"].update(mass=float(p["mass"]), drop_height=float(p["drop_height"]))
        doc["binder"]["binder_content_percent"] = float(p["binder_content_percent"])
        doc["materials"]["aggregate"].update(friction=float(p["friction"]), rolling_friction=float(p["rolling_friction"]))
        return doc

    def build(self):
        from dem.history import History
        from protocols.segregation import PileTest
        self.test = PileTest(self.test_document())
        sim = self.test.sim = self.test.build()
        sim.history = History([], every=10 ** 15)
        sim.history.columns = ["step", "time"] + list(COLUMNS)
        self._rows = 0
        self.sim = sim
        return sim

    def advance(self, sim, steps: int, callback=None, callback_every: int = 100) -> None:
        t = self.test
        done = 0
        while done < steps:
            k = min(t.chunk_steps, steps - done)
            t.advance(sim, k)
            done += k
            cols = [t.HISTORY.index(c) for c in COLUMNS]
            for row in t.rows[self._rows:]:
                sim.history.rows.append([sim.step_count, row[0]] + [row[c] for c in cols])
            self._rows = len(t.rows)
            if callback is not None and callback(sim):
                break
            if any(c.reached(sim) for c in t.stop_criteria()):
                break

    def stop_criteria(self):
        return [_TestEnds(self)]

    def remaining_steps(self, sim, criteria=None) -> int | None:
        return None if self.test is None else self.test.remaining_steps(sim)

    def curves(self, sim):
        return {PLOT: list(COLUMNS[:4]), MASS_PLOT: ["mass_in_pile"]}

    def describe(self) -> str:
        src = os.path.basename(self.path) if self.path else "default config"
        return f"pile ({src})" + (f": {self.test.describe()}" if self.test is not None else "")
