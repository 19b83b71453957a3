"""Viewer logic without Taichi or a browser: colours, legends, force chains, the section
plane, per-ball stress, size fractions, clumps and bonds on hand-made snapshots."""
import math

import numpy as np
import pytest

from app.viewer import colors
from app.viewer.frame import (DisplayOptions, ball_colors, compose, force_chains, fraction_index, fraction_label,
                              mean_stress, normal_forces, visible_balls)
from app.viewer.snapshot import (BondState, ClumpState, ClumpTemplateInfo, SceneInfo, Snapshot, WallInfo,
                                 default_curves)
from app.viewer import geometry


def lattice(k=4, spacing=1.9e-3, r=1.0e-3, stiffness=1.0e4, seed=0):
    """k³ balls on a cubic lattice overlapping their 6 neighbours; linear springs (random
    stiffness per contact so forces differ); contacts listed once with the force on i."""
    rng = np.random.default_rng(seed)
    idx = np.arange(k)
    pos = np.stack(np.meshgrid(idx, idx, idx, indexing="ij"), -1).reshape(-1, 3) * spacing
    n = len(pos)
    ii, jj = [], []
    for a in range(n):
        for b in range(a + 1, n):
            if abs(np.linalg.norm(pos[a] - pos[b]) - spacing) < 1e-12:
                ii.append(a)
                jj.append(b)
    ii, jj = np.array(ii), np.array(jj)
    d = pos[jj] - pos[ii]
    dist = np.linalg.norm(d, axis=1)
    nrm = d / dist[:, None]
    delta = 2 * r - dist
    kn = stiffness * rng.uniform(0.2, 3.0, len(ii))
    fn = kn * delta
    force = -fn[:, None] * nrm              # on ball i, pushing it away from j
    point = pos[ii] + (r - 0.5 * delta)[:, None] * nrm
    contacts = {"i": ii, "j": jj, "force": force, "point": point, "normal": nrm}
    radius = np.full(n, r)
    info = SceneInfo(n_balls=n, radius=radius, material=np.arange(n) % 2, material_names=["stone", "mastic"],
                     position0=pos.copy(), lo=pos.min(0) - r, hi=pos.max(0) + r,
                     history_columns=["step", "time"])
    vel = rng.normal(size=(n, 3))
    snap = Snapshot(step=10, time=1e-3, dt=1e-4, position=pos.copy(), velocity=vel, contacts=contacts,
                    wall_offset=np.zeros((0, 3)))
    return info, snap, fn


# ---- colour maps --------------------------------------------------------------------
@pytest.mark.parametrize("name", ["viridis", "inferno"])
def test_colour_maps_are_monotonic_in_luminance(name):
    t = np.linspace(0, 1, 257)
    lum = colors.luminance(colors.colormap(t, name))
    assert np.all(np.diff(lum) >= -1e-3)          # rounding to uint8 may tie
    assert lum[-1] - lum[0] > 0.5                 # and spans most of the range


def test_continuous_colours_follow_values_and_clip():
    info, snap, _ = lattice()
    speed = np.linalg.norm(snap.velocity, axis=1)
    rgb, vals, legend = ball_colors(info, snap, DisplayOptions(color_by="speed", color_min=0.0, color_max=2.0))
    assert np.allclose(vals, speed)
    lum = colors.luminance(rgb)
    order = np.argsort(speed)
    assert np.all(np.diff(lum[order]) >= -1e-3)   # faster balls are brighter
    assert legend.vmin == 0.0 and legend.vmax == 2.0 and legend.unit == "m/s"
    fast = speed >= 2.0
    assert np.all(rgb[fast] == colors.colormap([1.0])[0])   # clipped to the top colour
    assert np.all(np.isnan(colors.colormap([np.nan]).astype(float)) == False)  # noqa: E712  (grey, not NaN)
    assert np.all(colors.colormap([np.nan])[0] == colors.NEUTRAL)


def test_material_colours_and_categorical_legend():
    info, snap, _ = lattice()
    rgb, _, legend = ball_colors(info, snap, DisplayOptions(color_by="material"))
    assert legend.kind == "categorical"
    assert [e[0] for e in legend.entries] == ["stone", "mastic"]
    for m in (0, 1):
        assert np.all(rgb[info.material == m] == colors.TABLEAU10[m])
    html = legend.to_html()
    assert "stone" in html and "mastic" in html and "rgb(31,119,180)" in html


