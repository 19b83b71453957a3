"""The ``mastic`` command line.

  mastic demo [--out DIR]            the small virtual triaxial test series: prints c and φ
  mastic demo --pour [--out DIR]     pour spheres into a cylinder, print the bed's porosity
  mastic run SCENE.toml --out DIR    run a scene file into a run directory
  mastic run triaxial [CONFIG] --out DIR   the virtual triaxial test series: c and φ
  mastic run penetration [CONFIG] --out DIR   the uniaxial penetration test: P, Rτ, failure mode
  mastic run pile [CONFIG] --out DIR   the segregation pile test: angle of repose, zones, Lacey index
  mastic run ... --vtk EVERY         also VTK frames for ParaView every EVERY steps (DIR/vtk)
  mastic export RUN_DIR --vtk        a finished run's state as VTK files for ParaView
  mastic shape ...                   aggregate shape utility (params, make, fill)
  mastic bench throughput ...        engine benchmarks (figures and JSON, not tests)
  mastic view [SCENE] [--demo]       live browser viewer (viser), prints its local address
  mastic specimen gradation NAME     a gradation's sieve table and curve, mass per fraction
  mastic sweep CONFIG --out DIR      a factor study on dask.distributed (or --study NAME)

Bad input ends with one line on stderr naming the key, the value and what is allowed.
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings


def _run(args) -> int:
    from .protocol_run import is_protocol
    if args.vtk is not None:
        from .export.vtk import check_every
        check_every(args.vtk)      # before the scene file is read or Taichi starts
    if is_protocol(args.scene):
        return _run_protocol(args)
    if args.config is not None:
        from dem.errors import ConfigError
        raise ConfigError("config", args.config, f"only a protocol takes a config ({args.scene} is a scene file)")
    from dem import scenefile
    scene = scenefile.load(args.scene)   # a bad scene file fails here, before Taichi starts
    if args.resume:
        from dem.checkpoint import read_checkpoint
        read_checkpoint(args.resume)     # and so does a bad checkpoint file
    from .rundir import sigterm_raises
    from .runner import run_scene
    with sigterm_raises():
        res = run_scene(scene, args.out, overwrite=args.overwrite, quiet=args.quiet, resume=args.resume, vtk=args.vtk)
    print(f"{res['steps']} steps, {res['simulated_time']:.6g} s simulated in {res['wall_time']:.3g} s "
          f"({res['particle_steps_per_second']:.3g} particle-steps/s) -> {os.path.abspath(args.out)}")
    return 0


def _run_protocol(args) -> int:
    from .protocol_run import run_protocol
    res = run_protocol(args.scene, args.config, args.out, overwrite=args.overwrite, quiet=args.quiet, vtk=args.vtk)
    if args.scene == "triaxial":
        _print_triaxial(res["summary"], args.out)
    elif args.scene == "penetration":
        s = res["summary"]
        for t in s.get("tests", [s]):
            print(f"D = {1e3 * t['indenter_diameter']:.4g} mm: P = {t['peak_load'] / 1e3:.4g} kN, "
                  f"Rτ = {t['penetration_strength'] / 1e6:.4g} MPa"
                  + (f", bonds broken in shear {100 * t['shear_share']:.0f} %" if "shear_share" in t else ""))
        print(f"-> {os.path.abspath(args.out)}")
    elif args.scene == "pile":
        s = res["summary"]
        z = s["zones"]
        print(f"angle of repose {s['angle_of_repose_deg']:.1f}° ± {s['angle_of_repose_stderr_deg']:.1f}°, "
              f"Lacey index {s['lacey_index']:.3f}, coarse ratio top/middle/toe "
              + "/".join(f"{100 * z[k]['coarse_ratio']:.0f}" for k in ("top", "middle", "toe"))
              + f" % (mix {100 * s['mix_coarse_ratio']:.0f} %), {s['mass_in_pile']:.3g} of {s['mass_fed']:.3g} kg "
              f"in the pile -> {os.path.abspath(args.out)}")
    return 0


def _print_triaxial(s: dict, out: str) -> None:
    """The series' figures as a laboratory reports them (MPa, degrees), on stdout."""
    for t in s["tests"]:
        head = f"σ3 = {t['confining_pressure'] / 1e6:.3g} MPa: peak σ1−σ3 = {t['peak_deviator_stress'] / 1e6:.4g} MPa"
        if t["e50"] is None:    # the curve never rose: the specimen cannot stand at this σ3
            print(f"{head} (no strength: the deviator never rose above its start)")
        else:
            print(f"{head} at εa = {100 * t['axial_strain_at_peak']:.2f} %, E50 = {t['e50'] / 1e6:.4g} MPa")
    se = s.get("cohesion_se")
    print(f"Mohr–Coulomb: c = {s['cohesion'] / 1e6:.4g} MPa"
          + (f" ± {se / 1e6:.2g}" if se is not None else "")
          + f", φ = {s['friction_angle_deg']:.1f}°"
          + (f" ± {s['friction_angle_se_deg']:.1f}°" if s.get("friction_angle_se_deg") is not None else "")
          + f" (R² = {s['r2']:.3f}) -> {os.path.abspath(out)}")


def _export(args) -> int:
    from .export.vtk import FOLDER, export_run
    got = export_run(args.run_dir)
    folder = os.path.join(os.path.abspath(args.run_dir), FOLDER)
    pvd = [n for n in got["files"] if n.endswith(".pvd")]
    print(f"{', '.join(pvd)} -> {folder}"
          + (f" (beside the run's own frames: {', '.join(got['frames'])})" if got["frames"] else ""))
    return 0


