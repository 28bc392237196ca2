#!/usr/bin/env bash
# Side-by-side: bbm-sim against YADE polyhedra on the same tetrahedral pack (docs/bench/sim.md).
# Installs Debian's yade with apt-get (only here). Env: N (cubes per side, default 4 => 384 blocks),
# STEPS (YADE steps, default 10; YADE polyhedra cost ~1 ms per contact-step), INFLATE (default 0.01).
# Both sides time steps 2..12 of the same pack (bbm: fresh packs, repeated) in CPU time.
# ROUNDS (default 1): YADE and bbm's bench alternate ROUNDS times; the first round is reported in full,
# and with more, each round's per-contact-step ratio (1 thread) and their median and range.
set -euo pipefail
cd "$(dirname "$0")/../.."
N=${N:-4}; STEPS=${STEPS:-10}; INFLATE=${INFLATE:-0.01}; ROUNDS=${ROUNDS:-1}
mkdir -p bench/out/sim
if ! command -v yade >/dev/null 2>&1; then
  echo "== installing yade (apt-get)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq yade >/dev/null
fi
echo "== YADE $(yade --version 2>/dev/null | head -1)"
for round in $(seq 1 "$ROUNDS"); do
  [ "$ROUNDS" -gt 1 ] && echo "== round $round of $ROUNDS"
  OMP_NUM_THREADS=1 yade -n -j1 -x bench/sim/yade_pack.py "$N" "$STEPS" "$INFLATE" 2>&1 | grep "yade polyhedra" | tee "bench/out/sim/yade$round.txt"
  echo "== bbm-sim (criterion bench, release)"
  BBM_PACK_N=$N BBM_PACK_INFLATE=$INFLATE cargo bench -p bbm-sim --bench pack -- --warm-up-time 1 --measurement-time 3 2>&1 \
    | grep -E "^pack[0-9]+ inflate" | tee "bench/out/sim/bbm$round.txt"
done
cp bench/out/sim/yade1.txt bench/out/sim/yade.txt; cp bench/out/sim/bbm1.txt bench/out/sim/bbm.txt
ROUNDS=$ROUNDS python3 - <<'PY'
import os, re
def per_contact_us(y, b, threads="1"):
    y_ms = float(re.search(r"([0-9.e+-]+) ms/step", y).group(1))
    y_us = 1e3 * y_ms / int(re.search(r"(\d+) real interactions", y).group(1))
    line = [l for l in b.splitlines() if re.search(r"threads=(\d+)", l).group(1) == threads][0]
    return y_us, float(re.search(r"([0-9.e+-]+) us per active contact-step", line).group(1))
rounds = int(os.environ["ROUNDS"])
if rounds > 1:
    ratios = []
    for r in range(1, rounds + 1):
        y_us, us = per_contact_us(open(f"bench/out/sim/yade{r}.txt").read(), open(f"bench/out/sim/bbm{r}.txt").read())
        ratios.append(y_us / us)
        print(f"round {r}: YADE {y_us:.1f} us, bbm 1 thread {us:.3f} us per contact-step: {y_us / us:.0f}x")
    ratios.sort()
    med = ratios[len(ratios) // 2] if len(ratios) % 2 else 0.5 * (ratios[len(ratios) // 2 - 1] + ratios[len(ratios) // 2])
    print(f"paired rounds ({rounds}): YADE / bbm 1 thread per contact-step median {med:.0f}x (range {ratios[0]:.0f}-{ratios[-1]:.0f})")
y = open("bench/out/sim/yade.txt").read()
b = open("bench/out/sim/bbm.txt").read()
y_ms = float(re.search(r"([0-9.e+-]+) ms/step", y).group(1))
y_real = int(re.search(r"(\d+) real interactions", y).group(1))
y_us = 1e3 * y_ms / y_real
print(f"YADE polyhedra (1 thread, CPU): {y_ms:.3f} ms/step over steps 2..12, {y_us:.1f} us per real contact-step ({y_real} real)")
for line in b.splitlines():
    t = re.search(r"threads=(\d+)", line).group(1)
    ms = float(re.search(r"([0-9.e+-]+) ms/step \(CPU", line).group(1))
    act = float(re.search(r"\(([0-9.]+) active\)", line).group(1))
    us = float(re.search(r"([0-9.e+-]+) us per active contact-step", line).group(1))
    ev = float(re.search(r"([0-9.]+) contact evaluations/step", line).group(1))
    print(f"bbm threads={t} (CPU): {ms:.3f} ms/step over the same steps ({ev:.0f} evaluations, {act:.0f} active): "
          f"{us:.3f} us per active contact-step; per step YADE/bbm {y_ms / ms:.0f}x, "
          f"per contact-step (each tool's own count) {y_us / us:.0f}x")
PY
