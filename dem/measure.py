"""Measurement regions and what is measured in them (numpy, outside the hot loop).

* porosity: void fraction of the region, from jittered lattice samples (one random point
  in each cell of a regular lattice, fixed seed) tested against every ball, so overlaps
  count once and a regular packing cannot alias with the lattice; with n samples the
  standard error is below √(φ(1−φ)/n).
* coordination number: contacts per ball, over balls whose centre lies in the region
  (ball–ball contacts count for both balls, ball–wall contacts for the ball).
* stress (Love–Weber): σ = (1/V) Σ_balls Σ_contacts (x_c − x_b) ⊗ f_c, tension positive,
  symmetrised, over balls whose centre lies in the region of volume V (Pa).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError


@dataclass
class Region:
    """A sphere (center, radius), a cylinder (center of its base, axis, radius, length) or
    a box (lo, hi corners); all lengths in m."""
    shape: str
    center: np.ndarray | None = None
    radius: float = 0.0
    axis: np.ndarray | None = None
    length: float = 0.0
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    name: str = ""

    @staticmethod
    def sphere(center, radius, name=""):
        return Region("sphere", center=np.asarray(center, float), radius=float(radius), name=name)

    @staticmethod
    def cylinder(center, axis, radius, length, name=""):
        a = np.asarray(axis, float)
        return Region("cylinder", center=np.asarray(center, float), axis=a / np.linalg.norm(a),
                      radius=float(radius), length=float(length), name=name)

    @staticmethod
    def box(lo, hi, name=""):
        return Region("box", lo=np.asarray(lo, float), hi=np.asarray(hi, float), name=name)

    @property
    def volume(self) -> float:
        """Region volume (m³)."""
        if self.shape == "sphere":
            return 4.0 / 3.0 * math.pi * self.radius ** 3
        if self.shape == "cylinder":
            return math.pi * self.radius ** 2 * self.length
        return float(np.prod(self.hi - self.lo))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.shape == "sphere":
            return self.center - self.radius, self.center + self.radius
        if self.shape == "box":
            return self.lo, self.hi
        ends = np.array([self.center, self.center + self.axis * self.length])
        ext = self.radius * np.sqrt(np.clip(1.0 - self.axis ** 2, 0.0, 1.0))
        return ends.min(axis=0) - ext, ends.max(axis=0) + ext

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """Boolean mask of points (N,3) inside the region."""
        pts = np.asarray(pts, float).reshape(-1, 3)
        if self.shape == "sphere":
            return np.sum((pts - self.center) ** 2, axis=1) <= self.radius ** 2
        if self.shape == "box":
            return np.all((pts >= self.lo) & (pts <= self.hi), axis=1)
        rel = pts - self.center
        h = rel @ self.axis
        rad2 = np.sum(rel ** 2, axis=1) - h ** 2
        return (h >= 0) & (h <= self.length) & (rad2 <= self.radius ** 2)


def region_from_config(d: dict, where: str) -> Region:
    """Build a region from a ``[[measurements]]`` table (keys named in the error)."""
    shape = d.get("shape")
    try:
        if shape == "sphere":
            return Region.sphere(d["center"], d["radius"], d.get("name", ""))
        if shape == "cylinder":
            return Region.cylinder(d["center"], d.get("axis", [0, 0, 1]), d["radius"], d["length"], d.get("name", ""))
        if shape == "box":
            return Region.box(d["lo"], d["hi"], d.get("name", ""))
    except KeyError as exc:
        raise ConfigError(f"{where}.{exc.args[0]}", None, f"required for shape = {shape!r}") from None
    raise ConfigError(f"{where}.shape", shape, 'allowed: "sphere", "cylinder" or "box"')


def porosity(region: Region, position: np.ndarray, radius: np.ndarray, samples: int = 400_000,
             seed: int = 12345, solids=()) -> float:
    """Void fraction (-) of ``region`` from about ``samples`` jittered lattice points.

    The solid is the union of the balls (centres, radii in m) and of ``solids``: (centre (m),
    bounding radius (m), inside(points) → bool mask) for bodies of other shapes (clumps
    counted by their true shape)."""
    from scipy.spatial import cKDTree   # here, not at import: scene files and `mastic run --help` need no scipy
    lo, hi = region.bounds()
    vol_box = float(np.prod(hi - lo))
    h = (vol_box / samples) ** (1.0 / 3.0)
    axes = [lo[k] + h * np.arange(max(int(np.ceil((hi[k] - lo[k]) / h)), 1)) for k in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    pts += np.random.default_rng(seed).random(pts.shape) * h
    pts = pts[region.contains(pts)]
    if len(pts) == 0:
        return 1.0
    covered = np.zeros(len(pts), bool)
    if solids:
        tree = cKDTree(pts)
        for centre, reach, inside in solids:
            idx = np.asarray(tree.query_ball_point(centre, reach), int)
            if len(idx):
                covered[idx[inside(pts[idx])]] = True
    if len(radius) == 0:
        return 1.0 - covered.mean()
    rmax = float(radius.max())
    near = (np.all(position + radius[:, None] >= lo - rmax, axis=1)
            & np.all(position - radius[:, None] <= hi + rmax, axis=1))
    c, r = position[near], radius[near]
    if len(c) == 0:
        return 1.0 - covered.mean()
    pairs = cKDTree(pts).sparse_distance_matrix(cKDTree(c), rmax, output_type="ndarray")
    hit = pairs["v"] < r[pairs["j"]]
    covered[pairs["i"][hit]] = True
    return 1.0 - covered.mean()


def coordination_number(region: Region, position: np.ndarray, contacts: dict,
                        particle: np.ndarray | None = None) -> float:
    """Mean number of contacts (-) of particles whose centre is in ``region``;
    ``particle`` (bool per position) marks which positions are particles (default all)."""
    inside = region.contains(position)
    if particle is not None:
        inside &= particle
    nb = int(inside.sum())
    if nb == 0:
        return 0.0
    i, j = contacts["i"], contacts["j"]
    count = np.count_nonzero(inside[i]) + np.count_nonzero((j >= 0) & inside[np.maximum(j, 0)])
    return count / nb


def stress(region: Region, position: np.ndarray, contacts: dict) -> np.ndarray:
    """Average stress tensor (3,3) in Pa, tension positive (Love–Weber)."""
    inside = region.contains(position)
    i, j, f, pt = contacts["i"], contacts["j"], contacts["force"], contacts["point"]
    s = np.zeros((3, 3))
    sel = inside[i]
    if np.any(sel):
        s += np.einsum("ka,kb->ab", pt[sel] - position[i[sel]], f[sel])
    selj = (j >= 0) & inside[np.maximum(j, 0)]
    if np.any(selj):
        jj = j[selj]
        s += np.einsum("ka,kb->ab", pt[selj] - position[jj], -f[selj])
    s /= region.volume
    return 0.5 * (s + s.T)


def ball_stress(position: np.ndarray, radius: np.ndarray, contacts: dict) -> np.ndarray:
    """Each ball's own Love–Weber stress (N,3,3) in Pa, tension positive: the sum over its
    contacts and bonds of (x_c − x_b) ⊗ f_c over the ball's volume 4/3 π r³, symmetrised
    (a clump member: over its sphere's volume). The volume-weighted sum of these over the
    balls of a region is ``stress`` of that region times its volume."""
    n = len(radius)
    i, j, f, pt = contacts["i"], contacts["j"], contacts["force"], contacts["point"]
    s = np.zeros((n, 3, 3))
    if len(i):
        np.add.at(s, i, np.einsum("ka,kb->kab", pt - position[i], f))
        on = j >= 0
        jj = j[on]
        np.add.at(s, jj, np.einsum("ka,kb->kab", pt[on] - position[jj], -f[on]))
    s /= (4.0 / 3.0 * math.pi * np.asarray(radius, float) ** 3)[:, None, None]
    return 0.5 * (s + s.transpose(0, 2, 1))
