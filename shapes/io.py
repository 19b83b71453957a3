"""Reading closed triangle meshes (STL, OBJ, PLY) and writing outputs atomically.

Mesh files carry no units; vertices are taken as metres unless a ``scale`` factor is given
(``scale=0.001`` for a file drawn in millimetres).  Anything unusable (missing, empty,
corrupt, not a triangle mesh, open, inconsistently wound) raises :class:`ShapeError` with
one line ``"<file>: <what is wrong>"``.  Writes go to a temporary file in the destination
folder and are moved into place with ``os.replace``, so a reader never sees half a file and
a failed write leaves nothing behind.
"""

from __future__ import annotations

import io as _io
import os
import warnings
from pathlib import Path
from typing import Mapping

import numpy as np
import trimesh

from dem import atomic

from .errors import ShapeError

MESH_SUFFIXES = (".stl", ".obj", ".ply")


def _parse(path: Path, data: bytes) -> trimesh.Trimesh:
    """Parse bytes into one Trimesh or raise ShapeError (no validation of closedness)."""
    kind = path.suffix.lower().lstrip(".")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            geometry = trimesh.load(_io.BytesIO(data), file_type=kind, process=True)
    except Exception as exc:  # trimesh raises many types for corrupt input
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ShapeError(f"{path}: cannot be read as {kind.upper()} ({reason})") from None
    if isinstance(geometry, trimesh.Scene):
        meshes = [g for g in geometry.dump() if isinstance(g, trimesh.Trimesh)]
        if not meshes:
            raise ShapeError(f"{path}: no triangles found (not a valid {kind.upper()} file?)")
        geometry = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    if not isinstance(geometry, trimesh.Trimesh):
        raise ShapeError(f"{path}: is not a triangle mesh (found {type(geometry).__name__})")
    return geometry


def _edge_problems(mesh: trimesh.Trimesh) -> tuple[int, int]:
    """(boundary edges, non-manifold edges) of a mesh."""
    _, counts = np.unique(np.asarray(mesh.edges_sorted), axis=0, return_counts=True)
    return int(np.sum(counts == 1)), int(np.sum(counts > 2))


def validate_closed(mesh: trimesh.Trimesh, name: str = "mesh") -> trimesh.Trimesh:
    """Check that ``mesh`` is a single closed, consistently wound body with positive volume.

    Returns the mesh (inverted in place if it was inside out); raises :class:`ShapeError`
    naming ``name`` otherwise.
    """
    if len(mesh.faces) == 0:
        raise ShapeError(f"{name}: contains no triangles (empty or unreadable file)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ShapeError(f"{name}: has non-finite vertex coordinates")
    if not mesh.is_watertight:
        boundary, nonmanifold = _edge_problems(mesh)
        raise ShapeError(
            f"{name}: mesh is not watertight ({boundary} open edges, {nonmanifold} non-manifold edges)"
        )
    if not mesh.is_winding_consistent:
        raise ShapeError(f"{name}: faces are not consistently oriented")
    bodies = int(mesh.body_count)
    if bodies != 1:
        raise ShapeError(f"{name}: contains {bodies} separate bodies; give one particle per file")
    volume = float(mesh.volume)
    if volume < 0.0:
        mesh.invert()
        volume = -volume
    if not volume > 0.0:
        raise ShapeError(f"{name}: mesh encloses no volume")
    return mesh


def load_mesh(path: str | os.PathLike, scale: float = 1.0) -> trimesh.Trimesh:
    """Load a closed triangle mesh from an STL, OBJ or PLY file; vertices multiplied by
    ``scale`` to give metres.  Raises :class:`ShapeError` with one line naming the file."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ShapeError(f"{path}: unsupported format {path.suffix or '(none)'!r}; use .stl, .obj or .ply")
    if not (scale > 0.0 and np.isfinite(scale)):
        raise ShapeError(f"{path}: scale {scale!r} is not allowed; need a positive factor")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ShapeError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ShapeError(f"{path}: is a folder, not a mesh file") from None
    except OSError as exc:
        raise ShapeError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not data.strip():
        raise ShapeError(f"{path}: file is empty")
    mesh = _parse(path, data)
    if scale != 1.0:
        mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices) * scale, faces=mesh.faces, process=False)
    return validate_closed(mesh, str(path))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + ``os.replace``, umask mode)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ShapeError(f"{path}: folder {folder} does not exist")
    atomic.write_bytes(path, data)
    return path


def save_stl(mesh: trimesh.Trimesh, path: str | os.PathLike) -> Path:
    """Write ``mesh`` (vertices in m) as a binary STL file, atomically."""
    data = trimesh.exchange.stl.export_stl(mesh)
    return atomic_write_bytes(path, data)


def save_npz(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> Path:
    """Write plain (non-object) numpy arrays to an uncompressed ``.npz`` file, atomically.
    Object arrays are refused so the file loads with ``allow_pickle=False``."""
    clean = {}
    for key, value in arrays.items():
        value = np.asarray(value)
        if value.dtype == object:
            raise ShapeError(f"{path}: array {key!r} has object dtype and would need pickling")
        clean[key] = value
    buffer = _io.BytesIO()
    np.savez(buffer, **clean)
    return atomic_write_bytes(path, buffer.getvalue())
