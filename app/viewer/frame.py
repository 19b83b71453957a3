"""From a snapshot to what is drawn: ball instances and colours, clumps, force chains in
width bins, bonds, walls, regions, the section plane and the legends (numpy only).

``compose(info, snap, options)`` is pure: the viser backend draws its result, the null
backend keeps it for tests, and both run it on the viewer thread, not the simulation's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import colors, geometry
from .snapshot import BOND_STATES, SceneInfo, Snapshot

COLOR_MODES = ("material", "size fraction", "speed", "displacement", "stress", "broken bonds")
AXES = {"x": 0, "y": 1, "z": 2}
# sieve sizes (mm) of asphalt gradations (AASHTO M 92 / EN 933-2 style series)
SIEVES_MM = (0.075, 0.15, 0.3, 0.6, 1.18, 2.36, 4.75, 9.5, 12.5, 19.0, 25.0, 37.5, 50.0)
BOND_COLORS = {"intact": (40, 170, 80), "broken in tension": (220, 40, 40), "broken in shear": (245, 150, 20)}


@dataclass
class DisplayOptions:
    """What the viewer shows. ``chain_threshold``: show only contacts whose normal force
    exceeds this fraction of the mean normal force; ``section_position``: where the
    section plane sits along ``section_axis``, as a fraction of the scene's extent (balls
    whose centre lies beyond it, on the + side, are hidden)."""
    color_by: str = "material"
    color_min: float | None = None
    color_max: float | None = None
    balls: bool = True
    clump_spheres: bool = False
    chains: bool = True
    chain_threshold: float = 1.0    # the strong force network: above the mean normal force
    width_bins: int = 4
    max_chains: int = 20_000        # at most this many segments: the strongest (bounds each frame's data)
    wall_contacts: bool = True
    bonds: bool = True
    walls: bool = True
    regions: bool = False
    section: bool = False
    section_axis: str = "x"
    section_position: float = 0.5
    sieves_mm: tuple = SIEVES_MM

    def validate(self) -> None:
        if self.color_by not in COLOR_MODES:
            raise ValueError(f"color_by {self.color_by!r}: allowed {', '.join(COLOR_MODES)}")
        if self.section_axis not in AXES:
            raise ValueError(f"section_axis {self.section_axis!r}: allowed x, y, z")
        if not (int(self.width_bins) >= 1):
            raise ValueError("width_bins must be ≥ 1")
        if not (float(self.chain_threshold) >= 0):
            raise ValueError("chain_threshold must be ≥ 0")

    def plane(self, info: SceneInfo) -> tuple[np.ndarray, float]:
        """Section plane as (unit normal, offset): a point x is beyond it when x·n > offset."""
        a = AXES[self.section_axis]
        n = np.zeros(3)
        n[a] = 1.0
        return n, float(info.lo[a] + float(self.section_position) * (info.hi[a] - info.lo[a]))


@dataclass
class Instances:
    """One instanced node: positions (K,3), orientations wxyz (K,4), scales (K,), colours
    (K,3) uint8 and the index of each instance in the snapshot (ball or clump index)."""
    positions: np.ndarray
    wxyz: np.ndarray
    scales: np.ndarray
    colors: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return int(len(self.index))


@dataclass
class ChainBin:
    """Force-chain segments whose normal force lies in [lo, hi) (the last bin includes hi)."""
    lo: float
    hi: float
    width: float            # m (world units)
    segments: np.ndarray    # (K, 2, 3)
    colors: np.ndarray      # (K, 2, 3) uint8
    force: np.ndarray       # (K,) N
    contact: np.ndarray     # (K,) index into the snapshot's contacts


@dataclass
class Mesh:
    name: str
    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class Frame:
    step: int
    time: float
    balls: Instances
    values: np.ndarray                      # per-ball colour value (NaN for categories)
    visible: np.ndarray                     # per-ball: not hidden by the section plane
    clumps: list[Instances]
    chains: list[ChainBin]
    mean_force: float
    threshold_force: float
    bonds: dict[str, np.ndarray]            # state name → (K,2,3) segments
    walls: list[Mesh]
    regions: list[Mesh]
    section: Mesh | None
    legend: colors.Legend
    chain_legend: colors.Legend


# ---- per-ball quantities ----------------------------------------------------------------
def normal_forces(contacts: dict) -> np.ndarray:
    """Normal force magnitude (N, compression ≥ 0) of each contact: −f·n, f on ball i,
    n from i towards j."""
    f = np.asarray(contacts["force"], float).reshape(-1, 3)
    n = np.asarray(contacts["normal"], float).reshape(-1, 3)
    return np.maximum(-np.einsum("ij,ij->i", f, n), 0.0)


def mean_stress(info: SceneInfo, snap: Snapshot) -> np.ndarray:
    """Per-ball mean stress p = −tr(σ)/3 (Pa, compression positive), σ = (1/V) Σ (x_c − x_b) ⊗ f_c
    over the ball's contacts, V its volume."""
    n = snap.n_balls
    c = snap.contacts
    i, j = np.asarray(c["i"], int), np.asarray(c["j"], int)
    if len(i) == 0:
        return np.zeros(n)
    pos = snap.position
    f = np.asarray(c["force"], float)
    x = np.asarray(c["point"], float)
    w_i = np.einsum("ij,ij->i", x - pos[i], f)
    tr = np.bincount(i, weights=w_i, minlength=n)
    bb = j >= 0
    jj = j[bb]
    w_j = np.einsum("ij,ij->i", x[bb] - pos[jj], -f[bb])
    tr += np.bincount(jj, weights=w_j, minlength=n)
    vol = 4.0 / 3.0 * math.pi * info.radius ** 3
    return -tr / (3.0 * vol)


