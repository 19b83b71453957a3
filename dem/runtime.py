"""The single Taichi runtime of a process: arch with CPU fallback, precision, determinism.

Taichi is initialised once per process; a scene asking for another arch, precision or
thread mode re-initialises it (``ti.reset``), which invalidates earlier simulations'
fields. A new simulation also re-initialises it when no earlier engine is alive any more
(``hold``), which frees their fields and keeps its kernels' offline-cache keys those of a
fresh process. Taichi is not thread-safe: call it from one thread only.
"""
from __future__ import annotations

import contextlib
import gc
import io
import os
import sys
import time
import warnings
import weakref
from dataclasses import dataclass

with warnings.catch_warnings():
    # taichi 1.7 calls deprecated stdlib functions on import
    warnings.simplefilter("ignore", DeprecationWarning)
    import taichi as ti

from . import frontend_cache
from .errors import ConfigError

# a memo of pure steps of Taichi's kernel front end (source positions, function sources,
# their re-filled lines): the same kernels, compiled in less time; see dem/frontend_cache.py
frontend_cache.install()


@dataclass(frozen=True)
class RuntimeConfig:
    arch: str = "cpu"            # "cpu" or "cuda"
    precision: str = "f64"       # "f64", "f32" or "mixed" (f64 positions, f32 everything else)
    deterministic: bool = False  # one CPU thread: bit-identical reruns
    debug: bool = False


_current: RuntimeConfig | None = None
_backend: str | None = None
_generation = 0
# The engines whose fields live in the current runtime (weakly held), and whether any was
# made since the last init. Taichi frees no field until ti.reset() and numbers every field
# of a process in one sequence that enters each kernel's offline-cache key, so without a
# reset every new engine misses the cache and compiles against a growing field tree (a
# one-ball scene: 5 s warm after a reset, 23 s then 39 s for the 2nd and 3rd engine without)
_holders: "weakref.WeakSet" = weakref.WeakSet()
_held = False


from .settings import PRECISIONS, check_precision  # noqa: E402 (kept beside its users; Taichi-free for scene files)


def real_type(precision: str):
    """Taichi float type of the contact arithmetic, forces, velocities and histories."""
    if precision == "f64":
        return ti.f64
    if precision in ("f32", "mixed"):
        return ti.f32
    check_precision(precision)


def position_type(precision: str):
    """Taichi float type of absolute positions (balls, clump centroids, walls): f64 in
    "mixed", so a step's displacement is not lost in the round-off of the position."""
    real_type(precision)
    return ti.f32 if precision == "f32" else ti.f64


# Taichi guards its offline kernel cache with a lock file that it creates and deletes; a
# process killed while holding it (Ctrl-C at start-up, kill -9, a crashed test worker) leaves
# it behind, and from then on every process fails to take it ("Lock .../ticache.lock
# failed"), loads nothing from the cache and stores nothing: every start compiles cold. A
# holder keeps it for well under a second (reading or writing the cache's metadata), so a
# lock older than this is stale.
STALE_LOCK_S = 120.0


def cache_folder() -> str:
    """The offline kernel cache folder Taichi will use (TI_OFFLINE_CACHE_FILE_PATH or its default)."""
    return os.environ.get("TI_OFFLINE_CACHE_FILE_PATH") or ti.lang.impl.default_cfg().offline_cache_file_path


def clear_stale_cache_lock(folder: str, max_age: float = STALE_LOCK_S) -> bool:
    """Remove ``folder``/ticache.lock when it is older than ``max_age`` seconds (left by a
    killed process); return True when one was removed. A fresh lock is left to its holder."""
    lock = os.path.join(folder, "ticache.lock")
    try:
        age = time.time() - os.path.getmtime(lock)
    except OSError:
        return False
    if age <= max_age:
        return False
    try:
        os.remove(lock)
    except OSError:
        return False
    print(f"mastic: removed a stale Taichi cache lock {lock} ({age:.0f} s old, left by a killed process)",
          file=sys.stderr)
    return True


def ensure(cfg: RuntimeConfig) -> str:
    """Initialise Taichi for ``cfg`` unless it already is; return the backend in use.
    Taichi is also re-initialised when every engine registered with ``hold`` is gone.

    ``arch = "cuda"`` asks for CUDA and falls back to the CPU with a warning when no GPU
    is present (never ``ti.gpu``, which can crash headless machines).
    """
    global _current, _backend, _generation, _held
    if cfg.arch not in ("cpu", "cuda"):
        raise ConfigError("simulation.arch", cfg.arch, 'allowed: "cpu" or "cuda"')
    real = real_type(cfg.precision)
    if _current == cfg and not (_held and _idle()):
        return _backend
    if _current is not None:
        ti.reset()
    clear_stale_cache_lock(cache_folder())
    # fast_math: about 25 % faster force passes; non-finite values are therefore detected
    # on numpy copies (Simulation.check_health), never inside kernels
    # cfg_optimization off: Taichi's control-flow passes grow with the square of a kernel's
    # size and took most of the cold compile of the 4-lane force pass (step kernel 2.7 →
    # 1.8 s); LLVM does the same store forwarding and dead-store removal, and the lattice
    # step runs as fast without them (1.03 ×, 1.05 ×)
    kwargs = dict(default_fp=real, default_ip=ti.i32, fast_math=True, cfg_optimization=False,
                  offline_cache=True, debug=cfg.debug, log_level=ti.WARN)
    if cfg.deterministic:
        kwargs["cpu_max_num_threads"] = 1
    arch = ti.cpu
    if cfg.arch == "cuda":
        arch = [ti.cuda]
    # ti.init prints "[Taichi] Starting on arch=..." to stdout, which belongs to the output
    # asked for (JSON); the backend is reported by Simulation.backend and result.json instead
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore", DeprecationWarning)
        ti.init(arch=arch, **kwargs)
    chosen = ti.cfg.arch
    _backend = "cuda" if chosen == ti.cuda else "cpu"
    if cfg.arch == "cuda" and _backend != "cuda":
        warnings.warn("simulation.arch = 'cuda' but no CUDA device is available; running on the CPU",
                      RuntimeWarning, stacklevel=2)
    _current = cfg
    _generation += 1
    _held = False
    return _backend


def restart() -> str:
    """Re-initialise Taichi with the current config (or the default one): every field is
    freed and every simulation made so far is invalid; ``TI_*`` environment settings such
    as the kernel cache folder are read afresh. Returns the backend in use."""
    global _current
    cfg = _current or RuntimeConfig()
    _current = None          # ensure then calls ti.init, which resets first
    return ensure(cfg)


def hold(engine) -> None:
    """Register ``engine`` as an owner of fields in the current runtime: while it lives, a
    later ``ensure`` with the same config keeps the runtime (and its fields) as they are;
    once no registered engine lives, the next ``ensure`` re-initialises Taichi, which frees
    the old fields and lets the new engine's kernels load from the offline cache."""
    global _held
    _holders.add(engine)
    _held = True


def _idle() -> bool:
    """Whether no registered engine lives (collecting cycles first: an engine and its
    simulation refer to each other through wall handles and controllers)."""
    if len(_holders):
        gc.collect()
    return not len(_holders)


def generation() -> int:
    """Counter that changes whenever Taichi is re-initialised (fields become invalid)."""
    return _generation


def current() -> RuntimeConfig | None:
    return _current


def cpu_threads() -> int:
    if _current is not None and _current.deterministic:
        return 1
    return os.cpu_count() or 1
