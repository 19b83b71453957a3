"""The protocol layer: a virtual test as config → ``build()`` → ``run()`` → result → run directory.

A protocol is a subclass of ``Protocol`` that declares

* ``name``: the protocol's identifier (the TOML table of its config, the prefix of its errors);
* ``keys``: its config keys as ``dem.scenefile.Key`` objects (kind, default, unit, doc,
  choices, range), validated by the scene file's machinery, so a bad value is a one-line
  ``ConfigError`` naming ``<protocol>.<key>`` and the resolved config (defaults filled in)
  is what a run directory's config.toml holds;
* ``build()``: a ``dem.Simulation`` of its scene;
* ``stop_criteria()``: when a run ends (``StopCriterion`` objects; ``run(stop=…)`` adds more);
* ``summarize(sim)``, ``tables(sim)``, ``figures(sim)``: what its result reports.

``run(progress=…)`` advances the simulation in chunks (``advance``, where a protocol drives
its walls between chunks) and checks the stop criteria between them; ``result()`` is a
``ProtocolResult`` that ``write(out_dir)`` writes as a run directory (DESIGN.md contract 2:
config.toml, result.json, history.csv, further tables as CSV, plots as PNG, status.json)
through ``dem.rundir.RunDirectory``.

Protocols use the engine's public API only and never import ``app/``; the viewer adapts them
(``app/viewer/protocol.py``). Importing this module does not start Taichi: only ``build()``
does, so a command line can validate a config first.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from dem.errors import ConfigError
from dem.scenefile import REQUIRED, Key, key_lines, validate_table

__all__ = ["Key", "REQUIRED", "Protocol", "Series", "ProtocolResult", "Table", "StopCriterion", "Steps", "SimTime",
           "RecorderReaches", "When", "StageDone", "ContactsEnded", "line_plot", "observe_chunks", "chunk_done"]


# ---------------------------------------------------------------------------------------
# Stop criteria
# ---------------------------------------------------------------------------------------

class StopCriterion:
    """Ends a run once ``reached(sim)``; checked between chunks of steps.

    ``remaining_steps(sim)`` is the number of steps still to go when the criterion knows it
    (a bound: chunks then end exactly on it, and progress has a total), else None.
    """
    description = "stop criterion"

    def reached(self, sim) -> bool:
        raise NotImplementedError

    def remaining_steps(self, sim) -> int | None:
        return None

    def __repr__(self) -> str:
        return self.description


class Steps(StopCriterion):
    """Stop once the simulation has taken ``n`` steps in all (-)."""

    def __init__(self, n: int):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ConfigError("stop.steps", n, "must be an integer ≥ 0")
        self.n = int(n)
        self.description = f"{self.n} steps"

    def reached(self, sim) -> bool:
        return sim.step_count >= self.n

    def remaining_steps(self, sim) -> int:
        return max(0, self.n - sim.step_count)


class SimTime(StopCriterion):
    """Stop once the simulated time reaches ``t`` (s), to within half a step."""

    def __init__(self, t: float):
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not (math.isfinite(t) and t >= 0):
            raise ConfigError("stop.time", t, "must be a finite time ≥ 0 (s)")
        self.t = float(t)
        self.description = f"t = {self.t:g} s"

    def reached(self, sim) -> bool:
        return sim.time >= self.t - 0.5 * sim.dt

    def remaining_steps(self, sim) -> int:
        left = self.t - sim.time
        # the same half-step tolerance as reached(): never a step past the target
        return 0 if left < 0.5 * sim.dt else max(1, int(math.ceil(left / sim.dt - 1e-9)))


class RecorderReaches(StopCriterion):
    """Stop once the recorder column ``column`` (a stable name such as ``ball:0:velocity:z``
    or ``wall:top:force:z``, contract 3) reaches ``value`` from below (``rising``) or above.

    The value is read from the simulation when checked, not from the last history row, so
    the history's sampling interval does not delay the stop.
    """

    def __init__(self, column: str, value: float, rising: bool = True):
        self.column, self.value, self.rising = str(column), float(value), bool(rising)
        self.description = f"{self.column} {'≥' if rising else '≤'} {self.value:g}"
        self._read = None

    def _reader(self, sim):
        from dem import history   # the engine's recorders (no Taichi at import)
        for rec in sim.history.recorders:
            if self.column in rec.columns:
                return rec, rec.columns.index(self.column)
        for name in (self.column, self.column.rsplit(":", 1)[0]):
            try:
                rec = history.parse(name, sim, key="stop.recorder")
            except ConfigError:
                continue
            if self.column in rec.columns:
                return rec, rec.columns.index(self.column)
        raise ConfigError("stop.recorder", self.column, "unknown recorder column (see `mastic run --help`)")

    def current(self, sim) -> float:
        if self._read is None or self._read[0] is not sim:
            self._read = (sim, *self._reader(sim))
        _, rec, i = self._read
        return float(rec.read(sim)[i])

    def reached(self, sim) -> bool:
        v = self.current(sim)
        return v >= self.value if self.rising else v <= self.value


class When(StopCriterion):
    """Stop once ``fn(sim)`` is true (a protocol's own condition, e.g. "the ball has left the
    floor"); ``description`` says what it waits for."""

    def __init__(self, fn: Callable[[object], bool], description: str = "condition"):
        self.fn, self.description = fn, description

    def reached(self, sim) -> bool:
        return bool(self.fn(sim))


class StageDone(StopCriterion):
    """Reached once the protocol ``test`` has reached its stage ``"done"``; a subclass gives
    ``remaining_steps`` from the test's stages."""
    description = "test finished"

    def __init__(self, test):
        self.test = test

    def reached(self, sim) -> bool:
        return self.test.stage == "done"


class ContactsEnded(StopCriterion):
    """Reached once contacts have happened and none is left (every impact has separated)."""
    description = "all contacts ended"

    def __init__(self):
        self.touched = False

    def reached(self, sim) -> bool:
        if sim.contact_figures()["count"] > 0:
            self.touched = True
            return False
        return self.touched


def remaining_steps(sim, criteria: Iterable[StopCriterion]) -> int | None:
    """The fewest steps any bounded criterion still allows (None when none is bounded)."""
    known = [n for n in (c.remaining_steps(sim) for c in criteria) if n is not None]
    return min(known) if known else None


# ---------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------

_NAME = re.compile(r"[a-z0-9][a-z0-9_.-]*\Z")
# names the run directory itself uses: a table or plot must not take them
_RESERVED = {"config", "result", "status", "checkpoint"}


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name) or name in _RESERVED:
        raise ConfigError(what, name, "must be a lower-case file name stem (a-z, 0-9, _ . -), not "
                          + "/".join(sorted(_RESERVED)))
    return name


