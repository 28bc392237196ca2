#!/usr/bin/env bash
# Side by side on the same closed surfaces and size targets: TetGen (pip `tetgen`,
# `-pq1.5/15 -a` with fixedvolume=True and maxvolume = the volume of a regular tet of the
# target edge, E^3 / (6 sqrt 2)) against bbm-mesh (release, one thread: TetGen is serial).
# Surfaces: the exact cube.stl of `bbm-phantom cube`, and the rough grain surface bbm-mesh
# writes for `bbm-phantom grain` -> bbm-segment -> bbm-mesh (surfaces/grain-1.stl, its
# refined remeshed surface, which both meshers then get as input).
# Prints tets/s, the fraction of tets with min dihedral < 10 deg, and the ratios; writes
# bench/out/blocks/tetgen.json. Peers go into the throwaway venv bench/.venv (gitignored).
#
# Usage: bench/blocks/compare_tetgen.sh [EDGES_UM="100 60"]   (run from anywhere)
set -euo pipefail
EDGES=${1:-"100 60"}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
OUT="$ROOT/bench/out/blocks"
rm -rf "$OUT" && mkdir -p "$OUT"
VENV="$ROOT/bench/.venv"
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
"$VENV/bin/python" -c "import tetgen, trimesh, numpy" 2>/dev/null || "$VENV/bin/pip" install -q tetgen trimesh numpy
cd "$ROOT"
cargo build --release -q -p bbm-phantom -p bbm-segment -p bbm-mesh
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release"
"$BIN/bbm-phantom" cube --out "$OUT/cube" > /dev/null
"$BIN/bbm-phantom" grain --out "$OUT/grainp" > /dev/null
"$BIN/bbm-segment" "$OUT/grainp/volume.tif" --out "$OUT/grains" > /dev/null
"$BIN/bbm-mesh" "$OUT/grains/labels.tif" --out "$OUT/grainm" --edge-um 60 --quiet
cp "$OUT/cube/cube.stl" "$OUT/cube.stl"
cp "$(ls "$OUT"/grainm/surfaces/grain-*.stl | head -1)" "$OUT/grain.stl"

rows="$OUT/rows.jsonl"
: > "$rows"
for surf in cube grain; do
  for e in $EDGES; do
    d="$OUT/ours-$surf-$e"
    t0=$(date +%s.%N)
    "$BIN/bbm-mesh" "$OUT/$surf.stl" --out "$d" --edge-um "$e" --threads 1 --quiet
    t1=$(date +%s.%N)
    "$VENV/bin/python" - "$d/mesh.json" "$surf" "$e" "$t0" "$t1" >> "$rows" <<'PY'
import json, sys
m = json.load(open(sys.argv[1])); g = m["grains"][0]
wall = float(sys.argv[5]) - float(sys.argv[4])
print(json.dumps({"tool": "bbm-mesh", "surface": sys.argv[2], "edge_um": float(sys.argv[3]),
    "tets": g["blocks"], "fill_s": g["time_s"], "wall_s": wall,
    "below_10deg": g["blocks_below_10deg"], "min_dihedral_deg": g["min_dihedral_deg"],
    "volume_ratio": g["union_volume_um3"] / g["surface_volume_um3"]}))
PY
    "$VENV/bin/python" - "$OUT/$surf.stl" "$surf" "$e" >> "$rows" <<'PY'
import json, math, sys, time
import numpy as np, tetgen, trimesh
s = trimesh.load(sys.argv[1], process=True)
e = float(sys.argv[3]); vmax = e**3 / (6 * math.sqrt(2))
t0 = time.perf_counter()
tg = tetgen.TetGen(np.asarray(s.vertices, float), np.asarray(s.faces, np.int32))
nodes, elem, *_ = tg.tetrahedralize(plc=True, quality=True, minratio=1.5, mindihedral=15.0,
                                     fixedvolume=True, maxvolume=vmax, quiet=True)
dt = time.perf_counter() - t0
p = nodes[elem[:, :4]]                     # (n, 4, 3)
faces = [(1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1)]
n = np.stack([np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a]) for a, b, c in faces], 1)
n /= np.linalg.norm(n, axis=2, keepdims=True)
# Dihedral at the edge shared by faces i, j: pi - angle between their outward normals.
dih = np.stack([np.pi - np.arccos(np.clip((n[:, i] * n[:, j]).sum(1), -1, 1))
                for i in range(4) for j in range(i + 1, 4)], 1)
mind = np.degrees(dih.min(1))
vol = np.abs(np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))) / 6
print(json.dumps({"tool": "tetgen " + tetgen.__version__, "surface": sys.argv[2], "edge_um": e,
    "tets": int(len(elem)), "fill_s": dt, "wall_s": dt, "below_10deg": int((mind < 10).sum()),
    "min_dihedral_deg": float(mind.min()), "volume_ratio": float(vol.sum() / s.volume)}))
PY
  done
done
git -C "$ROOT" rev-parse HEAD > "$OUT/commit.txt"
"$VENV/bin/python" - "$rows" "$OUT/tetgen.json" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
json.dump(rows, open(sys.argv[2], "w"), indent=1)
print(f"{'surface':7} {'edge':>5} {'tool':14} {'tets':>8} {'fill s':>7} {'tets/s':>9} {'<10deg':>8} {'min dih':>7} {'V/Vsurf':>12}")
for r in rows:
    r["tets_per_s"] = r["tets"] / r["fill_s"]
    print(f"{r['surface']:7} {r['edge_um']:5.0f} {r['tool']:14} {r['tets']:8d} {r['fill_s']:7.3f} {r['tets_per_s']:9.0f} "
          f"{100 * r['below_10deg'] / r['tets']:7.3f}% {r['min_dihedral_deg']:7.2f} {r['volume_ratio']:12.9f}")
for o, t in zip(rows[0::2], rows[1::2]):
    print(f"{o['surface']} {o['edge_um']:.0f} um: bbm-mesh / tetgen speed {o['tets_per_s'] / t['tets_per_s']:.2f}x "
          f"(bbm-mesh wall incl. surface prep and output {o['tets'] / o['wall_s']:.0f} tets/s)")
PY
