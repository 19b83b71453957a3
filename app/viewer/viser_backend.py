"""The viser backend: the scene and the run control in a browser.

Scene tree (names are stable; the browser test reads them):
  /mastic/balls              instanced spheres (one node, per-ball radius and colour)
  /mastic/clumps/t<k>        instanced true-shape meshes, one node per clump template
  /mastic/chains/bin<k>      force-chain segments, one node per width bin
  /mastic/bonds/<state>      bonds: intact, broken in tension, broken in shear
  /mastic/walls/<name>       plane patches, cylinders, STL walls (moved with the walls)
  /mastic/regions/<name>     measurement regions (wireframes, when asked)
  /mastic/section            the section plane (when on)

GUI callbacks run in viser's thread pool: run-control callbacks only enqueue commands on
the ``RunSession``; display callbacks only change options (the viewer thread redraws).
Drawing happens on the viewer thread inside ``server.atomic()``, then ``flush()``.
"""
from __future__ import annotations

import contextlib
import io
import math
import os
import threading
import time as _time
import warnings

import numpy as np

from . import geometry
from .base import Viewer, lower_priority
from .frame import AXES, BOND_COLORS, COLOR_MODES, DisplayOptions, Frame
from .snapshot import SceneInfo, Snapshot

LOOPBACK = ("127.0.0.1", "localhost", "::1")
WALL_STYLE = {"plane": ((150, 150, 160), 0.35), "cylinder": ((120, 140, 180), 0.10), "mesh": ((160, 160, 150), 0.5)}
PLOT_SECONDS = 0.5   # live plots update at most twice a second


def _fmt(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.3g}"


