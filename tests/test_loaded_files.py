"""Loaded files carry a format and version check: a specimen, a checkpoint, a clump
template, a mesh and a recording cut short at random places (numpy's generator, seed 19),
or of a foreign or older format, is refused with one line on stderr (exit code 2) naming
the file, before Taichi starts, and nothing is written. Each file kind is cut at 12 places
spread over its whole length (one in each twelfth, so the header, the middle and the last
bytes are all hit)."""
import json
import os
import zipfile

import msgspec
import numpy as np
import pytest
import zstandard

from app.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TEMPLATE = os.path.join(ROOT, "assets", "templates", "stone_20v_d10mm.npz")
MESH = os.path.join(ROOT, "assets", "meshes", "polyhedron_20v_d10mm.stl")
CUTS = 12


def cuts(size: int, rng) -> list[int]:
    """One random length in each of CUTS equal slices of [0, size)."""
    edges = np.linspace(0, size, CUTS + 1).astype(int)
    return [int(rng.integers(lo, max(hi, lo + 1))) for lo, hi in zip(edges[:-1], edges[1:])]


def truncated(src: str, folder, rng):
    """Copies of ``src`` cut short, as (length, path)."""
    with open(src, "rb") as fh:
        raw = fh.read()
    for n in cuts(len(raw), rng):
        path = folder / f"cut{n}{os.path.splitext(src)[1]}"
        path.write_bytes(raw[:n])
        yield n, path


