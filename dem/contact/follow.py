"""Carrying a bond's history vectors along with its contact plane."""
import taichi as ti

from .lanes import column, one_lane
from .response import onto_plane


@ti.func
def follow(h, n, twist):
    """Turn history vector ``h`` by the pair's mean spin ``twist`` (rad) about the new normal
    ``n``, then onto the new tangent plane keeping its length (PFC's incremental update)."""
    return column(onto_plane(one_lane(h + twist * n.cross(h)), one_lane(n)), 0)
