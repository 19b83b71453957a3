"""Cylinder walls: the contact of a ball with the tube's face and, for a finite cylinder,
with the two rim circles at its ends."""
import taichi as ti

# lengths at or above this are unbounded (inf, or 1e300 in the fields; f32 turns 1e300 to inf)
UNBOUNDED = 1e30


@ti.func
def cylinder_contact(rel, r, a, radius, length, inside):
    """Contact of a ball of radius ``r`` (m) centred at ``rel`` (m, from the axis point)
    with a cylinder of unit axis ``a``, ``radius`` (m) and ``length`` (m; ≥ UNBOUNDED: no
    ends); ``inside`` 1 when the balls are inside it. Returns the overlap δ (m, negative
    for a gap), the unit normal from the ball towards the wall, and the unit radial
    direction u of the ball from the axis (along which a change of radius moves the wall).

    Within the length the tube's face is the nearest part. Beyond an end of a finite
    cylinder the nearest part is that end's rim circle, point at radius R on the ball's
    side: without it a ball slips round the end (a lifted-mould repose test gave 16.8°
    against 18.9° with the same tube as a mesh wall)."""
    h = rel.dot(a)
    radial = rel - h * a
    rho = radial.norm()
    delta = -1e300
    n = a
    u = a
    if rho > 0.0:
        u = radial / rho
        if length >= UNBOUNDED or (0.0 <= h and h <= length):
            if inside == 1:
                delta = r + rho - radius
                n = u
            else:
                delta = radius + r - rho
                n = -u
        else:
            # nearest point of the rim circle at the end the ball is beyond
            end = ti.select(h < 0.0, 0.0, length)
            d = (end - h) * a + (radius - rho) * u
            dist = d.norm()
            if dist > 0.0:
                delta = r - dist
                n = d / dist
    return delta, n, u
