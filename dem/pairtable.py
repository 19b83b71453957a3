"""Per-pair records stored in groups of the force pass's lane count.

The force pass evaluates ``lanes`` consecutive pairs side by side and holds each result
as an n × lanes matrix (a column per pair). Storing the records the same way, pair k as
column k % lanes of group k // lanes, lets it load and store a whole group with vector
moves instead of taking every lane's values apart (in f64; see ``state.allocate``); one
pair's values stay within one group's record. A group of one is the plain layout, a
record per pair. Everything else reads and writes one pair through ``get``/``put``, and
the host sees flat (count, n) arrays through ``to_numpy``/``load``, so snapshots and
checkpoints keep their layout.
"""
import numpy as np
import taichi as ti


def field(n: int, lanes: int, dtype, count: int):
    """A table of ``count`` pair records of n components, grouped by ``lanes``."""
    return ti.Matrix.field(n, lanes, dtype, max(1, -(-int(count) // lanes)))


@ti.func
def slot(f: ti.template(), k):
    """Group and lane of pair k ≥ 0: a shift and a mask for a power-of-two lane count
    (``//`` and ``%`` on signed integers round towards −∞, which costs a correction)."""
    g, l = 0, 0
    if ti.static(f.m & (f.m - 1) == 0):
        g = k >> ti.static(f.m.bit_length() - 1)
        l = k & ti.static(f.m - 1)
    else:
        g = ti.raw_div(k, ti.static(f.m))
        l = k - g * ti.static(f.m)
    return g, l


@ti.func
def get(f: ti.template(), k):
    """Record of pair k (an n-vector)."""
    g, l = slot(f, k)
    return ti.Vector([f[g][c, l] for c in ti.static(range(f.n))])


@ti.func
def put(f: ti.template(), k, v):
    """Store v (an n-vector) as the record of pair k."""
    g, l = slot(f, k)
    for c in ti.static(range(f.n)):
        f[g][c, l] = v[c]


def _grouped(f) -> tuple[np.ndarray, tuple]:
    """The table as (groups, n, lanes) and the shape Taichi uses for it (a one-column
    matrix comes back as vectors)."""
    a = f.to_numpy()
    return a.reshape(a.shape[0], f.n, f.m), a.shape


@ti.func
def get_group(f: ti.template(), q, ks):
    """Records of the pairs ks (group q of an L-lane pass) as an n × L matrix: the table's
    group q itself when the pass has as many lanes as the table's groups (one vector load
    per component), else pair by pair."""
    L = ti.static(ks.n)
    out = ti.Matrix.zero(f.dtype, f.n, L)
    if ti.static(L == f.m):
        out = f[q]
    else:
        out = ti.Matrix.cols([get(f, ks[l]) for l in ti.static(range(L))])
    return out


@ti.func
def put_group(f: ti.template(), q, ks, m):
    """Store the n × L results m of the pairs ks (group q of an L-lane pass). In a whole
    group the last group's spare lanes, which repeat the last pair, land in unused slots."""
    if ti.static(ks.n == f.m):
        f[q] = m
    else:
        for l in ti.static(range(ks.n)):
            put(f, ks[l], ti.Vector([m[c, l] for c in ti.static(range(f.n))]))


def to_numpy(f, count: int) -> np.ndarray:
    """The first ``count`` records as a (count, n) array (n = 1: a (count,) array)."""
    a, _ = _grouped(f)
    flat = np.swapaxes(a, 1, 2).reshape(-1, f.n)[:count]
    return flat[:, 0] if f.n == 1 else flat


def load(f, records: np.ndarray) -> None:
    """Store (count, n) records (at most the table's size) as pairs 0 … count − 1."""
    a, shape = _grouped(f)
    groups, n, lanes = a.shape
    flat = np.swapaxes(a, 1, 2).reshape(-1, n)
    src = np.asarray(records, dtype=a.dtype).reshape(len(records), -1) if len(records) else np.zeros((0, n))
    k = min(len(src), len(flat))
    flat[:k] = src[:k, :n]
    f.from_numpy(np.ascontiguousarray(np.swapaxes(flat.reshape(groups, lanes, n), 1, 2)).reshape(shape))
