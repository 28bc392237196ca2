#!/usr/bin/env bash
# Read speed of a 16-bit N^3 multi-page TIFF: bbm-volume vs Python tifffile, same file, one run.
# Also times a plain read of the file's bytes (the "disk/memory speed" ceiling).
#
#   bench/volume/compare_tifffile.sh            # N=512 (256 MiB file), 5 repeats, best of each
#   N=256 REPEATS=3 bench/volume/compare_tifffile.sh
#
# Needs: cargo, python3 (+ network once for pip). Python packages go in a throwaway venv under
# bench/.venv (gitignored); the test file goes in bench/out/volume (gitignored).
# VOLBENCH_BIN=path skips the cargo build (use an already-built release volbench example).
set -euo pipefail
cd "$(dirname "$0")/../.."
N=${N:-512}
REPEATS=${REPEATS:-5}
OUT=bench/out/volume
mkdir -p "$OUT"

if [ -z "${VOLBENCH_BIN:-}" ]; then
  cargo build --release -q -p bbm-volume --example volbench
  VOLBENCH_BIN="${CARGO_TARGET_DIR:-target}/release/examples/volbench"
fi
if [ ! -x bench/.venv/bin/python ]; then
  python3 -m venv bench/.venv
fi
bench/.venv/bin/python -m pip install -q numpy tifffile

FILE="$OUT/u16_${N}cubed.tif"
"$VOLBENCH_BIN" write "$FILE" "$N" 4.95
cat "$FILE" > /dev/null   # warm the page cache so every reader sees the same state

BBM=$("$VOLBENCH_BIN" read "$FILE" "$REPEATS")
echo "$BBM"
BBM_MBPS=$(echo "$BBM" | awk '/bbm_read_MBps/ {print $2}')

bench/.venv/bin/python - "$FILE" "$REPEATS" "$BBM_MBPS" <<'PY'
import sys, time, platform
import numpy as np, tifffile
path, reps, bbm = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
def best(f):
    t = []
    for _ in range(reps):
        s = time.perf_counter(); r = f(); t.append(time.perf_counter() - s)
    return min(t), r
tb, a = best(lambda: tifffile.imread(path))
nbytes = a.nbytes
rb, raw = best(lambda: open(path, "rb").read())
print(f"tifffile_read_s {tb:.4f}")
print(f"tifffile_read_MBps {nbytes / tb / 1e6:.0f}")
print(f"plain_file_read_MBps {len(raw) / rb / 1e6:.0f}")
print(f"ratio_bbm_over_tifffile {bbm / (nbytes / tb / 1e6):.2f}")
print(f"versions: python {platform.python_version()}, numpy {np.__version__}, tifffile {tifffile.__version__}")
assert a.shape[0] == a.shape[1] == a.shape[2] and a.dtype == np.uint16
PY
