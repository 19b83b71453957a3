"""``RunSession``: one simulation, its own thread, a command queue and snapshot streaming.

The session owns the ``Simulation``; only its thread (the one that runs ``serve()``) builds
and advances it, so Taichi is used from one thread — and it must be the thread that
initialised Taichi (the CPU backend asserts so): ``mastic view`` serves on the main thread,
tests and notebooks use ``drive(script)``. Anything else — viser's GUI callbacks
in their thread pool, a notebook cell, a test — talks to it through ``submit`` (start,
pause, resume, step, stop, set_params, select, call, quit), which only enqueues.

While running, the simulation is advanced in chunks of about a second with a callback every
few steps; the callback publishes a snapshot to the viewers when one is due (every
1/rate seconds) and ends the chunk as soon as a command waits. States:
idle (nothing built) → ready (built, step 0) → running ⇄ paused → finished | stopped;
error when building or running raised.
"""
from __future__ import annotations

import queue
import threading
import time as _time
import traceback
from concurrent.futures import Future
from dataclasses import dataclass, field

from .protocol import Protocol
from .snapshot import Capturer, scene_info

STATES = ("idle", "ready", "running", "paused", "finished", "stopped", "error", "closed")


class Pacer:
    """When the next snapshot is due: one every 1/rate seconds of a clock, on a fixed grid
    while the simulation keeps up; after a stall (a compile, a slow chunk) the grid restarts
    from then, so no burst of snapshots follows to catch up."""

    def __init__(self):
        self.next = 0.0            # clock time (s) from which the next snapshot is due

    def due(self, now: float) -> bool:
        """Is a snapshot due at clock time ``now`` (s)?"""
        return now >= self.next

    def published(self, now: float, rate: float) -> None:
        """A snapshot went out at ``now`` (s); the next is due one period (1/``rate`` Hz) on."""
        period = 1.0 / float(rate)
        nxt = self.next + period
        self.next = nxt if nxt > now else now + period


@dataclass
class Command:
    kind: str
    arg: object = None
    future: Future = field(default_factory=Future)


