#!/usr/bin/env bash
# Load blocks.vtu with VTK's XML reader and check cell count and total volume against
# blocks.json. Usage: bench/blocks/check_vtu.sh OUTDIR   (OUTDIR written by bbm-mesh)
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
venv="$here/.venv"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install -q vtk
"$venv/bin/python" - "$1" <<'PY'
import json, sys, vtk
out = sys.argv[1]
r = vtk.vtkXMLUnstructuredGridReader(); r.SetFileName(f"{out}/blocks.vtu"); r.Update()
g = r.GetOutput()
bf = json.load(open(f"{out}/blocks.json"))
assert g.GetNumberOfCells() == len(bf["blocks"]), (g.GetNumberOfCells(), len(bf["blocks"]))
# Volume from the faces as VTK parsed them (divergence theorem over fan triangles): checks
# that VTK reads the faces/faceoffsets layout. vtkCellSizeFilter's own polyhedron volume is
# printed too: it is off on a few merged (--merge) blocks with two nearly coplanar faces,
# whose faces VTK nevertheless reads as written.
vol = 0.0
for i in range(g.GetNumberOfCells()):
    c = g.GetCell(i)
    assert c.GetClassName() == "vtkPolyhedron", c.GetClassName()
    for k in range(c.GetNumberOfFaces()):
        f = c.GetFace(k)
        pts = [f.GetPoints().GetPoint(j) for j in range(f.GetNumberOfPoints())]
        a = pts[0]
        for b, d in zip(pts[1:-1], pts[2:]):
            vol += (a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0]) + a[2] * (b[0] * d[1] - b[1] * d[0])) / 6
want = sum(gr["volume"] for gr in bf["grains"])
assert abs(vol / want - 1) < 1e-6, (vol, want)
q = vtk.vtkCellSizeFilter(); q.SetInputData(g); q.ComputeVolumeOn(); q.Update()
vq = sum(q.GetOutput().GetCellData().GetArray("Volume").GetValue(i) for i in range(g.GetNumberOfCells()))
print(f"ok: {g.GetNumberOfCells()} cells, volume from VTK's faces {vol:.9e} um^3 (blocks.json {want:.9e}); vtkCellSizeFilter {vq:.9e}")
PY
