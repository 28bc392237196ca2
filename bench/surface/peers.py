"""Peer surface extractors on the same label volume as bbm-surface (see compare_peers.sh).

Usage: peers.py LABELS.raw N STL_OUT OURS_JSON [REPS=5]
Prints one JSON object: per tool, seconds (fastest of REPS runs: the least disturbed by other
load on a shared machine), median_seconds, triangles, triangles/s, open grains. compare_peers.sh
gives every tool, ours included, the same REPS.
"""
import json, sys, time
import numpy as np

raw, n, stl, ours_json = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
REPS = int(sys.argv[5]) if len(sys.argv) > 5 else 5
labels = np.fromfile(raw, dtype="<u4").reshape(n, n, n)  # (z, y, x)
ids = np.unique(labels)
ids = ids[ids != 0]
out = {"n": n, "grains": int(len(ids))}

MEDIANS = {}

def timed(f, reps=REPS):
    """(result, fastest seconds) of `reps` runs; the median goes to MEDIANS[f.__name__]."""
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        r = f()
        times.append(time.perf_counter() - t)
    MEDIANS[f.__name__] = float(np.median(times))
    return r, min(times)

# scikit-image: marching_cubes per label on its padded crop (the fair way to use it per label).
import skimage
from skimage.measure import marching_cubes
from scipy import ndimage

def skimage_all():
    # Timed: bounding boxes, crops and marching cubes only.
    faces = []
    for sl, lab in zip(ndimage.find_objects(labels), range(1, labels.max() + 1)):
        if sl is None:
            continue
        crop = np.pad((labels[sl] == lab).astype(np.float32), 2)
        v, f, _, _ = marching_cubes(crop, 0.5)
        faces.append(f)
    return faces

faces, dt = timed(skimage_all)
tris = sum(len(f) for f in faces)
open_ = 0
for f in faces:  # untimed: grains with an edge not in exactly two triangles
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, c = np.unique(e, axis=0, return_counts=True)
    open_ += int(np.any(c != 2))
out["skimage_marching_cubes"] = {"version": skimage.__version__, "seconds": dt,
                                 "median_seconds": MEDIANS["skimage_all"], "repetitions": REPS, "triangles": tris,
                                 "triangles_per_s": tris / dt, "non_manifold_or_open_grains": open_}

import vtk
from vtk.util import numpy_support

img = vtk.vtkImageData()
img.SetDimensions(n, n, n)
img.SetSpacing(5.0, 5.0, 5.0)
arr = numpy_support.numpy_to_vtk(labels.ravel(order="C").astype(np.int32), deep=True)
img.GetPointData().SetScalars(arr)
nl = int(ids.max())

def vtk_run(alg):
    alg.SetInputData(img)
    alg.Update()
    return alg.GetOutput().GetNumberOfCells()

def dfe():
    a = vtk.vtkDiscreteFlyingEdges3D()
    a.GenerateValues(nl, 1, nl)
    a.ComputeNormalsOff(); a.ComputeGradientsOff(); a.ComputeScalarsOn()
    return vtk_run(a)

t, dt = timed(dfe)
out["vtk_discrete_flying_edges_3d"] = {"version": vtk.vtkVersion.GetVTKVersion(), "seconds": dt,
                                       "median_seconds": MEDIANS["dfe"], "triangles": t,
                                       "triangles_per_s": t / dt,
                                       "threads": vtk.vtkMultiThreader.GetGlobalDefaultNumberOfThreads()}

def sn():
    a = vtk.vtkSurfaceNets3D()
    a.GenerateLabels(nl, 1, nl)
    a.SetOutputMeshTypeToTriangles()
    return vtk_run(a)

t, dt = timed(sn)
out["vtk_surface_nets_3d"] = {"seconds": dt, "median_seconds": MEDIANS["sn"], "triangles": t, "triangles_per_s": t / dt}

# Our STL opens in trimesh, closed, with the volume we reported.
import trimesh
ours = {}
for line in open(ours_json):
    ours.update(json.loads(line))
m = trimesh.load(stl)
ok = bool(m.is_watertight) and bool(abs(float(m.volume) / ours["stl_volume_um3"] - 1) < 1e-4)
out["trimesh_check"] = {"version": trimesh.__version__, "is_watertight": bool(m.is_watertight),
                        "is_winding_consistent": bool(m.is_winding_consistent), "volume_um3": float(m.volume),
                        "bbm_volume_um3": ours["stl_volume_um3"], "ok": ok}
out["bbm_surface"] = {k: ours[k] for k in ("seconds", "triangles", "triangles_per_s", "fastest_seconds",
                                           "fastest_triangles_per_s", "repetitions", "closed_manifold", "threads")}
print(json.dumps(out, indent=1))
assert ok, "trimesh does not see our STL as watertight with our volume"