@dataclass
class Table:
    """Named columns of numbers (one list per row), written as CSV with a header row."""
    columns: list[str]
    rows: list[list] = field(default_factory=list)

    @classmethod
    def from_history(cls, history) -> "Table":
        """The engine's history (``sim.history``): step, time (s) and one column per recorder."""
        return cls(list(history.columns), [list(r) for r in history.rows])

    @classmethod
    def from_columns(cls, **columns) -> "Table":
        """A table from equal-length arrays, one per column."""
        arrays = [np.atleast_1d(np.asarray(v)) for v in columns.values()]
        if len({a.shape[0] for a in arrays}) > 1:
            raise ValueError("columns of a table must have equal lengths")
        return cls(list(columns), [list(r) for r in zip(*(a.tolist() for a in arrays))])

    def column(self, name: str) -> np.ndarray:
        return np.array([r[self.columns.index(name)] for r in self.rows], float)

    def to_csv(self) -> str:
        def cell(v):
            if isinstance(v, (bool, np.bool_)):
                return str(int(v))
            if isinstance(v, (int, np.integer)):
                return str(int(v))
            return repr(float(v))     # round-trips exactly
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for row in self.rows:
            w.writerow([cell(v) for v in row])
        return buf.getvalue()

    @classmethod
    def from_csv(cls, text: str) -> "Table":
        rows = list(csv.reader(io.StringIO(text)))
        if not rows:
            return cls([])
        return cls(rows[0], [[float(v) for v in r] for r in rows[1:]])


