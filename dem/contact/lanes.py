"""Lane algebra: the contact law evaluated for L contacts side by side.

A per-contact scalar is an L-vector (one entry a lane), a per-contact 3-vector a 3 × L
matrix (one column a lane). The force pass hands each CPU thread L pairs at once so that
their long dependency chains (square roots and divisions one behind the other) interleave
and the compiler can pack the lanes into SIMD registers; one contact is a 1-lane call.
"""
import taichi as ti


@ti.func
def scale(s, v):
    """Lane-wise s · v (s: L-vector, v: 3 × L)."""
    return ti.Matrix([[s[l] * v[c, l] for l in ti.static(range(v.m))] for c in ti.static(range(3))])


@ti.func
def dot(a, b):
    """Lane-wise a · b of two 3 × L matrices: an L-vector."""
    return ti.Vector([a[0, l] * b[0, l] + a[1, l] * b[1, l] + a[2, l] * b[2, l] for l in ti.static(range(a.m))])


@ti.func
def norm_sqr(a):
    """Lane-wise |a|²."""
    return dot(a, a)


@ti.func
def cross(a, b):
    """Lane-wise a × b of two 3 × L matrices."""
    L = ti.static(a.m)
    return ti.Matrix([[a[1, l] * b[2, l] - a[2, l] * b[1, l] for l in ti.static(range(L))],
                      [a[2, l] * b[0, l] - a[0, l] * b[2, l] for l in ti.static(range(L))],
                      [a[0, l] * b[1, l] - a[1, l] * b[0, l] for l in ti.static(range(L))]])


@ti.func
def pick(mask, a, b):
    """Lane-wise a where ``mask`` (L-vector of 0/1) is set, else b (3 × L matrices)."""
    return ti.Matrix([[ti.select(mask[l], a[c, l], b[c, l]) for l in ti.static(range(a.m))]
                      for c in ti.static(range(3))])


@ti.func
def column(v, l: ti.template()):
    """Lane ``l`` of a 3 × L matrix as a 3-vector."""
    return ti.Vector([v[0, l], v[1, l], v[2, l]])


@ti.func
def one_lane(v):
    """A 3-vector as a 3 × 1 lane matrix."""
    return ti.Matrix([[v[0]], [v[1]], [v[2]]])


@ti.func
def col(law, c: ti.template()):
    """Column ``c`` of a pair-law row: a scalar for one law (vector), an L-vector for a
    lane matrix of laws (one law per lane, ncol × L)."""
    if ti.static(len(law.get_shape()) == 2):
        return law[c, :]
    else:
        return law[c]
