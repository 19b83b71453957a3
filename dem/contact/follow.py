"""Carrying a bond's history vectors along with its contact plane."""
import taichi as ti

from .response import onto_plane


@ti.func
def follow(h, n, twist):
    """Turn history vector ``h`` by the pair's mean spin ``twist`` (rad) about the new normal
    ``n``, then onto the new tangent plane keeping its length (PFC's incremental update)."""
    return onto_plane(h + twist * n.cross(h), n)