def test_size_fractions_follow_the_sieves():
    sieves = (2.36, 4.75, 9.5)
    d = np.array([1.0, 2.36, 2.37, 4.75, 6.0, 9.5, 12.0])
    k = fraction_index(d, sieves)
    assert k.tolist() == [0, 0, 1, 1, 2, 2, 3]
    assert fraction_label(0, sieves) == "< 2.36 mm"
    assert fraction_label(2, sieves) == "4.75–9.5 mm"
    assert fraction_label(3, sieves) == "> 9.5 mm"
    info, snap, _ = lattice(k=2)
    info.radius = np.array([0.5, 1.5, 3.0, 6.0, 0.5, 1.5, 3.0, 6.0]) * 1e-3     # d = 1, 3, 6, 12 mm
    _, vals, legend = ball_colors(info, snap, DisplayOptions(color_by="size fraction", sieves_mm=sieves))
    assert vals.tolist() == [0, 1, 2, 3] * 2
    assert [e[0] for e in legend.entries] == ["< 2.36 mm", "2.36–4.75 mm", "4.75–9.5 mm", "> 9.5 mm"]


def test_displacement_colour_is_distance_from_the_start_in_mm():
    info, snap, _ = lattice(k=2)
    snap.position = info.position0 + np.array([3e-3, 4e-3, 0.0])
    _, vals, legend = ball_colors(info, snap, DisplayOptions(color_by="displacement"))
    assert np.allclose(vals, 5.0) and legend.unit == "mm"


# ---- stress ------------------------------------------------------------------------
def test_mean_stress_of_a_ball_squeezed_by_two_equal_forces():
    # ball 0 pressed by ball 1 (+x) and a wall (−x) with force F: p = 2 F r / (3 V)
    r, F = 1e-3, 5.0
    pos = np.array([[0.0, 0, 0], [2 * r, 0, 0]])
    c = {"i": np.array([0, 0]), "j": np.array([1, -1]),
         "force": np.array([[-F, 0, 0], [F, 0, 0]]), "point": np.array([[r, 0, 0], [-r, 0, 0]]),
         "normal": np.array([[1.0, 0, 0], [-1.0, 0, 0]])}
    info = SceneInfo(2, np.full(2, r), np.zeros(2, int), ["a"], pos, pos.min(0) - r, pos.max(0) + r)
    snap = Snapshot(0, 0.0, 1e-6, pos, np.zeros((2, 3)), c, np.zeros((1, 3)))
    p = mean_stress(info, snap)
    vol = 4 / 3 * math.pi * r ** 3
    assert p[0] == pytest.approx(2 * F * r / (3 * vol), rel=1e-12)
    assert p[1] == pytest.approx(F * r / (3 * vol), rel=1e-12)      # ball 1 feels only ball 0
    assert np.all(normal_forces(c) == pytest.approx([F, F]))


# ---- force chains --------------------------------------------------------------------
@pytest.mark.parametrize("threshold,bins", [(0.0, 4), (0.8, 3), (1.5, 1), (0.0, 7)])
def test_chain_bins_partition_the_forces_above_the_threshold(threshold, bins):
    info, snap, fn = lattice()
    opt = DisplayOptions(chain_threshold=threshold, width_bins=bins)
    out, mean, thr, legend = force_chains(info, snap, opt, np.ones(info.n_balls, bool))
    assert mean == pytest.approx(fn.mean(), rel=1e-12)
    assert thr == pytest.approx(threshold * fn.mean(), rel=1e-12)
    assert len(out) == bins
    got = np.sort(np.concatenate([b.contact for b in out]))
    want = np.flatnonzero(fn > thr)
    assert got.tolist() == want.tolist()                  # each shown contact in exactly one bin
    for b in out:
        assert np.all((b.force >= b.lo - 1e-12) & (b.force <= b.hi + 1e-12))
        assert np.allclose(b.force, fn[b.contact])
        assert b.segments.shape == (len(b.force), 2, 3)
        assert np.allclose(b.segments[:, 0], snap.position[snap.contacts["i"][b.contact]])
        assert np.allclose(b.segments[:, 1], snap.position[snap.contacts["j"][b.contact]])
    widths = [b.width for b in out]
    assert widths == sorted(widths) and len(set(widths)) == bins      # wider for stronger
    his = [b.hi for b in out]
    assert his == sorted(his) and his[-1] == pytest.approx(fn.max())
    if bins > 1:
        # colour brightness rises with force
        f = np.concatenate([b.force for b in out])
        lum = colors.luminance(np.concatenate([b.colors[:, 0] for b in out]))
        assert np.all(np.diff(lum[np.argsort(f)]) >= -1e-3)


