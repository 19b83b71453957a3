"""Benchmark: what the live viewer costs the simulation (not a test; prints figures).

    python -m app.viewer.bench [--balls 20000] [--seconds 20] [--rate 10] [--json out.json]

A dense confined packing (balls on a cubic lattice overlapping their six neighbours, so
every ball has contacts and the force-chain layer is full: about 3 contacts per ball) runs

alternately plain (``sim.run``, the baseline) and in a ``RunSession`` streaming to the
viser backend at ``rate`` Hz (snapshots, colours, force-chain bins, legends, plots), with a
websocket client draining what the server sends (as a browser would; the browser's own
rendering is not counted), and prints particle-steps per second of each and the ratio
(mean viewer / mean baseline). ``MASTIC_VIEWER_NICE`` overrides the viewer threads'
priority (0 normal … 19 niceness, 20 the idle class: the default).
"""
from __future__ import annotations

import argparse
import json
import math
import threading
import time

import numpy as np


def lattice_model(n: int, spacing: float = 3.0e-3, overlap: float = 3.0e-6):
    """About ``n`` Hertz spheres on a k×k×k lattice in a box of six planes, overlapping
    by ``overlap`` (m); ball order shuffled as after a pour."""
    from dem import Material, SceneBuilder
    k = max(2, int(round(n ** (1.0 / 3.0))))
    r = 0.5 * (spacing + overlap)
    b = SceneBuilder()
    b.add_material(Material("grain", model="hertz", youngs_modulus=5.0e7, poisson_ratio=0.25, density=2700.0,
                            friction=0.5, restitution=0.5))
    idx = np.arange(k)
    pts = np.stack(np.meshgrid(idx, idx, idx, indexing="ij"), -1).reshape(-1, 3) * spacing + spacing / 2
    pts = pts[np.random.default_rng(0).permutation(len(pts))]
    b.add_balls(r, pts, material="grain")
    L = k * spacing
    for a in range(3):
        e = np.eye(3)[a]
        b.add_plane(e * (spacing / 2 - r + 0.5 * overlap), e, "grain", name=f"lo{'xyz'[a]}")
        b.add_plane(e * (L - spacing / 2 + r - 0.5 * overlap), -e, "grain", name=f"hi{'xyz'[a]}")
    return b.finalize()


class _Existing:
    """A protocol around an already built simulation (open-ended)."""
    name = "bench"
    params: list = []

    def __init__(self, sim):
        self.sim = sim

    def build(self):
        return self.sim

    def remaining_steps(self, sim):
        return None

    def progress(self, sim):
        return float("nan")

    def advance(self, sim, steps, callback=None, callback_every=100):
        sim.run(steps=int(steps), callback=callback, callback_every=max(1, int(callback_every)))

    def curves(self, sim):
        from .snapshot import default_curves
        return default_curves(list(sim.history.columns))

    def extras(self, sim):
        return {}

    def describe(self):
        return f"benchmark lattice of {self.sim.model.n_balls} balls"

    @property
    def config(self):
        return {}


def _camera_message() -> bytes:
    """The camera pose a browser sends first: viser counts a client as connected (and runs
    its on-connect callbacks) from that message on."""
    import msgspec.msgpack
    from viser import _messages
    msg = _messages.ViewerCameraMessage(wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.1, 0.1, 0.1), fov=1.0, near=0.001,
                                        far=100.0, image_height=600, image_width=800, look_at=(0.0, 0.0, 0.0),
                                        up_direction=(0.0, 0.0, 1.0))
    return msgspec.msgpack.encode(msg.as_serializable_dict())


def _drain_client(url: str, stop: threading.Event, counter: dict) -> None:
    """A websocket client that announces itself as a browser does (a camera pose) and then
    receives (and drops) everything the viser server sends."""
    import viser
    from websockets.sync.client import connect
    with connect(url.replace("http", "ws"), subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                 open_timeout=30) as ws:
        ws.send(_camera_message())
        while not stop.is_set():
            try:
                msg = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:
                return
            counter["bytes"] += len(msg)
            counter["messages"] += 1


def _nice_then(fn):
    def run(*args):
        from .base import lower_priority
        lower_priority(20)
        return fn(*args)
    return run


def _plain(sim, seconds: float) -> float:
    """Particle-steps per second of plain sim.run for about ``seconds``."""
    n = sim.model.n_balls
    t0 = time.perf_counter()
    s0 = sim.step_count
    sim.run(steps=20)
    per = (time.perf_counter() - t0) / 20
    steps = max(20, int(seconds / max(per, 1e-9)))
    t0 = time.perf_counter()
    s0 = sim.step_count
    sim.run(steps=steps)
    return n * (sim.step_count - s0) / (time.perf_counter() - t0)


