"""``mastic specimen make`` and ``mastic specimen report`` (protocols/specimen.py), sub-commands
of the ``specimen`` group (app/specimen_cli.py).

  mastic specimen make CONFIG.toml --out DIR    compact a specimen into a run directory
  mastic specimen report FILE.npz [--json]      the figures of a specimen file

``make`` validates the config (and samples and places the stones) before Taichi starts;
``report`` never starts it. Output asked for goes to stdout, messages to stderr.
"""
from __future__ import annotations

import argparse
import json
import os


def _reference() -> str:
    from protocols.specimen import Specimen
    return "config keys (SI units):\n" + Specimen.reference()


def _make(args) -> int:
    from protocols.specimen import Specimen
    from dem.rundir import check_target
    from .rundir import sigterm_raises
    from .runner import progress_bar
    proto = Specimen.from_toml(args.config)      # bad input fails here, before Taichi starts
    check_target(os.path.abspath(args.out), args.overwrite, [os.path.abspath(args.config)], args.out)
    update, close = progress_bar("mastic specimen make", args.quiet)
    with sigterm_raises():
        try:
            res = proto.run(progress=None if update is None else (lambda done, total, msg: update(done, total)))
        finally:
            close()
        path = res.write(args.out, overwrite=args.overwrite, protect=[args.config])
    s = res.summary
    print(f"{s['particles']} stones, coarse fraction {s['coarse_volume_fraction']:.4f} (target "
          f"{s['target_coarse_volume_fraction']:.4f}), VV {s['air_voids_percent']:.2f} %, VMA {s['vma_percent']:.2f} %, "
          f"DEM porosity {s['dem_porosity']:.4f}"
          + (f", {s['mastic'].get('links', 0)} {s['mastic']['model']} links" if s["mastic"]["model"] != "none" else "")
          + f"; {res.run['steps']} steps in {res.run['wall_time']:.3g} s -> {path}")
    return 0


def _report(args) -> int:
    from protocols.specimen import report
    fig = report(args.file)
    if args.json:
        print(json.dumps(fig, indent=2, allow_nan=True))
        return 0
    rows = [("particles", f"{fig['particles']}"),
            ("coarse volume fraction", f"{fig['coarse_volume_fraction']:.4f} (target "
                                       f"{fig['target_coarse_volume_fraction']:.4f})"),
            ("air voids VV", f"{fig['air_voids_percent']:.2f} %"), ("VMA", f"{fig['vma_percent']:.2f} %"),
            ("VFA", f"{fig['vfa_percent']:.2f} %"), ("DEM porosity", f"{fig['dem_porosity']:.4f}"),
            ("height", f"{fig['height'] * 1e3:.2f} mm"), ("largest overlap", f"{fig['max_overlap_ratio']:.2e} of a radius")]
    m = fig.get("mastic", {"model": "none"})
    rows.append(("mastic", m["model"]))
    if m["model"] != "none":
        rows += [("film thickness", f"{m['film_thickness'] * 1e3:.3f} mm (compaction film "
                                    f"{m['compaction_film'] * 1e3:.3f} mm)"),
                 ("links", f"{m.get('links', 0)} ({m.get('links_per_stone', 0.0):.2f} per stone, gap ≤ "
                           f"{m['link_gap'] * 1e3:.3f} mm)")]
    w = max(len(k) for k, _ in rows)
    lines = [f"{k:<{w}}  {v}" for k, v in rows]
    lines.append("sieve (mm)  passing (%)  target (%)")
    for s, p, t in zip(fig["sieves_mm"], fig["passing_percent"], fig["target_passing_percent"]):
        lines.append(f"{s:>10g}  {p:>11.2f}  {t:>10.2f}")
    print("\n".join(lines))
    return 0


def add_make(group) -> None:
    """``specimen make`` on the ``specimen`` group's sub-parsers."""
    from .cli import OVERWRITE_HELP
    m = group.add_parser("make", help="compact a specimen into a run directory",
                         formatter_class=argparse.RawDescriptionHelpFormatter,
                         description="Sample the stones of a gradation, place them in the mould and compact "
                                     "them with the servo platen; writes specimen.npz, result.json, config.toml, "
                                     "history.csv, compaction.png and sieve.png.", epilog=_reference)
    m.add_argument("config", help="specimen config (TOML)")
    m.add_argument("--out", required=True, help="run directory to write")
    m.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    m.set_defaults(func=_make)


def add_report(group) -> None:
    """``specimen report`` on the ``specimen`` group's sub-parsers."""
    r = group.add_parser("report", help="the figures of a specimen file")
    r.add_argument("file", help="specimen.npz")
    r.add_argument("--json", action="store_true", help="print result.json's figures as JSON")
    r.set_defaults(func=_report)
