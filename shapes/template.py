"""Clump templates: spheres that fill a shape, with the exact shape's mass properties.

A :class:`ClumpTemplate` lives in the principal frame of the *true* shape: the centroid is
the origin and the principal axes of inertia are x, y, z (moments ascending).  Its mass
properties come from the exact shape, never from the overlapping spheres; the spheres are
only the contact geometry.  ``centroid`` and ``principal_axes`` say where that frame sat in
the original mesh: ``x_original = centroid + principal_axes @ x_template``.

Templates are saved as plain ``.npz`` files (no pickles; ``np.load(allow_pickle=False)``),
written atomically.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import trimesh

from .errors import ShapeError
from .io import save_npz

FORMAT = "mastic-clump-template"
VERSION = 1


@dataclass(frozen=True, eq=False)
class FillReport:
    """How well the spheres approximate the true shape (relative values are fractions).

    * ``volume_error``: (V_true - V_union) / V_true (>= 0: inscribed spheres).
    * ``inertia_error``: (I_true_k - I_union_k) / I_true_k for the sorted principal moments
      of the union as a uniform body; ``inertia_error_max`` the largest magnitude.
    * ``centroid_offset``: |centroid of the union| / d_eq.
    * ``hausdorff_forward``: max over the true surface of the distance to the union, / d_eq.
    * ``hausdorff_reverse``: max over the union surface of the distance to the true
      surface, / d_eq.
    * ``union_volume`` (m^3) with ``union_volume_uncertainty`` (m^3) of its estimate,
      ``equivalent_diameter`` d_eq (m) of the true shape.
    """

    n_spheres: int
    volume_error: float
    inertia_error: np.ndarray
    inertia_error_max: float
    centroid_offset: float
    hausdorff_forward: float
    hausdorff_reverse: float
    union_volume: float
    union_volume_uncertainty: float
    equivalent_diameter: float

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = [float(v) for v in value] if isinstance(value, np.ndarray) else (
                int(value) if f.name == "n_spheres" else float(value))
        return out

    def format(self) -> str:
        """Human-readable multi-line summary."""
        ie = ", ".join(f"{100 * v:+.2f} %" for v in self.inertia_error)
        return "\n".join([
            f"spheres                 {self.n_spheres}",
            f"volume error            {100 * self.volume_error:.2f} %  "
            f"(union {self.union_volume:.6g} m^3 +- {self.union_volume_uncertainty:.2g})",
            f"principal inertia error {ie}  (max {100 * self.inertia_error_max:.2f} %)",
            f"centroid offset         {100 * self.centroid_offset:.3f} % of d_eq",
            f"surface deviation       true->spheres {100 * self.hausdorff_forward:.2f} % of d_eq, "
            f"spheres->true {100 * self.hausdorff_reverse:.2f} % of d_eq",
            f"equivalent diameter     {self.equivalent_diameter:.6g} m",
        ])


@dataclass(frozen=True, eq=False)
class ClumpTemplate:
    """Rigid clump: spheres (centres in m, radii in m) in the principal frame of the true
    shape, exact mass properties per unit density (volume m^3, principal moments m^5 about
    x, y, z), the original-frame centroid (m) and principal axes (columns), the true-shape
    triangle mesh in the template frame (for a viewer), the fill report and a source label."""

    centres: np.ndarray
    radii: np.ndarray
    volume: float
    centroid: np.ndarray
    principal_moments: np.ndarray
    principal_axes: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    report: FillReport
    source: str = ""

    @property
    def n_spheres(self) -> int:
        """Number of spheres."""
        return int(len(self.radii))

    def mass(self, density: float) -> float:
        """Mass (kg) of the true shape at ``density`` (kg/m^3)."""
        return float(density) * self.volume

    def inertia(self, density: float) -> np.ndarray:
        """Principal moments (kg m^2) about x, y, z at ``density`` (kg/m^3)."""
        return float(density) * np.asarray(self.principal_moments)

    def mesh(self) -> trimesh.Trimesh:
        """The true shape as a trimesh in the template frame (m)."""
        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the template to a ``.npz`` file atomically (no pickled objects)."""
        arrays = {
            "format": np.array(FORMAT),
            "version": np.array(VERSION),
            "source": np.array(str(self.source)),
            "centres": np.asarray(self.centres, float),
            "radii": np.asarray(self.radii, float),
            "volume": np.array(float(self.volume)),
            "centroid": np.asarray(self.centroid, float),
            "principal_moments": np.asarray(self.principal_moments, float),
            "principal_axes": np.asarray(self.principal_axes, float),
            "vertices": np.asarray(self.vertices, float),
            "faces": np.asarray(self.faces, np.int64),
        }
        for f in fields(FillReport):
            arrays["report_" + f.name] = np.asarray(getattr(self.report, f.name))
        return save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ClumpTemplate":
        """Read a template written by :meth:`save`; :class:`ShapeError` naming the file if
        it is missing, corrupt or not a template."""
        path = Path(path)
        try:
            # our own handle: np.load leaks its own when the file is not a zip (a cut one)
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
                required = ["format", "version", "centres", "radii", "volume", "vertices", "faces"]
                missing = [k for k in required if k not in data.files]
                if missing or str(data["format"]) != FORMAT:
                    raise ShapeError(f"{path}: not a Mastic clump template")
                if int(data["version"]) > VERSION:
                    raise ShapeError(f"{path}: template version {int(data['version'])} is newer than {VERSION}")
                report = FillReport(**{
                    f.name: (np.array(data["report_" + f.name]) if f.name == "inertia_error"
                             else data["report_" + f.name].item())
                    for f in fields(FillReport)
                })
                return cls(
                    centres=np.array(data["centres"]), radii=np.array(data["radii"]),
                    volume=float(data["volume"]), centroid=np.array(data["centroid"]),
                    principal_moments=np.array(data["principal_moments"]),
                    principal_axes=np.array(data["principal_axes"]),
                    vertices=np.array(data["vertices"]), faces=np.array(data["faces"]),
                    report=report, source=str(data["source"]),
                )
        except ShapeError:
            raise
        except FileNotFoundError:
            raise ShapeError(f"{path}: no such file") from None
        except KeyError:
            raise ShapeError(f"{path}: incomplete Mastic clump template (missing arrays)") from None
        except Exception as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise ShapeError(f"{path}: cannot be read as a clump template ({reason})") from None
