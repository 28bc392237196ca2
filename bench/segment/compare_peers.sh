#!/usr/bin/env bash
# bbm-segment vs the peer tools a researcher uses today, step by step, on the same u16 phantom,
# in one run. CPU seconds (process time, all threads) and wall seconds, and the ratios.
#
#   bench/segment/compare_peers.sh              # N=256 (30 grains)
#   N=512 GRAINS=200 bench/segment/compare_peers.sh
#
# Peers (pip, in the throwaway venv bench/.venv, gitignored): SimpleITK
# GradientAnisotropicDiffusion, scikit-image threshold_otsu / h_maxima / watershed, SciPy
# distance_transform_edt, the multi-threaded `edt`, connected-components-3d. Files go to
# bench/out/segment (gitignored). SEGMENT_BIN / PHANTOM_BIN skip the cargo build.
set -euo pipefail
cd "$(dirname "$0")/../.."
N=${N:-256}
GRAINS=${GRAINS:-30}
SNR=${SNR:-10}
OUT=bench/out/segment
mkdir -p "$OUT"
TD="${CARGO_TARGET_DIR:-target}"
if [ -z "${SEGMENT_BIN:-}" ]; then
  cargo build --release -q -p bbm-segment --bins --examples
  SEGMENT_BIN="$TD/release/bbm-segment"
  PHANTOM_BIN="$TD/release/examples/make_phantom"
fi
if [ ! -x bench/.venv/bin/python ]; then
  python3 -m venv bench/.venv
fi
bench/.venv/bin/python -m pip install -q numpy scipy scikit-image SimpleITK edt connected-components-3d tifffile

"$PHANTOM_BIN" "$N" "$GRAINS" "$SNR" "$OUT"
SCAN="$OUT/pack$N.tif"
TRUTH="$OUT/pack${N}_truth.tif"
cat "$SCAN" > /dev/null

# ours: 5 iterations (the peers' setting) and the defaults (10 iterations)
"$SEGMENT_BIN" "$SCAN" --out "$OUT/ours5_$N" --iterations 5 --truth "$TRUTH" --quiet
"$SEGMENT_BIN" "$SCAN" --out "$OUT/ours_$N" --truth "$TRUTH" --quiet
/usr/bin/time -f "bbm-segment defaults, whole process: %e s wall, %U+%S s CPU, %M KiB max RSS" \
  "$SEGMENT_BIN" "$SCAN" --out "$OUT/ours_time_$N" --quiet

bench/.venv/bin/python - "$SCAN" "$OUT/ours5_$N/segment.json" "$OUT/ours_$N/segment.json" <<'PY'
import sys, json, time, platform, subprocess
import numpy as np, tifffile, scipy, skimage, SimpleITK as sitk, edt, cc3d
from scipy import ndimage as ndi
from skimage.filters import threshold_otsu
from skimage.morphology import h_maxima
from skimage.segmentation import watershed
scan, ours5_path, ours_path = sys.argv[1:4]
vol = tifffile.imread(scan)
print(f"volume {vol.shape} {vol.dtype}; python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
      f"scikit-image {skimage.__version__}, SimpleITK {sitk.Version_VersionString()}, edt {__import__('importlib.metadata').metadata.version('edt')}, "
      f"cc3d {__import__('importlib.metadata').metadata.version('connected-components-3d')}")
peer = {}
def timed(name, tool, f, *a, **k):
    c0, w0 = time.process_time(), time.perf_counter()
    r = f(*a, **k)
    peer[name] = (tool, time.process_time() - c0, time.perf_counter() - w0)
    print(f"  peer {name:10s} {tool:42s} {peer[name][1]:8.2f} CPU-s {peer[name][2]:8.2f} s", flush=True)
    return r
