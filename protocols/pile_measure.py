"""Measurements of a pile of particles: surface profile, angle of repose, zones and indices.

Pure numpy (no Taichi, no matplotlib): the segregation pile test (``protocols.segregation``)
calls these on the particles' centres, radii, sieve sizes and masses; the tests call them on
synthetic piles.

* ``surface_profile``: the height of the highest particle surface (max of z + r over the
  particles whose centres lie in the cell) in radial bins and angular sectors about the
  pile's axis.
* ``repose_fit``: the angle of repose from a straight-line least-squares fit h = a + b r of
  every (r, h) point of the profile between two radii (the slope, not one point), its
  standard error from the fit's residuals: se(b) = √(s² / Σ(r − r̄)²), s² = Σe² / (n − 2);
  the angle is atan(−b) and its standard error se(b) / (1 + b²) (rad → degrees).
* ``pile_radius``: the radius about the axis that holds a given share of the pile's mass;
  ``cone_foot``: the pile radius as the foot of the fitted cone, iterated from it.
* ``zone_of``: which zone (top, middle, toe: bands of r / R) a particle belongs to.
* ``coarse_ratio``: the mass share of particles coarser than a size (retained on it).
* ``deviation_sum``: Σ |P_zone − P_mix| over the sieves (percentage points).
* ``lacey_index``: Lacey's mixing index M = (σ0² − σ²) / (σ0² − σR²) of the coarse mass
  fraction over sample cells: σ² its mass-weighted variance about the pile's share p,
  σ0² = p (1 − p) (fully segregated: M = 0), σR² the variance a random mixture of the same
  particles would show (M ≈ 1): for particles of two kinds of mean masses w_c and w_f
  (Poole, Taylor & Wall 1964) a cell of mass M_i has variance p (1 − p) (p w_f + (1 − p) w_c) / M_i,
  so with the mass weighting σR² = p (1 − p) (p w_f + (1 − p) w_c) K / Σ M_i over K cells.
* ``label_noise``: the sampling noise of an index under no segregation, estimated by
  permutation: the coarse/fine labels shuffled among the same particles' places (the
  null hypothesis that size and place are unrelated), the index recomputed each time; the
  standard deviation over the permutations.

Units: m, kg, degrees for angles; ratios are fractions (0–1), passing in percent.
"""
from __future__ import annotations

import math

import numpy as np

from .gradation import PASS_RTOL, sieve_analysis

__all__ = ["ZONES", "surface_profile", "repose_fit", "cone_foot", "pile_radius", "zone_of", "coarse_ratio", "deviation_sum",
           "lacey_index", "lacey_cells", "label_noise", "zone_passing"]

#: the zones, inner to outer
ZONES = ("top", "middle", "toe")


def _polar(position, centre) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(position, float).reshape(-1, 3)
    dx, dy = p[:, 0] - centre[0], p[:, 1] - centre[1]
    return np.hypot(dx, dy), np.arctan2(dy, dx)


