"""A picture of a run's VTK frames, drawn offscreen by VTK (the library ParaView is built on)
as a ParaView pipeline draws them: free balls as spheres of their radius (a Glyph filter),
clumps as their surfaces, contacts as tubes coloured by their normal force, the walls
(a cylinder clipped open at the front). For the README (``python -m app.docs paraview``);
needs ``pip install vtk`` (not a dependency of Mastic: ParaView users have their own).
"""
from __future__ import annotations

import os

import numpy as np

from dem import atomic
from dem.errors import ConfigError

from .vtk import FOLDER, read_pvd


def _last(folder: str, kind: str) -> str | None:
    path = os.path.join(folder, f"{kind}.pvd")
    if not os.path.isfile(path):
        return None
    frames = read_pvd(path)
    return os.path.join(folder, frames[-1][1]) if frames else None


def render_frames(run_dir: str, out: str, width: int = 1400, height: int = 640) -> str:
    """Draw the last frame of ``run_dir``/vtk into the PNG ``out``; returns ``out``."""
    try:
        import vtk
    except ImportError:
        raise ConfigError("vtk", None, "the picture is drawn by VTK: pip install vtk") from None
    folder = os.path.join(run_dir, FOLDER)
    if _last(folder, "particles") is None:
        raise ConfigError("RUN_DIR", run_dir, f"holds no {FOLDER}/particles.pvd; run it with --vtk EVERY")

    def read(kind):
        path = _last(folder, kind)
        if path is None:
            return None
        r = vtk.vtkXMLUnstructuredGridReader()
        r.SetFileName(path)
        r.Update()
        return r

    bodies, forces = vtk.vtkRenderer(), vtk.vtkRenderer()
    bodies.SetViewport(0.0, 0.0, 0.5, 1.0)
    forces.SetViewport(0.5, 0.0, 1.0, 1.0)
    for r in (bodies, forces):
        r.SetBackground(1.0, 1.0, 1.0)
    ren = bodies

    def add(port, color=None, opacity=1.0, lut=None, array=None, cells=True):
        geo = vtk.vtkGeometryFilter()
        geo.SetInputConnection(port)
        m = vtk.vtkPolyDataMapper()
        m.SetInputConnection(geo.GetOutputPort())
        if array is None:
            m.ScalarVisibilityOff()
        else:
            m.SetScalarModeToUseCellFieldData() if cells else m.SetScalarModeToUsePointFieldData()
            m.SelectColorArray(array)
            m.SetLookupTable(lut)
            m.UseLookupTableScalarRangeOn()
        a = vtk.vtkActor()
        a.SetMapper(m)
        if color is not None:
            a.GetProperty().SetColor(*color)
        a.GetProperty().SetOpacity(opacity)
        ren.AddActor(a)
        return a

    # free balls (clump members are drawn by their clump's surface) as spheres of their radius
    p = read("particles")
    free = vtk.vtkThreshold()
    free.SetInputConnection(p.GetOutputPort())
    free.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "clump")
    free.SetThresholdFunction(vtk.vtkThreshold.THRESHOLD_BETWEEN)
    free.SetLowerThreshold(-1.5)
    free.SetUpperThreshold(-0.5)
    sphere = vtk.vtkSphereSource()
    sphere.SetRadius(1.0)
    sphere.SetThetaResolution(20)
    sphere.SetPhiResolution(14)
    glyph = vtk.vtkGlyph3D()
    glyph.SetInputConnection(free.GetOutputPort())
    glyph.SetSourceConnection(sphere.GetOutputPort())
    glyph.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "radius")
    glyph.SetScaleModeToScaleByScalar()
    glyph.SetScaleFactor(1.0)
    glyph.SetColorModeToColorByScale()
    add(glyph.GetOutputPort(), color=(0.80, 0.70, 0.52))
    clumps = read("clumps")
    if clumps is not None:
        lut = vtk.vtkLookupTable()
        lut.SetNumberOfTableValues(2)
        lut.SetTableValue(0, 0.55, 0.56, 0.60)
        lut.SetTableValue(1, 0.72, 0.50, 0.38)
        lut.SetTableRange(0, 1)
        add(clumps.GetOutputPort(), lut=lut, array="template").GetProperty().SetInterpolationToFlat()
    ren = forces
    contacts = read("contacts")
    heat = vtk.vtkLookupTable()
    if contacts is not None and contacts.GetOutput().GetNumberOfCells():
        from vtk.util.numpy_support import vtk_to_numpy
        fn = vtk_to_numpy(contacts.GetOutput().GetCellData().GetArray("normal_force_magnitude"))
        hi = float(np.percentile(fn, 95))       # a few impacts would leave the rest one colour
        to_points = vtk.vtkCellDataToPointData()
        to_points.SetInputConnection(contacts.GetOutputPort())
        geo = vtk.vtkGeometryFilter()
        geo.SetInputConnection(to_points.GetOutputPort())
        tube = vtk.vtkTubeFilter()
        tube.SetInputConnection(geo.GetOutputPort())
        tube.SetRadius(0.00035)
        tube.SetNumberOfSides(10)
        heat.SetHueRange(0.66, 0.0)
        heat.SetTableRange(0.0, hi)
        heat.Build()
        add(tube.GetOutputPort(), lut=heat, array="normal_force_magnitude", cells=False)
        bar = vtk.vtkScalarBarActor()
        bar.SetLookupTable(heat)
        bar.SetTitle("normal force (N)")
        bar.SetNumberOfLabels(4)
        bar.SetLabelFormat("%.2g")
        for t in (bar.GetTitleTextProperty(), bar.GetLabelTextProperty()):
            t.SetColor(0.1, 0.1, 0.1)
            t.ItalicOff()
            t.ShadowOff()
        bar.SetUnconstrainedFontSize(True)
        bar.GetTitleTextProperty().SetFontSize(18)
        bar.GetLabelTextProperty().SetFontSize(16)
        bar.SetPosition(0.80, 0.15)
        bar.SetWidth(0.17)
        bar.SetHeight(0.7)
        ren.AddViewProp(bar)
    walls = read("walls")
    bounds = p.GetOutput().GetBounds()
    if walls is not None:
        # the walls within the bed's box, clipped open at the front (y < centre), so the bed shows
        pad = 0.15 * max(bounds[1] - bounds[0], bounds[3] - bounds[2])
        box = vtk.vtkBox()
        box.SetBounds(bounds[0] - pad, bounds[1] + pad, 0.5 * (bounds[2] + bounds[3]), bounds[3] + pad,
                      bounds[4] - pad, bounds[5] + pad)
        for r in (bodies, forces):
            ren = r
            clip = vtk.vtkClipDataSet()
            clip.SetInputConnection(walls.GetOutputPort())
            clip.SetClipFunction(box)
            clip.InsideOutOn()
            add(clip.GetOutputPort(), color=(0.70, 0.74, 0.80), opacity=0.3)
    cam = bodies.GetActiveCamera()
    cx, cy, cz = [(bounds[2 * k] + bounds[2 * k + 1]) / 2 for k in range(3)]
    size = max(bounds[1] - bounds[0], bounds[3] - bounds[2], bounds[5] - bounds[4])
    cam.SetFocalPoint(cx, cy, cz)
    cam.SetPosition(cx + 1.1 * size, cy - 1.8 * size, cz + 1.3 * size)
    cam.SetViewUp(0.0, 0.0, 1.0)
    bodies.ResetCamera(bounds)
    cam.Zoom(1.25)
    forces.SetActiveCamera(cam)
    for r, text in ((bodies, "particles (spheres by radius) and clumps (true shapes)"),
                    (forces, "contacts: lines coloured by normal force (scale to its 95th percentile)")):
        label = vtk.vtkTextActor()
        label.SetInput(text)
        label.GetTextProperty().SetColor(0.1, 0.1, 0.1)
        label.GetTextProperty().SetFontSize(18)
        label.SetPosition(12, 12)
        r.AddViewProp(label)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.AddRenderer(bodies)
    win.AddRenderer(forces)
    win.SetSize(width, height)
    win.SetMultiSamples(8)
    win.Render()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.Update()
    png = vtk.vtkPNGWriter()
    png.SetWriteToMemory(1)
    png.SetInputConnection(grab.GetOutputPort())
    png.Write()
    from vtk.util.numpy_support import vtk_to_numpy
    from app.docs import small_png            # a palette of 128 colours: a third of the size
    return atomic.write_bytes(out, small_png(vtk_to_numpy(png.GetResult()).tobytes()))
