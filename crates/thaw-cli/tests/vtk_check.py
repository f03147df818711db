"""Open a thaw run directory with VTK's own readers and report what they see.

Usage: python3 vtk_check.py DIR

Reads every DIR/frames/particles_NNNNN.vtp (vtkXMLPolyDataReader) and .ply (vtkPLYReader),
DIR/particles.pvd (vtkXMLGenericDataObjectReader for the collection's files, and its XML
for the times) and DIR/surfaces/*.ply (vtkPLYReader), checks that the readers succeed and
agree with each other, and prints one JSON object on stdout for the Rust test
(crates/thaw-cli/tests/formats.rs) to compare with what thaw wrote. Exits 3 when the `vtk`
package is missing, 1 when a check fails.
"""

import json
import os
import re
import sys
import xml.etree.ElementTree as ET

try:
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy
except ImportError as e:
    print(f"cannot import vtk ({e}); install it with `python3 -m pip install vtk`", file=sys.stderr)
    sys.exit(3)


def fail(message):
    print(f"vtk_check: {message}", file=sys.stderr)
    sys.exit(1)


def read_vtp(path):
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(path)
    r.Update()
    if r.GetErrorCode() != 0:
        fail(f"{path}: vtkXMLPolyDataReader error {r.GetErrorCode()}")
    return r.GetOutput()


def read_ply(path):
    if not vtk.vtkPLYReader.CanReadFile(path):
        fail(f"{path}: vtkPLYReader cannot read it")
    r = vtk.vtkPLYReader()
    r.SetFileName(path)
    r.Update()
    return r.GetOutput()


def points(data):
    return vtk_to_numpy(data.GetPoints().GetData()) if data.GetNumberOfPoints() else None


def main():
    if len(sys.argv) != 2:
        fail("usage: python3 vtk_check.py DIR")
    run = sys.argv[1]
    frames_dir = os.path.join(run, "frames")
    names = sorted(n for n in os.listdir(frames_dir) if re.fullmatch(r"particles_\d{5}\.vtp", n))
    if not names:
        fail(f"no .vtp frames in {frames_dir}")
    report = {"vtk_version": vtk.vtkVersion.GetVTKVersion(), "frames": [], "pvd": [], "surfaces": []}
    for name in names:
        vtp_path = os.path.join(frames_dir, name)
        ply_path = vtp_path[:-4] + ".ply"
        vtp = read_vtp(vtp_path)
        ply = read_ply(ply_path)
        pd = vtp.GetPointData()
        t = pd.GetArray("temperature")
        phase = pd.GetArray("phase")
        if t is None or phase is None:
            fail(f"{vtp_path}: no temperature or phase array")
        time = vtp.GetFieldData().GetArray("TimeValue")
        if ply.GetNumberOfPoints() != vtp.GetNumberOfPoints():
            fail(f"{name}: {vtp.GetNumberOfPoints()} points in the .vtp, {ply.GetNumberOfPoints()} in the .ply")
        pv, pp = points(vtp), points(ply)
        if pv is not None and abs(pv - pp).max() > 0.0:
            fail(f"{name}: positions differ between the .vtp and the .ply")
        report["frames"].append(
            {
                "file": name,
                "vtp_points": vtp.GetNumberOfPoints(),
                "vtp_verts": vtp.GetNumberOfVerts(),
                "ply_points": ply.GetNumberOfPoints(),
                "time": time.GetValue(0) if time is not None else None,
                "temperature": [float(x) for x in vtk_to_numpy(t)],
                "phase": [int(x) for x in vtk_to_numpy(phase)],
            }
        )
    pvd_path = os.path.join(run, "particles.pvd")
    for ds in ET.parse(pvd_path).getroot().iter("DataSet"):
        f = os.path.join(run, ds.get("file"))
        g = vtk.vtkXMLGenericDataObjectReader()
        g.SetFileName(f)
        g.Update()
        out = g.GetOutput()
        if out is None or g.GetErrorCode() != 0:
            fail(f"{pvd_path}: {f} does not load with vtkXMLGenericDataObjectReader")
        report["pvd"].append({"time": float(ds.get("timestep")), "file": ds.get("file"), "points": out.GetNumberOfPoints()})
    surf_dir = os.path.join(run, "surfaces")
    if os.path.isdir(surf_dir):
        for name in sorted(os.listdir(surf_dir)):
            if not name.endswith(".ply"):
                continue
            mesh = read_ply(os.path.join(surf_dir, name))
            normals = mesh.GetPointData().GetNormals()
            report["surfaces"].append(
                {
                    "file": name,
                    "points": mesh.GetNumberOfPoints(),
                    "polys": mesh.GetNumberOfPolys(),
                    "has_normals": normals is not None,
                }
            )
    print(json.dumps(report))


main()
