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
q = vtk.vtkCellSizeFilter(); q.SetInputData(g); q.ComputeVolumeOn(); q.Update()
vol = sum(q.GetOutput().GetCellData().GetArray("Volume").GetValue(i) for i in range(g.GetNumberOfCells()))
want = sum(gr["volume"] for gr in bf["grains"])
assert abs(vol / want - 1) < 1e-6, (vol, want)
print(f"ok: {g.GetNumberOfCells()} cells, volume {vol:.6e} um^3 (blocks.json {want:.6e})")
PY