def test_wall_contacts_join_the_centre_to_the_contact_point():
    info, snap, fn = lattice(k=2)
    c = snap.contacts
    c["i"] = np.append(c["i"], 0)
    c["j"] = np.append(c["j"], -1)
    c["force"] = np.vstack([c["force"], [[0, 0, 7.0]]])
    c["normal"] = np.vstack([c["normal"], [[0, 0, -1.0]]])
    c["point"] = np.vstack([c["point"], [[0, 0, -1e-3]]])
    out, *_ = force_chains(info, snap, DisplayOptions(width_bins=1), np.ones(info.n_balls, bool))
    k = list(out[0].contact).index(len(c["i"]) - 1)
    assert np.allclose(out[0].segments[k], [[0, 0, 0], [0, 0, -1e-3]])
    assert out[0].force[k] == pytest.approx(7.0)
    out, mean, *_ = force_chains(info, snap, DisplayOptions(width_bins=1, wall_contacts=False),
                                 np.ones(info.n_balls, bool))
    assert len(c["i"]) - 1 not in out[0].contact and mean == pytest.approx(fn.mean())


# ---- section plane ------------------------------------------------------------------
@pytest.mark.parametrize("axis,frac", [("x", 0.5), ("y", 0.3), ("z", 0.81), ("x", 0.0), ("z", 1.0)])
def test_section_plane_hides_exactly_the_balls_beyond_it(axis, frac):
    info, snap, fn = lattice(k=5)
    opt = DisplayOptions(section=True, section_axis=axis, section_position=frac, chain_threshold=0.0)
    a = "xyz".index(axis)
    offset = info.lo[a] + frac * (info.hi[a] - info.lo[a])
    vis = visible_balls(info, snap, opt)
    assert vis.tolist() == (snap.position[:, a] <= offset).tolist()
    frame = compose(info, snap, opt)
    assert sorted(frame.balls.index.tolist()) == np.flatnonzero(snap.position[:, a] <= offset).tolist()
    assert np.allclose(frame.balls.positions, snap.position[frame.balls.index])
    assert np.allclose(frame.balls.scales, info.radius[frame.balls.index])
    shown = np.concatenate([b.contact for b in frame.chains]) if frame.chains else np.zeros(0, int)
    c = snap.contacts
    assert np.all(vis[c["i"][shown]] & vis[c["j"][shown]])          # no chain reaches a hidden ball
    both = np.flatnonzero(vis[c["i"]] & vis[c["j"]] & (fn > 0))
    assert sorted(shown.tolist()) == both.tolist()
    assert frame.section is not None and np.allclose(frame.section.vertices[:, a], offset)


def test_section_plane_clips_wall_faces_beyond_it():
    info, snap, _ = lattice(k=3)
    v, f = geometry.cylinder_tube([0, 0, 1], 5e-3, -1e-3, 6e-3, segments=24, rings=6)
    info.walls = [WallInfo("mould", "cylinder", 0, v, f)]
    snap.wall_offset = np.array([[0.0, 0.0, 1e-3]])
    opt = DisplayOptions(section=True, section_axis="y", section_position=0.5)
    frame = compose(info, snap, opt)
    n, off = opt.plane(info)
    w = frame.walls[0]
    cen = (w.vertices + w.offset)[w.faces].mean(axis=1)
    assert 0 < len(w.faces) < len(f)
    assert np.all(cen[:, 1] <= off)
    allcen = (v + snap.wall_offset[0])[f].mean(axis=1)
    assert len(w.faces) == int(np.sum(allcen[:, 1] <= off))
    assert np.allclose(w.offset, [0, 0, 1e-3])