@dataclass
class ProtocolResult:
    """What a protocol run reports.

    protocol: the protocol's name; config: its resolved config (written as config.toml,
    under ``[<protocol>]``, unless the protocol's config is a document of several tables:
    ``document`` then holds it and is written as it is); summary: figures (name → number, list or small dict; SI units,
    names or the protocol's doc say which); history: the time series (history.csv); tables:
    further tables (``<name>.csv``); figures: plots (name → a matplotlib ``Figure`` or a
    callable returning one, ``<name>.png``); run: the engine's figures (steps, simulated and
    wall time, particle-steps per second, versions; ``dem.rundir.summary``); stopped_by: the
    stop criterion that ended the run; files: further files (file name → a function that
    writes it at the path it is given, such as a specimen's .npz); folders: further folders
    written during the run (name in the run directory → the folder, moved in on writing:
    ``--vtk``'s frames).
    """
    protocol: str
    config: dict
    summary: dict = field(default_factory=dict)
    history: Table | None = None
    tables: dict[str, Table] = field(default_factory=dict)
    figures: dict[str, object] = field(default_factory=dict)
    run: dict = field(default_factory=dict)
    stopped_by: str = ""
    files: dict[str, Callable[[str], object]] = field(default_factory=dict)
    document: dict | None = None
    folders: dict[str, str] = field(default_factory=dict)

    def result_json(self) -> dict:
        return {"protocol": self.protocol, "stopped_by": self.stopped_by, "summary": self.summary, **self.run}

    def write(self, out: str, overwrite: bool = False, protect: Iterable[str] = ()) -> str:
        """Write the run directory ``out`` atomically (all files appear together, or none);
        ``overwrite`` replaces an earlier run directory there (never other files). Returns
        its absolute path."""
        import tomli_w
        from dem.rundir import RunDirectory, toml_ready
        names = {_check_name(n, f"{self.protocol}.tables") for n in self.tables}
        plots = {_check_name(n, f"{self.protocol}.figures") for n in self.figures}
        if "history" in names:
            raise ConfigError(f"{self.protocol}.tables", "history", "is the history table itself; use another name")
        for f in self.files:
            stem, dot, ext = f.rpartition(".")
            _check_name(stem, f"{self.protocol}.files")
            if not dot or ext not in ("npz", "json", "txt") or f"{stem}.csv" in names or stem in plots:
                raise ConfigError(f"{self.protocol}.files", f, "must be <stem>.npz, .json or .txt, "
                                  "not the name of a table or plot")
        with RunDirectory(out, overwrite, protect=protect) as rd:
            rd.write_text("config.toml", tomli_w.dumps(toml_ready(
                self.document if self.document is not None else {self.protocol: self.config})))
            rd.write_json("result.json", self.result_json())
            if self.history is not None:
                rd.write_text("history.csv", self.history.to_csv())
            for name in sorted(names):
                rd.write_text(f"{name}.csv", self.tables[name].to_csv())
            for name in sorted(plots):
                fig = self.figures[name]
                fig = fig() if callable(fig) else fig
                fig.savefig(rd.path(f"{name}.png"), format="png", dpi=110)
            for name in sorted(self.files):
                self.files[name](rd.path(name))
            for name in sorted(self.folders):
                os.replace(self.folders[name], rd.path(_check_name(name, f"{self.protocol}.folders")))
            return rd.commit(command="protocol", protocol=self.protocol)

    @classmethod
    def read(cls, out: str) -> "ProtocolResult":
        """A run directory written by ``write`` read back (figures are not read)."""
        from dem import runstatus
        status = runstatus.read(out)
        if status is None:
            raise ConfigError("run directory", out, f"has no {runstatus.NAME}; not a Mastic run directory")
        with open(os.path.join(out, "config.toml"), "rb") as fh:
            cfg = tomllib.load(fh)
        with open(os.path.join(out, "result.json"), encoding="utf-8") as fh:
            res = json.load(fh)
        name = res["protocol"]
        history = tables = None
        if os.path.isfile(os.path.join(out, "history.csv")):
            with open(os.path.join(out, "history.csv"), encoding="utf-8") as fh:
                history = Table.from_csv(fh.read())
        tables = {}
        for f in status.get("files", []):
            if f.endswith(".csv"):
                with open(os.path.join(out, f), encoding="utf-8") as fh:
                    tables[f[:-4]] = Table.from_csv(fh.read())
        run = {k: v for k, v in res.items() if k not in ("protocol", "stopped_by", "summary")}
        return cls(name, cfg.get(name, {}), res.get("summary", {}), history, tables, {}, run,
                   res.get("stopped_by", ""))


def line_plot(table: Table, x: str, ys: list[str], xlabel: str, ylabel: str, title: str = "",
              styles: dict[str, str] | None = None) -> Callable[[], object]:
    """A figure maker for ``ProtocolResult.figures``: columns ``ys`` of ``table`` against ``x``
    (matplotlib is imported only when the figure is drawn)."""
    def make():
        from matplotlib.figure import Figure    # no pyplot: no GUI backend, no global state
        fig = Figure(figsize=(6.0, 4.0))
        ax = fig.add_subplot()
        xs = table.column(x)
        for y in ys:
            ax.plot(xs, table.column(y), (styles or {}).get(y, "-"), label=y)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        return fig
    return make


