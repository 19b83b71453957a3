"""Mesh walls: the closest point of a triangle, as a Taichi function."""
import taichi as ti


@ti.func
def closest_on_triangle(p, a, b, c):
    """Closest point to p on triangle abc (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = ab.dot(ap)
    d2 = ac.dot(ap)
    res = a
    done = False
    if d1 <= 0.0 and d2 <= 0.0:
        res = a
        done = True
    if not done:
        bp = p - b
        d3 = ab.dot(bp)
        d4 = ac.dot(bp)
        if d3 >= 0.0 and d4 <= d3:
            res = b
            done = True
        if not done:
            vc = d1 * d4 - d3 * d2
            if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
                res = a + ab * (d1 / (d1 - d3))
                done = True
            if not done:
                cp = p - c
                d5 = ab.dot(cp)
                d6 = ac.dot(cp)
                if d6 >= 0.0 and d5 <= d6:
                    res = c
                    done = True
                if not done:
                    vb = d5 * d2 - d1 * d6
                    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
                        res = a + ac * (d2 / (d2 - d6))
                        done = True
                    if not done:
                        va = d3 * d6 - d5 * d4
                        if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
                            res = b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))
                            done = True
                        if not done:
                            denom = 1.0 / (va + vb + vc)
                            res = a + ab * (vb * denom) + ac * (vc * denom)
    return res