# ---- clumps and bonds ---------------------------------------------------------------
def test_clumps_are_instances_of_their_template_and_hide_their_spheres():
    info, snap, _ = lattice(k=2)
    tet = ClumpTemplateInfo(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]) * 1e-3,
                            np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.uint32), "tet")
    cube_v, cube_f = geometry.box_mesh([-1e-3] * 3, [1e-3] * 3)
    info.clump_templates = [tet, ClumpTemplateInfo(cube_v, cube_f, "cube")]
    ball_clump = np.array([0, 0, 1, 1, 2, -1, -1, -1])        # balls 0-4 belong to clumps 0-2
    wxyz = np.array([[1, 0, 0, 0], [math.cos(0.3), math.sin(0.3), 0, 0], [0, 0, 0, 1.0]])
    snap.clumps = ClumpState(template=np.array([0, 1, 1]), position=np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]]),
                             orientation=wxyz, velocity=np.array([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]]),
                             material=np.array([1, 0, 1]), ball_clump=ball_clump)
    frame = compose(info, snap, DisplayOptions(color_by="material"))
    assert sorted(frame.balls.index.tolist()) == [5, 6, 7]        # free balls only
    assert [len(c) for c in frame.clumps] == [1, 2]
    assert frame.clumps[1].index.tolist() == [1, 2]
    assert np.allclose(frame.clumps[1].wxyz, wxyz[1:])
    assert np.allclose(frame.clumps[1].positions, [[1, 1, 1], [2, 2, 2]])
    assert np.all(frame.clumps[1].colors == colors.categorical([0, 1]))
    frame = compose(info, snap, DisplayOptions(color_by="speed", color_min=0.0, color_max=3.0))
    lum = colors.luminance(np.concatenate([frame.clumps[0].colors, frame.clumps[1].colors]))
    assert lum[0] < lum[1] < lum[2]
    frame = compose(info, snap, DisplayOptions(clump_spheres=True))
    assert len(frame.balls) == 8


def test_bond_layers_and_broken_bond_counts():
    info, snap, _ = lattice(k=2)
    snap.bonds = BondState(i=np.array([0, 0, 1, 2, 4]), j=np.array([1, 2, 3, 3, 5]),
                           state=np.array([0, 1, 2, 1, 0]))
    frame = compose(info, snap, DisplayOptions(color_by="broken bonds"))
    assert {k: len(v) for k, v in frame.bonds.items()} == {"intact": 2, "broken in tension": 2, "broken in shear": 1}
    assert np.allclose(frame.bonds["broken in shear"][0], snap.position[[1, 3]])
    assert frame.values.tolist() == [1, 1, 2, 2, 0, 0, 0, 0]
    assert frame.legend.vmin == 0 and frame.legend.vmax == 2
    frame = compose(info, snap, DisplayOptions(bonds=False))
    assert frame.bonds == {}
    # the section plane hides bonds to hidden balls
    frame = compose(info, snap, DisplayOptions(section=True, section_axis="x", section_position=0.4))
    vis = frame.visible
    assert sum(len(v) for v in frame.bonds.values()) == int(np.sum(vis[snap.bonds.i] & vis[snap.bonds.j]))


def test_compose_without_chains_or_balls_and_default_curves():
    info, snap, _ = lattice(k=2)
    frame = compose(info, snap, DisplayOptions(chains=False, balls=False))
    assert frame.chains == [] and len(frame.balls) == 0 and frame.mean_force > 0
    cols = ["step", "time", "energy:kinetic", "energy:strain", "wall:floor:force:x", "wall:floor:force:z",
            "contacts:count", "contacts:max_overlap", "ball:0:velocity:x", "ball:0:velocity:z"]
    g = default_curves(cols)
    assert g["energies (J)"] == ["energy:kinetic", "energy:strain"]
    assert g["wall floor force"] == ["wall:floor:force:x", "wall:floor:force:z"]
    assert g["contact counts"] == ["contacts:count"]
    assert g["ball:0:velocity"] == ["ball:0:velocity:x", "ball:0:velocity:z"]
    with pytest.raises(ValueError, match="color_by"):
        DisplayOptions(color_by="colour of money").validate()


def test_chain_cap_keeps_the_strongest_contacts():
    info, snap, fn = lattice(k=5)
    opt = DisplayOptions(chain_threshold=0.0, width_bins=3, max_chains=50)
    out, mean, thr, _ = force_chains(info, snap, opt, np.ones(info.n_balls, bool))
    got = np.sort(np.concatenate([b.contact for b in out]))
    assert len(got) == 50
    assert got.tolist() == np.sort(np.argsort(fn)[-50:]).tolist()
    assert mean == pytest.approx(fn.mean()) and np.all(fn[got] > thr)