def surface_profile(position, radius, centre, r_max: float, bins: int, sectors: int = 1
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(bin centres (bins,) m, heights (sectors, bins) m): in each radial bin of width
    r_max / bins and each of ``sectors`` equal angular sectors about ``centre`` (x, y; m),
    the highest particle surface max(z + r) of the particles whose centres lie there (NaN
    where none does)."""
    rho, theta = _polar(position, centre)
    top = np.asarray(position, float).reshape(-1, 3)[:, 2] + np.asarray(radius, float)
    width = r_max / bins
    ib = np.floor(rho / width).astype(np.int64)
    isec = np.floor((theta + math.pi) / (2.0 * math.pi) * sectors).astype(np.int64) % sectors
    ok = ib < bins
    h = np.full(sectors * bins, -np.inf)
    np.maximum.at(h, isec[ok] * bins + ib[ok], top[ok])
    h[~np.isfinite(h)] = np.nan
    return (np.arange(bins) + 0.5) * width, h.reshape(sectors, bins)


def repose_fit(r, heights, r_lo: float, r_hi: float) -> dict:
    """Least-squares line h = a + b r through every finite point of ``heights`` (any shape
    whose last axis matches the radii ``r``, m) with r_lo ≤ r ≤ r_hi. Returns the angle of
    repose atan(−b) and its standard error (degrees), the slope b (-), intercept a (m) and
    the points used; the angle is NaN with fewer than 3 points."""
    r = np.asarray(r, float)
    h = np.asarray(heights, float)
    rr = np.broadcast_to(r, h.shape)
    sel = np.isfinite(h) & (rr >= r_lo) & (rr <= r_hi)
    x, y = rr[sel], h[sel]
    out = {"angle_deg": math.nan, "stderr_deg": math.nan, "slope": math.nan, "intercept": math.nan,
           "points": int(x.size)}
    if x.size < 3 or np.ptp(x) == 0.0:
        return out
    xm = x.mean()
    sxx = float(((x - xm) ** 2).sum())
    b = float(((x - xm) * (y - y.mean())).sum() / sxx)
    a = float(y.mean() - b * xm)
    s2 = float(((y - a - b * x) ** 2).sum()) / (x.size - 2)
    se_b = math.sqrt(s2 / sxx)
    out.update(angle_deg=math.degrees(math.atan(-b)), stderr_deg=math.degrees(se_b / (1.0 + b * b)),
               slope=b, intercept=a)
    return out


def cone_foot(r, heights, r0: float, lo: float, hi: float, rounds: int = 3) -> tuple[float, dict]:
    """The pile radius R (m) as the foot of its fitted cone, and the fit: from a first
    estimate ``r0`` (m), the profile is fitted between lo·R and hi·R (``repose_fit``) and R
    becomes the radius where the line meets the floor, −a/b, kept within [r0/2, 2 r0]
    (a scattered skirt of stones does not stretch R, nor does a flat fit run it away);
    ``rounds`` times. R = r0 when the fit fails."""
    R = float(r0)
    fit = repose_fit(r, heights, lo * R, hi * R) if R > 0 else repose_fit(r, heights, 0.0, -1.0)
    for _ in range(rounds):
        if not (math.isfinite(fit["slope"]) and fit["slope"] < 0.0):
            break
        R = min(max(-fit["intercept"] / fit["slope"], 0.5 * r0), 2.0 * r0)
        fit = repose_fit(r, heights, lo * R, hi * R)
    return R, fit


def pile_radius(position, masses, centre, share: float) -> float:
    """The radius about ``centre`` (m) within which ``share`` (0–1) of the mass lies (0 for
    no mass)."""
    rho, _ = _polar(position, centre)
    m = np.asarray(masses, float)
    if rho.size == 0 or m.sum() <= 0.0:
        return 0.0
    order = np.argsort(rho)
    c = np.cumsum(m[order])
    k = int(np.searchsorted(c, share * c[-1], side="left"))
    return float(rho[order][min(k, rho.size - 1)])


def zone_of(position, radius, centre, pile_r: float, edges, depth: float = 0.0,
            profile: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Zone of each particle: 0 top, 1 middle, 2 toe, −1 none. Zone k holds the centres
    with edges[k] ≤ r / pile_r < edges[k + 1] (``edges``: 4 increasing fractions); with
    ``depth`` > 0 (m) only those whose top lies within ``depth`` of the surface of their
    radial bin (``profile``: one sector's (bin centres, heights) from ``surface_profile``)."""
    rho, _ = _polar(position, centre)
    e = np.asarray(edges, float)
    rel = rho / pile_r if pile_r > 0 else np.full(rho.shape, np.inf)
    z = np.searchsorted(e, rel, side="right") - 1
    z = np.where((rel >= e[0]) & (rel < e[-1]), z, -1)
    if depth > 0.0 and profile is not None:
        rc, h = profile
        width = 2.0 * rc[0]
        ib = np.minimum(np.floor(rho / width).astype(np.int64), rc.size - 1)
        top = np.asarray(position, float).reshape(-1, 3)[:, 2] + np.asarray(radius, float)
        surface = np.asarray(h, float).reshape(-1)[ib]
        z = np.where(np.isfinite(surface) & (top >= surface - depth), z, -1)
    return z.astype(np.int64)


def coarse_ratio(sizes, masses, coarse_size: float) -> float:
    """Mass share (0–1) of the particles retained on an opening ``coarse_size`` (m): sieve
    size above it (NaN for no mass)."""
    d, m = np.asarray(sizes, float), np.asarray(masses, float)
    total = float(m.sum())
    if total <= 0.0:
        return math.nan
    return float(m[d > coarse_size * (1.0 + PASS_RTOL)].sum()) / total


def zone_passing(sizes, masses, sieves, cut_size: float) -> np.ndarray:
    """Percent of the particles' mass passing each sieve (m): ``sieve_analysis`` without
    fines (NaN below the cut; NaN everywhere for no mass)."""
    m = np.asarray(masses, float)
    if m.size == 0 or m.sum() <= 0.0:
        return np.full(len(sieves), np.nan)
    return sieve_analysis(sizes, m, sieves, 0.0, cut_size)


def deviation_sum(passing, reference) -> float:
    """Σ |passing − reference| (percentage points) over the sieves where both are finite."""
    a, b = np.asarray(passing, float), np.asarray(reference, float)
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.abs(a[ok] - b[ok]).sum())