img = sitk.GetImageFromArray(vol.astype(np.float32))
f = sitk.GradientAnisotropicDiffusionImageFilter()
f.SetNumberOfIterations(5); f.SetTimeStep(0.0625); f.SetConductanceParameter(2.0)
filt = sitk.GetArrayFromImage(timed("diffusion", "SimpleITK GradientAnisotropicDiffusion x5", f.Execute, img))
t = timed("threshold", "skimage threshold_otsu", threshold_otsu, filt)
binary = filt > t
lab = timed("cleanup", "cc3d connected_components (+ size filter)",
            lambda b: cc3d.dust(b, threshold=100, connectivity=26, in_place=False), binary)
binary = lab > 0
dist = timed("distance", "scipy distance_transform_edt", ndi.distance_transform_edt, binary)
d2 = timed("distance_edt", "edt.edt (float32, all threads)", edt.edt, binary, parallel=0)
hm = timed("markers", "skimage h_maxima(h=2) + ndi.label", lambda d: ndi.label(h_maxima(d, 2.0))[0], dist)
print(f"  peer h_maxima markers: {hm.max()}")
ws = timed("watershed", "skimage watershed(-dist, markers, mask)", watershed, -dist, hm, mask=binary)
print(f"  peer watershed labels: {ws.max()}")

def ours(path):
    r = json.load(open(path))
    return {s["name"]: (s["cpu_s"], s["wall_s"]) for s in r["steps"]}, r
o5, r5 = ours(ours5_path)
o, r = ours(ours_path)
rows = [("diffusion", "diffusion"), ("threshold", "threshold"), ("cleanup", "cleanup"), ("distance", "distance"),
        ("distance_edt", "distance"), ("markers", "markers"), ("watershed", "watershed")]
print("\n| step | peer | peer CPU-s | bbm (5 it) CPU-s | ratio |")
print("|---|---|---|---|---|")
for p, mine in rows:
    tool, pc, pw = peer[p]
    oc = o5[mine][0]
    print(f"| {p} | {tool} | {pc:.2f} | {oc:.2f} | {pc / max(oc, 0.01):.1f}x |")
peer_total = sum(peer[k][1] for k in ["diffusion", "threshold", "distance", "markers", "watershed"])
peer_total_edt = peer_total - peer["distance"][1] + peer["distance_edt"][1]
ours5_total = sum(c for c, w in o5.values())
ours_total = sum(c for c, w in o.values())
print(f"\npeer pipeline (ITK diffusion x5, Otsu, SciPy EDT, h_maxima, watershed): {peer_total:.2f} CPU-s; with `edt`: {peer_total_edt:.2f}")
print(f"bbm-segment, 5 iterations, all steps incl. edge check, clean-up, measure, checks: {ours5_total:.2f} CPU-s "
      f"({sum(w for c, w in o5.values()):.2f} s wall) -> {peer_total / ours5_total:.1f}x ({peer_total_edt / ours5_total:.1f}x vs the edt variant)")
print(f"bbm-segment defaults (10 iterations): {ours_total:.2f} CPU-s ({sum(w for c, w in o.values()):.2f} s wall) -> "
      f"{peer_total / ours_total:.1f}x ({peer_total_edt / ours_total:.1f}x vs the edt variant)")
print(f"bbm accuracy (5 it): {r5['accuracy']['grains_found']}/{r5['accuracy']['grains_true']} grains, mean Dice {r5['accuracy']['mean_dice']:.4f}, "
      f"min {r5['accuracy']['min_dice']:.4f}; defaults: {r['accuracy']['grains_found']}/{r['accuracy']['grains_true']}, "
      f"mean Dice {r['accuracy']['mean_dice']:.4f}, min {r['accuracy']['min_dice']:.4f}")
f32_mib = vol.size * 4 / 2**20
print(f"bbm peak RSS {r['peak_rss_mib']:.0f} MiB = {r['peak_rss_mib'] / f32_mib:.2f} x the f32 volume ({f32_mib:.0f} MiB); threads {r['parameters']['threads']}")
PY
echo "commit $(git rev-parse --short HEAD)$(git diff --quiet -- stages/segment || echo '+dirty'); $(nproc) cores; load $(cut -d' ' -f1-3 /proc/loadavg)"
