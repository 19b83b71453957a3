"""Ball generators: random non-overlapping clouds of spheres in a box or a cylinder."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .errors import ConfigError


def cloud(c: dict, where: str, avoid: tuple[np.ndarray, np.ndarray] | None = None,
          max_attempts: int = 400, radii: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Radii (m) and centres (m) of ``c["count"]`` balls placed without overlap.

    Radii are uniform in [radius_min, radius_max]; centres are drawn in the region so each
    ball lies entirely inside it, largest balls first (random sequential addition).
    radii: place these radii (m) in this order instead (bounding spheres of clumps).
    avoid: (centres (K,3), radii (K,)) of balls already in the scene, which the new ones
    do not overlap either.
    """
    n = c["count"]
    rmin, rmax = c["radius_min"], c["radius_max"]
    if n < 1:
        raise ConfigError(f"{where}.count", n, "must be ≥ 1")
    if not (rmin > 0):
        raise ConfigError(f"{where}.radius_min", rmin, "must be > 0 (m)")
    if not (rmax >= rmin):
        raise ConfigError(f"{where}.radius_max", rmax, "must be ≥ radius_min (m)")
    rng = np.random.default_rng(c["seed"])
    radii = np.sort(rng.uniform(rmin, rmax, n))[::-1] if radii is None else np.asarray(radii, float)
    if c["shape"] == "box":
        for key in ("lo", "hi"):
            if c[key] is None:
                raise ConfigError(f"{where}.{key}", None, "is required for shape = \"box\"")
        lo, hi = np.asarray(c["lo"]), np.asarray(c["hi"])
        if np.any(hi - lo <= 2 * rmax):
            raise ConfigError(f"{where}.hi", c["hi"], "box must be larger than the largest ball in every direction")

        def draw(r, k):
            return lo + r + rng.random((k, 3)) * (hi - lo - 2 * r)
    else:
        for key in ("center", "radius", "length"):
            if c[key] is None:
                raise ConfigError(f"{where}.{key}", None, "is required for shape = \"cylinder\"")
        base = np.asarray(c["center"])
        axis = np.asarray(c["axis"], float)
        if np.linalg.norm(axis) == 0:
            raise ConfigError(f"{where}.axis", c["axis"], "must be a non-zero vector")
        axis = axis / np.linalg.norm(axis)
        e1 = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        R, L = c["radius"], c["length"]
        if R <= rmax or L <= 2 * rmax:
            raise ConfigError(f"{where}.radius", R, "cylinder must be larger than the largest ball")

        def draw(r, k):
            rho = (R - r) * np.sqrt(rng.random(k))
            th = 2 * np.pi * rng.random(k)
            h = r + rng.random(k) * (L - 2 * r)
            return base + np.outer(h, axis) + np.outer(rho * np.cos(th), e1) + np.outer(rho * np.sin(th), e2)

    old_c, old_r = avoid if avoid is not None else (np.zeros((0, 3)), np.zeros(0))
    old_c, old_r = np.asarray(old_c, float).reshape(-1, 3), np.asarray(old_r, float).reshape(-1)
    m = len(old_r)
    # the balls already there come first, so every check sees them
    placed = np.concatenate([old_c, np.zeros((n, 3))])
    radii_all = np.concatenate([old_r, radii])
    reach = max(rmax, float(old_r.max()) if m else 0.0)
    accepted = m
    tree = cKDTree(placed[:m]) if m else None
    pending = []
    for k, r in enumerate(radii):
        ok = False
        for _ in range(max_attempts):
            p = draw(r, 1)[0]
            if tree is not None:
                idx = tree.query_ball_point(p, r + reach)
                if idx and np.any(np.linalg.norm(placed[idx] - p, axis=1) < r + radii_all[idx]):
                    continue
            if pending:
                pp = np.array(pending)
                if np.any(np.linalg.norm(placed[pp] - p, axis=1) < r + radii_all[pp]):
                    continue
            ok = True
            break
        if not ok:
            raise ConfigError(f"{where}.count", n, f"only {accepted - m} balls fit without overlap; "
                              "enlarge the region or reduce count")
        placed[m + k] = p
        pending.append(m + k)
        accepted += 1
        if len(pending) >= 64:
            tree = cKDTree(placed[:accepted])
            pending = []
    return radii, placed[m:]
