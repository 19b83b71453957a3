"""``mastic bench ...`` sub-commands."""
from __future__ import annotations

from dem.errors import ConfigError


def _throughput(args) -> int:
    from .throughput import report, throughput, write_json
    sizes = [args.n] if args.n else [20_000, 200_000, 1_000_000]
    for n in sizes:
        if n < 8:
            raise ConfigError("--n", n, "must be ≥ 8 balls")
    if args.steps < 1:
        raise ConfigError("--steps", args.steps, "must be ≥ 1")
    if args.repeat < 1:
        raise ConfigError("--repeat", args.repeat, "must be ≥ 1")
    res = throughput(sizes, args.steps, peer=args.peer, precision=args.precision, cores=args.cores,
                     repeat=args.repeat, phases=args.phases, arch=args.arch)
    print(report(res))
    if args.json:
        write_json(args.json, res)
    return 0


def _polydisperse(args) -> int:
    from .polydisperse import polydisperse, report
    from .throughput import write_json
    if args.n < 8:
        raise ConfigError("--n", args.n, "must be ≥ 8 balls")
    if args.steps < 1:
        raise ConfigError("--steps", args.steps, "must be ≥ 1")
    if args.grid_levels is not None and not (1 <= args.grid_levels <= 16):
        raise ConfigError("--grid-levels", args.grid_levels, "must be from 1 to 16")
    res = polydisperse(args.n, args.steps, grid_levels=args.grid_levels)
    print(report(res))
    if args.json:
        write_json(args.json, res)
    return 0


def _accuracy(args) -> int:
    from .accuracy import accuracy, plot, report
    from .throughput import write_json
    res = accuracy()
    print(report(res))
    if args.json:
        write_json(args.json, res)
    if args.png:
        plot(res, args.png)
    return 0


def _compile(args) -> int:
    from .other import compile_times
    from .throughput import write_json
    if args.turns < 1:
        raise ConfigError("--turns", args.turns, "must be ≥ 1")
    res = compile_times(args.turns)
    sec, up = res["seconds"], res["speedup_of_memo"]
    print(f"start-up of a 500-ball scene (import + compile + 5 steps): cold {sec['cold']:.1f} s, "
          f"warm {sec['warm']:.1f} s; without the front-end memo cold {sec['cold_without_memo']:.1f} s, "
          f"warm {sec['warm_without_memo']:.1f} s (memo {up['cold']:.2f} x cold, {up['warm']:.2f} x warm)")
    if args.json:
        write_json(args.json, res)
    return 0


def _agreement(args) -> int:
    from .agreement import agreement, report
    from .throughput import write_json
    if args.n < 8:
        raise ConfigError("--n", args.n, "must be ≥ 8 balls")
    if args.steps < 1:
        raise ConfigError("--steps", args.steps, "must be ≥ 1")
    res = agreement(args.arch, args.precision, args.n, args.steps)
    print(report(res))
    if args.json:
        write_json(args.json, res)
    return 1 if "error" in res else 0


def _specimen(args) -> int:
    from .protocols import SIZES, specimen_bench, specimen_report
    from .throughput import write_json
    shapes = [s.strip() for s in args.shapes.split(",") if s.strip()]
    for s in shapes:
        if s not in ("sphere", "polyhedron", "ellipsoid"):
            raise ConfigError("--shapes", s, "allowed: sphere, polyhedron, ellipsoid (comma-separated)")
    if not shapes:
        raise ConfigError("--shapes", args.shapes, "name at least one of sphere, polyhedron, ellipsoid")
    res = specimen_bench(args.size, shapes)
    print(specimen_report(res))
    if args.json:
        write_json(args.json, res)
    return 0


def _triaxial(args) -> int:
    from .protocols import triaxial_bench, triaxial_report
    from .throughput import write_json
    safeties = []
    for f in (args.safety or "").split(","):
        if f.strip():
            try:
                v = float(f)
            except ValueError:
                raise ConfigError("--safety", f, "must be numbers in (0, 1], comma-separated") from None
            if not 0.0 < v <= 1.0:
                raise ConfigError("--safety", v, "must be in (0, 1]")
            safeties.append(v)
    if args.specimen:
        import os
        if not os.path.isfile(args.specimen):
            raise ConfigError("--specimen", args.specimen, "no such file; expected a specimen.npz")
    res = triaxial_bench(args.size, safeties, series=not args.no_series, specimen_file=args.specimen)
    print(triaxial_report(res))
    if args.json:
        write_json(args.json, res)
    return 0


def _pile(args) -> int:
    from .protocols import PILE_MASSES, pile_bench, pile_report
    from .throughput import write_json
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    for s in sizes or [args.sizes]:
        if s not in PILE_MASSES:
            raise ConfigError("--sizes", s, "allowed: " + ", ".join(PILE_MASSES) + " (comma-separated)")
    res = pile_bench(sizes)
    print(pile_report(res))
    if args.json:
        write_json(args.json, res)
    return 0


