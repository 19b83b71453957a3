"""Remake the README's pictures and the stored example notebooks (a maintainer's tool).

    python -m app.docs notebooks [NAME.ipynb ...]   run assets/notebooks/* and store their outputs
    python -m app.docs viewer [--out docs/images/viewer.png]       the live viewer page
    python -m app.docs demo-plot RUN_DIR [--out docs/images/demo_bed.png]   from ``mastic demo --pour``
    python -m app.docs paraview RUN_DIR [--out docs/images/paraview.png]   a run's --vtk frames, drawn by VTK

Needs the test extra (nbclient, Playwright) and Debian's chromium (``.ci/browser-setup.sh``).

A stored notebook keeps every output of its run except the 3D views: the embedded viser
client is 0.8 MB of JavaScript per view and a code host shows no scripts anyway, so each
embedded view becomes a PNG of that view as headless Chromium draws it, and the live view's
IFrame (a server gone with the kernel) becomes its text. Run the notebook for interactive views.
"""
from __future__ import annotations

import argparse
import base64
import html as _html
import io
import os
import re
import shutil
import socket
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = os.path.join(ROOT, "assets", "notebooks")
IMAGES = os.path.join(ROOT, "docs", "images")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
EMBED = "__VISER_EMBED_DATA__"


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def chromium_path() -> str:
    """Debian's chromium (``MASTIC_CHROMIUM`` overrides)."""
    path = os.environ.get("MASTIC_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not path:
        raise SystemExit("no chromium: run .ci/browser-setup.sh")
    return path


def small_png(png: bytes, colors: int = 128) -> bytes:
    """``png`` reduced to a palette of ``colors`` (a screenshot shrinks 3-5x, looks the same)."""
    from PIL import Image
    img = Image.open(io.BytesIO(png)).convert("RGB")
    out = io.BytesIO()
    img.quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        out, "PNG", optimize=True)
    return out.getvalue()


def _wait_scene(frame, timeout_ms: int = 120_000) -> None:
    frame.wait_for_function("() => window.__viserSceneTree && Object.keys(window.__viserSceneTree.getState())"
                            ".some(k => k.startsWith('/mastic/'))", timeout=timeout_ms)


_NO_TOAST = """() => document.querySelectorAll('.mantine-Notification-root, [class*=Notification]')
                      .forEach(e => e.remove())"""


def settled_screenshot(page, timeout: float = 30.0, interval: float = 1.0) -> bytes:
    """A screenshot once two in a row are the same: viser fades the scene in and software
    WebGL draws slowly on a busy machine. Without the toast about software WebGL (a headless
    browser always shows it). A recording that keeps playing never settles: the last one
    after ``timeout`` seconds."""
    def shot():
        for frame in page.frames:
            frame.evaluate(_NO_TOAST)
        return page.screenshot(timeout=300_000)     # software WebGL on a busy machine
    end = time.monotonic() + timeout
    last = shot()
    while time.monotonic() < end:
        time.sleep(interval)
        now = shot()
        if now == last:
            break
        last = now
    return last


def picture_of_view(browser, html_text: str, width: int = 900) -> bytes:
    """A PNG of one embedded view (the HTML of ``notebook.Embedded``) as Chromium draws it."""
    m = re.search(r'height="(\d+)"', html_text)
    height = int(m.group(1)) if m else 450
    page = browser.new_page(viewport={"width": width, "height": height + 2})
    try:
        page.set_content(html_text)
        _wait_scene(page.frames[-1])
        return small_png(settled_screenshot(page))
    finally:
        page.close()


def execute_notebook(path: str, timeout: int = 3600):
    """Run ``path`` with nbclient from the repository root; returns the executed notebook."""
    import nbformat
    from nbclient import NotebookClient
    nb = nbformat.read(path, as_version=4)
    env_path = os.environ.get("PYTHONPATH", "")
    os.environ["PYTHONPATH"] = ROOT + (os.pathsep + env_path if env_path else "")
    NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": ROOT}}).execute()
    return nb


def store_outputs(nb, browser) -> int:
    """Replace each embedded view of an executed notebook by its picture and drop the live
    view's IFrame (and the cache-lock warnings of a busy machine); returns the number of
    pictures made."""
    made = 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        cell.metadata.pop("execution", None)
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                # Taichi's warning that another process held the shared kernel cache says
                # something about the machine that stored the notebook, not about the notebook
                out["text"] = "".join(line for line in out["text"].splitlines(True) if "ticache.lock failed" not in line)
            data = out.get("data", {})
            text = data.get("text/html", "")
            if EMBED in _html.unescape(text):
                png = picture_of_view(browser, text)
                data.pop("text/html")
                data["image/png"] = base64.b64encode(png).decode("ascii")
                made += 1
            elif text.startswith("<iframe src=\"http://127.0.0.1:"):
                data.pop("text/html")
        cell.outputs = [o for o in cell.get("outputs", []) if o.get("output_type") != "stream" or o["text"]]
    return made


