"""Exports of runs to the formats other tools read (``app.export.vtk``: VTK for ParaView)."""
