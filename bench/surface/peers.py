"""Peer surface extractors on the same label volume as bbm-surface (see compare_peers.sh).

Usage: peers.py LABELS.raw N STL_OUT OURS_JSON [REPS=5]   (the shape is OURS_JSON's shape_zyx, else N³)
Prints one JSON object: per tool, seconds (fastest of REPS runs: the least disturbed by other
load on a shared machine), median_seconds, triangles, triangles/s, open grains. compare_peers.sh
gives every tool, ours included, the same REPS.
"""
import json, sys, time
import numpy as np

raw, n, stl, ours_json = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
REPS = int(sys.argv[5]) if len(sys.argv) > 5 else 5
ours = {}
for line in open(ours_json):
    ours.update(json.loads(line))
# The volume's (z, y, x) shape as bbm-surface read it (any shape with BBM_LABELS_TIF), else n³.
shape = tuple(ours.get("shape_zyx", (n, n, n)))
labels = np.fromfile(raw, dtype="<u4").reshape(shape)  # (z, y, x)
ids = np.unique(labels)
ids = ids[ids != 0]
out = {"shape_zyx": list(shape), "grains": int(len(ids))}

MEDIANS = {}

def timed(f, reps=REPS):
    """(result, fastest seconds) of `reps` runs; the median goes to MEDIANS[f.__name__]."""
    times = []
    r = None
    for _ in range(reps):
        # The last run's result is freed before the clock starts (as bbm's pack example does).
        r = None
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

# Paired rounds (ROUNDS > 1, with BBM_ARGV: the pack example's command line as a JSON list): bbm and
# scikit-image alternate, REPS runs each per round, so a change of the shared host's speed between
# the two tools shows as the spread of the per-round ratios instead of biasing one ratio.
import os, subprocess
ROUNDS = int(os.environ.get("ROUNDS", "1"))
if ROUNDS > 1 and os.environ.get("BBM_ARGV"):
    argv = json.loads(os.environ["BBM_ARGV"])
    rounds = []
    for _ in range(ROUNDS):
        p = subprocess.run(argv, capture_output=True, text=True, check=True,
                           env=dict(os.environ, BBM_REPS=str(REPS)))
        b = json.loads([l for l in p.stdout.splitlines() if l.startswith("{")][-1])
        faces = None
        faces, sk = timed(skimage_all)
        skm = MEDIANS["skimage_all"]
        rounds.append({"bbm_fastest_s": b["fastest_seconds"], "bbm_median_s": b["seconds"],
                       "skimage_fastest_s": sk, "skimage_median_s": skm,
                       "ratio_fastest": (b["triangles"] / b["fastest_seconds"]) / (tris / sk),
                       "ratio_median": (b["triangles"] / b["seconds"]) / (tris / skm)})
    rf = sorted(r["ratio_fastest"] for r in rounds)
    rm = sorted(r["ratio_median"] for r in rounds)
    out["paired_rounds"] = {"rounds": rounds, "repetitions_per_round": REPS,
                            "ratio_fastest_median_of_rounds": float(np.median(rf)),
                            "ratio_fastest_range": [rf[0], rf[-1]],
                            "ratio_median_median_of_rounds": float(np.median(rm)),
                            "ratio_median_range": [rm[0], rm[-1]]}
    faces = None

import vtk
from vtk.util import numpy_support

img = vtk.vtkImageData()
img.SetDimensions(shape[2], shape[1], shape[0])
img.SetSpacing(5.0, 5.0, 5.0)
arr = numpy_support.numpy_to_vtk(labels.ravel(order="C").astype(np.int32), deep=True)
img.GetPointData().SetScalars(arr)
nl = int(ids.max())

def vtk_run(alg):
    # The filter is returned with its count so that its output, like every tool's result, is
    # freed outside the timed run.
    alg.SetInputData(img)
    alg.Update()
    return alg.GetOutput().GetNumberOfCells(), alg

def dfe():
    a = vtk.vtkDiscreteFlyingEdges3D()
    a.GenerateValues(nl, 1, nl)
    a.ComputeNormalsOff(); a.ComputeGradientsOff(); a.ComputeScalarsOn()
    return vtk_run(a)

(t, _), dt = timed(dfe)
out["vtk_discrete_flying_edges_3d"] = {"version": vtk.vtkVersion.GetVTKVersion(), "seconds": dt,
                                       "median_seconds": MEDIANS["dfe"], "triangles": t,
                                       "triangles_per_s": t / dt,
                                       "threads": vtk.vtkMultiThreader.GetGlobalDefaultNumberOfThreads()}

def sn():
    a = vtk.vtkSurfaceNets3D()
    a.GenerateLabels(nl, 1, nl)
    a.SetOutputMeshTypeToTriangles()
    return vtk_run(a)

(t, _), dt = timed(sn)
out["vtk_surface_nets_3d"] = {"seconds": dt, "median_seconds": MEDIANS["sn"], "triangles": t, "triangles_per_s": t / dt}

# Our STL opens in trimesh, closed, with the volume we reported.
import trimesh
m = trimesh.load(stl)
ok = bool(m.is_watertight) and bool(abs(float(m.volume) / ours["stl_volume_um3"] - 1) < 1e-4)
out["trimesh_check"] = {"version": trimesh.__version__, "is_watertight": bool(m.is_watertight),
                        "is_winding_consistent": bool(m.is_winding_consistent), "volume_um3": float(m.volume),
                        "bbm_volume_um3": ours["stl_volume_um3"], "ok": ok}
out["bbm_surface"] = {k: ours[k] for k in ("seconds", "triangles", "triangles_per_s", "fastest_seconds",
                                           "fastest_triangles_per_s", "repetitions", "closed_manifold", "threads")}
print(json.dumps(out, indent=1))
assert ok, "trimesh does not see our STL as watertight with our volume"
