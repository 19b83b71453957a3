"""Running a sweep's runs as Dask tasks, resumably, and gathering them into one table.

The sweep's folder::

    DIR/sweep.json           the design (protocol, factors, every run's values and seed)
    DIR/runs/0001/           one run directory per run (dem/rundir.py: atomic, status.json)
    DIR/runs/0001.json       the run's outcome: status, error, wall time, worker
    DIR/results.csv|.parquet one row per run (protocols.sweep_analysis writes the rest)

A run whose directory has a complete status.json is complete: a rerun skips it and runs the
others again (failed ones, and ones that never finished). The task itself (``task(spec)``,
given by the caller: it knows the protocols) catches a run's error and returns it, so a
failed run never stops the sweep; a run whose worker died is resubmitted (the scheduler
reschedules it first; ``KilledWorker`` after its allowed failures resubmits it here) and
writes its directory once, so the table never holds a run twice. Needs dask.distributed,
imported only by the functions that use it.
"""
from __future__ import annotations

import json
import math
import os

from dem import atomic, runstatus
from dem.errors import ConfigError

from .sweep import Run, Sweep, get_path

__all__ = ["check_folder", "prepare", "pending", "execute", "gather", "run_dir", "is_complete", "headline"]

MANIFEST = "sweep.json"


def run_dir(out: str, run: Run) -> str:
    """The run directory of ``run`` in the sweep folder ``out``."""
    return os.path.join(out, "runs", run.id)


def _outcome_path(out: str, run: Run) -> str:
    return os.path.join(out, "runs", f"{run.id}.json")


def is_complete(path: str) -> bool:
    """Whether ``path`` is a run directory whose status.json says complete."""
    status = runstatus.read(path)
    return status is not None and status.get("status") == "complete"


