"""``mastic specimen ...``: virtual specimens of asphalt mixtures.

  mastic specimen gradation NAME|FILE.toml [--cut-size M] [--png F] [--json]
  mastic specimen make CONFIG.toml --out DIR     (app/specimen_make.py)
  mastic specimen report FILE.npz [--json]

A sub-command is a function ``add(group)`` that adds its parser to the ``specimen`` group and
sets ``func`` (``func(args) -> exit code``); list it in ``SUBCOMMANDS``. Handlers import what
they need when they run, so ``mastic --help`` loads none of it, and none of these commands
imports Taichi unless it simulates. Bad input raises ``dem.errors.MasticError`` (one line on
stderr, exit code 2, from ``app.cli.dispatch``); output asked for goes alone to stdout.
"""
from __future__ import annotations

import argparse
import io
import json
import math
import os
import sys

#: the tables a specimen config may hold (``mastic specimen make`` reads them all); the
#: gradation command reads [gradation], [mould] and [mix] and leaves the others to make
SPECIMEN_TABLES = ("seed", "mould", "gradation", "mix", "particles", "mastic", "compaction")


def _float_option(text: str | None, option: str, allowed: str, test) -> float | None:
    """A number option parsed here, so a bad value is the one-line error of every bad input."""
    from dem.errors import ConfigError
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(option, text, f"must be {allowed}") from None
    if not (math.isfinite(value) and test(value)):
        raise ConfigError(option, text, f"must be {allowed}")
    return value


def png_target(path: str | None, option: str = "--png") -> str | None:
    """``path`` checked before any work: a .png file in an existing folder, not a folder."""
    from dem.errors import ConfigError
    if path is None:
        return None
    if not path.lower().endswith(".png"):
        raise ConfigError(option, path, "must be a .png file")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ConfigError(option, path, f"folder {folder} does not exist")
    if os.path.isdir(path):
        raise ConfigError(option, path, "is a folder; give a .png file name")
    return path


def write_figure(fig, path: str) -> None:
    """A matplotlib figure as PNG, written atomically (all of it or nothing)."""
    from dem.atomic import write_bytes
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_bytes(path, buf.getvalue())


# ---------------------------------------------------------------------------------------
# mastic specimen gradation
# ---------------------------------------------------------------------------------------

def _read_source(source: str) -> tuple[str, dict | None]:
    """What the positional argument is: ("name", None) for a shipped gradation's name,
    ("file", None) for a gradation file, ("config", doc) for a specimen config."""
    from dem.errors import ConfigError
    from protocols.gradation import shipped_gradations
    if source.lower() in {n.lower() for n in shipped_gradations()}:
        return "name", None
    if not source.lower().endswith(".toml"):
        raise ConfigError("gradation", source, "unknown gradation; shipped: " + ", ".join(shipped_gradations())
                          + " (or a gradation file or specimen config, .toml)")
    from protocols.gradation import read_toml
    doc = read_toml(source, "gradation", "a gradation file or a specimen config (TOML)")
    if "gradation" not in doc:
        return "file", None
    unknown = [k for k in doc if k not in SPECIMEN_TABLES]
    if unknown:
        raise ConfigError(unknown[0], "…", "unknown table of a specimen config; allowed: " + ", ".join(SPECIMEN_TABLES))
    return "config", doc


def resolve_gradation(source: str, cut_size: float | None = None):
    """(gradation, cut size in m or None, specimen config or None) for the command's SOURCE:
    a shipped name, a gradation file, or a specimen config whose [gradation] sets the cut
    size (``cut_size`` m overrides it)."""
    from protocols.gradation import gradation_from_config, load_gradation
    kind, doc = _read_source(source)
    if kind != "config":
        g = load_gradation(source)
        return g, (None if cut_size is None else g.check_cut(cut_size, "--cut-size")), None
    from dem.errors import ConfigError
    table = doc["gradation"]
    if cut_size is not None and isinstance(table, dict):
        table = {**table, "cut_size": cut_size}
    try:
        g, cfg = gradation_from_config(table, base_dir=os.path.dirname(os.path.abspath(source)))
    except ConfigError as exc:
        if cut_size is not None and exc.key == "gradation.cut_size":    # the option's value, not the file's
            raise ConfigError("--cut-size", exc.value, exc.allowed) from None
        raise
    return g, cfg["cut_size"], doc