class RunSession:
    """Run control around a ``Protocol``.

    protocol: what to run (or None until ``select``); viewers: Viewer(s) to stream to;
    rate: snapshots per second (Hz; may change while running); sources: name → protocol
    factory for ``select``; autostart: start running as soon as ``serve()`` begins;
    clock: seconds on the session thread (default ``time.perf_counter``): it paces the
    snapshots and measures the run's speed, so a test can inject one and check the schedule
    without depending on how fast the machine is.
    """

    def __init__(self, protocol: Protocol | None = None, viewers=None, rate: float = 10.0,
                 sources: dict | None = None, autostart: bool = False, source_name: str | None = None,
                 clock=None):
        if not (float(rate) > 0):
            raise ValueError("rate must be > 0 (Hz)")
        self.protocol = protocol
        self.viewers = list(viewers) if isinstance(viewers, (list, tuple)) else ([viewers] if viewers else [])
        self.rate = float(rate)
        self.sources = dict(sources or {})
        self.source_name = source_name or (protocol.name if protocol is not None else None)
        self.autostart = autostart
        self.state = "idle"
        self.message = ""
        self.step = 0              # last published step (any thread may read)
        self.sim_time = 0.0
        self.progress = 0.0
        self.rate_measured = float("nan")   # particle-steps per second while running
        self.sim = None            # touch only from the session thread
        self.snapshots = 0
        self.dirty = False         # parameters changed since the last build
        self._q: queue.Queue[Command] = queue.Queue()
        self._capture: Capturer | None = None
        self._thread: threading.Thread | None = None
        self._clock = clock or _time.perf_counter
        self._pacer = Pacer()
        self._steps_per_second = None
        self._run_seconds = 0.0
        self._run_steps = 0
        self._budgeted = False     # inside a "step" command (runs to its end)
        self._state_cv = threading.Condition()
        for v in self.viewers:
            v.session = self

    # ---- commands (any thread) ----------------------------------------------------------
    def submit(self, kind: str, arg=None) -> Future:
        cmd = Command(kind, arg)
        self._q.put(cmd)
        return cmd.future

    def start(self) -> Future:
        return self.submit("start")

    def pause(self) -> Future:
        return self.submit("pause")

    def resume(self) -> Future:
        return self.submit("resume")

    def step_once(self, n: int = 1) -> Future:
        return self.submit("step", int(n))

    def stop(self) -> Future:
        return self.submit("stop")

    def set_params(self, values: dict) -> Future:
        return self.submit("set_params", dict(values))

    def select(self, name: str) -> Future:
        return self.submit("select", name)

    def build(self) -> Future:
        return self.submit("build")

    def call(self, fn) -> Future:
        """Run ``fn(sim)`` on the session thread; the future holds its result."""
        return self.submit("call", fn)

    def quit(self) -> Future:
        return self.submit("quit")

    def wait_state(self, states, timeout: float = 60.0) -> bool:
        """Wait until the state is one of ``states`` (a name or a collection)."""
        want = {states} if isinstance(states, str) else set(states)
        end = _time.perf_counter() + timeout
        with self._state_cv:
            while self.state not in want:
                if self.state == "closed":
                    return False
                left = end - _time.perf_counter()
                if left <= 0:
                    return False
                self._state_cv.wait(min(left, 0.1))
            return True

    # ---- the session thread ------------------------------------------------------------
    def drive(self, script, timeout: float | None = None):
        """Serve on this thread while ``script(session)`` runs on another one (it submits
        commands and watches); quit when it returns. Returns its result or raises its
        exception. This is how tests and notebooks control a run from the Taichi thread."""
        box: dict = {}

        def runner():
            try:
                box["result"] = script(self)
            except BaseException as exc:   # handed back to the caller below
                box["error"] = exc
            finally:
                self.quit()
        t = threading.Thread(target=runner, name="mastic-driver", daemon=True)
        t.start()
        try:
            self.serve()
        finally:
            t.join(timeout)
        if "error" in box:
            raise box["error"]
        return box.get("result")

    def start_thread(self) -> threading.Thread:
        """Run ``serve()`` on a new thread. Taichi's CPU backend only runs on the thread that
        initialised it, so use this only in a process where nothing has used Taichi yet
        (and nothing else will); otherwise serve on the Taichi thread (``serve``/``drive``)."""
        self._thread = threading.Thread(target=self.serve, name="mastic-simulation", daemon=True)
        self._thread.start()
        return self._thread

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def serve(self) -> None:
        """The command loop; returns after ``quit``. Call on the thread that runs Taichi."""
        if self.protocol is not None and self.state == "idle":
            self._guard(self._build)
            if self.autostart and self.state == "ready":
                self._set_state("running")
        while self.state != "closed":
            if self.state == "running":
                self._guard(self._run_chunk)
                self._drain()
            else:
                try:
                    cmd = self._q.get(timeout=0.2)
                except queue.Empty:
                    continue
                self._handle(cmd)

    def _drain(self) -> None:
        while True:
            try:
                cmd = self._q.get_nowait()
            except queue.Empty:
                return
            self._handle(cmd)
            if self.state == "closed":
                return

    def _handle(self, cmd: Command) -> None:
        try:
            result = self._dispatch(cmd)
            cmd.future.set_result(result)
        except Exception as exc:
            if cmd.kind in ("set_params", "select", "call"):
                self.message = f"{cmd.kind}: {exc}"
                self._notify()
            cmd.future.set_exception(exc)

    def _dispatch(self, cmd: Command):
        k, s = cmd.kind, self.state
        if k == "quit":
            self._set_state("closed")
            return None
        if k == "call":
            return cmd.arg(self.sim)
        if k == "select":
            if s in ("running", "paused"):
                raise RuntimeError("stop the run before choosing another scene")
            if cmd.arg not in self.sources:
                raise KeyError(f"unknown source {cmd.arg!r}; known: {', '.join(self.sources)}")
            self.protocol = self.sources[cmd.arg]()
            self.source_name = cmd.arg
            self.dirty = False
            self._guard(self._build)
            return self.state
        if k == "set_params":
            if s in ("running", "paused"):
                raise RuntimeError("parameters can only be edited before a start (stop the run first)")
            if self.protocol is None:
                raise RuntimeError("no scene selected")
            self.protocol.configure(cmd.arg)
            self.dirty = True
            self.message = "parameters changed: Start rebuilds the scene"
            self._notify()
            return self.protocol.config
        if k == "build":
            if s in ("running", "paused"):
                raise RuntimeError("stop the run first")
            self._guard(self._build)
            return self.state
        if k == "start":
            if s == "paused":
                self._set_state("running")
            elif s in ("idle", "finished", "stopped", "error") or self.dirty or (s == "ready" and self.sim is None):
                self._guard(self._build)
                if self.state == "ready":
                    self._set_state("running")
            elif s == "ready":
                self._set_state("running")
            return self.state
        if k == "pause":
            if s == "running":
                self._enter("paused")
            return self.state
        if k == "resume":
            if s == "paused" or (s == "ready" and not self.dirty):
                self._set_state("running")
            return self.state
        if k == "step":
            if s in ("paused", "ready") and self.sim is not None:
                n = max(1, int(cmd.arg or 1))
                left = self.protocol.remaining_steps(self.sim)
                if left is not None:
                    n = min(n, left)
                if n > 0:
                    self._guard(lambda: self._advance(n, budgeted=True))
                if self.state in ("ready", "paused"):
                    self._enter("paused" if not self._finished() else "finished")
                else:
                    self._publish()
            return self.state
        if k == "stop":
            if s in ("running", "paused", "ready"):
                self._enter("stopped")
            return self.state
        raise ValueError(f"unknown command {k!r}")

    def _guard(self, fn) -> None:
        try:
            fn()
        except Exception as exc:
            self.message = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
            self._set_state("error")
            if self.sim is not None and self._capture is not None:
                try:
                    self._publish()
                except Exception:
                    pass

    def _enter(self, state: str) -> None:
        """Publish the snapshot of a new state, then announce the state: whoever waits for
        it finds that snapshot already in the viewers' mailboxes."""
        self._publish(state=state)
        self._set_state(state)

    def _set_state(self, state: str) -> None:
        if self.sim is not None and self.protocol is not None:
            try:
                self.progress = self.protocol.progress(self.sim)
            except Exception:
                pass
        with self._state_cv:
            self.state = state
            self._state_cv.notify_all()
        self._notify()

    def _notify(self) -> None:
        for v in self.viewers:
            try:
                v.session_changed()
            except Exception:
                traceback.print_exc()

    # ---- building, running, publishing ----------------------------------------------
    def _build(self) -> None:
        if self.protocol is None:
            raise RuntimeError("no scene selected")
        self.message = f"building {self.protocol.describe()} …"
        self._notify()
        self.sim = None
        sim = self.protocol.build()
        self.dirty = False
        self._open(sim)
        self._steps_per_second = None
        self._run_seconds = 0.0
        self._run_steps = 0
        self.rate_measured = float("nan")
        self._enter("ready")

    def _open(self, sim) -> None:
        """Show ``sim``: its scene to the viewers, snapshots from it from now on."""
        self.sim = sim
        self._capture = Capturer(sim, self.protocol.extras)
        info = scene_info(sim, title=self.protocol.describe(), curves=self.protocol.curves(sim),
                          total_steps=self.protocol.remaining_steps(sim), extras=self.protocol.extras(sim),
                          curve_x=self.protocol.curve_axes(sim))
        for v in self.viewers:
            v.open(info)
        self.message = self.protocol.describe()

    def _finished(self) -> bool:
        left = self.protocol.remaining_steps(self.sim)
        return left is not None and left <= 0

    def _run_chunk(self) -> None:
        sim = self.sim
        if self._finished():
            self._finish()
            return
        sps = self._steps_per_second
        chunk = 20 if sps is None else max(1, int(sps))          # about one second per chunk
        left = self.protocol.remaining_steps(sim)
        if left is not None:
            chunk = min(chunk, left)
        self._advance(chunk)
        if self._finished() and self.state == "running":
            self._finish()

    def _finish(self) -> None:
        # the step count is final before anyone woken by the state change reads it
        self.step = self.sim.step_count
        self.sim_time = self.sim.time
        self._enter("finished")

    def _advance(self, n: int, budgeted: bool = False) -> None:
        sim = self.sim
        sps = self._steps_per_second
        # a callback about every 5 ms of simulation (and at least one per publish period)
        every = 1 if sps is None else max(1, min(int(sps * 0.005), int(sps / (4 * self.rate)) or 1))
        start_step = sim.step_count
        t0 = self._clock()
        self._budgeted = budgeted
        self.protocol.advance(sim, n, callback=self._tick, callback_every=every)
        dt = self._clock() - t0
        done = sim.step_count - start_step
        nxt = getattr(self.protocol, "sim", None)
        if nxt is not None and nxt is not sim:
            # the protocol went on in a simulation of its own (the next test of a series):
            # the last snapshot of this one, then the viewers switch to the new scene
            self._publish()
            self._open(nxt)
        if done > 0 and dt > 0:
            self._run_seconds += dt
            self._run_steps += done
            # first chunks include kernel compilation: weight the latest chunk most
            cur = done / dt
            self._steps_per_second = cur if sps is None else 0.5 * sps + 0.5 * cur
            self.rate_measured = sim.model.n_balls * self._run_steps / self._run_seconds

    def _tick(self, sim) -> bool:
        now = self._clock()
        if self._pacer.due(now):
            self._publish(now)
        # stop the chunk when a command waits (not during a "step": it runs to its end)
        return (not self._budgeted) and not self._q.empty()

    def _publish(self, now: float | None = None, state: str | None = None) -> None:
        if self.sim is None or self._capture is None:
            return
        self._pacer.published(self._clock() if now is None else now, self.rate)
        sim = self.sim
        left = self.protocol.remaining_steps(sim)
        total = None if left is None else sim.step_count + left
        snap = self._capture(state=state or self.state, message=self.message, done=sim.step_count, total=total,
                             rate=self.rate_measured)
        self.step = snap.step
        self.sim_time = snap.time
        self.progress = self.protocol.progress(sim)
        self.snapshots += 1
        for v in self.viewers:
            v.publish(snap)

    # ---- bookkeeping -----------------------------------------------------------------
    def capture_seconds(self) -> float:
        """Time the simulation thread spent taking snapshots (s)."""
        return self._capture.seconds if self._capture is not None else 0.0
