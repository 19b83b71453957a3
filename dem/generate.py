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


def power_law_radii(n: int, rmin: float, rmax: float, rng, exponent: float = 4.0) -> np.ndarray:
    """``n`` radii (m) in [rmin, rmax] with number density ∝ r^−exponent, largest first.
    exponent 4: equal solid volume in every logarithmic size interval (a Fuller-like
    grading, as aggregate and mastic balls span it in a specimen); 0: uniform."""
    u = rng.random(n)
    if exponent == 1.0:
        r = rmin * (rmax / rmin) ** u
    else:
        a = 1.0 - exponent
        r = (rmin ** a + u * (rmax ** a - rmin ** a)) ** (1.0 / a)
    return np.sort(r)[::-1]


def scatter_in_box(radii: np.ndarray, lo, hi, rng, classes: int = 12, rounds: int = 2000) -> np.ndarray:
    """Centres (m) for ``radii`` (placed largest first) inside the box [lo, hi] without
    overlap, by vectorised dart throwing: the balls go in size classes (log-spaced); each
    round draws a position for every unplaced ball of the class, keeps those clear of the
    placed balls (nearest neighbour per placed class against r + that class's largest
    radius, a conservative test) and of the earlier candidates of the round. Raises
    ``ConfigError`` when the box is too full to place them in ``rounds`` rounds a class."""
    radii = np.asarray(radii, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    n = len(radii)
    out = np.full((n, 3), np.nan)
    if n == 0:
        return out.reshape(0, 3)
    rmin, rmax = float(radii.min()), float(radii.max())
    if np.any(hi - lo <= 2 * rmax):
        raise ConfigError("box", [lo.tolist(), hi.tolist()], "must be larger than the largest ball")
    edges = rmin * (rmax / rmin) ** (np.arange(1, classes) / classes) if rmax > rmin else np.zeros(0)
    cls = np.searchsorted(edges, radii)            # 0 smallest … classes-1 largest
    trees = []                                     # (tree, largest radius) of placed classes
    for c in sorted(set(cls.tolist()), reverse=True):
        todo = np.flatnonzero(cls == c)
        rc = float(radii[todo].max())
        old, recent = np.zeros(0, int), np.zeros(0, int)    # placed of this class: in old_tree, since
        old_tree = None
        for _ in range(rounds):
            if len(todo) == 0:
                break
            r = radii[todo]
            p = lo + r[:, None] + rng.random((len(todo), 3)) * (hi - lo - 2 * r[:, None])
            ok = np.ones(len(todo), bool)
            mine = [(old_tree, rc)] if old_tree is not None else []
            if len(recent):
                mine.append((cKDTree(out[recent]), rc))
            for tree, rt in trees + mine:
                d, _ = tree.query(p, k=1, distance_upper_bound=float(r.max()) + rt)
                ok &= d >= r + rt
            # candidates of this round against each other: the later one of a close pair goes
            cand = np.flatnonzero(ok)
            if len(cand) > 1:
                pairs = cKDTree(p[cand]).query_pairs(2 * float(r.max()), output_type="ndarray")
                if len(pairs):
                    a, b = pairs.min(axis=1), pairs.max(axis=1)
                    clash = np.linalg.norm(p[cand[a]] - p[cand[b]], axis=1) < r[cand[a]] + r[cand[b]]
                    ok[cand[b[clash]]] = False
            keep = todo[ok]
            out[keep] = p[ok]
            recent = np.concatenate([recent, keep])
            if len(recent) > 0.05 * len(old) + 64:
                old = np.concatenate([old, recent])
                old_tree, recent = cKDTree(out[old]), np.zeros(0, int)
            todo = todo[~ok]
        if len(todo):
            raise ConfigError("count", n, f"{len(todo)} balls of radius ≤ {radii[todo].max():.4g} m did not fit; "
                              "enlarge the box")
        trees.append((cKDTree(out[cls == c]), rc))
    return out
