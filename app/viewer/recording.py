""".viser recordings: write, read back, play in viser's static client, export to HTML.

A recording is what the viewer drew, frame by frame with the wall-clock gaps between
frames (viser's ``StateSerializer`` format: zstd-compressed msgpack). It plays back in a
browser without Python in two ways:

* ``export_html(rec, out.html)``: one self-contained HTML file (viser's client with the
  recording embedded); open it from disk;
* viser's static client (``viser-build-client --out-dir DIR``, or ``static_client(DIR)``
  here) served by any static web server, at ``index.html?playbackPath=<file>.viser``.

``play(rec)`` does the latter from Python (``mastic view --play FILE.viser``), and
``load(rec)`` reads a recording back (duration, messages, the scene nodes it creates).
"""
from __future__ import annotations

import base64
import functools
import http.server
import os
import shutil
import tempfile
import threading
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path


def client_index() -> Path:
    """viser's built client (a single index.html)."""
    import viser
    return Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


def write_atomic(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, creating its folder."""
    from dem import atomic
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    atomic.write_bytes(path, data)


@dataclass
class Recording:
    """A recording read back: its length (s), viser version, messages (time, dict) and the
    number of messages of each type."""
    path: str
    duration: float
    viser_version: str
    messages: list = field(repr=False, default_factory=list)
    counts: Counter = field(default_factory=Counter)

    @property
    def node_names(self) -> set[str]:
        """Scene nodes the recording creates."""
        return {m.get("name") for _, m in self.messages if isinstance(m, dict) and "name" in m and "props" in m}

    def frame_times(self) -> list[float]:
        """Distinct times at which messages were recorded (one per drawn frame)."""
        return sorted({float(t) for t, _ in self.messages})


def load(path: str) -> Recording:
    """Read a .viser recording (ValueError if it is not one)."""
    import msgspec
    import zstandard
    raw = Path(path).read_bytes()
    if len(raw) < 16:
        raise ValueError(f"{path}: not a .viser recording (too short)")
    size = int.from_bytes(raw[:8], "little")
    try:
        inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=size)
    except zstandard.ZstdError as exc:
        raise ValueError(f"{path}: not a .viser recording, or a truncated one ({exc})") from None
    n = int.from_bytes(inner[:8], "little")
    try:
        meta = msgspec.msgpack.decode(inner[8:8 + n])
        msgs = [(float(t), m) for t, m in meta["messages"]]
        duration, version = float(meta["durationSeconds"]), str(meta.get("viserVersion", ""))
    except (msgspec.DecodeError, KeyError, TypeError, ValueError, AttributeError):
        # decoded, but not viser's recording layout (another program's zstd file, or a
        # recording of a viser whose format differs)
        raise ValueError(f"{path}: not a .viser recording (no messages and duration inside)") from None
    older = _older_major(version)
    if older:
        raise ValueError(f"{path}: recorded with viser {version}, older than this viewer's {older}, "
                         "whose client plays another message format; record it again")
    counts = Counter(m.get("type", "?") if isinstance(m, dict) else "?" for _, m in msgs)
    return Recording(str(path), duration, version, msgs, counts)


def _older_major(version: str) -> str | None:
    """The installed viser's version when ``version`` (a recording's) is of an older major
    release (its messages changed between major releases), else None; an unknown version
    (none recorded, or not numbers) is not refused."""
    import viser
    try:
        mine, theirs = int(str(viser.__version__).split(".")[0]), int(version.split(".")[0])
    except (ValueError, AttributeError):
        return None
    return str(viser.__version__) if theirs < mine else None


def recording_html(path: str, dark_mode: bool = False) -> str:
    """Self-contained HTML (viser's client with the recording embedded)."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    page = client_index().read_text()
    inject = (f'<script>window.__VISER_EMBED_DATA__="{data}";'
              f'window.__VISER_EMBED_CONFIG__={{darkMode:{"true" if dark_mode else "false"}}};</script>')
    head = page.index("</head>")
    return page[:head] + inject + page[head:]


def export_html(path: str, out: str, dark_mode: bool = False) -> str:
    """Write ``recording_html(path)`` to ``out``; returns the absolute path."""
    write_atomic(out, recording_html(path, dark_mode).encode("utf-8"))
    return os.path.abspath(out)


def static_client(out_dir: str) -> str:
    """Copy viser's static client (index.html) to ``out_dir`` (like ``viser-build-client``)."""
    os.makedirs(out_dir, exist_ok=True)
    shutil.copyfile(client_index(), os.path.join(out_dir, "index.html"))
    return os.path.join(out_dir, "index.html")


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


class Player:
    """A static web server for one recording: ``url`` plays it, ``close()`` stops it."""

    def __init__(self, path: str, host: str = "127.0.0.1", port: int = 0):
        self.dir = tempfile.mkdtemp(prefix="mastic-play-")
        static_client(self.dir)
        name = "recording.viser"
        shutil.copyfile(path, os.path.join(self.dir, name))
        handler = functools.partial(_Quiet, directory=self.dir)
        self.server = http.server.ThreadingHTTPServer((host, int(port)), handler)
        self.thread = threading.Thread(target=self.server.serve_forever, name="mastic-play", daemon=True)
        self.thread.start()
        h, p = self.server.server_address[:2]
        self.url = f"http://{h}:{p}/index.html?playbackPath={name}"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def play(path: str, host: str = "127.0.0.1", port: int = 0) -> Player:
    """Serve viser's static client and the recording (daemon thread) until ``close()``."""
    return Player(path, host, port)
