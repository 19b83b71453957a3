"""``mastic sweep CONFIG --out DIR``: a factor study, its runs as tasks on dask.distributed.

  mastic sweep CONFIG.toml --out DIR [--scheduler tcp://HOST:PORT] [--workers N] [--json]
  mastic sweep --study NAME [--size small|full] --out DIR ...

The sweep config and its design: ``protocols.sweep``; running the runs, resuming and
gathering the table: ``protocols.sweep_exec``; one run: ``app.sweep_task``; the plots and
the sensitivity table: ``protocols.sweep_analysis``. The runs go to a LocalCluster of
``--workers`` processes (one thread each) or to the cluster of ``--scheduler``; Mastic
never runs a scheduler of its own. Progress (a bar with ETA) and the Dask dashboard's
address go to stderr; with ``--json`` the results table goes to stdout.
"""
from __future__ import annotations

import json
import math
import os
import sys

from dem.errors import ConfigError, MasticError

#: what `mastic sweep` needs beyond Mastic's own dependencies (the "sweep" extra)
NEEDS = ("distributed", "pandas", "pyarrow", "SALib")


def require() -> None:
    """A one-line error unless the sweep extra's packages are installed."""
    import importlib.util
    missing = [m for m in NEEDS if importlib.util.find_spec(m) is None]
    if missing:
        raise MasticError(f"mastic sweep needs {', '.join(missing)}: pip install \"mastic[sweep]\"")


def load(config: str | None, study: str | None, size: str):
    """The ``Sweep`` of a sweep config file or of a built-in study, each factor's levels
    checked against the protocol before anything runs."""
    from protocols.sweep import load_sweep, sweep_from_dict
    from protocols.sweep_studies import study as study_config
    from .sweep_task import base_document, entries
    if (config is None) == (study is None):
        raise ConfigError("CONFIG", config, "give a sweep config or --study NAME (one of them)")
    known = entries()
    if study is not None:
        doc, base = study_config(study, size, known)
        sweep = sweep_from_dict(doc, os.getcwd(), known,
                                lambda protocol, path: base if base is not None else base_document(protocol, None))
    else:
        sweep = load_sweep(config, known, base_document)
    check_levels(sweep, known[sweep.protocol])
    return sweep


def check_levels(sweep, entry) -> None:
    """Validate the run documents at every level of each factor (the first and last
    sample of a range), the others at their first; a refused one is a one-line error
    naming the factor's path."""
    from .sweep_task import check
    runs = sweep.runs
    seen = set()
    for f in sweep.factors:
        values = f.levels if f.levels is not None else [min(r.values[f.name] for r in runs),
                                                       max(r.values[f.name] for r in runs)]
        for v in values:
            run = next(r for r in runs if r.values[f.name] == v) if f.levels is not None else \
                min(runs, key=lambda r: abs(r.values[f.name] - v))
            key = json.dumps(sweep.document(run), sort_keys=True, default=str)
            if key in seen:
                continue
            seen.add(key)
            try:
                check(entry, sweep.document(run), sweep.base_dir)
            except ConfigError as exc:
                raise ConfigError(f"factors.{f.name} (path {f.path})", f.label(v), str(exc)) from None


def client_for(scheduler: str | None, workers: int | None, processes: bool = True, dashboard: str | None = ":0"):
    """A Dask client: of the cluster at ``scheduler``, or of a new LocalCluster of
    ``workers`` worker processes with one thread each (default: the CPU count). Returns
    (client, cluster or None)."""
    from distributed import Client, LocalCluster
    if scheduler is not None:
        if workers is not None:
            raise ConfigError("--workers", workers, "sizes a local cluster only; the cluster of --scheduler has its own")
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, ValueError, TimeoutError) as exc:
            raise ConfigError("--scheduler", scheduler, f"no Dask scheduler answers there ({type(exc).__name__}: "
                              f"{exc}); start one with `dask scheduler`") from None
    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=dashboard)
    return Client(cluster), cluster