def gradation_report(g, cut: float | None = None, doc: dict | None = None) -> dict:
    """The figures of ``mastic specimen gradation`` for gradation ``g``: its sieve table, and
    with a cut size ``cut`` (m) the volumetrics and the mass per fraction for the specimen
    config ``doc``'s [mould] and [mix] (their defaults without one: Ø100 × 150 mm, the
    worked example's mix). SI: sizes in m except keys ending in _mm, masses kg, volume m³."""
    from protocols.volumetrics import mix_from_config, mould_volume
    d = g.to_dict()
    rep = {"name": g.name, "source": g.source, "sieves_mm": d["sieves_mm"],
           "min_passing_percent": d.get("min_passing_percent"), "max_passing_percent": d.get("max_passing_percent"),
           "design_passing_percent": d["passing_percent"], "cut_size": cut}
    if cut is None:
        return rep
    volume, mould = mould_volume((doc or {}).get("mould", {}))
    mix, mcfg = mix_from_config((doc or {}).get("mix", {}))
    p_cut = g.passing_at(cut)
    coarse = mix.coarse_aggregate_mass(volume, p_cut)
    rep.update({
        "passing_at_cut_percent": p_cut,
        "mould": {**mould, "volume": volume},
        "mix": mcfg,
        "volumetrics": mix.to_dict(p_cut),
        "coarse_aggregate_mass": coarse,
        "fine_aggregate_mass": mix.volume_fractions(p_cut).fine * volume * mix.aggregate_density,
        "binder_mass": mix.binder_content_percent / 100.0 * mix.density * volume,
        "fractions": [{"lower_mm": round(f.lower * 1000.0, 9), "upper_mm": round(f.upper * 1000.0, 9),
                       "mass_percent": f.mass_percent, "mass": float(m)}
                      for f, m in zip(g.fractions(cut), g.fraction_masses(coarse, cut))],
    })
    return rep


def _mould_text(mould: dict) -> str:
    if mould["shape"] == "cylinder":
        return f"Ø{mould['diameter'] * 1000:g} × {mould['height'] * 1000:g} mm cylinder"
    return f"{mould['length'] * 1000:g} × {mould['width'] * 1000:g} × {mould['height'] * 1000:g} mm prism"


def gradation_table(rep: dict) -> str:
    """``gradation_report`` as a text table: sieve, limits, design and, with a cut size, the
    mass retained on each sieve above the cut (kg) in the specimen."""
    cut = rep["cut_size"]
    n = len(rep["sieves_mm"])
    rows = [(f"{s:g}", a, b, d) for s, a, b, d in zip(rep["sieves_mm"], rep["min_passing_percent"] or [None] * n,
                                                      rep["max_passing_percent"] or [None] * n,
                                                      rep["design_passing_percent"])]
    retained = {}
    if cut is not None:
        retained = {f"{f['lower_mm']:g}": f["mass"] for f in rep["fractions"]}
        cut_mm = f"{round(cut * 1000.0, 9):g}"
        if cut_mm not in {r[0] for r in rows}:
            # a cut between two sieves gets its own row, on which its fraction is retained
            at = next(i for i, s in enumerate(rep["sieves_mm"]) if s < cut * 1000.0)
            rows.insert(at, (cut_mm, None, None, rep["passing_at_cut_percent"]))
        rows = [(s + " cut" if s == cut_mm else s, a, b, d) for s, a, b, d in rows]
        retained = {(s + " cut" if s == cut_mm else s): m for s, m in retained.items()}

    def cell(v, width, fmt):
        return f"{'-' if v is None else format(v, fmt):>{width}}"

    lines = [rep["name"] + (f": {rep['source']}" if rep["source"] else ""),
             f"{'sieve (mm)':>10} {'min (%)':>8} {'max (%)':>8} {'design (%)':>10}"
             + (f" {'retained (kg)':>13}" if cut is not None else "")]
    for s, a, b, d in rows:
        line = f"{s:>10} {cell(a, 8, '.1f')} {cell(b, 8, '.1f')} {cell(d, 10, '.2f')}"
        if s in retained:
            line += f" {retained[s]:13.4f}"
        lines.append(line)
    if cut is not None:
        v = rep["volumetrics"]
        lines.append(f"cut size {cut * 1000:g} mm: {rep['passing_at_cut_percent']:.2f} % passing goes into the "
                     f"mastic; {rep['coarse_aggregate_mass']:.4g} kg of coarse aggregate in a "
                     f"{_mould_text(rep['mould'])}")
        lines.append(f"Gmm {v['gmm']:.3f}, Gmb {v['gmb']:.3f}, VV {v['air_voids_percent']:.1f} %, VMA "
                     f"{v['vma_percent']:.1f} %, VFA {v['vfa_percent']:.1f} %; volume fractions: coarse "
                     f"{v['coarse_volume_fraction']:.3f}, mastic {v['mastic_volume_fraction']:.3f}, "
                     f"air {v['air_volume_fraction']:.3f}")
    return "\n".join(lines) + "\n"