def test_regions_are_drawn_when_asked():
    from dem.measure import Region
    info, snap, _ = lattice(k=2)
    info.regions = {"core": Region.sphere([0, 0, 0], 1e-3), "box": Region.box([0, 0, 0], [1e-3, 2e-3, 3e-3]),
                    "tube": Region.cylinder([0, 0, 0], [0, 0, 1], 1e-3, 2e-3)}
    assert compose(info, snap, DisplayOptions()).regions == []
    regions = {m.name: m for m in compose(info, snap, DisplayOptions(regions=True)).regions}
    assert set(regions) == {"core", "box", "tube"}
    assert np.allclose(np.linalg.norm(regions["core"].vertices, axis=1), 1e-3)
    assert np.allclose(regions["box"].vertices.max(axis=0), [1e-3, 2e-3, 3e-3])
    t = regions["tube"].vertices
    assert np.allclose(np.hypot(t[:, 0], t[:, 1]), 1e-3) and t[:, 2].min() == 0 and t[:, 2].max() == pytest.approx(2e-3)


def test_wall_meshes_of_planes_cylinders_and_stl_files():
    import os
    from dem import Material, SceneBuilder
    from app.viewer.snapshot import wall_meshes
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    stl = os.path.join(root, "assets", "meshes", "polyhedron_20v_d10mm.stl")
    b = SceneBuilder()
    b.add_material(Material("m", model="hertz", youngs_modulus=1e8, poisson_ratio=0.25, density=2600.0))
    b.add_ball(1e-3, [0, 0, 5e-3], material="m")
    b.add_ball(1e-3, [0, 0, 9e-3], material="m")
    b.add_plane([0, 0, 0], [0, 0, 1], "m", name="floor")
    b.add_cylinder([0, 0, 0], [0, 0, 1], 4e-3, "m", inside=True, name="mould")
    b.add_mesh(stl, "m", name="grain")
    m = b.finalize()
    walls = {w.name: w for w in wall_meshes(m)}
    assert [w.kind for w in walls.values()] == ["plane", "cylinder", "mesh"]
    assert np.allclose(walls["floor"].vertices[:, 2], 0.0) and len(walls["floor"].faces) == 2
    v = walls["mould"].vertices
    assert np.allclose(np.hypot(v[:, 0], v[:, 1]), 4e-3)
    lo, hi = m.domain(pad=0.0)
    assert v[:, 2].min() <= lo[2] + 1e-12 and v[:, 2].max() >= hi[2] - 1e-12     # spans the scene
    g = m.walls.find("grain")
    tris = m.walls.mesh_triangles[m.walls.mesh_of_triangle == m.walls.local_index[g]]
    w = walls["grain"]
    assert np.allclose(w.vertices[w.faces], tris)


def test_a_cylinder_is_drawn_at_its_radius_now():
    """A cylinder whose radius moves (radial velocity, servo) is drawn at the radius of
    the snapshot, not at its starting one; its axis point and length stay."""
    from dem import Material, SceneBuilder, Settings, Simulation
    from app.viewer.snapshot import Capturer, scene_info
    b = SceneBuilder()
    b.add_material(Material("m", model="hertz", youngs_modulus=1e8, poisson_ratio=0.25, density=2600.0))
    b.add_ball(1e-3, [0, 0, 2e-3], material="m")
    b.add_cylinder([0, 0, 0], [0, 0, 1], 4e-3, "m", inside=True, length=6e-3, name="mould")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, 0)))
    info = scene_info(sim)
    sim.walls["mould"].radial_velocity = 0.5
    sim.run(steps=200)
    radius = sim.walls["mould"].radius
    assert radius > 4e-3 + 1e-5
    frame = compose(info, Capturer(sim, raw=False)(), DisplayOptions())
    (w,) = frame.walls
    assert np.allclose(np.hypot(w.vertices[:, 0], w.vertices[:, 1]), radius, rtol=1e-12)
    assert np.isclose(w.vertices[:, 2].min(), 0.0) and np.isclose(w.vertices[:, 2].max(), 6e-3)