# ---------------------------------------------------------------------------------------
# The protocol base
# ---------------------------------------------------------------------------------------

ProgressFn = Callable[[int, "int | None", str], None]

#: the functions ``observe_chunks`` has registered, called as fn(protocol, sim, final)
_CHUNK_OBSERVERS: list[Callable[["Protocol", object, bool], None]] = []


@contextlib.contextmanager
def observe_chunks(fn: Callable[["Protocol", object, bool], None]):
    """Within the block, ``fn(protocol, sim, final)`` is called by every protocol's run
    (a specimen, each test of a series): once before its first chunk, after each chunk of
    steps and, with ``final`` true, when the run ends. A caller (``mastic run ... --vtk``)
    writes frames through it without the protocols knowing of it."""
    _CHUNK_OBSERVERS.append(fn)
    try:
        yield fn
    finally:
        _CHUNK_OBSERVERS.remove(fn)


def chunk_done(protocol: "Protocol", sim, final: bool = False) -> None:
    """Tell the observers (``observe_chunks``) that ``protocol`` has advanced ``sim``."""
    for fn in list(_CHUNK_OBSERVERS):
        fn(protocol, sim, final)


class Protocol:
    """Base of the virtual tests (see the module doc).

    ``Protocol(config=None, **overrides)``: ``config`` a dict (the protocol's TOML table),
    ``overrides`` single keys; both are validated against ``keys``.
    """

    name = "protocol"
    #: config schema: key → ``dem.scenefile.Key`` (a subclass may compute it per instance)
    keys: dict[str, Key] = {}
    #: steps per chunk of ``run()``: stop criteria are checked (and walls driven) between chunks
    chunk_steps: int = 100

    def __init__(self, config: dict | None = None, **overrides):
        self.config = self.validate({**(config or {}), **overrides})
        self.sim = None
        self.stopped_by = ""

    # ---- config ----------------------------------------------------------------------
    def validate(self, raw: dict) -> dict:
        """``raw`` checked against ``keys`` with defaults filled in; then ``check``."""
        cfg = validate_table(self.keys, raw, self.name)
        self.check(cfg)
        return cfg

    def check(self, config: dict) -> None:
        """Constraints between keys (raise ``ConfigError("<name>.<key>", value, allowed)``)."""

    def configure(self, values: dict) -> None:
        """Change keys by name; nothing changes when a value is refused."""
        self.config = self.validate({**self.config, **values})

    @classmethod
    def from_toml(cls, path: str, **kwargs) -> "Protocol":
        """The protocol configured by table ``[<name>]`` of a TOML file (a run directory's
        config.toml reruns its run)."""
        from dem.scenefile import load_toml
        doc = load_toml(path)
        unknown = [k for k in doc if k != cls.name]
        if unknown:
            raise ConfigError(unknown[0], "…", f"unknown table; allowed: [{cls.name}]")
        return cls(doc.get(cls.name, {}), **kwargs)

    @classmethod
    def reference(cls) -> str:
        """The config keys as text (unit, doc, choices or range, default)."""
        return "\n".join([f"[{cls.name}]", *key_lines(cls.keys)])

    def describe(self) -> str:
        return self.name

    # ---- running ---------------------------------------------------------------------
    def build(self):
        """Build and return the ``dem.Simulation`` of this protocol's scene (starts Taichi)."""
        raise NotImplementedError

    def stop_criteria(self) -> list[StopCriterion]:
        """The criteria that end a run of this protocol (at least one bounded one, such as
        ``SimTime`` or ``Steps``, so that a run always ends)."""
        return []

    def advance(self, sim, steps: int, callback=None, callback_every: int = 100) -> None:
        """Advance ``sim`` by ``steps`` steps (a protocol that drives its walls between
        chunks overrides this); ``callback(sim)`` returning True stops early."""
        sim.run(steps=int(steps), callback=callback, callback_every=max(1, int(callback_every)))

    def remaining_steps(self, sim, criteria: Iterable[StopCriterion] | None = None) -> int | None:
        """Steps left before a bounded criterion ends the run (None: unknown)."""
        return remaining_steps(sim, self.stop_criteria() if criteria is None else criteria)

    def run(self, progress: ProgressFn | None = None, stop: StopCriterion | Iterable[StopCriterion] | None = None,
            chunk: int | None = None) -> "ProtocolResult":
        """Build (if not built yet), advance in chunks of ``chunk`` steps until a stop
        criterion (``stop_criteria()`` and ``stop``) is reached, and return ``result()``.

        progress(done, total, message) is called after each chunk: steps done in this run,
        the steps a bounded criterion allows in all (None when unknown), and a short text.
        """
        criteria = list(self.stop_criteria())
        if stop is not None:
            criteria += [stop] if isinstance(stop, StopCriterion) else list(stop)
        if self.sim is None:
            self.sim = self.build()
        sim = self.sim
        if remaining_steps(sim, criteria) is None:
            raise ConfigError(f"{self.name}.stop", [c.description for c in criteria],
                              "a run needs a bounded stop criterion (Steps or SimTime) so that it ends")
        chunk = int(chunk or self.chunk_steps)
        if chunk < 1:
            raise ConfigError(f"{self.name}.chunk", chunk, "must be an integer ≥ 1 (steps)")
        start = sim.step_count
        chunk_done(self, sim)
        while True:
            hit = next((c for c in criteria if c.reached(sim)), None)
            if hit is not None:
                break
            left = remaining_steps(sim, criteria)
            self.advance(sim, max(1, min(chunk, left)))
            chunk_done(self, sim)
            if progress is not None:
                left = remaining_steps(sim, criteria)
                done = sim.step_count - start
                progress(done, done + left, f"{self.name}: t = {sim.time:.4g} s")
        self.stopped_by = hit.description
        chunk_done(self, sim, final=True)
        return self.result()

    # ---- results -----------------------------------------------------------------------
    def summarize(self, sim) -> dict:
        """Summary figures of a finished run (name → number; SI)."""
        return {}

    def tables(self, sim) -> dict[str, Table]:
        """Tables besides the history (name → Table)."""
        return {}

    def figures(self, sim) -> dict[str, object]:
        """Plots (name → matplotlib Figure, or a callable returning one; see ``line_plot``)."""
        return {}

    def result(self) -> ProtocolResult:
        """The result of the run so far."""
        if self.sim is None:
            raise RuntimeError(f"{self.name}: result() before run()")
        from dem.rundir import summary
        sim = self.sim
        sim.finish_history()
        return ProtocolResult(self.name, dict(self.config), self.summarize(sim), Table.from_history(sim.history),
                              self.tables(sim), self.figures(sim), summary(sim), self.stopped_by)