def _gradation(args) -> int:
    png = png_target(args.png)
    cut = _float_option(args.cut_size, "--cut-size", "a size in m > 0, e.g. 0.00236", lambda v: v > 0.0)
    g, cut, doc = resolve_gradation(args.source, cut)
    rep = gradation_report(g, cut, doc)        # every check is done before anything is written
    if png is not None:
        from protocols.gradation import gradation_figure
        write_figure(gradation_figure(g, cut), png)
    sys.stdout.write(json.dumps(rep, indent=2) + "\n" if args.json else gradation_table(rep))
    if png is not None:
        print(f"sieve curve -> {os.path.abspath(png)}", file=sys.stderr)
    if cut is not None and doc is None:
        print("mass per fraction for the default mould (Ø100 × 150 mm) and mix (Pb 4.8 %, 2700 kg/m³ aggregate, "
              "1030 kg/m³ binder, VV 4 %); a specimen config's [mould] and [mix] give others", file=sys.stderr)
    return 0


def _gradation_epilog() -> str:
    # rendered only when the help is shown (app.cli._Parser): the names come from the tables
    from protocols.gradation import shipped_gradations
    return ("NAME is a shipped gradation (" + ", ".join(shipped_gradations()) + "); FILE.toml a gradation file "
            "(sieves_mm with min_passing_percent and max_passing_percent, or passing_percent) or a specimen config "
            "([gradation] and optionally [mould] and [mix]; its cut size applies).")


def _add_gradation(group) -> None:
    g = group.add_parser(
        "gradation", help="a gradation's sieve table and curve, and the mass per fraction for a specimen",
        description="The sieve table of a gradation (sieve, the standard's min and max, the design curve: the "
                    "midpoint unless a curve is given) and, for a cut size, the mass of aggregate retained on "
                    "each sieve above it in a specimen, with the mix volumetrics.",
        epilog=_gradation_epilog)
    g.add_argument("source", metavar="NAME|FILE.toml", help="a shipped gradation, a gradation file or a specimen config")
    g.add_argument("--cut-size", metavar="M", help="cut size in m (a sieve or between two): finer aggregate goes "
                   "into the mastic; adds the mass per fraction")
    g.add_argument("--png", metavar="FILE", help="write the sieve curve (log sieve axis, the standard's limits)")
    g.add_argument("--json", action="store_true", help="print the figures as JSON instead of the table")
    g.set_defaults(func=_gradation)


def _add_make(group) -> None:
    from .specimen_make import add_make, add_report
    add_make(group)
    add_report(group)


#: the ``specimen`` group's sub-commands
SUBCOMMANDS = [_add_gradation, _add_make]


def add_subcommand(sub) -> argparse.ArgumentParser:
    """Register ``specimen`` with its sub-commands on the main CLI's subparsers; returns the
    ``specimen`` parser (its sub-command group is ``parser.group``)."""
    p = sub.add_parser("specimen", help="virtual specimens: gradation, mix volumetrics",
                       description="Virtual specimens of asphalt mixtures: gradation control and mix volumetrics.")
    p.group = p.add_subparsers(dest="specimen_command", required=True, metavar="COMMAND")
    for add in SUBCOMMANDS:
        add(p.group)
    return p
