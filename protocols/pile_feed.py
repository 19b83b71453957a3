"""The feed of the segregation pile test: a hopper with a sliding gate, or a mass-rate feed.

Hopper (``kind = "hopper"``): an axisymmetric conical hopper, generated from its parameters
as a triangle mesh (``hopper_mesh``): a cone from the outlet (diameter ``outlet_width``, its
rim at the drop height) widening upwards at ``wall_angle`` from the vertical to the bin
diameter, and a vertical cylindrical bin above it up to the height that gives the
hopper's ``capacity`` (m³). A square plate under the outlet (``gate_mesh``) holds the fill;
at the gate-opening time it slides sideways out of the way, like a slide gate, at
``gate_speed``, and stops once clear.

The fill is the sampled loose mix placed without overlap in the bin by random sequential
addition (``dem.generate.cloud``) at ``fill_fraction``; it falls into the cone and rests on
the closed gate before the gate opens.

Mass-rate feed (``kind = "rate"``): a conveyor's drop modelled as a stream that enters at
``mass_rate`` (kg/s) from a spout of diameter ``spout_width`` at the drop height. Every
particle exists from the start (adding particles during a run rebuilds the engine):
the ones waiting are parked in a sparse lattice beside the scene, held still by a body
force that cancels their weight (``Simulation.set_body_force``), and released in batches
(``release_schedule``) by moving them to the spout (``Simulation.move_balls``) with the
exit speed, their body force set to zero.

Units: m, m³, kg, s, degrees for the wall angle (as a hopper drawing gives it).
"""
from __future__ import annotations

import math

import numpy as np

from dem.errors import ConfigError

__all__ = ["HopperGeometry", "hopper_geometry", "hopper_mesh", "gate_mesh", "fill_hopper", "parking_lattice",
           "release_schedule", "spout_positions"]


class HopperGeometry:
    """A conical hopper with a cylindrical bin: outlet radius ``r_out`` (m) at ``z_out`` (m),
    wall angle ``angle`` (rad from the vertical), bin radius ``r_bin`` (m), the cone's top at
    ``z_cone`` and the bin's top at ``z_top`` (m); the axis is x = y = 0."""

    def __init__(self, r_out: float, r_bin: float, angle: float, z_out: float, bin_height: float):
        self.r_out, self.r_bin, self.angle, self.z_out = float(r_out), float(r_bin), float(angle), float(z_out)
        self.cone_height = (self.r_bin - self.r_out) / math.tan(self.angle)
        self.z_cone = self.z_out + self.cone_height
        self.z_top = self.z_cone + float(bin_height)
        self.bin_height = float(bin_height)

    @property
    def cone_volume(self) -> float:
        """Volume of the cone (frustum) between outlet and bin (m³)."""
        h, a, b = self.cone_height, self.r_out, self.r_bin
        return math.pi * h * (a * a + a * b + b * b) / 3.0

    @property
    def volume(self) -> float:
        """Capacity: the cone and the bin (m³)."""
        return self.cone_volume + math.pi * self.r_bin ** 2 * self.bin_height

    def radius_at(self, z) -> np.ndarray:
        """The hopper's inner radius at height ``z`` (m; the outlet's below it)."""
        z = np.asarray(z, float)
        return np.clip(self.r_out + (z - self.z_out) * math.tan(self.angle), self.r_out, self.r_bin)

    def inside(self, position) -> np.ndarray:
        """Whether each centre (N, 3) lies in the hopper, at or above the outlet."""
        p = np.asarray(position, float).reshape(-1, 3)
        rho = np.hypot(p[:, 0], p[:, 1])
        return (p[:, 2] >= self.z_out) & (p[:, 2] <= self.z_top) & (rho <= self.radius_at(p[:, 2]))


def hopper_geometry(feed: dict, drop_height: float, solid_volume: float, d_max: float) -> HopperGeometry:
    """The hopper of a resolved ``[feed]`` table: outlet at ``drop_height`` (m) above the
    floor, bin diameter ``hopper_diameter`` (default: twice the outlet, at least 6 d_max),
    capacity ``capacity`` (m³; default: what holds the fill, ``solid_volume`` m³ of stone,
    at ``fill_fraction`` in the bin alone). The outlet must be wider than 3 d_max (narrower
    outlets arch and jam) and the capacity must hold the fill."""
    w = feed["outlet_width"] if feed["outlet_width"] is not None else 5.0 * d_max
    if w < 3.0 * d_max:
        raise ConfigError("feed.outlet_width", w, f"must be at least 3 × the largest particle ({3 * d_max:.4g} m): "
                          "a narrower outlet arches and jams")
    dbin = feed["hopper_diameter"] if feed["hopper_diameter"] is not None else max(2.0 * w, 6.0 * d_max)
    if dbin <= w:
        raise ConfigError("feed.hopper_diameter", dbin, f"must be wider than the outlet ({w:g} m)")
    angle = math.radians(feed["wall_angle"])
    cone = HopperGeometry(0.5 * w, 0.5 * dbin, angle, drop_height, 0.0)
    need = solid_volume / feed["fill_fraction"]          # the fill's cloud, in the bin alone
    area = math.pi * (0.5 * dbin) ** 2
    height = max(need / area, 2.5 * d_max)
    if feed["capacity"] is not None:
        height = (feed["capacity"] - cone.cone_volume) / area
        if height * area < need:
            raise ConfigError("feed.capacity", feed["capacity"], f"must hold the fill: at least "
                              f"{cone.cone_volume + need:.4g} m³ (the cone {cone.cone_volume:.3g} m³ and the loose "
                              f"mix at fill_fraction {feed['fill_fraction']:g} in the bin)")
    return HopperGeometry(0.5 * w, 0.5 * dbin, angle, drop_height, height)


