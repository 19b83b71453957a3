"""Where a step's time goes: each phase of the step kernel timed as a kernel of its own.

The phases are the engine's own ``ti.func`` passes (kick and drift, wall motion, the pair
pass, the bond pass, the final kick with each ball's gather of its pairs and its wall
contacts), each launched alone ``reps`` times; the fastest of three rounds is kept, so a
busy moment of the machine does not count. Timing a phase alone moves the state on (a kick without its force
pass), so this runs after the timed runs, never before them.
"""

import time

import taichi as ti


@ti.kernel
def _move_walls(e: ti.template(), dt: float):
    e._move_walls(dt)


@ti.kernel
def _contacts(e: ti.template(), dt: float):
    e._pair_forces(dt, e.lanes)


@ti.kernel
def _bonds(e: ti.template(), dt: float):
    e._bond_forces(dt)


@ti.kernel
def _final_kick(e: ti.template(), dt: float, alpha: float, fuse: ti.i32):
    e._final_kick(dt, alpha, fuse, dt)


def phase_times(engine, dt: float, alpha: float = 0.0, reps: int = 20) -> dict:
    """Milliseconds per call of each phase and of the whole step kernel."""
    calls = {"kick_drift": lambda: engine.kick_drift(dt), "move_walls": lambda: _move_walls(engine, dt),
             "contacts": lambda: _contacts(engine, dt), "final_kick": lambda: _final_kick(engine, dt, alpha, 0),
             "step": lambda: engine.step(dt, alpha)}
    if engine.can_fuse:
        # a run's steps between readings: the final kick runs on into the next step's first
        # half kick and drift, and a step is one launch of advance
        calls["final_kick_fused"] = lambda: _final_kick(engine, dt, alpha, 1)
        calls["step_fused"] = lambda: engine.advance(dt, alpha, 1, dt)
    if engine.features.bonds:
        calls["bonds"] = lambda: _bonds(engine, dt)
    for f in calls.values():
        f()                                 # compile
    ti.sync()
    best = {}
    for _ in range(3):
        for name, f in calls.items():
            t0 = time.perf_counter()
            for _ in range(reps):
                f()
            ti.sync()
            ms = (time.perf_counter() - t0) / reps * 1e3
            best[name] = min(best.get(name, float("inf")), ms)
    return best