def lacey_cells(position, cell_size: float) -> np.ndarray:
    """Sample cell of each centre: cubes of side ``cell_size`` (m), as one integer each."""
    p = np.asarray(position, float).reshape(-1, 3)
    if p.shape[0] == 0:
        return np.zeros(0, np.int64)
    ijk = np.floor((p - p.min(axis=0)) / cell_size).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    return ijk[:, 0] + dims[0] * (ijk[:, 1] + dims[1] * ijk[:, 2])


def lacey_index(coarse, masses, cells, min_particles: int = 1) -> float:
    """Lacey's mixing index (-) of the coarse mass fraction over sample ``cells`` (one
    integer per particle): 0 fully segregated, about 1 a random mixture (see the module
    doc). ``coarse``: whether each particle is coarse; only cells of at least
    ``min_particles`` particles count (a cell of one or two is segregated whatever the mix:
    σR² then nears σ0² and the index is ill-conditioned). NaN without both kinds or without
    two cells."""
    c = np.asarray(coarse, bool)
    m = np.asarray(masses, float)
    _, cell, count = np.unique(np.asarray(cells), return_inverse=True, return_counts=True)
    keep = count[cell] >= min_particles
    c, m = c[keep], m[keep]
    _, cell = np.unique(cell[keep], return_inverse=True)
    if m.size == 0:
        return math.nan
    total = float(m.sum())
    mc = float(m[c].sum())
    p = mc / total
    k = int(cell.max()) + 1
    if not (0.0 < p < 1.0) or k < 2:
        return math.nan
    cell_m = np.bincount(cell, weights=m, minlength=k)
    cell_c = np.bincount(cell, weights=np.where(c, m, 0.0), minlength=k)
    x = cell_c / cell_m
    var = float((cell_m * (x - p) ** 2).sum()) / total
    w_c, w_f = mc / int(c.sum()), (total - mc) / int((~c).sum())
    s0 = p * (1.0 - p)
    sr = s0 * (p * w_f + (1.0 - p) * w_c) * k / total
    return (s0 - var) / (s0 - sr)


def label_noise(index, sizes, masses, draws: int = 200, seed: int = 0) -> float:
    """Standard deviation of ``index(sizes, masses)`` (a function of the particles' sizes and
    masses at their places, in the order given) over ``draws`` random permutations of the
    particles among the places: the index's spread when size and place are unrelated (no
    segregation). NaN for fewer than two particles."""
    d, m = np.asarray(sizes, float), np.asarray(masses, float)
    if d.size < 2:
        return math.nan
    rng = np.random.default_rng(seed)
    vals = []
    for _ in range(draws):
        k = rng.permutation(d.size)
        vals.append(index(d[k], m[k]))
    vals = np.asarray(vals, float)
    vals = vals[np.isfinite(vals)]
    return float(vals.std(ddof=1)) if vals.size > 1 else math.nan