def store_notebooks(names=None) -> list[str]:
    """Execute the example notebooks (full size) and write them back with small outputs."""
    import nbformat
    from playwright.sync_api import sync_playwright
    names = names or sorted(f for f in os.listdir(NOTEBOOKS) if f.endswith(".ipynb"))
    os.environ.pop("MASTIC_NOTEBOOK_SMALL", None)
    written = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS, headless=True)
        try:
            for name in names:
                path = os.path.join(NOTEBOOKS, name)
                t0 = time.perf_counter()
                nb = execute_notebook(path)
                made = store_outputs(nb, browser)
                nbformat.write(nb, path)
                _say(f"{name}: ran in {time.perf_counter() - t0:.0f} s, {made} pictures, "
                     f"{os.path.getsize(path) / 1e3:.0f} kB")
                written.append(path)
        finally:
            browser.close()
    return written


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def viewer_screenshot(out: str, balls: int = 2000, duration: float = 0.5, color_by: str = "stress",
                      size=(1280, 800)) -> str:
    """Run ``mastic view`` on the demo, open it in headless Chromium, wait for the pour to
    finish and write a screenshot of the page (PNG) to ``out``."""
    from playwright.sync_api import sync_playwright
    port = _free_port()
    cmd = [sys.executable, "-m", "app.cli", "view", "--balls", str(balls), "--duration", str(duration),
           "--port", str(port), "--color-by", color_by, "--viewer-priority", "normal"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        m = None
        for line in proc.stdout:              # Taichi's banner comes first
            m = re.search(r"(http://127\.0\.0\.1:\d+)", line)
            if m:
                break
        if not m:
            raise SystemExit("mastic view printed no address")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS, headless=True)
            try:
                page = browser.new_page(viewport={"width": size[0], "height": size[1]})
                page.goto(m.group(1))
                _wait_scene(page)
                page.wait_for_function("() => document.body.innerText.includes('finished · step')",
                                       timeout=1800_000)
                png = small_png(settled_screenshot(page), colors=192)
            finally:
                browser.close()
    finally:
        proc.terminate()
        proc.wait(60)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "wb") as fh:
        fh.write(png)
    return out


def demo_plot(run_dir: str, out: str) -> str:
    """Two panels from a ``mastic demo --pour`` run directory: the kinetic energy of the pour on a
    log scale, and the floor's reaction against the bed's weight, as the bed settles."""
    import json
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    path = os.path.join(run_dir, "history.csv")
    with open(path) as fh:
        names = fh.readline().strip().split(",")
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    col = {n: rows[:, k] for k, n in enumerate(names)}
    with open(os.path.join(run_dir, "result.json")) as fh:
        res = json.load(fh)
    t = col["time"] * 1e3
    ke = col["energy:kinetic"]
    floor = -col["wall:floor:force:z"]      # the balls push the floor down: its reaction is up
    weight = None
    ck = os.path.join(run_dir, "checkpoint.npz")
    if os.path.isfile(ck):
        weight = float(np.load(ck)["mass"].sum()) * 9.81
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.0, 3.4))
    ok = ke > 0
    a1.semilogy(t[ok], ke[ok], color="#1f77b4")
    a1.set_xlabel("time (ms)")
    a1.set_ylabel("kinetic energy (J)")
    a1.set_title("the pour comes to rest")
    a2.plot(t, floor, color="#d62728", lw=0.8, label="floor reaction")
    if weight is not None:
        a2.axhline(weight, color="k", ls="--", lw=1.0, label=f"weight of the balls {weight:.3g} N")
        a2.set_ylim(0, max(2.5 * weight, 1.05 * float(np.nanmax(floor))))
    a2.set_xlabel("time (ms)")
    a2.set_ylabel("force (N)")
    a2.set_title("the floor takes the weight")
    a2.legend(loc="upper right", fontsize=8)
    bed = res["bed"]
    fig.suptitle(f"mastic demo: {res['balls']} spheres in a Ø{bed['mould_diameter'] * 1e3:.0f} mm mould — "
                 f"bed porosity {bed['porosity']:.3f}, coordination number {bed['coordination_number']:.2f}",
                 fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "wb") as fh:
        fh.write(small_png(buf.getvalue(), colors=64))
    return out


def main(argv=None) -> int:
    import warnings
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    p = argparse.ArgumentParser(prog="python -m app.docs", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    n = sub.add_parser("notebooks", help="run the example notebooks and store their outputs")
    n.add_argument("names", nargs="*", help="notebook file names (default: all in assets/notebooks)")
    v = sub.add_parser("viewer", help="screenshot of the live viewer on the demo")
    v.add_argument("--out", default=os.path.join(IMAGES, "viewer.png"))
    v.add_argument("--balls", type=int, default=2000)
    v.add_argument("--duration", type=float, default=0.5)
    d = sub.add_parser("demo-plot", help="plot of a mastic demo --pour run directory")
    d.add_argument("run_dir")
    d.add_argument("--out", default=os.path.join(IMAGES, "demo_bed.png"))
    w = sub.add_parser("paraview", help="the last --vtk frame of a run directory drawn offscreen by VTK")
    w.add_argument("run_dir")
    w.add_argument("--out", default=os.path.join(IMAGES, "paraview.png"))
    a = p.parse_args(argv)
    if a.what == "notebooks":
        for path in store_notebooks(a.names):
            print(path)
    elif a.what == "viewer":
        print(viewer_screenshot(a.out, a.balls, a.duration))
    elif a.what == "paraview":
        from app.export.render import render_frames
        print(render_frames(a.run_dir, a.out))
    else:
        print(demo_plot(a.run_dir, a.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