def refused(argv, capsys, words=()) -> str:
    """Run the command line; it must exit 2 with one stderr line (no traceback)."""
    assert main(argv) == 2, argv
    captured = capsys.readouterr()
    err = captured.err
    assert err.startswith("mastic: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    return err


SCENE = """
[simulation]
steps = 10
[[materials]]
name = "stone"
[[balls]]
radius = 0.005
position = [0.0, 0.0, 0.02]
[[walls]]
type = "plane"
name = "floor"
normal = [0.0, 0.0, 1.0]
"""


def scene_with(tmp_path, extra: str) -> str:
    path = tmp_path / "scene.toml"
    path.write_text(SCENE + extra)
    return str(path)


def test_cut_clump_templates_are_refused(tmp_path, capsys):
    rng = np.random.default_rng(19)
    for n, path in truncated(TEMPLATE, tmp_path, rng):
        scene = scene_with(tmp_path, f'[[clumps]]\ntemplate = "{path}"\nposition = [0.0, 0.03, 0.02]\n')
        refused(["run", scene, "--out", str(tmp_path / "out"), "--quiet"], capsys, ("clumps[0].template", str(path)))
    # a newer template (written by a later Mastic) and a foreign .npz
    with np.load(TEMPLATE) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(tmp_path / "newer.npz", **{**arrays, "version": np.array(99)})
    np.savez(tmp_path / "foreign.npz", centres=np.zeros((1, 3)))
    for name, words in (("newer.npz", "newer"), ("foreign.npz", "not a Mastic clump template")):
        scene = scene_with(tmp_path, f'[[clumps]]\ntemplate = "{tmp_path / name}"\nposition = [0.0, 0.03, 0.02]\n')
        refused(["run", scene, "--out", str(tmp_path / "out"), "--quiet"], capsys, (words,))
    assert not (tmp_path / "out").exists()


def test_cut_meshes_are_refused(tmp_path, capsys):
    rng = np.random.default_rng(19)
    for n, path in truncated(MESH, tmp_path, rng):
        scene = scene_with(tmp_path, f'[[walls]]\ntype = "mesh"\nname = "lid"\nfile = "{path}"\nscale = 1e-3\n')
        refused(["run", scene, "--out", str(tmp_path / "out"), "--quiet"], capsys, ("walls[1].file",))
    assert not (tmp_path / "out").exists()


def specimen_data():
    from protocols.specimen import FORMAT, FORMAT_VERSION
    rng = np.random.default_rng(5)
    return {"header": {"format": FORMAT, "format_version": FORMAT_VERSION, "mastic": {"model": "none"}},
            "position": rng.random((40, 3)) * 0.05, "radius": np.full(40, 0.002)}


def test_cut_specimens_are_refused(tmp_path, capsys):
    from protocols.specimen import FORMAT_VERSION, load_specimen, write_specimen
    good = tmp_path / "specimen.npz"
    write_specimen(str(good), specimen_data())
    assert len(load_specimen(str(good))["radius"]) == 40         # the uncut file reads
    rng = np.random.default_rng(19)
    for n, path in truncated(str(good), tmp_path, rng):
        cfg = tmp_path / "triaxial.toml"
        cfg.write_text(f'[specimen]\nfile = "{path}"\n')
        refused(["run", "triaxial", str(cfg), "--out", str(tmp_path / "out"), "--quiet"], capsys,
                ("specimen = ", str(path)))
    older = specimen_data()
    older["header"]["format_version"] = FORMAT_VERSION - 1
    write_specimen(str(tmp_path / "older.npz"), older)
    np.savez(tmp_path / "foreign.npz", position=np.zeros((2, 3)))
    for name, words in (("older.npz", f"format_version is {FORMAT_VERSION - 1}"), ("foreign.npz", "no header")):
        cfg = tmp_path / "triaxial.toml"
        cfg.write_text(f'[specimen]\nfile = "{tmp_path / name}"\n')
        refused(["run", "triaxial", str(cfg), "--out", str(tmp_path / "out"), "--quiet"], capsys, (words,))
    assert not (tmp_path / "out").exists()


def checkpoint_arrays(version=1):
    from dem.checkpoint import CHECKPOINT_KEYS
    arrays = {k: np.array(0) for k in CHECKPOINT_KEYS}
    arrays.update(meta_version=np.array(version), meta_fingerprint=np.array("0123456789abcdef"),
                  meta_history=np.zeros((3, 2)), meta_history_columns=np.array(["step", "time"]),
                  position=np.random.default_rng(2).random((200, 3)))
    return arrays


def test_cut_checkpoints_are_refused_before_taichi_starts(tmp_path, capsys):
    from dem.checkpoint import CHECKPOINT_VERSION, read_checkpoint
    from dem.simulation import write_npz_atomic
    good = tmp_path / "checkpoint.npz"
    write_npz_atomic(str(good), checkpoint_arrays())
    assert int(read_checkpoint(str(good))["meta_version"]) == CHECKPOINT_VERSION    # the uncut file reads
    scene = scene_with(tmp_path, "")
    rng = np.random.default_rng(19)
    for n, path in truncated(str(good), tmp_path, rng):
        refused(["run", scene, "--out", str(tmp_path / "out"), "--quiet", "--resume", str(path)], capsys,
                ("checkpoint = ", str(path)))
    write_npz_atomic(str(tmp_path / "older.npz"), checkpoint_arrays(version=CHECKPOINT_VERSION - 1))
    np.savez(tmp_path / "foreign.npz", position=np.zeros((2, 3)))
    with zipfile.ZipFile(tmp_path / "notnpy.npz", "w") as z:
        z.writestr("meta_version.npy", b"not an array")
    for name, words in (("older.npz", "written by an older Mastic"), ("foreign.npz", "no meta_version"),
                        ("notnpy.npz", "not a Mastic checkpoint")):
        refused(["run", scene, "--out", str(tmp_path / "out"), "--quiet", "--resume", str(tmp_path / name)],
                capsys, (words,))
    assert not (tmp_path / "out").exists()


def recording_bytes(version: str = "1.0") -> bytes:
    """A recording in viser's layout: uncompressed size, then zstd of (meta length, msgpack meta)."""
    meta = msgspec.msgpack.encode({"durationSeconds": 1.5, "viserVersion": version,
                                   "messages": [[0.1 * k, {"type": "SceneNodeMessage", "name": f"/n{k}",
                                                           "props": {}}] for k in range(60)]})
    inner = len(meta).to_bytes(8, "little") + meta
    return len(inner).to_bytes(8, "little") + zstandard.ZstdCompressor().compress(inner)


def test_cut_recordings_are_refused(tmp_path, capsys):
    from app.viewer import recording
    good = tmp_path / "run.viser"
    good.write_bytes(recording_bytes())
    assert len(recording.load(str(good)).messages) == 60          # the uncut file reads
    rng = np.random.default_rng(19)
    for n, path in truncated(str(good), tmp_path, rng):
        refused(["view", "--play", str(path)], capsys, ("--play = ", "not a .viser recording"))
    foreign = tmp_path / "foreign.viser"
    inner = json.dumps({"hello": 1}).encode()
    foreign.write_bytes(len(inner).to_bytes(8, "little") + zstandard.ZstdCompressor().compress(inner))
    refused(["view", "--play", str(foreign)], capsys, ("not a .viser recording",))
    older = tmp_path / "older.viser"
    older.write_bytes(recording_bytes(version="0.2.7"))          # viser 1.x plays another format
    refused(["view", "--play", str(older)], capsys, ("recorded with viser 0.2.7, older than",))


def test_the_shared_npz_reader_never_unpickles(tmp_path):
    """A .npz holding an object array (which needs pickle) is refused, not loaded."""
    from dem.errors import ConfigError
    from dem.npzfile import read_npz
    np.savez(tmp_path / "obj.npz", x=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ConfigError, match="not a Mastic specimen file"):
        read_npz(tmp_path / "obj.npz", "specimen", "specimen file", "expected a specimen")