def _ring(r: float, z: float, n: int) -> np.ndarray:
    t = 2.0 * math.pi * np.arange(n) / n
    return np.stack([r * np.cos(t), r * np.sin(t), np.full(n, z)], axis=1)


def _band(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Triangles (2n, 3, 3) joining two rings of n points."""
    a, b = lower, np.roll(lower, -1, axis=0)
    c, d = upper, np.roll(upper, -1, axis=0)
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])


def hopper_mesh(h: HopperGeometry, sections: int = 32) -> np.ndarray:
    """Triangles (T, 3, 3) of the hopper's wall (open at the outlet and at the top): the cone
    and the bin, ``sections`` facets around. The vertex radius is scaled so that each
    polygon's area is that of its circle (the facets' inscribed radius stays within
    1 − cos(π/n) of the nominal one)."""
    scale = math.sqrt(2.0 * math.pi / (sections * math.sin(2.0 * math.pi / sections)))
    out = _ring(h.r_out * scale, h.z_out, sections)
    cone = _ring(h.r_bin * scale, h.z_cone, sections)
    top = _ring(h.r_bin * scale, h.z_top, sections)
    return np.concatenate([_band(out, cone), _band(cone, top)])


def gate_mesh(h: HopperGeometry, margin: float) -> np.ndarray:
    """Two triangles of a square plate, side 2 (r_out + margin) (m), under the outlet at z_out."""
    s = h.r_out + margin
    z = h.z_out
    p = np.array([[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]])
    return np.array([[p[0], p[1], p[2]], [p[0], p[2], p[3]]])


def fill_hopper(h: HopperGeometry, radii: np.ndarray, seed: int) -> np.ndarray:
    """Centres (N, 3) m of spheres of ``radii`` (m) placed without overlap in the hopper's bin
    (random sequential addition, largest first; returned in the order of ``radii``)."""
    from dem import generate
    radii = np.asarray(radii, float)
    order = np.argsort(-radii, kind="stable")
    c = {"count": len(radii), "radius_min": float(radii.min()), "radius_max": float(radii.max()),
         "seed": int(seed), "shape": "cylinder", "center": [0.0, 0.0, h.z_cone], "axis": [0.0, 0.0, 1.0],
         "radius": h.r_bin * 0.98, "length": h.bin_height}
    try:
        _, placed = generate.cloud(c, "feed.fill_fraction", radii=radii[order], max_attempts=2000)
    except ConfigError as err:
        raise ConfigError("feed.fill_fraction", None, f"the fill does not fit in the hopper's bin ({err.allowed}); "
                          "lower feed.fill_fraction or give a larger feed.capacity") from None
    out = np.empty((len(radii), 3))
    out[order] = placed
    return out


def parking_lattice(radii: np.ndarray, corner, spacing: float) -> np.ndarray:
    """Centres (N, 3) m of a cubic lattice of pitch ``spacing`` (m, more than the largest
    diameter: no two parked particles touch) from ``corner`` (m) in +x, +y, +z, nearly cubic."""
    n = len(radii)
    k = max(1, int(math.ceil(n ** (1.0 / 3.0))))
    i = np.arange(n)
    grid = np.stack([i % k, (i // k) % k, i // (k * k)], axis=1).astype(float)
    return np.asarray(corner, float) + spacing * grid


def release_schedule(masses: np.ndarray, mass_rate: float, interval: float) -> np.ndarray:
    """Release time (s, from the start of the feed) of each particle, in the order given:
    every ``interval`` s the batch whose cumulative mass reaches ``mass_rate`` (kg/s) × the
    time releases (the feed's mass leads the line mass_rate·t by less than one batch)."""
    m = np.cumsum(np.asarray(masses, float))
    # particle k goes with the first batch time t_j = j·interval at which mass_rate·t_j ≥ m_{k-1}
    before = np.concatenate([[0.0], m[:-1]])
    return np.ceil(before / (mass_rate * interval) - 1e-12) * interval


def spout_positions(radii: np.ndarray, spout_radius: float, z: float, rng: np.random.Generator,
                    others: tuple[np.ndarray, np.ndarray] | None = None, attempts: int = 200) -> np.ndarray:
    """Centres (K, 3) m for the first K of the spheres of ``radii`` that fit in the spout's
    disc (radius ``spout_radius`` m, at height z, stacked upwards by a diameter when the
    disc is crowded) overlapping neither each other nor ``others`` (centres, radii); the
    rest wait for the next release (a backlog never grows into a batch that cannot fit)."""
    from scipy.spatial import cKDTree
    placed_x, placed_r = [], []
    ox, orad = (np.zeros((0, 3)), np.zeros(0)) if others is None else others
    tree = cKDTree(ox) if len(ox) else None
    rmax_o = float(orad.max()) if len(orad) else 0.0
    for r in radii:
        ok = None
        for a in range(attempts):
            layer = a // 50
            rho = max(spout_radius - r, 0.0) * math.sqrt(rng.random())
            t = 2.0 * math.pi * rng.random()
            x = np.array([rho * math.cos(t), rho * math.sin(t), z + r + layer * 2.0 * float(np.max(radii))])
            if tree is not None and any(np.linalg.norm(ox[j] - x) < orad[j] + r
                                        for j in tree.query_ball_point(x, r + rmax_o)):
                continue
            if any(np.linalg.norm(px - x) < pr + r for px, pr in zip(placed_x, placed_r)):
                continue
            ok = x
            break
        if ok is None:
            break
        placed_x.append(ok)
        placed_r.append(r)
    return np.array(placed_x).reshape(-1, 3)
