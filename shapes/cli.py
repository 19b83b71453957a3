"""Command-line shape utility: ``mastic shape params|make|fill``.

Hook into the main ``mastic`` parser with::

    sub = parser.add_subparsers(dest="command")
    shapes.cli.add_subcommands(sub)        # adds "mastic shape ..."
    args = parser.parse_args(argv)
    return args.func(args)                 # every shape handler returns an exit code

Standalone: ``python -m shapes.cli params FILE...`` (same commands without ``shape``).
Bad input never shows a traceback: each problem is one line on stderr.  Exit codes: 0 ok,
1 a file could not be used (for ``params``: at least one file failed), 2 invalid options.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Sequence

from .errors import ShapeError

MAX_SPHERES = 5000


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr (exit code 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


class _UsageError(Exception):
    """An option value that passed argparse but is not allowed (one-line message)."""


# ----------------------------------------------------------------------------- option types
def _int_range(lo: int, hi: int):
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed; need an integer {lo}..{hi}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is not allowed; need an integer {lo}..{hi}")
        return value
    return convert


def _float_check(test, allowed: str):
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed; need {allowed}") from None
        if not (math.isfinite(value) and test(value)):
            raise argparse.ArgumentTypeError(f"{text} is not allowed; need {allowed}")
        return value
    return convert


_ratio = _float_check(lambda v: 0.0 < v <= 1.0, "a ratio in (0, 1]")
_positive = _float_check(lambda v: v > 0.0, "a positive number")
_length = _float_check(lambda v: v > 0.0, "a positive length in m")


def _out_path(suffix: str):
    def convert(text: str) -> Path:
        path = Path(text)
        if path.suffix.lower() != suffix:
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed; the output must be a {suffix} file")
        folder = path.parent if str(path.parent) else Path(".")
        if not folder.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed; folder {str(folder)!r} does not exist")
        return path
    return convert


# ----------------------------------------------------------------------------- params
def _expand(items: Sequence[str]) -> list[tuple[str | None, Path | None, str | None]]:
    """(folder label, file, error) for every input; folders expand to their mesh files."""
    from .io import MESH_SUFFIXES   # trimesh: imported by the commands, not by building the parser

    out = []
    for item in items:
        path = Path(item)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
            if not files:
                out.append((str(path), None, f"{path}: folder has no .stl, .obj or .ply files"))
            out.extend((str(path), f, None) for f in files)
        elif not path.exists():
            out.append((None, path, f"{path}: no such file or folder"))
        else:
            out.append((None, path, None))
    return out


def _named(path, exc: Exception) -> str:
    """The error message, prefixed with the file name unless it already names it."""
    message = str(exc)
    return message if str(path) in message else f"{path}: {message}"


def _measure(path: Path, scale: float) -> dict:
    """Parameter row (SI units) of one mesh file or clump template (.npz)."""
    from .io import load_mesh
    from .params import clump_params, shape_params
    from .sieve import sieve_size_from_dimensions

    if path.suffix.lower() == ".npz":
        from .template import ClumpTemplate

        template = ClumpTemplate.load(path)
        row = {"file": str(path), "kind": "clump"}
        row.update(clump_params(template).to_dict())
    else:
        row = {"file": str(path), "kind": "mesh"}
        row.update(shape_params(load_mesh(path, scale=scale)).to_dict())
    row["sieve_size"] = sieve_size_from_dimensions(row["I"], row["S"])  # m, "ellipse" criterion
    return row


_COLUMNS = [("volume", "V (m³)"), ("surface_area", "A (m²)"), ("equivalent_diameter", "d_eq (m)"),
            ("sphericity", "ψ"), ("L", "L (m)"), ("I", "I (m)"), ("S", "S (m)"),
            ("elongation", "I/L"), ("flatness", "S/I"), ("flat_elongated_ratio", "L/S"),
            ("convexity", "conv."), ("angularity_index", "AI")]


def _print_table(rows: list[dict], groups: dict[str, list[dict]]) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from .params import PARAM_NAMES, ShapeParams, summarize

    console = Console(width=None if sys.stdout.isatty() else 220, soft_wrap=False)
    table = Table(show_header=True, header_style="bold", show_lines=False)
    table.add_column("file", overflow="fold")
    for _, title in _COLUMNS:
        table.add_column(title, justify="right")
    for row in rows:
        table.add_row(escape(row["file"]), *(f"{row[k]:.4g}" for k, _ in _COLUMNS))
    for folder, members in groups.items():
        stats = summarize([ShapeParams(**{k: r[k] for k in PARAM_NAMES}) for r in members])
        table.add_section()
        for label in ("mean", "std"):
            table.add_row(escape(f"{folder} {label} (n={len(members)})"),
                          *(f"{stats[label][k]:.4g}" for k, _ in _COLUMNS), style="italic")
    console.print(table)


def cmd_params(args: argparse.Namespace) -> int:
    """``params``: shape parameters of mesh files, folders and clump templates."""
    from tqdm import tqdm

    entries = _expand(args.paths)
    rows, groups, failed = [], {}, 0
    bar = tqdm(entries, desc="shape params", unit="file", file=sys.stderr, disable=None,
               leave=False) if any(folder for folder, _, _ in entries) else entries
    for folder, path, error in bar:
        if error is None:
            try:
                row = _measure(path, args.scale)
            except ShapeError as exc:
                error = _named(path, exc)
            except Exception as exc:  # a reader bug must not stop the batch
                error = f"{path}: unexpected error ({type(exc).__name__}: {' '.join(str(exc).split())})"
        if error is not None:
            failed += 1
            (tqdm.write if bar is not entries else print)(f"error: {error}", file=sys.stderr)
            continue
        row["folder"] = folder
        rows.append(row)
        if folder is not None:
            groups.setdefault(folder, []).append(row)
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif rows:
        _print_table(rows, groups)
    if failed:
        print(f"{failed} of {len(entries)} inputs failed", file=sys.stderr)
    return 1 if failed else 0


# ----------------------------------------------------------------------------- make
def _seed(value: int | None) -> int:
    import numpy as np
    return int(np.random.SeedSequence().entropy % (2**32)) if value is None else value


def cmd_make_polyhedron(args: argparse.Namespace) -> int:
    """``make polyhedron``: write a random convex polyhedron to an STL file."""
    import numpy as np

    from .io import save_stl
    from .params import shape_params
    from .polyhedron import random_polyhedron

    seed = _seed(args.seed)
    mesh = random_polyhedron(args.vertices, args.elongation, args.flatness, size=args.size,
                             size_measure=args.size_measure, rng=np.random.default_rng(seed))
    save_stl(mesh, args.out)
    p = shape_params(mesh)
    print(f"wrote {args.out}: {len(mesh.vertices)} vertices, seed {seed}, d_eq {p.equivalent_diameter:.4g} m, "
          f"I/L {p.elongation:.3f}, S/I {p.flatness:.3f}, sphericity {p.sphericity:.3f}")
    return 0


def cmd_make_ellipsoid(args: argparse.Namespace) -> int:
    """``make ellipsoid``: write an ellipsoid mesh (semi-axes a >= b >= c in m) to STL."""
    from .ellipsoid import ellipsoid_mesh
    from .io import save_stl

    a, b, c = args.axes
    if not a >= b >= c:
        raise _UsageError(f"argument --axes: {a:g} {b:g} {c:g} is not allowed; need semi-axes a >= b >= c > 0 (m)")
    mesh = ellipsoid_mesh(a, b, c, subdivisions=args.subdivisions)
    save_stl(mesh, args.out)
    print(f"wrote {args.out}: ellipsoid {a:g} x {b:g} x {c:g} m (semi-axes), {len(mesh.faces)} triangles")
    return 0


# ----------------------------------------------------------------------------- fill
def cmd_fill(args: argparse.Namespace) -> int:
    """``fill``: sphere-fill a mesh into a clump template (.npz) and print its report."""
    from .clump_fill import fill_spheres
    from .io import load_mesh

    mesh = load_mesh(args.file, scale=args.scale)
    try:
        template = fill_spheres(mesh, args.spheres, n_candidates=args.candidates, n_samples=args.samples,
                                seed=args.seed, source=str(args.file))
    except ShapeError as exc:
        raise ShapeError(_named(args.file, exc)) from None
    template.save(args.out)
    if args.json:
        json.dump({"file": str(args.file), "out": str(args.out), **template.report.to_dict()}, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(f"{args.file} -> {args.out}")
        print(template.report.format())
    return 0


# ----------------------------------------------------------------------------- wiring
def _guard(handler):
    """Run a handler; bad input becomes one line on stderr and a non-zero exit code."""

    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except _UsageError as exc:
            print(f"{args.shape_prog}: error: {exc}", file=sys.stderr)
            return 2
        except ShapeError as exc:
            print(f"{args.shape_prog}: error: {exc}", file=sys.stderr)
            return 1
        except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 1
        except OSError as exc:
            print(f"{args.shape_prog}: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
            return 1

    run.__doc__ = handler.__doc__
    return run


def add_shape_commands(parser: argparse.ArgumentParser) -> None:
    """Add the ``params``, ``make`` and ``fill`` commands to ``parser``."""
    sub = parser.add_subparsers(dest="shape_command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("params", help="shape parameters of mesh files or folders",
                       description="Shape parameters (SI units) of STL/OBJ/PLY meshes, folders of them "
                                   "(with mean and std per folder) and clump templates (.npz).")
    p.add_argument("paths", nargs="+", metavar="FILE_OR_FOLDER")
    p.add_argument("--json", action="store_true", help="print a JSON list, one object per file")
    p.add_argument("--scale", type=_positive, default=1.0, help="multiply mesh coordinates to get m (0.001 for mm)")
    p.set_defaults(func=_guard(cmd_params), shape_prog=p.prog)

    make = sub.add_parser("make", help="generate a particle mesh")
    kinds = make.add_subparsers(dest="shape_kind", metavar="KIND")
    kinds.required = True
    poly = kinds.add_parser("polyhedron", help="random convex polyhedron (convex hull of random points)")
    poly.add_argument("--vertices", type=_int_range(4, 100_000), default=20, help="number of vertices (4..100000)")
    poly.add_argument("--elongation", type=_ratio, default=1.0, help="target I/L in (0, 1]")
    poly.add_argument("--flatness", type=_ratio, default=1.0, help="target S/I in (0, 1]")
    poly.add_argument("--size", type=_length, default=0.01, help="size in m (see --size-measure), default 0.01")
    poly.add_argument("--size-measure", choices=["equivalent_diameter", "sieve", "L"], default="equivalent_diameter")
    poly.add_argument("--seed", type=_int_range(0, 2**32 - 1), default=None, help="random seed (default: random, printed)")
    poly.add_argument("--out", type=_out_path(".stl"), required=True, metavar="FILE.stl")
    poly.set_defaults(func=_guard(cmd_make_polyhedron), shape_prog=poly.prog)
    ell = kinds.add_parser("ellipsoid", help="ellipsoid with semi-axes a >= b >= c")
    ell.add_argument("--axes", type=_length, nargs=3, required=True, metavar=("A", "B", "C"),
                     help="semi-axes in m, a >= b >= c")
    ell.add_argument("--subdivisions", type=_int_range(0, 7), default=4, help="icosphere level 0..7 (default 4)")
    ell.add_argument("--out", type=_out_path(".stl"), required=True, metavar="FILE.stl")
    ell.set_defaults(func=_guard(cmd_make_ellipsoid), shape_prog=ell.prog)

    f = sub.add_parser("fill", help="fill a mesh with spheres into a clump template",
                       description="Fill a closed mesh with overlapping inscribed spheres; write a clump "
                                   "template (.npz) and print its error report.")
    f.add_argument("file", metavar="FILE")
    f.add_argument("--spheres", type=_int_range(1, MAX_SPHERES), required=True, help=f"number of spheres (1..{MAX_SPHERES})")
    f.add_argument("--out", type=_out_path(".npz"), required=True, metavar="TEMPLATE.npz")
    f.add_argument("--scale", type=_positive, default=1.0, help="multiply mesh coordinates to get m")
    f.add_argument("--candidates", type=_int_range(10, 100_000), default=2000, help="candidate centres (default 2000)")
    f.add_argument("--samples", type=_int_range(100, 200_000), default=16000, help="coverage samples (default 16000)")
    f.add_argument("--seed", type=_int_range(0, 2**32 - 1), default=0)
    f.add_argument("--json", action="store_true", help="print the report as JSON")
    f.set_defaults(func=_guard(cmd_fill), shape_prog=f.prog)


def add_subcommands(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Attach ``shape`` (with ``params``, ``make``, ``fill``) to the main CLI's sub-parsers.

    Every leaf command sets ``args.func``, a callable ``func(args) -> int`` (exit code).
    Returns the ``shape`` parser.
    """
    shape = subparsers.add_parser("shape", help="aggregate shapes: parameters, generation, sphere filling",
                                  description="Aggregate shapes: parameters, generation, sphere filling.")
    add_shape_commands(shape)
    return shape


def main(argv: Sequence[str] | None = None) -> int:
    """Standalone entry point: ``python -m shapes.cli params|make|fill ...``."""
    parser = _Parser(prog="python -m shapes.cli", description="Mastic shape utility (SI units).")
    add_shape_commands(parser)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