def run_sweep(sweep, out: str, client, quiet: bool = False, retries: int = 2,
              plots: bool = True) -> tuple[object, object, dict]:
    """Run the pending runs of ``sweep`` into ``out`` on ``client``, gather results.csv and
    results.parquet and write the analysis (its plots unless ``plots`` is False); returns (results table, sensitivity table,
    the outcomes of the runs made now by id)."""
    from protocols.sweep_analysis import analyse
    from protocols.sweep_exec import execute, gather, pending, prepare, write_results
    from .sweep_task import entries, run_task
    prepare(sweep, out)
    todo = pending(sweep, out)
    bar = None
    if not quiet:
        done = len(sweep.runs) - len(todo)
        print(f"mastic sweep: {len(sweep.runs)} runs, {done} complete already, {len(todo)} to run", file=sys.stderr)
    if not quiet and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), desc="mastic sweep", unit="run", file=sys.stderr, dynamic_ncols=True)

    def progress(outcome):
        if bar is not None:
            bar.update(1)
            if outcome["status"] != "complete":
                bar.write(f"run {outcome['id']} failed: {outcome['error']}", file=sys.stderr)
    try:
        outcomes = execute(sweep, out, client, run_task, entries()[sweep.protocol], todo, retries, progress) \
            if todo else {}
    finally:
        if bar is not None:
            bar.close()
        # an interrupted sweep still leaves the table of what is done ("not run" rows)
        table = gather(sweep, out)
        write_results(table, out)
    sens, _ = analyse(sweep, table, out, plots)
    return table, sens, outcomes


def _sweep(args) -> int:
    require()
    sweep = load(args.config, args.study, args.size)     # bad input fails here, before any worker starts
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", args.workers, "must be ≥ 1")
    from protocols.sweep_exec import check_folder
    check_folder(sweep, args.out)
    _quiet_dask()
    client, cluster = client_for(args.scheduler, args.workers)
    try:
        link = client.dashboard_link
        print(f"Dask dashboard: {link}" if link else "Dask dashboard: none (pip install bokeh)", file=sys.stderr)
        table, sens, _ = run_sweep(sweep, args.out, client, quiet=args.quiet)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    counts = table["status"].value_counts().to_dict()
    print(f"{len(table)} runs: " + ", ".join(f"{v} {k}" for k, v in counts.items())
          + f" -> {os.path.abspath(args.out)}/results.csv", file=sys.stderr)
    numeric = {f.name: f.numeric for f in sweep.factors}
    for r in dict.fromkeys(sens["response"]):
        top = sens[(sens["response"] == r) & (sens["rank"] == 1)].iloc[0]
        # a categorical factor's SRC is the root sum of squares of its levels': no sign
        src = f"SRC {top['src']:+.3f}" if numeric[top["factor"]] else f"|SRC| {top['src']:.3f}"
        print(f"{r}: most influential {top['factor']} ({src}, R² {top['r2']:.2f}"
              + (f", ST {top['ST']:.3f}" if math.isfinite(top["ST"]) else "") + ")", file=sys.stderr)
    if args.json:
        print(table.to_json(orient="records", indent=1, double_precision=15))
    return 0 if counts.get("complete", 0) == len(table) else 1


def _quiet_dask() -> None:
    """Dask's own INFO logs off stderr (the bar and the one-line messages stay readable);
    the worker processes read the level from the environment when they start."""
    import logging
    import warnings
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")
    # a loaded machine makes a worker's start slow, which dask warns about in each worker
    scratch = "ignore:Creating scratch directories:UserWarning"
    warnings.filterwarnings("ignore", message="Creating scratch directories", category=UserWarning)
    os.environ["PYTHONWARNINGS"] = ",".join(w for w in (os.environ.get("PYTHONWARNINGS"), scratch) if w)
    for name in ("distributed", "distributed.scheduler", "distributed.worker"):
        logging.getLogger(name).setLevel(logging.WARNING)
    # "worker process still alive after 4 s, killing" at close: a run's Taichi exits slowly
    logging.getLogger("distributed.nanny").setLevel(logging.ERROR)


def _epilog() -> str:
    from protocols.sweep_studies import STUDIES
    return "studies (--study NAME):\n" + "\n".join(f"  {k:<20} {v['doc']}" for k, v in STUDIES.items())


def add_subcommand(sub) -> None:
    """Register ``sweep`` on the main CLI's subparsers."""
    import argparse
    p = sub.add_parser("sweep", help="a factor study: many runs of a virtual test on dask.distributed",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Run a factor study (a sweep config, or a built-in study) as Dask tasks: one run "
                                   "directory per run under DIR/runs, results.csv and results.parquet (one row per "
                                   "run), main-effect and interaction plots and a sensitivity ranking. A rerun into "
                                   "the same DIR skips the complete runs.", epilog=_epilog)
    p.add_argument("config", nargs="?", help="sweep config (TOML): [sweep] and [[factors]]")
    p.add_argument("--out", required=True, help="the sweep's folder (made, or resumed when it holds this sweep)")
    p.add_argument("--study", help="a built-in study instead of CONFIG (see below)")
    p.add_argument("--size", default="small", help="the study's size: small (CI, minutes) or full (default small)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler to send the runs to "
                   "(default: a LocalCluster on this machine)")
    p.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: CPU count)")
    p.add_argument("--json", action="store_true", help="print the results table as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)
