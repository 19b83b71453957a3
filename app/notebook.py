"""Notebook helpers: a live view in a cell, a static snapshot, an animated recording, and a
small SVG plot of a history (no plotting library needed).

    from app import notebook
    view = notebook.live(sim)          # a viser server; the cell shows it in an IFrame
    view.run(duration=0.05)            # runs here (the Taichi thread), streams at 10 Hz
    notebook.snapshot(sim)             # the scene as it is now, embedded (no server left)
    rec = notebook.record(sim, duration=0.05, frames=40)   # an animation of a run
    rec.save("run.viser")              # plays back without Python (see app.viewer.recording)
    notebook.plot(sim.history, ["energy:kinetic"])

Taichi runs only on the thread that initialised it, so every helper that touches the
simulation runs on the calling (the notebook's) thread; the viser server works on its own.
"""
from __future__ import annotations

import html as _html
import math
import os
import socket
import time as _time

import numpy as np

from app.viewer.frame import DisplayOptions
from app.viewer.snapshot import (ClumpState, ClumpTemplateInfo, SceneInfo, Snapshot, Capturer,
                                 scene_info)

__all__ = ["LiveView", "Embedded", "live", "snapshot", "record", "animation", "plot", "show_templates"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _iframe_srcdoc(page: str, height: int) -> str:
    return (f'<div style="border:1px solid #ddd"><iframe srcdoc="{_html.escape(page, quote=True)}" '
            f'width="100%" height="{int(height)}" style="border:none;display:block"></iframe></div>')


class Embedded:
    """A self-contained view (viser's client with the scene or recording inside): shows in a
    cell, ``save_html(path)`` writes it, ``data`` is the .viser recording (bytes)."""

    def __init__(self, data: bytes, height: int = 450, title: str = ""):
        self.data = data
        self.height = int(height)
        self.title = title

    def __repr__(self) -> str:
        return f"viser view ({len(self.data) / 1e3:.0f} kB of scene data; interactive in a running notebook)"

    def html(self) -> str:
        import base64
        from app.viewer.recording import client_index
        page = client_index().read_text()
        b64 = base64.b64encode(self.data).decode("ascii")
        inject = f'<script>window.__VISER_EMBED_DATA__="{b64}";window.__VISER_EMBED_CONFIG__={{darkMode:false}};</script>'
        i = page.index("</head>")
        return page[:i] + inject + page[i:]

    def _repr_html_(self) -> str:
        return _iframe_srcdoc(self.html(), self.height)

    def save(self, path: str) -> str:
        """Write the recording (.viser)."""
        from app.viewer.recording import write_atomic
        write_atomic(path, self.data)
        return os.path.abspath(path)

    def save_html(self, path: str) -> str:
        from app.viewer.recording import write_atomic
        write_atomic(path, self.html().encode("utf-8"))
        return os.path.abspath(path)


class LiveView:
    """A viser server showing ``sim``; ``run`` advances the simulation on this thread and
    streams snapshots at ``rate`` Hz. In a cell it shows as an IFrame of the server.
    port: None (default) takes a free port on ``host``."""

    def __init__(self, sim, rate: float = 10.0, height: int = 600, host: str = "127.0.0.1", port: int | None = None,
                 options: DisplayOptions | None = None, title: str = ""):
        from app.viewer.viser_backend import ViserViewer
        port = _free_port() if port is None else port    # two notebooks (or a rerun) never share one
        self.sim = sim
        self.rate = float(rate)
        self.height = int(height)
        self.viewer = ViserViewer(host=host, port=port, options=options, gui=True)
        self.capture = Capturer(sim)
        self.viewer.open(scene_info(sim, title=title))
        self._next = 0.0
        self.publish("ready")

    @property
    def url(self) -> str:
        return self.viewer.url

    def publish(self, state: str = "running") -> None:
        self.viewer.publish(self.capture(state=state, done=self.sim.step_count))
        self._next = _time.perf_counter() + 1.0 / self.rate

    def _tick(self, sim) -> bool:
        if _time.perf_counter() >= self._next:
            self.publish("running")
        return False

    def run(self, steps: int | None = None, duration: float | None = None, callback_every: int = 20) -> None:
        """``sim.run(steps=…)`` or ``(duration=…)`` with live updates; the last state is drawn."""
        self.sim.run(steps=steps, duration=duration, callback=self._tick, callback_every=callback_every)
        self.publish("finished")
        self.viewer.wait_drawn(timeout=30)

    def set_options(self, **changes) -> None:
        self.viewer.set_options(**changes)

    def __repr__(self) -> str:
        return f"live view at {self.url} (served while this kernel runs)"

    def _repr_html_(self) -> str:
        return (f'<iframe src="{self.url}" width="100%" height="{self.height}" style="border:1px solid #ddd">'
                f'</iframe><div style="font-size:12px">live view: <a href="{self.url}" target="_blank">{self.url}</a></div>')

    def close(self) -> None:
        self.viewer.close()


def live(sim, **kwargs) -> LiveView:
    """A live view of ``sim`` (a ``dem.Simulation``); see ``LiveView``."""
    return LiveView(sim, **kwargs)


def _static(info: SceneInfo, snap: Snapshot, options: DisplayOptions | None, height: int) -> Embedded:
    from app.viewer.viser_backend import ViserViewer
    v = ViserViewer(port=_free_port(), options=options, gui=False)
    try:
        v.open(info)
        v.publish(snap)
        v.wait_drawn(timeout=60)
        data = v.scene_serializer().serialize()
    finally:
        v.close()
    return Embedded(data, height)


def snapshot(sim, options: DisplayOptions | None = None, height: int = 450, **option_changes) -> Embedded:
    """The scene as it is now, embedded in the cell (no server keeps running)."""
    opts = options or DisplayOptions()
    if option_changes:
        from dataclasses import replace
        opts = replace(opts, **option_changes)
    info = scene_info(sim)
    cap = Capturer(sim)
    return _static(info, cap(state="snapshot", done=sim.step_count), opts, height)


def record(sim, steps: int | None = None, duration: float | None = None, frames: int = 50,
           options: DisplayOptions | None = None, fps: float = 10.0, height: int = 450,
           path: str | None = None) -> Embedded:
    """Run ``sim`` for ``steps`` or ``duration`` and record ``frames`` evenly spaced frames
    (played back at ``fps``); returns the animation (and writes it to ``path`` if given)."""
    from app.viewer.viser_backend import ViserViewer
    if (steps is None) == (duration is None):
        raise ValueError("give steps or duration")
    total = int(steps) if steps is not None else max(1, int(math.ceil(float(duration) / sim.dt - 1e-9)))
    frames = max(1, int(frames))
    chunk = max(1, total // frames)
    v = ViserViewer(port=_free_port(), options=options, gui=False)
    v.frame_interval = 1.0 / float(fps)
    try:
        cap = Capturer(sim)
        v.open(scene_info(sim))
        v.start_recording()
        v.publish(cap(done=sim.step_count))
        v.wait_drawn(timeout=60)
        done = 0
        while done < total:
            n = min(chunk, total - done)
            sim.run(steps=n)
            done += n
            v.publish(cap(done=sim.step_count))
            v.wait_drawn(timeout=60)      # every frame is recorded (a live view would drop some)
        with v._record_lock:
            rec, v._recorder = v._recorder, None
        data = rec.serialize()
    finally:
        v.close()
    out = Embedded(data, height)
    if path:
        out.save(path)
    return out


def animation(path: str, height: int = 450) -> Embedded:
    """An existing .viser recording, embedded in the cell."""
    with open(path, "rb") as fh:
        return Embedded(fh.read(), height)


def show_templates(templates, options: DisplayOptions | None = None, height: int = 420, gap: float = 0.5,
                   spheres: bool = True) -> Embedded:
    """Clump templates (``shapes.ClumpTemplate``) in a row: each true shape (an instance of
    its template node, as clumps are drawn in a run) and, behind it, its sphere filling."""
    templates = list(templates)
    sizes = [float(np.ptp(np.asarray(t.vertices), axis=0).max()) for t in templates]
    step = (1.0 + gap) * max(sizes)
    radius, pos, mat = [], [], []
    cpos = []
    for k, t in enumerate(templates):
        x = np.array([k * step, 0.0, 0.0])
        cpos.append(x)
        if spheres:
            radius.append(np.asarray(t.radii, float))
            pos.append(np.asarray(t.centres, float) + x + [0.0, step, 0.0])
            mat.append(np.full(len(t.radii), k))
    radius = np.concatenate(radius) if radius else np.zeros(0)
    pos = np.concatenate(pos) if pos else np.zeros((0, 3))
    mat = np.concatenate(mat).astype(int) if mat else np.zeros(0, int)
    cpos = np.array(cpos)
    allp = np.vstack([pos, cpos]) if len(pos) else cpos
    lo, hi = allp.min(0) - max(sizes), allp.max(0) + max(sizes)
    names = [getattr(t, "source", "") or f"template {k}" for k, t in enumerate(templates)]
    info = SceneInfo(n_balls=len(radius), radius=radius, material=mat, material_names=names, position0=pos.copy(),
                     lo=lo, hi=hi, clump_templates=[ClumpTemplateInfo(np.asarray(t.vertices, float),
                                                                      np.asarray(t.faces, np.uint32), names[k])
                                                    for k, t in enumerate(templates)])
    m = len(templates)
    clumps = ClumpState(template=np.arange(m), position=cpos, orientation=np.tile([1.0, 0, 0, 0], (m, 1)),
                        material=np.arange(m), ball_clump=np.full(len(radius), -1))
    snap = Snapshot(step=0, time=0.0, dt=0.0, position=pos, velocity=np.zeros_like(pos),
                    contacts={"i": np.zeros(0, int), "j": np.zeros(0, int), "force": np.zeros((0, 3)),
                              "point": np.zeros((0, 3)), "normal": np.zeros((0, 3))},
                    wall_offset=np.zeros((0, 3)), clumps=clumps, state="snapshot")
    return _static(info, snap, options or DisplayOptions(color_by="material"), height)


# ---- plots -------------------------------------------------------------------------
class SVG:
    def __init__(self, text: str):
        self.text = text

    def _repr_svg_(self) -> str:
        return self.text

    def save(self, path: str) -> str:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(self.text)
        return os.path.abspath(path)


_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]


def plot(history, columns: list[str], x: str = "time", width: int = 560, height: int = 260,
         title: str = "") -> SVG:
    """A line plot (SVG) of history columns against ``x`` (a ``History`` or ``HistoryBuffer``)."""
    cols = list(history.columns)
    arr = history.array()
    for c in [x] + list(columns):
        if c not in cols:
            raise KeyError(f"{c!r} is not a history column; columns: {', '.join(cols)}")
    xs = arr[:, cols.index(x)] if len(arr) else np.zeros(0)
    ys = [arr[:, cols.index(c)] if len(arr) else np.zeros(0) for c in columns]
    pad_l, pad_r, pad_t, pad_b = 70, 10, 24, 36
    w, h = width - pad_l - pad_r, height - pad_t - pad_b
    x0, x1 = (float(xs.min()), float(xs.max())) if len(xs) else (0.0, 1.0)
    allv = np.concatenate(ys) if ys and len(xs) else np.zeros(1)
    allv = allv[np.isfinite(allv)] if np.any(np.isfinite(allv)) else np.zeros(1)
    y0, y1 = float(allv.min()), float(allv.max())
    if x1 <= x0:
        x1 = x0 + 1.0
    if y1 <= y0:
        y1 = y0 + (abs(y0) if y0 else 1.0)

    def px(v):
        return pad_l + (v - x0) / (x1 - x0) * w

    def py(v):
        return pad_t + h - (v - y0) / (y1 - y0) * h
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" '
             f'font-size="11"><rect width="100%" height="100%" fill="white"/>',
             f'<rect x="{pad_l}" y="{pad_t}" width="{w}" height="{h}" fill="none" stroke="#888"/>']
    for k in range(5):
        yv = y0 + (y1 - y0) * k / 4
        xv = x0 + (x1 - x0) * k / 4
        parts.append(f'<text x="{pad_l - 4}" y="{py(yv) + 4:.1f}" text-anchor="end">{yv:.3g}</text>')
        parts.append(f'<text x="{px(xv):.1f}" y="{pad_t + h + 14}" text-anchor="middle">{xv:.3g}</text>')
    parts.append(f'<text x="{pad_l + w / 2}" y="{height - 4}" text-anchor="middle">{_html.escape(x)}</text>')
    if title:
        parts.append(f'<text x="{pad_l + w / 2}" y="14" text-anchor="middle" font-weight="bold">{_html.escape(title)}</text>')
    for k, (c, y) in enumerate(zip(columns, ys)):
        ok = np.isfinite(y)
        pts = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in zip(xs[ok], y[ok]))
        color = _COLORS[k % len(_COLORS)]
        parts.append(f'<polyline fill="none" stroke="{color}" stroke-width="1.5" points="{pts}"/>')
        parts.append(f'<text x="{pad_l + 6}" y="{pad_t + 14 + 13 * k}" fill="{color}">{_html.escape(c)}</text>')
    parts.append("</svg>")
    return SVG("".join(parts))