def _demo(args) -> int:
    if not args.pour:
        if args.balls is not None or args.duration is not None:
            from dem.errors import ConfigError
            raise ConfigError("--balls" if args.balls is not None else "--duration",
                              args.balls if args.balls is not None else args.duration,
                              "applies to the pour only (mastic demo --pour)")
        from .protocol_run import run_protocol
        res = run_protocol("triaxial", None, args.out, overwrite=args.overwrite, quiet=args.quiet)
        _print_triaxial(res["summary"], args.out)
        return 0
    from .demo import run_demo
    from .rundir import sigterm_raises
    with sigterm_raises():
        res = run_demo(args.out, count=2000 if args.balls is None else args.balls,
                       duration=0.5 if args.duration is None else args.duration, overwrite=args.overwrite,
                       quiet=args.quiet)
    bed = res["bed"]
    print(f"settled bed of {res['balls']} spheres in a Ø{bed['mould_diameter'] * 1000:.0f} mm mould: "
          f"porosity {bed['porosity']:.3f}, coordination number {bed['coordination_number']:.2f}, "
          f"height {bed['height'] * 1000:.1f} mm")
    print(f"{res['steps']} steps in {res['wall_time']:.3g} s ({res['particle_steps_per_second']:.3g} particle-steps/s)"
          f" -> {os.path.abspath(args.out)}")
    return 0


OVERWRITE_HELP = ("replace an earlier run directory (one with status.json and only run files; never the "
                  "current folder, the scene file's folder or a folder of other files)")


class _Parser(argparse.ArgumentParser):
    """An epilog given as a function is rendered only when the help is shown: `mastic run`'s
    key reference loads the scene schema, which the other commands (and their start-up) need not."""

    def format_help(self) -> str:
        if callable(self.epilog):
            self.epilog = self.epilog()
        return super().format_help()


def _scene_reference() -> str:
    from dem.scenefile import reference
    return reference()


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mastic", description="Mastic: DEM virtual laboratory for asphalt mixtures")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene file or a virtual test (triaxial, penetration, pile)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Run a TOML scene file and write a run directory (config.toml, "
                                   "history.csv, result.json, checkpoint.npz, status.json); or run a virtual "
                                   "test: `mastic run triaxial|penetration|pile [CONFIG.toml] --out DIR` (without CONFIG, a small "
                                   "embedded default).",
                       epilog=_scene_reference)
    r.add_argument("scene", help="scene file (TOML), or a virtual test: triaxial, penetration, pile")
    r.add_argument("config", nargs="?", help="the virtual test's config (TOML; default: its embedded one)")
    r.add_argument("--out", required=True, help="run directory to write")
    r.add_argument("--resume", help="checkpoint.npz of an earlier run of the same scene to continue from")
    r.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--vtk", type=int, metavar="EVERY",
                   help="write VTK frames for ParaView every EVERY steps (and at the start and end) into "
                        "DIR/vtk: particles, clumps, walls, contacts, each with a .pvd time series")
    r.set_defaults(func=_run)
    x = sub.add_parser("export", help="export a finished run directory (--vtk: VTK files for ParaView)",
                       description="Write what a finished run directory holds (a scene run's checkpoint.npz, "
                                   "a protocol run's specimen.npz) as VTK files for ParaView into RUN_DIR/vtk "
                                   "(series final_*.pvd).")
    x.add_argument("run_dir", metavar="RUN_DIR", help="run directory written by `mastic run`")
    x.add_argument("--vtk", action="store_true", required=True, help="VTK files for ParaView (.vtu with .pvd)")
    x.set_defaults(func=_export)
    d = sub.add_parser("demo", help="the small virtual triaxial test series (c and φ); --pour: a pour of spheres",
                       description="Without options: the embedded small virtual triaxial test (the default of "
                                   "`mastic run triaxial`): makes an AC-13 specimen, tests it at four confining "
                                   "pressures and prints the Mohr–Coulomb c and φ. With --pour: pours spheres into "
                                   "a cylinder and prints the settled bed's porosity.")
    d.add_argument("--out", default="mastic-demo", help="run directory to write (default: mastic-demo)")
    d.add_argument("--pour", action="store_true", help="the pour of spheres instead of the triaxial test")
    d.add_argument("--balls", type=int, help="number of spheres of the pour (default 2000)")
    d.add_argument("--duration", type=float, help="simulated time of the pour in s (default 0.5)")
    d.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_demo)
    from shapes.cli import add_subcommands
    add_subcommands(sub)
    from .bench.cli import add_subcommand as add_bench
    add_bench(sub)
    from .viewer.cli import add_subcommand as add_view
    add_view(sub)
    from .specimen_cli import add_subcommand as add_specimen
    add_specimen(sub)
    from .sweep_cli import add_subcommand as add_sweep
    add_sweep(sub)
    return p


def main(argv=None) -> int:
    return dispatch(build_parser().parse_args(argv))


def dispatch(args) -> int:
    """Run a parsed sub-command; user errors become one line on stderr and exit code 2."""
    warnings.filterwarnings("ignore", category=DeprecationWarning, module="taichi")
    from dem.errors import MasticError
    from .rundir import Terminated
    try:
        return int(args.func(args) or 0)
    except MasticError as exc:
        print(f"mastic: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mastic: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("mastic: terminated", file=sys.stderr)
        return 143     # 128 + SIGTERM, as a shell reports a process it killed


if __name__ == "__main__":
    sys.exit(main())