class ViserViewer(Viewer):
    """A viser server showing the scene (and, with ``gui=True``, run control, display
    options, legends, live plots and recording).

    host: address to bind (127.0.0.1 by default; anything else warns, since whoever
    reaches it can control the run); port: wanted port (the next free one is taken if
    busy; ``port`` and ``url`` tell the one in use).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, options: DisplayOptions | None = None,
                 gui: bool = True, label: str = "Mastic", verbose: bool = False, record: str | None = None,
                 nice: int | None = None):
        import viser
        if nice is not None:
            self.nice = int(nice)
        if host not in LOOPBACK:
            warnings.warn(f"the viewer listens on {host}: anyone who can reach this address can watch and "
                          "control the run", RuntimeWarning, stacklevel=2)
        # viser's threads (event loop, callback pool) inherit the niceness of the thread that
        # creates the server: create it on a lowered-priority thread, so that serving the
        # browser never takes the CPU from the simulation threads
        box: dict = {}

        def make():
            lower_priority(self.nice)
            try:
                with _quiet(not verbose):
                    box["server"] = viser.ViserServer(host=host, port=int(port), label=label, verbose=verbose)
            except BaseException as exc:
                box["error"] = exc
        t = threading.Thread(target=make, name="mastic-viser-start", daemon=True)
        t.start()
        t.join()
        if "error" in box:
            raise box["error"]
        self.server = box["server"]
        self.host = host
        self.port = int(self.server.get_port())
        self.server.scene.set_up_direction("+z")
        self._gui_enabled = gui
        self._handles: dict[str, object] = {}
        self._wall_faces: dict[str, int] = {}
        self._balls_count = -1
        self._clump_counts: dict[int, int] = {}
        self._sphere = geometry.sphere_mesh(2)
        self._plots: dict[str, object] = {}
        self._last_plot = 0.0
        self._plot_rows = -1
        self._recorder = None
        self._record_path = record
        self._record_last = None
        self.frame_interval: float | None = None   # fixed time between recorded frames (s); None: wall clock
        self._record_lock = threading.Lock()
        self._param_handles: dict[str, object] = {}
        self._param_folder = None
        self._params_for = None
        self._gui_lock = threading.Lock()
        super().__init__(options, nice)
        if gui:
            self._build_gui()
        if record:
            self.start_recording()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{host}:{self.port}"

    # ---- GUI ----------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        opt = self.options
        with gui.add_folder("Run"):
            # buttons first: the status below changes length while running, and controls
            # that move under the pointer are hard to hit
            self.g_source = gui.add_dropdown("Scene", ["(none)"], initial_value="(none)")
            self.g_start = gui.add_button("Start", icon=None)
            self.g_pause = gui.add_button("Pause")
            self.g_resume = gui.add_button("Resume")
            self.g_step = gui.add_button("Step")
            self.g_stop = gui.add_button("Stop")
            self.g_nsteps = gui.add_number("Steps per Step", 100, min=1, max=10**7, step=1)
            self.g_progress = gui.add_progress_bar(0.0, animated=False)
            self.g_status = gui.add_markdown("**idle**")
            self._param_folder = gui.add_folder("Parameters", expand_by_default=False)
        with gui.add_folder("Display"):
            self.g_color = gui.add_dropdown("Colour by", list(COLOR_MODES), initial_value=opt.color_by)
            self.g_legend = gui.add_html("")
            self.g_balls = gui.add_checkbox("Balls", opt.balls)
            self.g_chains = gui.add_checkbox("Force chains", opt.chains)
            self.g_thr = gui.add_slider("Chain threshold (× mean)", 0.0, 3.0, 0.05, float(opt.chain_threshold))
            self.g_bins = gui.add_slider("Width bins", 1, 8, 1, int(opt.width_bins))
            self.g_wallc = gui.add_checkbox("Wall contacts", opt.wall_contacts)
            self.g_chain_legend = gui.add_html("")
            self.g_bonds = gui.add_checkbox("Bonds", opt.bonds)
            self.g_walls = gui.add_checkbox("Walls", opt.walls)
            self.g_regions = gui.add_checkbox("Regions", opt.regions)
            self.g_section = gui.add_checkbox("Section plane", opt.section)
            self.g_axis = gui.add_dropdown("Section axis", list(AXES), initial_value=opt.section_axis)
            self.g_secpos = gui.add_slider("Section position", 0.0, 1.0, 0.01, float(opt.section_position))
        self._plot_folder = gui.add_folder("Plots")
        with gui.add_folder("Recording", expand_by_default=False):
            self.g_rec_path = gui.add_text("File", self._record_path or "mastic-run.viser")
            self.g_rec = gui.add_button("Record")
            self.g_rec_stop = gui.add_button("Stop and save")
            self.g_rec_status = gui.add_markdown("not recording")

        def cmd(kind, arg=None):
            def cb(_event):
                if self.session is not None:
                    self.session.submit(kind, arg() if callable(arg) else arg)
            return cb
        self.g_start.on_click(cmd("start"))
        self.g_pause.on_click(cmd("pause"))
        self.g_resume.on_click(cmd("resume"))
        self.g_step.on_click(cmd("step", lambda: int(self.g_nsteps.value)))
        self.g_stop.on_click(cmd("stop"))

        @self.g_source.on_update
        def _(_event):
            s = self.session
            name = self.g_source.value
            if s is not None and name in s.sources and name != s.source_name:
                s.select(name)

        def opt_cb(name, handle, conv=lambda v: v):
            @handle.on_update
            def _(_event):
                self.set_options(**{name: conv(handle.value)})
        opt_cb("color_by", self.g_color)
        opt_cb("balls", self.g_balls)
        opt_cb("chains", self.g_chains)
        opt_cb("chain_threshold", self.g_thr, float)
        opt_cb("width_bins", self.g_bins, int)
        opt_cb("wall_contacts", self.g_wallc)
        opt_cb("bonds", self.g_bonds)
        opt_cb("walls", self.g_walls)
        opt_cb("regions", self.g_regions)
        opt_cb("section", self.g_section)
        opt_cb("section_axis", self.g_axis)
        opt_cb("section_position", self.g_secpos, float)

        @self.g_rec.on_click
        def _(_event):
            self._record_path = self.g_rec_path.value
            self.start_recording()

        @self.g_rec_stop.on_click
        def _(_event):
            try:
                path = self.stop_recording(self.g_rec_path.value)
                self.g_rec_status.content = f"saved `{path}`" if path else "not recording"
            except OSError as exc:
                self.g_rec_status.content = f"could not save: {exc}"

    def start_on_first_client(self) -> None:
        """Start the session's run when the first browser connects, so that whoever opens
        the page sees the run from its first step (not a pour that finished before the page
        loaded). Later connections change nothing; Start/Pause work as usual."""
        first = threading.Event()

        def connected(_client) -> None:
            # in viser's thread pool: only enqueue (the session thread runs Taichi)
            if not first.is_set() and self.session is not None:
                first.set()
                self.session.start()
        self.server.on_client_connect(connected)

    def session_changed(self) -> None:
        """Refresh the run-control widgets (called from the session thread)."""
        if not self._gui_enabled:
            return
        s = self.session
        if s is None:
            return
        with self._gui_lock:
            names = list(s.sources) or ([s.source_name] if s.source_name else ["(none)"])
            if tuple(self.g_source.options) != tuple(names):
                self.g_source.options = names
            if s.source_name in names and self.g_source.value != s.source_name:
                self.g_source.value = s.source_name
            if s.protocol is not None and self._params_for is not s.protocol:
                self._rebuild_params(s.protocol)
            editable = s.state not in ("running", "paused")
            for h in self._param_handles.values():
                h.disabled = not editable
            self.g_source.disabled = not editable
            self._write_status(s.state, s.step, s.sim_time, s.rate_measured, s.message)

    def _rebuild_params(self, protocol) -> None:
        for h in self._param_handles.values():
            h.remove()
        self._param_handles = {}
        self._params_for = protocol
        with self._param_folder:
            for p in protocol.params:
                if p.kind == "bool":
                    h = self.server.gui.add_checkbox(p.name, bool(p.value), hint=p.doc)
                else:
                    h = self.server.gui.add_number(f"{p.name} ({p.unit})" if p.unit != "-" else p.name, p.value,
                                                   min=p.min, max=p.max, step=p.step, hint=p.doc)
                self._param_handles[p.name] = h

                def make(name, handle):
                    def cb(_event):
                        if self.session is not None:
                            self.session.set_params({name: handle.value})
                    return cb
                h.on_update(make(p.name, h))

    def _write_status(self, state, step, t, rate, message="") -> None:
        if not self._gui_enabled:
            return
        text = f"**{state}** · step {int(step)}  \nt = {t:.4g} s  \n{_fmt(rate)} particle-steps/s"
        if message:
            text += f"  \n{message}"
        self.g_status.content = text

    # ---- scene ---------------------------------------------------------------------------
    def _show_info(self, info: SceneInfo) -> None:
        scene = self.server.scene
        for name in list(self._handles):
            self._remove(name)
        self._wall_faces.clear()
        self._balls_count = -1
        self._clump_counts.clear()
        self._sphere = geometry.sphere_mesh(2 if info.n_balls <= 5000 else 1)
        self._aim_pending = True
        self._handles["/mastic/chains"] = scene.add_frame("/mastic/chains", show_axes=False)
        self._handles["/mastic/bonds"] = scene.add_frame("/mastic/bonds", show_axes=False)
        self._handles["/mastic/walls"] = scene.add_frame("/mastic/walls", show_axes=False)
        if self._gui_enabled:
            self._setup_plots(info)

    def _aim(self, snap: Snapshot) -> None:
        """Point the camera at the balls (and finite walls) of the first frame of a scene."""
        info = self.info
        if snap.n_balls:
            r = info.radius[:, None]
            lo, hi = (snap.position - r).min(axis=0), (snap.position + r).max(axis=0)
        else:
            lo, hi = info.lo, info.hi
        center = 0.5 * (lo + hi)
        ext = max(float(np.linalg.norm(hi - lo)), 1e-6)
        # from the + side of every axis (the section plane hides the balls facing the camera),
        # at the distance where the box's bounding sphere (radius ext/2) just fills viser's
        # 75° field of view, with a little margin: the specimen fills the view
        direction = np.array([1.0, 1.2, 0.7]) / np.linalg.norm([1.0, 1.2, 0.7])
        distance = 1.1 * 0.5 * ext / math.sin(0.5 * math.radians(75.0))
        self._camera = (tuple(center + distance * direction), tuple(center), 0.01 * ext)
        self._send_camera()
        for client in self.server.get_clients().values():
            client.camera.position, client.camera.look_at = self._camera[0], self._camera[1]

    def _send_camera(self) -> None:
        cam = getattr(self, "_camera", None)
        if cam is not None:
            self.server.initial_camera.near = cam[2]
            self.server.initial_camera.position = cam[0]
            self.server.initial_camera.look_at = cam[1]

    def scene_serializer(self):
        """viser's serializer of the current scene, with the camera pose (for .viser files)."""
        ser = self.server.get_scene_serializer()
        self._send_camera()
        return ser

    def _remove(self, name: str) -> None:
        h = self._handles.pop(name, None)
        if h is not None:
            try:
                h.remove()
            except Exception:
                pass

    def _draw(self, frame: Frame, snap: Snapshot) -> None:
        scene = self.server.scene
        with self._record_lock:
            if self._recorder is not None:
                now = _time.perf_counter()
                if self._record_last is not None:
                    gap = self.frame_interval if self.frame_interval is not None else now - self._record_last
                    self._recorder.insert_sleep(min(max(gap, 0.0), 1.0))
                self._record_last = now
        if getattr(self, "_aim_pending", False):
            self._aim_pending = False
            self._aim(snap)
        with self.server.atomic():
            self._draw_balls(scene, frame)
            self._draw_clumps(scene, frame)
            self._draw_chains(scene, frame)
            self._draw_bonds(scene, frame)
            self._draw_walls(scene, frame)
            self._draw_regions(scene, frame)
            if frame.section is not None:
                self._handles["/mastic/section"] = scene.add_mesh_simple(
                    "/mastic/section", frame.section.vertices, frame.section.faces, color=(90, 160, 255),
                    opacity=0.12, side="double", cast_shadow=False, receive_shadow=False)
            else:
                self._remove("/mastic/section")
        self.server.flush()
        if self._gui_enabled:
            self.g_legend.content = frame.legend.to_html()
            self.g_chain_legend.content = frame.chain_legend.to_html() if self.options.chains else ""
            self._update_plots()

    def _draw_balls(self, scene, frame: Frame) -> None:
        b = frame.balls
        name = "/mastic/balls"
        if len(b) == 0:
            self._remove(name)
            self._balls_count = -1
            return
        h = self._handles.get(name)
        if h is None or len(b) != self._balls_count:
            v, f = self._sphere
            self._handles[name] = scene.add_batched_meshes_simple(
                name, v, f, batched_wxyzs=b.wxyz, batched_positions=b.positions, batched_scales=b.scales,
                batched_colors=b.colors, lod="off", cast_shadow=False, receive_shadow=False)
            self._balls_count = len(b)
        else:
            h.batched_positions = b.positions
            h.batched_scales = b.scales
            h.batched_colors = b.colors

    def _draw_clumps(self, scene, frame: Frame) -> None:
        info = self.info
        for t, inst in enumerate(frame.clumps):
            name = f"/mastic/clumps/t{t}"
            if len(inst) == 0:
                self._remove(name)
                self._clump_counts.pop(t, None)
                continue
            h = self._handles.get(name)
            if h is None or self._clump_counts.get(t) != len(inst):
                tpl = info.clump_templates[t]
                self._handles[name] = scene.add_batched_meshes_simple(
                    name, tpl.vertices, tpl.faces, batched_wxyzs=inst.wxyz, batched_positions=inst.positions,
                    batched_scales=inst.scales, batched_colors=inst.colors, lod="off", flat_shading=True,
                    cast_shadow=False, receive_shadow=False)
                self._clump_counts[t] = len(inst)
            else:
                h.batched_positions = inst.positions
                h.batched_wxyzs = inst.wxyz
                h.batched_scales = inst.scales
                h.batched_colors = inst.colors

    def _draw_chains(self, scene, frame: Frame) -> None:
        nb = len(frame.chains)
        for k, cb in enumerate(frame.chains):
            name = f"/mastic/chains/bin{k}"
            if len(cb.force) == 0:
                self._remove(name)
                continue
            self._handles[name] = scene.add_line_segments(name, cb.segments.astype(np.float32), cb.colors,
                                                          thickness=cb.width, thickness_units="world")
        for name in [n for n in self._handles if n.startswith("/mastic/chains/bin")]:
            if int(name.rsplit("bin", 1)[1]) >= nb:
                self._remove(name)

    def _draw_bonds(self, scene, frame: Frame) -> None:
        rmean = float(np.mean(self.info.radius)) if self.info.n_balls else 1.0
        names = set()
        for state, seg in frame.bonds.items():
            name = "/mastic/bonds/" + state.replace(" ", "_")
            names.add(name)
            if len(seg) == 0:
                self._remove(name)
                continue
            self._handles[name] = scene.add_line_segments(name, seg.astype(np.float32), BOND_COLORS[state],
                                                          thickness=0.25 * rmean, thickness_units="world")
        for name in [n for n in self._handles if n.startswith("/mastic/bonds/") and n not in names]:
            self._remove(name)

    def _draw_walls(self, scene, frame: Frame) -> None:
        names = set()
        for w in frame.walls:
            name = "/mastic/walls/" + "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in w.name)
            names.add(name)
            if len(w.faces) == 0:
                self._remove(name)
                self._wall_faces.pop(name, None)
                continue
            # its faces (a section plane hides some) and vertices (a cylinder's radius and a
            # ring's length move them)
            key = (hash(w.faces.tobytes()), hash(w.vertices.tobytes()))
            h = self._handles.get(name)
            if h is None or self._wall_faces.get(name) != key:
                color, opacity = WALL_STYLE.get(w.kind, WALL_STYLE["mesh"])
                self._handles[name] = scene.add_mesh_simple(name, w.vertices, w.faces, color=color, opacity=opacity,
                                                            side="double", cast_shadow=False, receive_shadow=False,
                                                            position=tuple(w.offset))
                self._wall_faces[name] = key
            else:
                h.position = tuple(w.offset)
        for name in [n for n in self._handles if n.startswith("/mastic/walls/") and n not in names]:
            self._remove(name)
            self._wall_faces.pop(name, None)

    def _draw_regions(self, scene, frame: Frame) -> None:
        names = set()
        for r in frame.regions:
            name = "/mastic/regions/" + r.name
            names.add(name)
            if name not in self._handles:
                self._handles[name] = scene.add_mesh_simple(name, r.vertices, r.faces, color=(240, 170, 0),
                                                            wireframe=True)
        for name in [n for n in self._handles if n.startswith("/mastic/regions/") and n not in names]:
            self._remove(name)

    def _status(self, snap: Snapshot) -> None:
        if not self._gui_enabled:
            return
        s = self.session
        state = s.state if s is not None else snap.state
        msg = s.message if s is not None else snap.message
        self._write_status(state, snap.step, snap.time, snap.rate, msg)
        frac = (snap.done / snap.total) if snap.total else 0.0
        self.g_progress.value = float(100.0 * min(max(frac, 0.0), 1.0))

    # ---- plots -------------------------------------------------------------------------
    def _setup_plots(self, info: SceneInfo) -> None:
        for h in self._plots.values():
            h.remove()
        self._plots = {}
        self._plot_rows = -1
        x = np.zeros(1)
        with self._plot_folder:
            for title, cols in info.curves.items():
                xcol = info.curve_x.get(title)
                series = [{"label": xcol.split(":", 1)[-1] if xcol else "t (s)"}] + [{"label": c.split(":", 1)[-1] if len(cols) > 1 else c,
                                                   "stroke": _PALETTE[k % len(_PALETTE)], "width": 1.5}
                                                  for k, c in enumerate(cols)]
                self._plots[title] = self.server.gui.add_uplot(
                    data=tuple([x] + [np.zeros(1)] * len(cols)), series=tuple(series), title=title, aspect=1.6,
                    scales={"x": {"time": False}})

    def _update_plots(self, force: bool = False) -> None:
        now = _time.perf_counter()
        n = len(self.history.rows)
        if not self._plots or n == self._plot_rows or (not force and now - self._last_plot < PLOT_SECONDS):
            return
        self._last_plot = now
        self._plot_rows = n
        arr = self.history.array()
        if len(arr) == 0:
            return
        cols = self.history.columns
        stride = max(1, len(arr) // 2000)
        for title, names in self.info.curves.items():
            h = self._plots.get(title)
            if h is None:
                continue
            xcol = self.info.curve_x.get(title, "time")
            t = arr[:, cols.index(xcol if xcol in cols else "time")]
            ys = [arr[::stride, cols.index(c)] for c in names if c in cols]
            if ys:
                h.data = tuple([t[::stride]] + ys)

    # ---- recording ---------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self._recorder is not None

    def start_recording(self) -> None:
        """Start recording everything drawn from now on (a .viser recording)."""
        with self._record_lock:
            if self._recorder is None:
                self._recorder = self.scene_serializer()
                self._record_last = None
        if self._gui_enabled:
            self.g_rec_status.content = "recording …"

    def stop_recording(self, path: str | None = None) -> str | None:
        """Stop recording and write it to ``path`` (atomically); returns the path."""
        with self._record_lock:
            rec, self._recorder = self._recorder, None
        if rec is None:
            return None
        data = rec.serialize()
        path = path or self._record_path or "mastic-run.viser"
        from .recording import write_atomic
        write_atomic(path, data)
        if self._gui_enabled:
            self.g_rec_status.content = f"saved `{path}`"
        return os.path.abspath(path)

    def _close(self) -> None:
        if self._recorder is not None and self._record_path:
            try:
                self.stop_recording(self._record_path)
            except OSError:
                pass
        with _quiet(True):
            self.server.stop()


@contextlib.contextmanager
def _quiet(on: bool):
    """Silence viser's banner and status prints (our CLI prints the address itself). viser
    prints them with rich, whose console in a notebook writes display outputs instead of
    stdout (a box with the port and "Server stopped" in every cell that makes a view), so
    rich's console is muted as well as stdout."""
    if not on:
        yield
        return
    import rich
    console = rich.get_console()
    was = console.quiet
    console.quiet = True
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        console.quiet = was


_PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]
