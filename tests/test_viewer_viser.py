"""The viser backend without a browser: address and port, the scene tree it builds,
recordings (save, load back, self-contained HTML, static playback) and ``mastic view``'s
headless mode."""
import gc
import socket
import time
import urllib.request

import numpy as np
import pytest

from app.viewer import DemoProtocol, RunSession, recording
from app.viewer.cli import main
from app.viewer.viser_backend import ViserViewer


def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.read()


def test_binds_to_loopback_and_reports_the_port_it_got():
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    port = busy.getsockname()[1]
    try:
        v = ViserViewer(port=port, gui=False, nice=0)
        try:
            assert v.server.get_host() == "127.0.0.1"
            assert v.port != port and v.port == v.server.get_port()
            assert v.url == f"http://127.0.0.1:{v.port}"
            assert b"<html" in _get(v.url)[:200].lower()
        finally:
            v.close()
    finally:
        busy.close()
    with pytest.warns(RuntimeWarning, match="anyone who can reach"):
        v = ViserViewer(host="127.0.0.2", port=port, gui=False, nice=0)
    v.close()
    gc.collect()


def test_scene_tree_and_recording_of_a_live_run(tmp_path):
    v = ViserViewer(port=8200, gui=True, nice=0)   # normal priority: every core runs a test worker
    s = RunSession(DemoProtocol(balls=200, duration=5.0), v, rate=20.0, autostart=True)
    out = tmp_path / "run.viser"

    def script(s):
        assert s.wait_state("running", 120)
        v.start_recording()
        t0 = time.perf_counter()
        drawn0 = v.frames_drawn
        # wait for a forming bed (100 chain segments), not the first bounce, so the paused
        # frame has contacts however slowly a loaded machine runs the pour, and for a dozen
        # frames drawn into the recording (about 0.6 s at 20 Hz; longer on a loaded machine)
        while not (v.frame is not None and sum(len(b.force) for b in v.frame.chains) >= 100
                   and v.frames_drawn - drawn0 >= 12):
            assert time.perf_counter() - t0 < 120, "no bed of contacts yet"
            time.sleep(0.1)
        time.sleep(max(0.0, 2.0 - (time.perf_counter() - t0)))
        s.pause().result(30)
        assert v.wait_drawn(step=s.step, timeout=20)
        names = set(v._handles)
        assert {"/mastic/balls", "/mastic/walls/floor", "/mastic/walls/mould", "/mastic/chains"} <= names
        assert any(n.startswith("/mastic/chains/bin") for n in names)
        balls = v._handles["/mastic/balls"]
        assert balls.batched_positions.shape == (200, 3)
        # the camera frames the specimen of the first frame: looks at the centre of its box,
        # whose bounding sphere fills most of viser's 75° view and fits inside it
        r = v.info.radius[:, None]
        lo, hi = (v.info.position0 - r).min(axis=0), (v.info.position0 + r).max(axis=0)
        eye, look = np.array(v.server.initial_camera.position), np.array(v.server.initial_camera.look_at)
        assert np.allclose(look, 0.5 * (lo + hi), rtol=0, atol=1e-9)
        fill = 0.5 * np.linalg.norm(hi - lo) / np.linalg.norm(eye - look) / np.sin(np.radians(37.5))
        assert 0.8 < fill < 1.0
        assert np.allclose(balls.batched_scales, v.info.radius, rtol=1e-6)
        # a section plane redraws the paused snapshot with fewer balls and a plane node
        v.set_options(section=True, section_axis="y", section_position=0.5)
        assert v.wait_drawn(timeout=20)
        kept = len(v.frame.balls)
        assert 0 < kept < 200
        assert v._handles["/mastic/balls"].batched_positions.shape == (kept, 3)
        assert "/mastic/section" in v._handles
        v.set_options(chains=False)
        assert v.wait_drawn(timeout=20)
        assert not any(n.startswith("/mastic/chains/bin") for n in v._handles)
        assert "**paused** · step" in v.g_status.content
        assert v.recording
        path = v.stop_recording(str(out))
        assert not v.recording and path == str(out)
    try:
        s.drive(script, timeout=180)
    finally:
        v.close()
    rec = recording.load(str(out))
    assert rec.duration > 1.0
    assert {"/mastic/balls", "/mastic/walls/floor"} <= rec.node_names
    assert any(n.startswith("/mastic/chains/bin") for n in rec.node_names)
    assert len(rec.frame_times()) >= 10                      # ≈ 20 Hz for 2 s, one time per frame
    assert not any("Gui" in t for t in rec.counts)           # the GUI is not part of a recording
    html = recording.export_html(str(out), str(tmp_path / "run.html"))
    with open(html, encoding="utf-8") as fh:
        text = fh.read()
    assert "__VISER_EMBED_DATA__" in text and len(text) > recording.client_index().stat().st_size
    with recording.play(str(out)) as player:
        url = player.url
        assert url.startswith("http://127.0.0.1:") and "playbackPath=recording.viser" in url
        base = url.split("index.html")[0]
        assert _get(base + "recording.viser") == out.read_bytes()
        assert b"<html" in _get(url)[:200].lower()
    with pytest.raises(ValueError, match="not a .viser recording"):
        (tmp_path / "bad.viser").write_bytes(b"x" * 64)
        recording.load(str(tmp_path / "bad.viser"))


def test_view_headless_runs_steps_and_records(tmp_path, capsys):
    out = tmp_path / "headless.viser"
    rc = main(["--balls", "150", "--duration", "1.0", "--headless-steps", "1500", "--rate", "20",
               "--record", str(out), "--port", "8210"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "1500 steps of demo: 150 spheres" in text and "recording saved" in text
    rec = recording.load(str(out))
    assert "/mastic/balls" in rec.node_names
    rc = main(["--play", str(out), "--export-html", str(tmp_path / "p.html")])
    assert rc == 0 and (tmp_path / "p.html").stat().st_size > 100_000


def test_view_reports_bad_input_in_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mastic: error: scene") and "file not found" in err[0]
    assert main(["--color-by", "mood", "--headless-steps", "1"]) == 2
    assert "--color-by" in capsys.readouterr().err


def test_the_run_waits_for_the_first_browser(tmp_path):
    """``mastic view`` builds the scene and starts the run only when a client connects, so a
    newcomer sees the pour from its start; a second client changes nothing."""
    import threading
    from app.viewer.bench import _drain_client
    v = ViserViewer(port=0, gui=True, nice=0)
    s = RunSession(DemoProtocol(balls=100, duration=5.0), v, rate=10.0, autostart=False)
    v.start_on_first_client()
    stop = threading.Event()
    counter = {"bytes": 0, "messages": 0}

    def script(s):
        assert s.wait_state("ready", 120)
        time.sleep(0.5)
        assert s.state == "ready" and s.step == 0          # nobody looks: nothing runs
        threading.Thread(target=_drain_client, args=(v.url, stop, counter), daemon=True).start()
        assert s.wait_state("running", 60)
        s.pause().result(60)
        threading.Thread(target=_drain_client, args=(v.url, stop, counter), daemon=True).start()
        end = time.monotonic() + 60
        while len(v.server.get_clients()) < 2:
            assert time.monotonic() < end, "the second client never connected"
            time.sleep(0.05)
        time.sleep(0.5)
        assert s.state == "paused"                          # a second client does not restart it
        assert counter["messages"] > 0
    try:
        s.drive(script, timeout=60)
    finally:
        stop.set()
        v.close()