def add_subcommand(sub) -> None:
    b = sub.add_parser("bench", help="benchmarks (figures printed and written as JSON)")
    bs = b.add_subparsers(dest="bench", required=True)
    t = bs.add_parser("throughput", help="dense Hertz–Mindlin lattice: particle-steps per second")
    t.add_argument("--n", type=int, help="one size (balls); default 20 000, 200 000 and 1 000 000")
    t.add_argument("--steps", type=int, default=200, help="time steps per size (default 200)")
    t.add_argument("--repeat", type=int, default=3,
                   help="timed runs per size, taking turns with the peer; medians are reported (default 3)")
    t.add_argument("--peer", choices=["liggghts"], help="also run the same scene in LIGGGHTS (mpirun -np CORES)")
    t.add_argument("--phases", action="store_true",
                   help="after the timed runs, time each phase of the step (kick, contacts, final kick) alone")
    t.add_argument("--cores", type=int, default=2, help="MPI ranks for the peer (default 2)")
    t.add_argument("--precision", choices=["f64", "f32", "mixed"], default="f64")
    t.add_argument("--arch", choices=["cpu", "cuda"], default="cpu", help="backend (cuda falls back to the CPU without a GPU)")
    t.add_argument("--json", help="write the figures to this JSON file")
    t.set_defaults(func=_throughput)
    p = bs.add_parser("polydisperse", help="settling bed with radii over a factor 10 against a monodisperse one")
    p.add_argument("--n", type=int, default=100_000, help="balls in each bed (default 100 000)")
    p.add_argument("--steps", type=int, default=200, help="time steps per bed (default 200)")
    p.add_argument("--grid-levels", type=int, help="force the broad-phase grid levels of the polydisperse bed "
                   "(1: single-level grid; default: one per factor 2 of radius)")
    p.add_argument("--json", help="write the figures to this JSON file")
    p.set_defaults(func=_polydisperse)
    a = bs.add_parser("accuracy", help="run time against error over time-step safety factor and precision")
    a.add_argument("--json")
    a.add_argument("--png", help="write the error-against-time plot here")
    a.set_defaults(func=_accuracy)
    g = bs.add_parser("agreement", help="the same short run on the CPU and on CUDA, compared ball by ball")
    g.add_argument("--arch", choices=["cpu", "cuda"], default="cuda", help="backend compared with the CPU (default cuda)")
    g.add_argument("--precision", choices=["f64", "f32", "mixed"], default="f64")
    g.add_argument("--n", type=int, default=8000, help="balls of the perturbed lattice (default 8 000)")
    g.add_argument("--steps", type=int, default=500, help="time steps (default 500)")
    g.add_argument("--json", help="write the figures to this JSON file")
    g.set_defaults(func=_agreement)
    c = bs.add_parser("compile", help="cold and warm (offline cache) start-up time of a typical scene, "
                                      "with and without the front-end memo")
    c.add_argument("--turns", type=int, default=1,
                   help="times the runs with and without the memo take turns; medians (default 1)")
    c.add_argument("--json", help="write the figures to this JSON file")
    c.set_defaults(func=_compile)
    s = bs.add_parser("specimen", help="build time of the AC-13 specimen, spheres and polyhedral clumps")
    s.add_argument("--size", choices=["full", "small"], default="full",
                   help="full: Ø100 × 150 mm (default); small: Ø60 × 60 mm")
    s.add_argument("--shapes", default="sphere,polyhedron", help="particle shapes, comma-separated "
                   "(default sphere,polyhedron)")
    s.add_argument("--json", help="write the figures to this JSON file")
    s.set_defaults(func=_specimen)
    x = bs.add_parser("triaxial", help="wall time of one triaxial test and of the four-pressure series")
    x.add_argument("--size", choices=["full", "small"], default="full",
                   help="full: Ø100 × 150 mm AC-13 specimen (default); small: Ø60 × 60 mm")
    x.add_argument("--specimen", help="test this specimen.npz instead of making one")
    x.add_argument("--no-series", action="store_true", help="time the single test only")
    x.add_argument("--safety", help="also run the single test at these time-step safety factors "
                   "(comma-separated): peak error and wall time against the smallest")
    x.add_argument("--json", help="write the figures to this JSON file")
    x.set_defaults(func=_triaxial)
    q = bs.add_parser("pile", help="wall time of the default segregation pile and of a 10 kg one")
    q.add_argument("--sizes", default="default,10kg", help="piles, comma-separated: default, 10kg (default both)")
    q.add_argument("--json", help="write the figures to this JSON file")
    q.set_defaults(func=_pile)
