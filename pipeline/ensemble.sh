#!/usr/bin/env bash
# How much of a fracture result is rounding: rerun the demo's simulation on the same blocks translated
# by k nm in x (k = 0..K-1, a change far below any physical scale that alters only the last bits of the
# coordinates) and print each run's peak load, displacement at peak, breakage energy, first fracture
# time and bonds broken, then their spread (docs/results.md, "How much of the demo is rounding").
# Needs a finished `make demo` (its mesh and release binaries) and python3 (standard library only).
# Usage: pipeline/ensemble.sh [K=6] [DEMO=pipeline/out/demo] [BIN=target/release] [OUT=pipeline/out/ensemble]
set -euo pipefail
K=${1:-6}
DEMO=${2:-pipeline/out/demo}
BIN=${3:-${CARGO_TARGET_DIR:-target}/release}
OUT=${4:-pipeline/out/ensemble}
# The demo's scene arguments (pipeline/studies.mk, demo).
SCENE_ARGS="--mold-radius-um 500 --max-displacement-um 150 --density-scaling 1e4 --plate-speed-m-per-s 0.5 \
  --settle-steps 200 --overlap-tolerance-um 40"
[ -f "$DEMO/mesh/blocks.json" ] || { echo "ensemble: no $DEMO/mesh/blocks.json; run make demo first" >&2; exit 1; }
mkdir -p "$OUT"
: > "$OUT/runs.txt"
for k in $(seq 0 $((K - 1))); do
  D="$OUT/k$k"; mkdir -p "$D/mesh"
  python3 - "$DEMO/mesh/blocks.json" "$D/mesh/blocks.json" "$k" <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); k = int(sys.argv[3])
f = {"m": 1.0, "mm": 1e-3, "um": 1e-6}[d["length_unit"]]
dx = k * 1e-9 / f
for b in d["blocks"]:
    b["vertices"] = [[v[0] + dx, v[1], v[2]] for v in b["vertices"]]
json.dump(d, open(sys.argv[2], "w"))
PY
  # shellcheck disable=SC2086
  "$BIN/bbm-scene" "$D/mesh/blocks.json" --out "$D/scene" $SCENE_ARGS > /dev/null
  "$BIN/bbm-simulate" "$D/scene/scene.json" --out "$D/sim" --quiet
  python3 - "$D/sim/summary.json" "$k" >> "$OUT/runs.txt" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); fr = s["fracture"]
first = fr["first_fractured_grain"] or {}
print(sys.argv[2], s["peak_load_n"], s["displacement_at_peak_m"], fr["breakage_energy_n_per_m"],
      first.get("time_s"), fr["bonds_broken"])
PY
  tail -1 "$OUT/runs.txt"
done
python3 - "$OUT/runs.txt" <<'PY'
import statistics as st, sys
rows = [l.split() for l in open(sys.argv[1])]
cols = [("peak load (N)", 1, 1.0), ("displacement at peak (mm)", 2, 1e3), ("breakage energy (N/m)", 3, 1.0),
        ("first fracture (ms)", 4, 1e3), ("bonds broken", 5, 1.0)]
print(f"{len(rows)} runs (blocks translated by 0..{len(rows) - 1} nm in x)")
for name, i, f in cols:
    v = [float(r[i]) * f for r in rows if r[i] != "None"]
    m = st.mean(v)
    sd = st.stdev(v) if len(v) > 1 else 0.0
    print(f"{name}: min {min(v):.4g}, max {max(v):.4g}, mean {m:.4g}, sd {sd:.3g} ({100 * sd / m:.1f}%), "
          f"range {100 * (max(v) - min(v)) / m:.1f}% of the mean")
PY
