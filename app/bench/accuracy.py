"""``mastic bench accuracy``: run time against error as the time step and precision vary.

Chung & Ooi test 1 (glass spheres at ±10 m/s: Hertz peak force) and test 3 (Al oxide on a
rigid plane at 3.9 m/s, e = 0.5: recovered restitution), and a settled polydisperse packing
under a sudden load against a reference run at 0.01 of the critical step
(``packing_accuracy``), are run at several fractions of the critical time step in f64 and f32. The recommended safety factor is the largest one
for which it and every smaller one keep the Hertz peak-force error under 0.5 % and the
restitution error under 1 % in f64.
"""
from __future__ import annotations

import math
import time

from dem import Material, SceneBuilder, Settings, Simulation

from .progress import bench_progress

SAFETIES = (0.05, 0.1, 0.2, 0.3, 0.5)
LIMIT = 0.005            # Hertz peak force
LIMIT_RESTITUTION = 0.01


def _run_until_separated(sim, max_steps=200_000):
    """Run to the end of the impact; returns the wall time (s) without the kernel compile."""
    sim.run(steps=1)                       # compiles the step kernel
    t0 = time.perf_counter()
    seen = {"touched": sim.contact_figures()["count"] > 0}

    def watch(s):
        n = s.contact_figures()["count"]
        if n:
            seen["touched"] = True
        return seen["touched"] and n == 0
    sim.run(steps=max_steps, callback=watch, callback_every=1)
    return time.perf_counter() - t0


def _test1(safety, precision):
    E, nu, rho, r, v = 4.8e10, 0.2, 2800.0, 0.01, 10.0
    b = SceneBuilder()
    b.add_material(Material("glass", model="hertz", youngs_modulus=E, poisson_ratio=nu, density=rho,
                            friction=0.0, restitution=1.0))
    b.add_ball(r, [0, 0, 0], [v, 0, 0])
    b.add_ball(r, [2 * r + 1e-6, 0, 0], [-v, 0, 0])
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=safety, precision=precision),
                     record=["contacts:max_normal_force"])
    wall = _run_until_separated(sim)
    es = 1 / (2 * (1 - nu ** 2) / E)
    m = rho * 4 / 3 * math.pi * r ** 3 / 2
    delta = (15 * m * (2 * v) ** 2 / (16 * es * math.sqrt(r / 2))) ** 0.4
    force = 4 / 3 * es * math.sqrt(r / 2) * delta ** 1.5
    peak = float(sim.history.column("contacts:max_normal_force").max())
    return abs(peak / force - 1), wall, sim.step_count


def _test3(safety, precision):
    E, nu, rho, r, v, e = 3.8e11, 0.23, 4000.0, 0.0025, 3.9, 0.5
    b = SceneBuilder()
    b.add_material(Material("ball", model="hertz", youngs_modulus=E, poisson_ratio=nu, density=rho,
                            friction=0.0, restitution=e))
    b.add_material(Material("rigid", model="hertz", youngs_modulus=math.inf, poisson_ratio=nu, density=rho,
                            friction=0.0, restitution=1.0))
    b.add_ball(r, [0, 0, r + 1e-9], [0, 0, -v], material="ball")
    b.add_plane([0, 0, 0], [0, 0, 1], "rigid")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0), safety=safety, precision=precision))
    wall = _run_until_separated(sim)
    return abs(sim.ball_vector(0, "velocity")[2] / v / e - 1), wall, sim.step_count


def accuracy(safeties=SAFETIES, precisions=("f64", "f32", "mixed"), packing: bool = True) -> dict:
    """Rows per precision and safety factor: Chung & Ooi tests 1 and 3 and (``packing``) the
    settled polydisperse packing of ``packing_accuracy``."""
    # each run is short (tens of steps) and costs mostly its engine's start-up, about the same for all
    costs = [1.0] * (2 * len(precisions) * len(safeties))
    if packing:
        from .packing_accuracy import packing_accuracy, packing_costs
        costs += packing_costs(safeties, precisions)
    rows = []
    with bench_progress("bench accuracy", costs) as bar:
        for precision in precisions:
            for s in safeties:
                with bar.run(f"Chung & Ooi test 1, {precision}, safety {s:g}"):
                    e1, w1, n1 = _test1(s, precision)
                with bar.run(f"Chung & Ooi test 3, {precision}, safety {s:g}"):
                    e3, w3, n3 = _test3(s, precision)
                rows.append({"precision": precision, "safety": s, "test1_peak_force_error": e1,
                             "test1_wall_time": w1, "test1_steps": n1, "test3_restitution_error": e3,
                             "test3_wall_time": w3, "test3_steps": n3})
        if packing:
            for row, extra in zip(rows, packing_accuracy(safeties, precisions, progress=bar)):
                row.update(extra)
    best = None
    for r in sorted((r for r in rows if r["precision"] == "f64"), key=lambda r: r["safety"]):
        if r["test1_peak_force_error"] < LIMIT and r["test3_restitution_error"] < LIMIT_RESTITUTION:
            best = r["safety"]
        else:
            break
    return {"benchmark": "accuracy", "rows": rows, "limit": LIMIT, "limit_restitution": LIMIT_RESTITUTION,
            "recommended_safety": best}


def report(res: dict) -> str:
    packing = any("packing_position_error" in r for r in res["rows"])
    head = f"{'prec':>5} {'safety':>6} {'test 1 peak F err':>17} {'steps':>6} {'test 3 e err':>12} {'steps':>6}"
    if packing:
        head += f" {'packing x err/r':>15} {'packing F err':>13}"
    lines = [head]
    for r in res["rows"]:
        line = (f"{r['precision']:>5} {r['safety']:>6.2f} {r['test1_peak_force_error'] * 100:>16.3f}% "
                f"{r['test1_steps']:>6} {r['test3_restitution_error'] * 100:>11.3f}% {r['test3_steps']:>6}")
        if packing:
            line += f" {r['packing_position_error']:>15.2e} {r['packing_force_error'] * 100:>12.3f}%"
        lines.append(line)
    lines.append(f"recommended safety factor (f64; peak force error < {res['limit'] * 100:.1f} %, restitution "
                 f"error < {res['limit_restitution'] * 100:.0f} % up to it): {res['recommended_safety']}")
    return "\n".join(lines)


def plot(res: dict, path: str) -> None:
    """PNG of error against wall time, one line per test and precision."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for prec, style in (("f64", "-o"), ("f32", "--s"), ("mixed", ":^")):
        rows = [r for r in res["rows"] if r["precision"] == prec]
        if not rows:
            continue
        cases = [("test1_peak_force_error", "test1_wall_time", "test 1 peak force"),
                 ("test3_restitution_error", "test3_wall_time", "test 3 restitution")]
        if "packing_force_error" in rows[0]:
            cases.append(("packing_force_error", "packing_wall_time", "packing peak force"))
        for key, wall, label in cases:
            ax.loglog([r[wall] for r in rows], [max(r[key], 1e-9) for r in rows], style, label=f"{label} ({prec})")
            for r in rows:
                ax.annotate(f"{r['safety']:g}", (r[wall], max(r[key], 1e-9)), fontsize=7)
    ax.axhline(res["limit"], color="grey", lw=0.8)
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("relative error")
    ax.set_title("Error against run time (labels: fraction of the critical step)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    from dem import atomic
    with atomic.replacing(path) as fh:
        fig.savefig(fh, format="png", dpi=120)
    plt.close(fig)
