"""The real page: headless Chromium (Debian's ``chromium``) driven by Playwright opens
``mastic view`` on a small demo and checks the scene tree (particles, force-chain layer),
pause/resume of the step counter and a non-blank screenshot.

Needs ``.ci/browser-setup.sh`` (apt chromium + pip playwright, no browser download).
"""
import base64
import os
import queue
import re
import shutil
import socket
import subprocess
import sys
import threading
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BALLS = 200
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium_path() -> str:
    path = os.environ.get("MASTIC_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    assert path, "Debian's chromium is not installed: run .ci/browser-setup.sh"
    return path


def view_command() -> list[str]:
    """``mastic view`` through the main CLI, as a user types it."""
    return [sys.executable, "-m", "app.cli", "view"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


COUNT_JS = """async ([b64, box]) => {
    // decode the screenshot with the browser's own PNG decoder and count the pixels of the
    // box (fractions of the width/height) that differ from the background colour
    const img = new Image();
    img.src = 'data:image/png;base64,' + b64;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width; c.height = img.height;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const all = g.getImageData(0, 0, img.width, img.height).data;
    const at = (x, y) => 4 * (y * img.width + x);
    const bg = at(Math.floor(0.6 * img.width), img.height - 5);   // empty floor of the view
    const x0 = Math.floor(box[0] * img.width), x1 = Math.floor(box[1] * img.width);
    const y0 = Math.floor(box[2] * img.height), y1 = Math.floor(box[3] * img.height);
    let differ = 0, total = 0;
    for (let y = y0; y < y1; y++) for (let x = x0; x < x1; x++) {
        const k = at(x, y);
        const d = Math.abs(all[k] - all[bg]) + Math.abs(all[k + 1] - all[bg + 1]) + Math.abs(all[k + 2] - all[bg + 2]);
        total++; if (d > 30) differ++;
    }
    return [differ, total, img.width, img.height];
}"""


@pytest.fixture
def viewer_process():
    port = free_port()
    # normal priority for the drawing threads: every core runs a test worker
    cmd = view_command() + ["--balls", str(BALLS), "--duration", "60", "--port", str(port), "--rate", "4",
                            "--viewer-priority", "normal"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue = queue.Queue()
    log: list[str] = []

    def pump():
        for line in proc.stdout:
            log.append(line)
            lines.put(line)
    threading.Thread(target=pump, daemon=True).start()
    url = None
    end = time.monotonic() + 120
    while url is None and time.monotonic() < end:
        try:
            line = lines.get(timeout=1)
        except queue.Empty:
            assert proc.poll() is None, "mastic view exited:\n" + "".join(log)
            continue
        m = re.search(r"Mastic viewer: (http://127\.0\.0\.1:(\d+))", line)
        if m:
            url = m.group(1)
            assert int(m.group(2)) == port           # the port it reports is the one it got
    assert url, "mastic view printed no address:\n" + "".join(log)
    yield url, log
    proc.terminate()                        # SIGTERM: the viewer closes like on Ctrl-C
    try:
        assert proc.wait(30) == 0
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)
    proc.stdout.close()


@pytest.mark.slow     # Chromium page load: the viser scene tree is checked in the default run
def test_the_page_shows_particles_force_chains_and_obeys_pause(viewer_process, tmp_path):
    from playwright.sync_api import sync_playwright
    url, log = viewer_process
    with sync_playwright() as p:
        # launch() starts Chromium with a fresh temporary --user-data-dir of its own (a
        # persistent context's extra blank tab stalls viser's frame-synchronised client)
        browser = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS, headless=True)
        ctx = browser.new_context(viewport={"width": 1200, "height": 800})
        try:
            page = ctx.new_page()
            page.goto(url)
            # the scene tree holds the particles and, once they land, the force-chain layer
            page.wait_for_function(
                "() => window.__viserSceneTree && Object.keys(window.__viserSceneTree.getState())"
                ".some(k => k.startsWith('/mastic/chains/bin'))", timeout=120_000)
            tree = page.evaluate("""() => {
                const s = window.__viserSceneTree.getState();
                const balls = s['/mastic/balls'].message;
                const bins = Object.keys(s).filter(k => k.startsWith('/mastic/chains/bin'));
                return {names: Object.keys(s), type: balls.type,
                        balls: balls.props.batched_positions.length / 3,
                        scales: balls.props.batched_scales.length,
                        segments: bins.map(k => s[k].message.props.points.length / 6),
                        chainType: s[bins[0]].message.type};
            }""")
            assert tree["type"] == "BatchedMeshesMessage" and tree["balls"] == BALLS and tree["scales"] == BALLS
            assert "/mastic/chains" in tree["names"] and "/mastic/walls/floor" in tree["names"]
            assert tree["chainType"] == "LineSegmentsMessage" and sum(tree["segments"]) > 0

            def step_counter():
                m = re.search(r"(\w+) · step (\d+)", page.inner_text("body"))
                assert m, page.inner_text("body")[:500]
                return m.group(1), int(m.group(2))

            def advances_beyond(step, timeout=60.0):
                end = time.monotonic() + timeout
                while time.monotonic() < end:
                    state, now = step_counter()
                    if now > step:
                        return state, now
                    time.sleep(0.25)
                raise AssertionError(f"the step counter stayed at {step}")

            state, s0 = step_counter()
            assert state == "running"
            assert advances_beyond(s0)[0] == "running"     # it counts while running
            page.get_by_role("button", name="Pause", exact=True).click()
            page.wait_for_function("() => document.body.innerText.includes('paused · step')", timeout=20_000)
            _, p1 = step_counter()
            time.sleep(2.0)
            state, p2 = step_counter()
            assert state == "paused" and p2 == p1          # pause stops the step counter
            page.get_by_role("button", name="Resume", exact=True).click()
            page.wait_for_function("() => document.body.innerText.includes('running · step')", timeout=20_000)
            state, r1 = advances_beyond(p2)                # resume restarts it
            assert state == "running"

            # a screenshot that is not blank: the specimen in the middle of the view
            png = page.screenshot()
            (tmp_path / "view.png").write_bytes(png)
            differ, total, w, h = page.evaluate(COUNT_JS, [base64.b64encode(png).decode(), [0.2, 0.68, 0.2, 0.95]])
            assert (w, h) == (1200, 800)
            assert differ / total > 0.01, f"only {differ} of {total} pixels of the view are not background"
        finally:
            ctx.close()
            browser.close()


@pytest.mark.slow     # Chromium page load: the viser scene tree is checked in the default run
def test_a_recording_plays_back_in_the_browser_without_python(tmp_path):
    """``mastic view --headless-steps N --record`` then ``--play --export-html``: the HTML file
    opens from disk (no server) and its scene tree holds the recorded particles."""
    from playwright.sync_api import sync_playwright
    from app.viewer.cli import main
    rec, page_file = tmp_path / "run.viser", tmp_path / "run.html"
    assert main(["--balls", "120", "--duration", "1", "--headless-steps", "800", "--rate", "50",
                 "--record", str(rec), "--port", str(free_port())]) == 0
    assert main(["--play", str(rec), "--export-html", str(page_file)]) == 0
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.goto(page_file.as_uri())
            page.wait_for_function("() => window.__viserSceneTree && "
                                   "'/mastic/balls' in window.__viserSceneTree.getState()", timeout=60_000)
            n = page.evaluate("() => window.__viserSceneTree.getState()['/mastic/balls']"
                              ".message.props.batched_positions.length / 3")
            assert n == 120
        finally:
            browser.close()