def measure_overhead(balls: int = 20_000, seconds: float = 10.0, rate: float = 10.0, client: bool = True,
                     port: int = 8097, rounds: int = 2, verbose: bool = True) -> dict:
    """Throughput with and without the viser backend streaming at ``rate`` Hz; returns the
    figures (particle-steps per second) and ``ratio`` = viewer / baseline.

    Runs alternate (baseline, viewer, baseline, viewer, …, baseline), ``seconds`` each, on the
    same simulation: the baseline is plain ``sim.run`` while the session is paused (the viewer
    idle), so both see the same machine, scene and state."""
    import os
    from dem import Settings, Simulation
    from .session import RunSession
    from .viser_backend import ViserViewer
    say = print if verbose else (lambda *a, **k: None)
    model = lattice_model(balls)
    sim = Simulation(model, Settings(dt=1e-6, gravity=(0, 0, -9.81)),
                     record=["energy:kinetic", "contacts:count", "wall:loz:force"], every=100)
    sim.run(steps=50)                            # compile
    nice = int(os.environ["MASTIC_VIEWER_NICE"]) if os.environ.get("MASTIC_VIEWER_NICE") else None
    viewer = ViserViewer(port=port, gui=True, nice=nice)
    stop = threading.Event()
    counter = {"bytes": 0, "messages": 0}
    drain = None
    if client:
        # the stand-in for the browser (which would be a process of its own) runs niced too
        drain = threading.Thread(target=_nice_then(_drain_client), args=(viewer.url, stop, counter), daemon=True)
        drain.start()
    session = RunSession(_Existing(sim), viewer, rate=rate, autostart=True)
    base, live, snaps, frames = [], [], [], []

    def script(s):
        assert s.wait_state("running", 120)
        time.sleep(3.0)                          # past the first chunks and snapshots
        for r in range(rounds + 1):
            s.pause().result(60)
            base.append(s.call(lambda sim: _plain(sim, seconds)).result(600))
            say(f"baseline: {base[-1]:.4g} particle-steps/s")
            if r == rounds:
                break
            s.resume().result(60)
            time.sleep(1.0)
            t0, k0 = time.perf_counter(), s.call(lambda sim: sim.step_count).result(60)
            c0, d0 = len(viewer.received), viewer.frames_drawn
            time.sleep(seconds)
            t1, k1 = time.perf_counter(), s.call(lambda sim: sim.step_count).result(60)
            live.append(sim.model.n_balls * (k1 - k0) / (t1 - t0))
            snaps.append((len(viewer.received) - c0) / (t1 - t0))
            frames.append((viewer.frames_drawn - d0) / (t1 - t0))
            say(f"with viser at {rate:g} Hz: {live[-1]:.4g} particle-steps/s ({snaps[-1]:.3g} snapshots/s, "
                f"{frames[-1]:.3g} frames drawn/s)")
    try:
        session.drive(script, timeout=120)
    finally:
        stop.set()
        if drain is not None:
            drain.join(5)
        viewer.close()
    b, v = float(np.mean(base)), float(np.mean(live))
    out = dict(balls=sim.model.n_balls, contacts=int(sim.contact_figures()["count"]), rate=rate, baseline=b,
               baseline_runs=base, viewer_rate=v, viewer_runs=live, ratio=v / b, overhead=1.0 - v / b,
               snapshots_per_second=float(np.mean(snaps)), frames_per_second=float(np.mean(frames)),
               capture_seconds_per_snapshot=float(np.median(session._capture.durations)) if session._capture else 0.0,
               draw_seconds_per_frame=viewer.draw_seconds / max(1, viewer.frames_drawn),
               fast_snapshots=bool(session._capture is not None and session._capture.raw),
               viewer_nice=viewer.nice, bytes_sent=counter["bytes"], client=client, cpus=os.cpu_count())
    say(f"{out['balls']} balls, {out['contacts']} contacts, {out['cpus']} CPUs: ratio viewer/baseline = "
        f"{out['ratio']:.3f} (overhead {100 * out['overhead']:.1f} %), {out['snapshots_per_second']:.3g} snapshots/s, "
        f"{out['frames_per_second']:.3g} frames drawn/s; snapshot (median) {1000 * out['capture_seconds_per_snapshot']:.1f} ms "
        f"on the simulation thread, frame {1000 * out['draw_seconds_per_frame']:.1f} ms on the viewer thread "
        f"(nice {out['viewer_nice']}), {counter['bytes'] / 1e6:.0f} MB sent")
    return out


def main(argv=None) -> int:
    import warnings
    warnings.filterwarnings("ignore", category=DeprecationWarning, module="taichi")
    p = argparse.ArgumentParser(prog="python -m app.viewer.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--balls", type=int, default=20_000)
    p.add_argument("--seconds", type=float, default=10.0, help="measuring time of each run (s)")
    p.add_argument("--rounds", type=int, default=2, help="viewer runs (between baseline runs)")
    p.add_argument("--rate", type=float, default=10.0, help="viewer updates per second (Hz)")
    p.add_argument("--no-client", action="store_true", help="no websocket client draining the server")
    p.add_argument("--port", type=int, default=8097)
    p.add_argument("--json", help="write the figures to this JSON file")
    a = p.parse_args(argv)
    out = measure_overhead(a.balls, a.seconds, a.rate, not a.no_client, a.port, a.rounds)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in out.items()}, fh,
                      indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