def broken_bond_counts(snap: Snapshot) -> np.ndarray:
    n = snap.n_balls
    if snap.bonds is None or len(snap.bonds.i) == 0:
        return np.zeros(n)
    broken = snap.bonds.state != 0
    return (np.bincount(snap.bonds.i[broken], minlength=n) + np.bincount(snap.bonds.j[broken], minlength=n)).astype(float)


def fraction_index(diameter_mm: np.ndarray, sieves_mm) -> np.ndarray:
    """Index k of the sieve fraction of each diameter: sieves[k-1] < d ≤ sieves[k] (0: passes
    the finest sieve; len(sieves): retained on the coarsest)."""
    return np.searchsorted(np.asarray(sieves_mm, float), np.asarray(diameter_mm, float) * (1 - 1e-9), side="left")


def fraction_label(k: int, sieves_mm) -> str:
    s = list(sieves_mm)
    if k == 0:
        return f"< {s[0]:g} mm"
    if k >= len(s):
        return f"> {s[-1]:g} mm"
    return f"{s[k - 1]:g}–{s[k]:g} mm"


def ball_colors(info: SceneInfo, snap: Snapshot, opt: DisplayOptions) -> tuple[np.ndarray, np.ndarray, colors.Legend]:
    """Colours (N,3) uint8, the values behind them (N,) and the legend for ``opt.color_by``."""
    mode = opt.color_by
    n = snap.n_balls
    if mode == "material":
        idx = info.material
        present = np.unique(idx)
        entries = [(info.material_names[k] if k < len(info.material_names) else str(k),
                    tuple(int(v) for v in colors.categorical([k])[0])) for k in present]
        return colors.categorical(idx), np.full(n, np.nan), colors.Legend("material", kind="categorical",
                                                                          entries=entries)
    if mode == "size fraction":
        k = fraction_index(2000.0 * info.radius, opt.sieves_mm)
        nfr = len(opt.sieves_mm) + 1
        rgb = colors.colormap(k / (nfr - 1))
        entries = [(fraction_label(int(q), opt.sieves_mm), tuple(int(v) for v in colors.colormap([q / (nfr - 1)])[0]))
                   for q in np.unique(k)]
        return rgb, k.astype(float), colors.Legend("size fraction (diameter)", kind="categorical", entries=entries)
    if mode == "speed":
        vals, title, unit, lo0 = np.linalg.norm(snap.velocity, axis=1), "speed", "m/s", 0.0
    elif mode == "displacement":
        vals, title, unit, lo0 = 1000.0 * np.linalg.norm(snap.position - info.position0, axis=1), "displacement", "mm", 0.0
    elif mode == "stress":
        vals, title, unit, lo0 = mean_stress(info, snap) / 1000.0, "mean stress (compression +)", "kPa", None
    else:
        vals, title, unit, lo0 = broken_bond_counts(snap), "broken bonds", "-", 0.0
    lo = opt.color_min if opt.color_min is not None else lo0
    hi = opt.color_max
    if mode == "broken bonds" and hi is None:
        hi = max(1.0, float(vals.max()) if len(vals) else 1.0)
    lo, hi = colors.nice_range(vals, lo, hi)
    rgb = colors.colormap(colors.normalise(vals, lo, hi))
    return rgb, vals, colors.Legend(title, unit, "continuous", lo, hi, "viridis")


