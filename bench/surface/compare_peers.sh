#!/usr/bin/env bash
# Side-by-side surface extraction on one multi-grain label volume: bbm-surface against
# VTK vtkDiscreteFlyingEdges3D / vtkSurfaceNets3D and scikit-image marching_cubes, plus a
# trimesh check of our STL. Peers go into a throwaway venv (bench/.venv, gitignored).
#
# Usage: bench/surface/compare_peers.sh [N=256] [GRAINS=60]   (run from the repository root)
#        LABELS_TIF=PATH bench/surface/compare_peers.sh           (a pipeline label volume instead:
#        bbm-phantom's truth.tif of `pack --size 512 --grains 200` or of `column3`, issue #4's volumes)
# Env: REPS (repetitions of every tool, ours included, default 5): each is timed by its fastest
# and its median run. ROUNDS (default 1): with more, bbm and scikit-image then alternate ROUNDS
# times, REPS runs each, and the per-round ratios are reported (peers.json "paired_rounds").
# Output: bench/out/surface/peers.json (and the table printed); numbers go to docs/bench/surface.md.
set -euo pipefail
N=${1:-256}
GRAINS=${2:-60}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
OUT="$ROOT/bench/out/surface"
mkdir -p "$OUT"
VENV="$ROOT/bench/.venv"
if [ ! -x "$VENV/bin/python" ]; then python3 -m venv "$VENV"; fi
"$VENV/bin/python" -c "import vtk, skimage, trimesh, scipy" 2>/dev/null || "$VENV/bin/pip" install -q vtk scikit-image trimesh numpy scipy
cd "$ROOT"
REPS=${REPS:-5}
# Every tool the same REPS runs; the fastest runs are the least disturbed by other load, so the
# ratios compare fastest with fastest, and medians with medians beside them.
BBM_LABELS_TIF=${LABELS_TIF:-} BBM_REPS=$REPS cargo run --release -q -p bbm-surface --example pack -- "$N" "$GRAINS" "$OUT/labels.raw" "$OUT/grain.stl" > "$OUT/ours.jsonl"
cat "$OUT/ours.jsonl"
# ROUNDS > 1: bbm and scikit-image alternate ROUNDS times (peers.py, "paired_rounds").
export ROUNDS=${ROUNDS:-1}
BBM_ARGV=$(python3 -c 'import json, sys; print(json.dumps(sys.argv[1:]))' env "BBM_LABELS_TIF=${LABELS_TIF:-}" \
  "${CARGO_TARGET_DIR:-$ROOT/target}/release/examples/pack" "$N" "$GRAINS")
export BBM_ARGV
"$VENV/bin/python" "$ROOT/bench/surface/peers.py" "$OUT/labels.raw" "$N" "$OUT/grain.stl" "$OUT/ours.jsonl" "$REPS" | tee "$OUT/peers.json"
"$VENV/bin/python" - "$OUT/peers.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
b = d["bbm_surface"]
ours = b["fastest_triangles_per_s"]
med = b["triangles"] / b["seconds"]
print(f"bbm-surface: {ours:.3g} tri/s, fastest {b['fastest_seconds']:.3f} s (median {b['seconds']:.3f} s) of {b['repetitions']}")
for k in ("vtk_discrete_flying_edges_3d", "vtk_surface_nets_3d", "skimage_marching_cubes"):
    p = d[k]
    print(f"{k}: {p['triangles_per_s']:.3g} tri/s, fastest {p['seconds']:.2f} s (median {p['median_seconds']:.2f} s); "
          f"bbm-surface is {ours / p['triangles_per_s']:.1f}x fastest to fastest, "
          f"{med / (p['triangles'] / p['median_seconds']):.1f}x median to median")
if "paired_rounds" in d:
    r = d["paired_rounds"]
    print(f"paired rounds ({len(r['rounds'])} x {r['repetitions_per_round']} runs each): bbm / skimage "
          f"{r['ratio_fastest_median_of_rounds']:.1f}x fastest to fastest (range {r['ratio_fastest_range'][0]:.1f}-"
          f"{r['ratio_fastest_range'][1]:.1f}), {r['ratio_median_median_of_rounds']:.1f}x median to median "
          f"(range {r['ratio_median_range'][0]:.1f}-{r['ratio_median_range'][1]:.1f})")
PY
git -C "$ROOT" rev-parse HEAD > "$OUT/commit.txt"
