#!/usr/bin/env bash
# Side-by-side: bbm-sim against YADE polyhedra on the same tetrahedral pack (docs/bench/sim.md).
# Installs Debian's yade with apt-get (only here). Env: N (cubes per side, default 4 => 384 blocks),
# STEPS (YADE steps, default 10; YADE polyhedra cost ~1 ms per contact-step), INFLATE (default 0.01).
set -euo pipefail
cd "$(dirname "$0")/../.."
N=${N:-4}; STEPS=${STEPS:-10}; INFLATE=${INFLATE:-0.01}
mkdir -p bench/out/sim
if ! command -v yade >/dev/null 2>&1; then
  echo "== installing yade (apt-get)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq yade >/dev/null
fi
echo "== YADE $(yade --version 2>/dev/null | head -1)"
OMP_NUM_THREADS=1 yade -n -j1 -x bench/sim/yade_pack.py "$N" "$STEPS" "$INFLATE" 2>&1 | grep "yade polyhedra" | tee bench/out/sim/yade.txt
echo "== bbm-sim (criterion bench, release)"
BBM_PACK_N=$N BBM_PACK_INFLATE=$INFLATE cargo bench -p bbm-sim --bench pack -- --warm-up-time 1 --measurement-time 3 2>&1 \
  | grep -E "^pack[0-9]+ inflate" | tee bench/out/sim/bbm.txt
python3 - <<'PY'
import re
y = open("bench/out/sim/yade.txt").read()
b = open("bench/out/sim/bbm.txt").read()
y_ms = float(re.search(r"([0-9.e+-]+) ms/step", y).group(1))
y_real = int(re.search(r"(\d+) real interactions", y).group(1))
print(f"YADE polyhedra (1 thread): {y_ms:.3f} ms/step, {1e3 * y_ms / y_real:.1f} us per real contact-step ({y_real} real)")
for line in b.splitlines():
    t = re.search(r"threads=(\d+)", line).group(1)
    ms = float(re.search(r"([0-9.e+-]+) ms/step", line).group(1))
    act = int(re.search(r"\((\d+) active", line).group(1))
    ev = float(re.search(r"([0-9.]+) contact evaluations/step", line).group(1))
    print(f"bbm threads={t}: {ms:.3f} ms/step ({ev:.0f} evaluations, {act} active): "
          f"{1e3 * ms / max(act, 1):.2f} us per active contact-step; step ratio YADE/bbm {y_ms / ms:.0f}x, "
          f"per active contact {(1e3 * y_ms / y_real) / (1e3 * ms / max(act, 1)):.0f}x")
PY