def check_folder(sweep: Sweep, out: str) -> None:
    """Refuse (one line naming the folder) a sweep folder ``out`` that is neither new, nor
    empty, nor a folder of this same sweep (same fingerprint); writes nothing."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise ConfigError("--out", out, "exists and is not a folder")
    path = os.path.join(out, MANIFEST)
    if os.path.isdir(out) and os.listdir(out):
        try:
            with open(path, encoding="utf-8") as fh:
                old = json.load(fh)
        except (OSError, ValueError):
            raise ConfigError("--out", out, f"is not empty and holds no readable {MANIFEST}: not a sweep folder; "
                              "choose a new folder") from None
        if not isinstance(old, dict) or old.get("fingerprint") != sweep.fingerprint():
            raise ConfigError("--out", out, "holds a different sweep (its design, base config or seeds differ); "
                              "choose a new folder")


def prepare(sweep: Sweep, out: str) -> None:
    """Make (or take up again) the sweep folder ``out`` (``check_folder``) and write its
    sweep.json."""
    check_folder(sweep, out)
    path = os.path.join(out, MANIFEST)
    os.makedirs(os.path.join(out, "runs"), exist_ok=True)
    atomic.write_text(path, json.dumps(sweep.manifest(), indent=1, default=str) + "\n")


def pending(sweep: Sweep, out: str) -> list[Run]:
    """The runs of ``sweep`` that are not complete in ``out``."""
    return [r for r in sweep.runs if not is_complete(run_dir(out, r))]


def spec(sweep: Sweep, run: Run, out: str, entry) -> dict:
    """What a task needs to make run ``run`` (JSON-ready): its id, the protocol and its
    ``entry`` (how the worker finds it), the run's config document, the folder its relative
    file names are read from and its run directory."""
    return {"id": run.id, "protocol": sweep.protocol, "entry": list(entry) if entry else None,
            "document": sweep.document(run), "base_dir": sweep.base_dir,
            "out": os.path.abspath(run_dir(out, run))}


def _record(out: str, run: Run, outcome: dict) -> None:
    atomic.write_text(_outcome_path(out, run), json.dumps(outcome, indent=1, default=str) + "\n")


def execute(sweep: Sweep, out: str, client, task, entry, runs: list[Run] | None = None, retries: int = 2,
            progress=None) -> dict[str, dict]:
    """Run ``runs`` (default: the pending ones) of ``sweep`` on the Dask ``client``, each as
    ``task(spec)`` (a module-level function the workers can import); returns each run's
    outcome by id. A run whose worker was lost more often than the scheduler allows is
    resubmitted up to ``retries`` times, then recorded as failed. ``progress(outcome)`` is
    called as each run ends."""
    from distributed import as_completed
    runs = pending(sweep, out) if runs is None else runs
    by_key, attempts, outcomes = {}, {}, {}
    tag = sweep.fingerprint()

    def submit(run: Run):
        attempts[run.id] = attempts.get(run.id, 0) + 1
        fut = client.submit(task, spec(sweep, run, out, entry), key=f"mastic-run-{tag}-{run.id}-{attempts[run.id]}",
                            pure=False)
        by_key[fut.key] = run
        return fut
    pool = as_completed([submit(r) for r in runs])
    for fut in pool:
        run = by_key[fut.key]
        try:
            outcome = fut.result()
        except Exception as exc:          # the task itself never raises: the worker running it died
            if attempts[run.id] <= retries:
                pool.add(submit(run))
                continue
            outcome = {"id": run.id, "status": "failed", "wall_time": None, "worker": None,
                       "error": f"lost its worker {attempts[run.id]} times ({type(exc).__name__}: {exc})"}
        outcome["attempts"] = attempts[run.id]
        _record(out, run, outcome)
        outcomes[run.id] = outcome
        if progress is not None:
            progress(outcome)
        fut.release()
    return outcomes


def _flat_numbers(d: dict, prefix: str = "") -> dict:
    """The numbers and booleans at the top level of ``d`` (as floats)."""
    out = {}
    for k, v in d.items():
        if isinstance(v, bool):
            out[prefix + k] = float(v)
        elif isinstance(v, (int, float)):
            out[prefix + k] = float(v)
    return out


def headline(result: dict, responses: list[str]) -> dict:
    """The figures of a run's result.json for its row: the summary's top-level numbers
    (a scene's: result.json's own) and each dotted ``responses`` path (NaN where absent)."""
    summary = result.get("summary", result) if isinstance(result, dict) else {}
    row = _flat_numbers(summary)
    for r in responses:
        try:
            v = get_path(summary, r)
        except ConfigError:
            v = math.nan
        row[r] = float(v) if isinstance(v, (int, float)) else math.nan
    return row


def gather(sweep: Sweep, out: str):
    """The results table (a pandas DataFrame): one row per run of the design, in run order:
    run id, design point, the factors (numbers as they are, other levels by label), seed,
    status (complete, failed, not run), error, wall time (s), the headline figures."""
    import pandas as pd
    rows = []
    for run in sweep.runs:
        row = {"run": run.id, "point": run.point}
        for f in sweep.factors:
            v = run.values[f.name]
            row[f.name] = float(v) if f.numeric else f.label(v)
        row["seed"] = run.seed
        outcome = {}
        try:
            with open(_outcome_path(out, run), encoding="utf-8") as fh:
                outcome = json.load(fh)
        except (OSError, ValueError):
            pass
        path = run_dir(out, run)
        figures = {}
        if is_complete(path):
            status, error = "complete", ""
            try:
                with open(os.path.join(path, "result.json"), encoding="utf-8") as fh:
                    res = json.load(fh)
                figures = headline(res, sweep.responses)
            except (OSError, ValueError) as exc:
                status, error = "failed", f"result.json unreadable ({exc})"
            wall = outcome.get("wall_time") if outcome.get("status") == "complete" else None
            if wall is None and figures:
                wall = res.get("wall_time")
        elif outcome:
            status, error, wall = "failed", outcome.get("error", ""), outcome.get("wall_time")
        else:
            status, error, wall = "not run", "", None
        row.update({"status": status, "error": error, "wall_time": wall, "run_dir": os.path.join("runs", run.id)})
        row.update({k: v for k, v in figures.items() if k not in row})
        rows.append(row)
    return pd.DataFrame(rows)


def write_results(table, out: str) -> tuple[str, str]:
    """results.csv and results.parquet of ``table``, each written atomically."""
    import io
    csv = os.path.join(out, "results.csv")
    atomic.write_text(csv, table.to_csv(index=False))
    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    pq = os.path.join(out, "results.parquet")
    atomic.write_bytes(pq, buf.getvalue())
    return csv, pq
