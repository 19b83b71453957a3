"""The example notebooks run headless (nbclient, small sizes) and show what they promise."""
import os

import base64
import html as _html
import re

import nbformat
import pytest

from app.viewer import recording

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = os.path.join(ROOT, "assets", "notebooks")


def run_notebook(name, monkeypatch):
    from nbclient import NotebookClient
    monkeypatch.setenv("MASTIC_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("PYTHONPATH", ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    nb = nbformat.read(os.path.join(NOTEBOOKS, name), as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": ROOT}}).execute()
    return nb


def code_cells(nb):
    """The code cells of an executed notebook, none of which raised."""
    code = [c for c in nb.cells if c.cell_type == "code"]
    for c in code:
        assert not any(o.get("output_type") == "error" for o in c.get("outputs", []))
    return code


def embedded_nodes(html_text, tmp_path):
    """Scene nodes of every viser recording embedded in an output's HTML."""
    found = []
    for k, b64 in enumerate(re.findall(r'__VISER_EMBED_DATA__="([^"]+)"', _html.unescape(html_text))):
        path = tmp_path / f"embedded{k}.viser"
        path.write_bytes(base64.b64decode(b64))
        found.append(recording.load(str(path)).node_names)
    return found


def outputs(cell):
    text, html = [], []
    for o in cell.get("outputs", []):
        if o.get("output_type") == "stream":
            text.append(o.get("text", ""))
        data = o.get("data", {})
        text.append(data.get("text/plain", ""))
        html.append(data.get("text/html", "") + data.get("image/svg+xml", ""))
    return "".join(text), "".join(html)


@pytest.mark.slow   # 34 s; default run: the shapes notebook and the stored notebooks' check
def test_quickstart_notebook_runs_and_shows_views_and_plots(monkeypatch, tmp_path):
    code = code_cells(run_notebook("quickstart.ipynb", monkeypatch))
    allhtml = "".join(outputs(c)[1] for c in code)
    alltext = "".join(outputs(c)[0] for c in code)
    assert 'iframe src="http://127.0.0.1:' in allhtml                 # the live view
    assert allhtml.count("__VISER_EMBED_DATA__") >= 2                 # snapshot and recording
    assert allhtml.count("<polyline") >= 2                            # the plots
    assert "80 balls" in alltext and "contacts" in alltext
    # the settled bed is in balance: floor reaction + mould friction = weight (averaged over
    # 50 ms of a rattling bed: within 5 %), and the floor takes most of it
    weight, floor, mould, share = (float(v) for v in re.search(
        r"weight ([\d.e+-]+) N: floor carries ([\d.e+-]+) N, mould friction ([\d.e+-]+) N, together ([\d.]+) %",
        alltext).groups())
    assert floor + mould == pytest.approx(weight, rel=0.05) and share == pytest.approx(100, abs=5)
    assert floor > 0.5 * weight
    snap, anim = embedded_nodes(allhtml, tmp_path)
    assert {"/mastic/balls", "/mastic/section", "/mastic/walls/mould"} <= snap    # cut open
    assert any(n.startswith("/mastic/chains/bin") for n in snap)
    assert "/mastic/balls" in anim


def test_shapes_notebook_runs_and_shows_the_templates(monkeypatch, tmp_path):
    code = code_cells(run_notebook("shapes.ipynb", monkeypatch))
    text = "".join(outputs(c)[0] for c in code)
    assert "sphericity" in text and "volume error" in text
    (nodes,) = embedded_nodes(outputs(code[-1])[1], tmp_path)
    assert {"/mastic/clumps/t0", "/mastic/clumps/t1", "/mastic/clumps/t2", "/mastic/balls"} <= nodes


@pytest.mark.slow   # the default-run budget; default run: the quickstart notebook and the stored notebooks' check
def test_pavement_notebook_loads_a_bonded_slab_and_cracks_it(monkeypatch, tmp_path):
    """The bonded two-layer slab: the floor carries the wheel load (within 1 %), the
    surface deflects most under the plate, the overload breaks bonds in tension, and the
    snapshots show force chains and the intact and broken bond layers."""
    code = code_cells(run_notebook("pavement.ipynb", monkeypatch))
    text = "".join(outputs(c)[0] for c in code)
    allhtml = "".join(outputs(c)[1] for c in code)
    wheel, floor = (float(v) for v in re.search(r"wheel load ([\d.e+-]+) N, floor reaction ([\d.e+-]+) N", text).groups())
    assert floor == pytest.approx(wheel, rel=0.01)
    centre, edge = (float(v) for v in re.search(r"plate centre ([\d.e+-]+) mm, at the slab edge ([\d.e+-]+) mm", text).groups())
    assert centre > 10 * abs(edge) > 0 or centre > 0 and edge == 0
    broken, total, tension = (int(v) for v in re.search(r"(\d+) of (\d+) bonds broken \((\d+) in tension", text).groups())
    assert total > 0 and 0 < broken < total and tension > 0
    snaps = embedded_nodes(allhtml, tmp_path)
    assert len(snaps) == 2
    assert any(n.startswith("/mastic/chains/bin") for n in snaps[0])
    assert "/mastic/bonds/intact" in snaps[0]
    assert "/mastic/bonds/broken_in_tension" in snaps[1]


@pytest.mark.parametrize("name,pictures", [("quickstart.ipynb", 2), ("shapes.ipynb", 1), ("pavement.ipynb", 2)])
def test_the_shipped_notebooks_carry_small_outputs(name, pictures):
    """The notebooks in the repository read on a code host without running: every code cell
    ran (in order, none failed), the 3D views are stored as pictures (``python -m app.docs
    notebooks``), and no cell holds the viser client, viser's server box or a dead IFrame."""
    path = os.path.join(NOTEBOOKS, name)
    assert os.path.getsize(path) < 300_000
    nb = nbformat.read(path, as_version=4)
    code = code_cells(nb)
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    pngs = sum("image/png" in o.get("data", {}) for c in code for o in c.get("outputs", []))
    assert pngs >= pictures
    text = nbformat.writes(nb)
    assert "__VISER_EMBED_DATA__" not in text and "Server stopped" not in text and "<iframe" not in text