# ---- section plane ------------------------------------------------------------------
def visible_balls(info: SceneInfo, snap: Snapshot, opt: DisplayOptions) -> np.ndarray:
    """Balls not hidden by the section plane: centre x with x·n ≤ offset."""
    if not opt.section:
        return np.ones(snap.n_balls, bool)
    n, off = opt.plane(info)
    return snap.position @ n <= off


# ---- force chains -------------------------------------------------------------------
def force_chains(info: SceneInfo, snap: Snapshot, opt: DisplayOptions, visible: np.ndarray):
    """Width bins of the contacts above the threshold; returns (bins, mean, threshold, legend).

    Mean normal force: over all active contacts considered (ball–ball, plus ball–wall when
    ``wall_contacts``) with a positive normal force. Shown: normal force > threshold × mean,
    and the balls involved not hidden by the section plane. Bins split [threshold force,
    largest shown force] into ``width_bins`` equal intervals; wider lines for stronger bins.
    """
    c = snap.contacts
    i = np.asarray(c["i"], int)
    j = np.asarray(c["j"], int)
    fn = normal_forces(c) if len(i) else np.zeros(0)
    use = (j >= 0) | (bool(opt.wall_contacts) & (j < 0))
    active = use & (fn > 0)
    mean = float(fn[active].mean()) if np.any(active) else 0.0
    thr = float(opt.chain_threshold) * mean
    vis_j = np.where(j >= 0, visible[np.maximum(j, 0)], True) if len(j) else np.zeros(0, bool)
    shown = active & (fn > thr) & (visible[i] if len(i) else np.zeros(0, bool)) & vis_j
    idx = np.flatnonzero(shown)
    cap = int(opt.max_chains) if opt.max_chains else 0
    if cap and len(idx) > cap:
        # keep the strongest: the threshold rises to the cap-th largest force
        cut = np.partition(fn[idx], len(idx) - cap)[len(idx) - cap]
        idx = idx[fn[idx] >= cut][-cap:] if np.sum(fn[idx] >= cut) > cap else idx[fn[idx] >= cut]
        thr = max(thr, float(np.nextafter(cut, -np.inf)))
    nb = max(1, int(opt.width_bins))
    fmax = float(fn[idx].max()) if len(idx) else thr
    edges = np.linspace(thr, fmax, nb + 1) if fmax > thr else np.array([thr] * nb + [fmax])
    which = np.clip(np.searchsorted(edges, fn[idx], side="right") - 1, 0, nb - 1) if fmax > thr else np.zeros(len(idx), int)
    rmean = float(np.mean(info.radius)) if info.n_balls else 1.0
    span = fmax - thr if fmax > thr else 1.0
    pos = snap.position
    bins = []
    # all shown segments at once (float32, as drawn), then split by bin
    order = np.argsort(which, kind="stable")
    idx, which = idx[order], which[order]
    seg = np.empty((len(idx), 2, 3), np.float32)
    seg[:, 0] = np.take(pos, i[idx], axis=0)
    jj = j[idx]
    wall = jj < 0
    seg[:, 1] = np.take(pos, np.maximum(jj, 0), axis=0)
    if np.any(wall):
        seg[wall, 1] = np.asarray(c["point"], float)[idx[wall]]
    rgb = np.empty((len(idx), 2, 3), np.uint8)
    rgb[:, 0] = rgb[:, 1] = colors.colormap((fn[idx] - thr) / span, "inferno")
    cuts = np.searchsorted(which, np.arange(nb + 1))
    for k in range(nb):
        a, b = cuts[k], cuts[k + 1]
        bins.append(ChainBin(lo=float(edges[k]), hi=float(edges[k + 1]), width=rmean * (0.12 + 0.5 * (k + 1) / nb),
                             segments=seg[a:b], colors=rgb[a:b], force=fn[idx[a:b]], contact=idx[a:b]))
    legend = colors.Legend("contact normal force", "N", "continuous", thr, max(fmax, thr + 1e-300), "inferno")
    return bins, mean, thr, legend


