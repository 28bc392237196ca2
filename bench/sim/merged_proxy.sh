#!/usr/bin/env bash
# Instructions per step of the merged cube's post-peak phase, by callgrind (deterministic: the
# host's load does not move it). The cube of `make cube` filled with merged convex blocks
# (`bbm-mesh --blocks 11000 --merge`, 4–8 vertices each), `make cube`'s scene except for bond
# strengths of 1 kPa, so that the bonds break within the first steps and the blocks then touch as
# the fragments of a crushed cube do: at step 30, 24.7 k live contacts with 14.6 k intact bonds,
# against 24.7 k and 13.7 k in the real run at 50 µm. The unbonded pairs take the narrow phase
# of small convex blocks (sim/src/geom/small.rs). docs/bench/sim.md, session 16.
#
# Usage: bench/sim/merged_proxy.sh   (from the repository root; needs valgrind)
# Env: WARM (steps before the measured phase, default 30), STEPS ("10 30": two lengths, per step
# is their difference), BIN (an already built pack_profile, to compare builds).
# Prints per run the state hash (equal across bit-identical builds) and the instruction count.
set -euo pipefail
cd "$(dirname "$0")/../.."
WARM=${WARM:-30}; STEPS=${STEPS:-"10 30"}
OUT=bench/out/sim/merged_proxy
mkdir -p "$OUT"
T=${CARGO_TARGET_DIR:-target}/release
cargo build --release --quiet -p bbm-phantom -p bbm-mesh -p bbm-sim --example pack_profile
cargo build --release --quiet -p bbm-phantom -p bbm-mesh -p bbm-sim
BIN=${BIN:-$T/examples/pack_profile}
[ -f "$OUT/mesh/blocks.json" ] || {
  "$T/bbm-phantom" cube --out "$OUT/phantom" --quiet
  "$T/bbm-mesh" "$OUT/phantom/cube.stl" --out "$OUT/mesh" --blocks 11000 --merge --threads 2 --quiet
}
# make cube's scene (pipeline/studies.mk: CUBE_SCENE_ARGS, CUBE_PARAMS) with 1 kPa bonds and no
# settling stage (pack_profile runs the scene's first stage, which must be the load)
"$T/bbm-scene" "$OUT/mesh/blocks.json" --out "$OUT/scene" --max-displacement-um 80 --density-scaling 1e3 \
  --body-dt-floor-fraction 1 --plate-speed-m-per-s 0.035 --settle-steps 0 --stop-fraction 0.5 \
  --plate-modulus-gpa 70 --bond-modulus-gpa 70 --bond-strength-mpa 0.001 --bond-radius-rule min-enclosing >/dev/null
declare -A IR
for S in $STEPS; do
  log="$OUT/run$S.log"
  valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file="$OUT/callgrind.$S" \
    "$BIN" scene "$OUT/scene/scene.json" "$WARM" "$S" >"$log" 2>&1 &
  pid=$!
  until grep -q READY "$log" 2>/dev/null; do
    kill -0 "$pid" 2>/dev/null || { cat "$log"; exit 1; }
    sleep 0.5
  done
  callgrind_control -i on "$pid" >/dev/null 2>&1
  wait "$pid"
  IR[$S]=$(sed -n 's/.*Collected : \([0-9]*\).*/\1/p' "$log")
  echo "steps $S: $(grep -o 'state [0-9a-f]*' "$log"), ${IR[$S]} instructions"
done
set -- $STEPS
echo "per step: $(( (IR[$2] - IR[$1]) / ($2 - $1) )) instructions ($(git rev-parse --short HEAD))"
