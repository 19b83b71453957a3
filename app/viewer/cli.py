"""``mastic view``: watch a run live in a browser.

  mastic view                      the built-in demo (2000 spheres poured into a cylinder);
                                   the run starts when the first browser opens the page
  mastic view SCENE.toml           a scene file
  mastic view triaxial [CONFIG]    the virtual triaxial test of a `mastic run triaxial` config
                                   (default: the embedded one), test after test, with σ1 − σ3
                                   and σ3 against εa live in the plot panel
  mastic view pile [CONFIG]        the segregation pile test of a `mastic run pile` config,
                                   coloured by size fraction, the segregation history plotted
  mastic view --play RUN.viser     play a recording back (viser's static client)

The viewer binds to 127.0.0.1 unless ``--host`` says otherwise (with a warning) and prints
the address it actually got. ``--headless-steps N`` runs N steps without a browser (null
backend, or a recording with ``--record``) and exits — for CI and scripts.

Hook into the main CLI with ``add_subcommand(subparsers)``; ``python -m app.viewer`` runs
the same command standalone.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings


PRIORITIES = {"idle": 20, "low": 10, "normal": 0}


def configure_parser(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("scene", nargs="?", help="scene file (TOML), or triaxial, or pile; default: the built-in demo")
    p.add_argument("config", nargs="?", help="with triaxial or pile: its config (TOML; default: the embedded one)")
    p.add_argument("--demo", action="store_true", help="run the built-in demo (the default without SCENE)")
    p.add_argument("--balls", type=int, default=2000, help="demo: number of spheres (default 2000)")
    p.add_argument("--duration", type=float, default=None, help="simulated time in s (demo default 0.5)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; another address lets others control the run)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if busy)")
    p.add_argument("--rate", type=float, default=10.0, help="viewer updates per second (default 10 Hz)")
    p.add_argument("--record", metavar="FILE.viser", help="record the run to a .viser file (saved on exit)")
    p.add_argument("--headless-steps", type=int, metavar="N", help="run N steps without a browser, then exit")
    p.add_argument("--paused", action="store_true", help="build the scene but wait for Start")
    p.add_argument("--start-now", action="store_true",
                   help="start the run at once (default: when the first browser connects)")
    p.add_argument("--viewer-priority", choices=list(PRIORITIES), default="idle",
                   help="CPU priority of the viewer's threads: idle (default; the simulation first, fewer "
                        "frames when it uses every core), low or normal (steadier frames, slower simulation)")
    p.add_argument("--color-by", default="material", help="initial colouring (material, size fraction, speed, "
                                                           "displacement, stress, broken bonds)")
    p.add_argument("--play", metavar="FILE.viser", help="play a recording back instead of running")
    p.add_argument("--export-html", metavar="OUT.html", help="with --play: write a self-contained HTML player and exit")
    p.set_defaults(func=run)
    return p


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``view`` on the main CLI's subparsers."""
    p = subparsers.add_parser("view", help="watch a run live in a browser (viser)",
                              description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n")[1],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    return configure_parser(p)


def _protocol(args):
    from .protocol import DemoProtocol, SceneFileProtocol
    if args.scene == "triaxial" and not args.demo and not os.path.isfile(args.scene):
        from .triaxial import TriaxialProtocol
        return TriaxialProtocol(args.config), "triaxial"
    if args.scene == "pile" and not args.demo and not os.path.isfile(args.scene):
        from .pile import PileProtocol
        return PileProtocol(args.config), "pile"
    if args.config is not None:
        from dem.errors import ConfigError
        raise ConfigError("config", args.config, "only `mastic view triaxial|pile CONFIG` takes a second argument")
    if args.scene and not args.demo:
        proto = SceneFileProtocol(args.scene)
        if args.duration is not None:
            if "duration" in proto.config:
                proto.configure({"duration": args.duration})
            else:
                from dem.errors import ConfigError
                raise ConfigError("--duration", args.duration, "this scene file counts steps; edit steps in the viewer")
        return proto, os.path.basename(args.scene)
    over = {"balls": args.balls}
    if args.duration is not None:
        over["duration"] = args.duration
    return DemoProtocol(**over), "demo"


def _term_is_interrupt() -> None:
    """SIGTERM ends the viewer like Ctrl-C (recording saved, server closed)."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return

    def handler(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, handler)


def _say(text: str) -> None:
    print(text, flush=True)


def run(args) -> int:
    from dem.errors import ConfigError
    if args.rate is not None and not args.rate > 0:
        raise ConfigError("--rate", args.rate, "must be > 0 (Hz)")
    if args.play:
        return _play(args)
    from .frame import COLOR_MODES, DisplayOptions
    if args.color_by not in COLOR_MODES:
        raise ConfigError("--color-by", args.color_by, "allowed: " + ", ".join(COLOR_MODES))
    from .protocol import sources
    from .session import RunSession
    proto, name = _protocol(args)
    srcs = sources(args.scene if not args.demo and name not in ("triaxial", "pile") else None)
    if name in ("triaxial", "pile"):
        srcs[name] = lambda: proto
    # the pile's segregation is what one watches: coloured by size unless asked otherwise
    color_by = "size fraction" if name == "pile" and args.color_by == "material" else args.color_by
    opts = DisplayOptions(color_by=color_by)
    if args.headless_steps is not None:
        return _headless(args, proto, name, srcs, opts)
    from .viser_backend import ViserViewer
    with warnings.catch_warnings():
        warnings.simplefilter("always", RuntimeWarning)
        viewer = ViserViewer(host=args.host, port=args.port, options=opts, record=args.record,
                             nice=PRIORITIES[args.viewer_priority])
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"mastic view: warning: listening on {args.host}; anyone who can reach it can control the run",
              file=sys.stderr, flush=True)
    _say(f"Mastic viewer: {viewer.url}  (open it in a browser; Ctrl-C to quit)")
    session = RunSession(proto, [viewer], rate=args.rate, sources=srcs, autostart=args.start_now and not args.paused,
                         source_name=name)
    if args.paused:
        print("mastic view: press Start in the page to run the scene", file=sys.stderr, flush=True)
    elif not args.start_now:
        viewer.start_on_first_client()
        print("mastic view: the run starts when a browser opens the page (--start-now: at once)",
              file=sys.stderr, flush=True)
    _term_is_interrupt()
    try:
        session.serve()
    except KeyboardInterrupt:
        pass
    finally:
        if args.record:
            path = viewer.stop_recording(args.record)
            if path:
                _say(f"recording saved: {path}")
        viewer.close()
    return 0


def _headless(args, proto, name, srcs, opts) -> int:
    from .base import NullViewer
    from .session import RunSession
    viewers = [NullViewer(opts, nice=PRIORITIES[args.viewer_priority])]
    rec = None
    if args.record:
        from .viser_backend import ViserViewer
        rec = ViserViewer(host="127.0.0.1", port=args.port, options=opts, gui=False, record=args.record,
                          nice=PRIORITIES[args.viewer_priority])
        viewers.append(rec)
    session = RunSession(proto, viewers, rate=args.rate, sources=srcs, source_name=name)
    session.submit("step", int(args.headless_steps))
    session.submit("quit")
    t0 = time.perf_counter()
    session.serve()
    wall = time.perf_counter() - t0
    for v in viewers:
        v.wait_drawn(timeout=30)
    null = viewers[0]
    if session.state == "error" or (session.message and session.message.startswith(("NumericalError", "ConfigError"))):
        print(f"mastic view: error: {session.message}", file=sys.stderr)
    _say(f"{session.step} steps of {proto.describe()} in {wall:.3g} s; {len(null.received)} snapshots "
         f"at {args.rate:g} Hz, {null.frames_drawn} frames composed; "
         f"{session.rate_measured:.3g} particle-steps/s")
    if rec is not None:
        path = rec.stop_recording(args.record)
        rec.close()
        _say(f"recording saved: {path}")
    null.close()
    return 1 if session.state == "error" else 0


def _play(args) -> int:
    from . import recording
    from dem.errors import ConfigError
    if not os.path.isfile(args.play):
        raise ConfigError("--play", args.play, "file not found")
    try:
        rec = recording.load(args.play)
    except ValueError as exc:
        raise ConfigError("--play", args.play, str(exc)) from None
    if args.export_html:
        out = recording.export_html(args.play, args.export_html)
        _say(f"{out}: self-contained player ({rec.duration:.3g} s, {len(rec.messages)} messages)")
        return 0
    player = recording.play(args.play, args.host, args.port)
    _say(f"Mastic recording ({rec.duration:.3g} s): {player.url}  (Ctrl-C to quit)")
    _term_is_interrupt()
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        player.close()
    return 0


def main(argv=None) -> int:
    from app.cli import dispatch
    p = configure_parser(argparse.ArgumentParser(prog="mastic view", description=__doc__.split("\n\n")[0]))
    return dispatch(p.parse_args(argv))