def bond_layers(snap: Snapshot, visible: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    b = snap.bonds
    if b is None:
        return out
    pos = snap.position
    for code, name in BOND_STATES.items():
        sel = (b.state == code) & visible[b.i] & visible[b.j]
        out[name] = np.stack([pos[b.i[sel]], pos[b.j[sel]]], axis=1) if np.any(sel) else np.zeros((0, 2, 3))
    return out


# ---- clumps ---------------------------------------------------------------------------
def clump_instances(info: SceneInfo, snap: Snapshot, opt: DisplayOptions, ball_rgb: np.ndarray,
                    ball_vals: np.ndarray) -> list[Instances]:
    cs = snap.clumps
    if cs is None or not info.clump_templates:
        return []
    m = len(cs.template)
    rgb = np.tile(colors.NEUTRAL, (m, 1))
    if opt.color_by == "material" and cs.material is not None:
        rgb = colors.categorical(cs.material)
    elif opt.color_by == "speed" and cs.velocity is not None:
        v = np.linalg.norm(cs.velocity, axis=1)
        lo, hi = colors.nice_range(v, 0.0, opt.color_max)
        rgb = colors.colormap(colors.normalise(v, lo, hi))
    elif cs.ball_clump is not None:
        member = cs.ball_clump >= 0
        if np.any(member):
            if opt.color_by in ("material", "size fraction"):
                # the first member ball's colour
                first = np.full(m, -1)
                idx = np.flatnonzero(member)[::-1]
                first[cs.ball_clump[idx]] = idx
                ok = first >= 0
                rgb[ok] = ball_rgb[first[ok]]
            else:
                cnt = np.bincount(cs.ball_clump[member], minlength=m)
                vals = np.bincount(cs.ball_clump[member], weights=np.nan_to_num(ball_vals[member]), minlength=m)
                mean = np.where(cnt > 0, vals / np.maximum(cnt, 1), np.nan)
                lo, hi = colors.nice_range(ball_vals, opt.color_min, opt.color_max)
                rgb = colors.colormap(colors.normalise(mean, lo, hi))
    vis = np.ones(m, bool)
    if opt.section:
        n, off = opt.plane(info)
        vis = cs.position @ n <= off
    out = []
    for t in range(len(info.clump_templates)):
        sel = np.flatnonzero((cs.template == t) & vis)
        scale = np.ones(len(sel), np.float32) if cs.scale is None else cs.scale[sel].astype(np.float32)
        out.append(Instances(cs.position[sel].astype(np.float32), cs.orientation[sel].astype(np.float32),
                             scale, rgb[sel], sel))
    return out


# ---- the frame --------------------------------------------------------------------------
_IDENTITY = np.zeros((0, 4), np.float32)


def _identity(n: int) -> np.ndarray:
    """(n, 4) identity quaternions (shared, read-only)."""
    global _IDENTITY
    if len(_IDENTITY) < n:
        _IDENTITY = np.tile(np.array([1, 0, 0, 0], np.float32), (max(n, 2 * len(_IDENTITY)), 1))
        _IDENTITY.setflags(write=False)
    return _IDENTITY[:n]


def _f32(a: np.ndarray) -> np.ndarray:
    return a if a.dtype == np.float32 else a.astype(np.float32)

def compose(info: SceneInfo, snap: Snapshot, opt: DisplayOptions) -> Frame:
    """Everything the viewer draws for ``snap`` under options ``opt``."""
    opt.validate()
    visible = visible_balls(info, snap, opt)
    rgb, vals, legend = ball_colors(info, snap, opt)
    show = visible.copy()
    if snap.clumps is not None and snap.clumps.ball_clump is not None and info.clump_templates and not opt.clump_spheres:
        show &= snap.clumps.ball_clump < 0
    if not opt.balls:
        show[:] = False
    if show.all():
        sel = np.arange(len(show))
        balls = Instances(snap.position.astype(np.float32), _identity(len(sel)), _f32(info.radius), rgb, sel)
    else:
        sel = np.flatnonzero(show)
        balls = Instances(snap.position[sel].astype(np.float32), _identity(len(sel)),
                          info.radius[sel].astype(np.float32), rgb[sel], sel)
    clumps = clump_instances(info, snap, opt, rgb, vals)
    if opt.chains:
        chains, mean, thr, chain_legend = force_chains(info, snap, opt, visible)
    else:
        _, mean, thr, chain_legend = force_chains(info, snap, replace(opt, width_bins=1), visible)
        chains = []
    bonds = bond_layers(snap, visible) if opt.bonds else {}
    walls = []
    if opt.walls:
        for g, w in enumerate(info.walls):
            off = snap.wall_offset[g] if g < len(snap.wall_offset) else np.zeros(3)
            radii = getattr(snap, "wall_radius", None)
            lengths = getattr(snap, "wall_length", None)
            if radii is not None and g < len(radii):
                # drawn at its radius (a servo-driven cylinder) and length (a ring following
                # the platens) now; kept until they change
                length = float(lengths[g]) if lengths is not None and g < len(lengths) else None
                w = info.walls[g] = w.at_radius(float(radii[g]), length)
            faces = w.faces
            if opt.section:
                n, o = opt.plane(info)
                faces = geometry.visible_faces(w.vertices + off, w.faces, n, o)
            walls.append(Mesh(w.name, w.kind, w.vertices, faces, np.asarray(off, float)))
    regions = []
    if opt.regions:
        for name, reg in info.regions.items():
            v, f = geometry.region_mesh(reg)
            regions.append(Mesh(name, reg.shape, v, f))
    section = None
    if opt.section:
        n, o = opt.plane(info)
        center = 0.5 * (info.lo + info.hi)
        corners = np.array(np.meshgrid(*zip(info.lo, info.hi), indexing="ij")).reshape(3, -1).T
        e1, e2 = geometry._basis(n)
        half = 0.6 * max(float(np.ptp(corners @ e1)), float(np.ptp(corners @ e2)), 1e-9)
        v, f = geometry.plane_patch(n * o, n, center, half)
        section = Mesh("section", "plane", v + n * o, f)
    return Frame(step=snap.step, time=snap.time, balls=balls, values=vals, visible=visible, clumps=clumps,
                 chains=chains, mean_force=mean, threshold_force=thr, bonds=bonds, walls=walls, regions=regions,
                 section=section, legend=legend, chain_legend=chain_legend)