# ---------------------------------------------------------------------------------------
# A series of tests on one specimen
# ---------------------------------------------------------------------------------------

class Series(Protocol):
    """Several tests of one specimen, each on a fresh copy of it (a triaxial series over
    confining pressures, a penetration study over indenter diameters). A subclass names
    ``test_class`` (the single test's ``Protocol``, built as ``test_class(config,
    packing=…)``), lists its tests in ``variants()`` and reports them in ``result()``.
    ``packing``: the specimen (``protocols.triaxial.Packing``)."""

    test_class: type = Protocol

    def __init__(self, config: dict | None = None, packing=None, **overrides):
        super().__init__(config, **overrides)
        if packing is None:
            raise ConfigError(f"{self.name}.specimen", None, f"a {self.name} series needs a specimen (Packing)")
        self.packing = packing
        self.tests: list[Protocol] = []
        self.results: list[ProtocolResult] = []

    def variants(self) -> list[tuple[dict, str]]:
        """Each test's config and its label in progress messages (e.g. "σ3 = 0.1 MPa")."""
        raise NotImplementedError

    def run(self, progress=None, stop=None, chunk=None) -> ProtocolResult:
        runs = self.variants()
        for n, (config, label) in enumerate(runs):
            test = self.test_class(config, packing=self.packing)

            def each(done, total, message, n=n, label=label, test=test):
                if progress is not None:
                    progress(done, total, f"test {n + 1}/{len(runs)} ({label}, {test.stage}): {message}")
            self.tests.append(test)
            self.results.append(test.run(progress=each, chunk=chunk))
        return self.result()

    def run_figures(self) -> dict:
        """The run's figures (result.json ``run``): the last test's, with the steps, wall time
        (s) and simulated time (s) summed over the tests."""
        run = dict(self.results[-1].run) if self.results else {}
        for k in ("steps", "wall_time", "simulated_time"):
            if all(k in r.run for r in self.results):
                run[k] = sum(r.run[k] for r in self.results)
        return run
