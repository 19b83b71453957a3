"""The triaxial series in the viewer (null backend): the session builds the first test,
runs it to its end, goes on to the next in its own simulation, and the plot panel's
history holds the rows of the current test's own table; the rings are drawn at their live
radius and length."""
import numpy as np
import pytest

from app.viewer.frame import DisplayOptions, compose
from app.viewer.triaxial import PLOT, TriaxialProtocol
from dem.materials import Material
from protocols.triaxial import DEFAULT_CONFIG, Packing
from helpers import serve_to_end

STONE = Material(name="stone", model="linear", density=2700.0, normal_stiffness=1e6, shear_stiffness=1e6,
                 friction=0.5, restitution=0.5)


def lattice(r=0.0025, layers=4, mould=0.0125):
    """Equal spheres on a simple cubic lattice touching each other, inside a mould: dense at
    once, so the test consolidates in a few hundred steps."""
    g = np.arange(-4, 5) * 2 * r
    x, y = np.meshgrid(g, g)
    keep = np.hypot(x, y) + r <= mould
    pts = [np.column_stack([x[keep], y[keep], np.full(keep.sum(), r * (2 * k + 1))]) for k in range(layers)]
    pos = np.concatenate(pts)
    return Packing(pos, np.full(len(pos), r), mould, 2 * r * layers, STONE)


def _check_plot_and_rings(test, v, s, strain):
    # the plot: σ1 − σ3 and σ3 against εa, the values of the test's table row by row
    assert v.info.curves[PLOT] == ["triaxial:deviator", "triaxial:sigma3"]
    assert v.info.curve_x[PLOT] == "triaxial:axial_strain"
    t = test.table()
    assert len(t.rows) >= 3 and test.stage == "done"
    for col, name in (("triaxial:axial_strain", "axial_strain"), ("triaxial:deviator", "deviator"),
                      ("triaxial:sigma3", "sigma3")):
        np.testing.assert_array_equal(v.history.column(col), t.column(name))
    assert t.column("axial_strain")[-1] >= strain - 1e-12
    # the two rings drawn where they are now: the cylinder's vertices at the live radius,
    # over the live length from the live axis point
    frame = compose(v.info, s._capture(), DisplayOptions())
    for ring in test.rings:
        mesh = next(m for m in frame.walls if m.name == ring.name)
        pts = mesh.vertices + mesh.offset
        assert np.hypot(pts[:, 0], pts[:, 1]).max() == pytest.approx(ring.radius, rel=1e-6)
        assert pts[:, 2].min() == pytest.approx(ring.position[2], abs=1e-9)
        assert pts[:, 2].max() == pytest.approx(ring.position[2] + ring.length, abs=1e-9)


def test_one_triaxial_test_runs_live_and_plots_its_table():
    """The default config's second confining pressure (0.1 MPa), two rings."""
    proto = TriaxialProtocol(packing=lattice(), test=2, rings=2, max_axial_strain=0.003)
    test, sim, v, s = serve_to_end(proto)
    assert test.config["confining_pressure"] == 1e5 and sim is test.sim
    _check_plot_and_rings(test, v, s, 0.003)


@pytest.mark.slow   # two tests, 3 min on the loaded 2-core machine; one test is covered by default
def test_triaxial_series_runs_live_test_after_test(tmp_path):
    cfg = tmp_path / "triaxial.toml"
    # the config's specimen is only validated: the test passes its own packing
    spec = DEFAULT_CONFIG.split("[triaxial]")[0]
    cfg.write_text(spec + "[triaxial]\nconfining_pressures = [1.0e5, 2.0e5]\n")
    proto = TriaxialProtocol(str(cfg), packing=lattice(), test=0, rings=2, max_axial_strain=0.002)
    test, sim, v, s = serve_to_end(proto)
    # both tests ran, each in its own simulation; the session shows the last one
    assert [t.config["confining_pressure"] for t in proto.done] == [1e5, 2e5]
    assert proto.done[-1] is test and sim is test.sim and proto.done[0].sim is not sim
    assert proto.remaining_steps(sim) == 0 and proto.progress(sim) == 1.0
    _check_plot_and_rings(test, v, s, 0.002)
