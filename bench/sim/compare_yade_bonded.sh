#!/usr/bin/env bash
# Side-by-side: bbm-sim's bonded cube (the pipeline's 1 mm cube, ~6,600 tetrahedra, every shared face
# bonded) against YADE bonded spheres (CohFrictPhys) with the same body and bond counts, in one run
# (docs/bench/sim.md). Installs Debian's yade with apt-get if missing (only here, never a build dependency).
# Env: BLOCKS (bbm-mesh --blocks, default 6600), STEPS (timed steps, default 1600: bbm's rate is the difference
# of two whole runs of STEPS/4 and 5·STEPS/4 steps, and each run's ~0.3 s of setup noise lands in that
# difference; at 400 it moved bbm's rate 3× within one run, at 1600 1.26×, docs/bench/sim.md session 18), THREADS (bbm threads,
# default "1 2"), YADE_STEPS (default 400), LOB (1 = linear contact in parallel on intact bonded faces,
# `bbm-scene --linear-on-bonded-faces`, PFC's linearpbond and the coming scene default; 0 = off; default 1).
# Rates are interaction-steps per CPU-second of the whole step (both codes), with setup removed by
# timing two run lengths and taking the difference. ROUNDS (default 1): with more, bbm on 1 thread and
# YADE then alternate ROUNDS more times and each round's ratio is printed with their median and range
# (this host's speed moves within minutes, so one ratio can be off by a third). Each bbm rate is also given
# from the longer run alone as YADE's is (its contact-steps over the stage loops' CPU time, summary.json
# `loop_cpu_s`: no setup in it, so no difference of two runs' setup noise), with the rounds' median of both.
# Two comparisons, both printed: (a) every interaction counted on both sides: YADE's cube gets bbm's two
# loading plates (yade_bonded.py PLATES=1: boxes on the bottom and top layers, their sphere-box contacts
# real interactions, as YADE counts them) and bbm's count adds its active plate contacts (summary.json
# `wall_contact_steps`); (b) bbm's block-block evaluations only against YADE's cube without plates (the
# headline before session 21: bbm's time then includes its ~1,500 plate contacts, uncounted, and YADE's
# has no plate work); and (c) the same scene without walls in both codes: the bottom layer fixed and the top
# layer moving down at 0.035 m/s (bbm `fixity` regions of the blocks whose centroids lie within 60 um of the
# cube's bottom and top faces, the plates removed and one settle stage of the same steps; YADE
# yade_bonded.py PLATES=fix, blockedDOFs on the bottom and top layers), the bonds every interaction in both.
set -euo pipefail
cd "$(dirname "$0")/../.."
BLOCKS=${BLOCKS:-6600}; STEPS=${STEPS:-1600}; THREADS=${THREADS:-"1 2"}; YADE_STEPS=${YADE_STEPS:-400}; LOB=${LOB:-1}
export ROUNDS=${ROUNDS:-1}
OUT=bench/out/sim/bonded
mkdir -p "$OUT"
if ! command -v yade >/dev/null 2>&1; then
  echo "== installing yade (apt-get)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq yade >/dev/null
fi
echo "== $(git rev-parse --short HEAD 2>/dev/null || echo '?') | $(yade --version 2>/dev/null | head -1) | $(rustc --version) | load: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== building bbm (release)"
cargo build --release --quiet -p bbm-phantom -p bbm-mesh -p bbm-sim -p bbm-report
BIN=${CARGO_TARGET_DIR:-target}/release
[ -f "$OUT/mesh/blocks.json" ] || {
  "$BIN/bbm-phantom" cube --out "$OUT/phantom" --quiet
  "$BIN/bbm-mesh" "$OUT/phantom/cube.stl" --out "$OUT/mesh" --blocks "$BLOCKS" --threads 2 --quiet
}
python3 - "$BIN" "$OUT" "$STEPS" "$YADE_STEPS" "$LOB" $THREADS <<'PY'
import json, os, resource, subprocess, sys, re
binp, out, steps, ysteps, lob = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5] == "1"
threads = [int(t) for t in sys.argv[6:]]
blocks = json.load(open(f"{out}/mesh/blocks.json"))
nb, nf = len(blocks["blocks"]), len(blocks["shared_faces"])

def cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime

def bbm(t, n, fix=False):
    """Loading at the paper's plate speed 0.035 m/s with density scaling 1e4, n steps; (cpu s, summary).
    fix: no plates; the bottom layer fixed and the top layer prescribed at 0.035 m/s (comparison (c))."""
    sc = f"{out}/scene{n}"
    subprocess.run([f"{binp}/bbm-scene", f"{out}/mesh/blocks.json", "--out", sc, "--density-scaling", "1e4",
                    "--settle-steps", "0", "--max-load-steps", str(n), "--history-every", "1000"]
                   + (["--linear-on-bonded-faces"] if lob else []),
                   check=True, stdout=subprocess.DEVNULL)
    scene, run = f"{sc}/scene.json", f"{out}/run{t}_{n}"
    if fix:
        s = json.load(open(scene))
        zb, zt = s["walls"]["bottom_plate"]["point_m"][2], s["walls"]["top_plate"]["point_m"][2]
        d = 60e-6
        s["walls"] = {"bottom_plate": None, "top_plate": None, "mold": None}
        s["fixity"] = [{"region": {"kind": "half_space", "point_m": [0, 0, zb + d], "normal": [0, 0, -1]}},
                       {"region": {"kind": "half_space", "point_m": [0, 0, zt - d], "normal": [0, 0, 1]},
                        "velocity_m_per_s": [0, 0, -0.035]}]
        s["stages"] = [{"kind": "settle", "max_steps": n}]
        scene, run = f"{sc}/scene_fixity.json", f"{run}_fixity"
        json.dump(s, open(scene, "w"), indent=1)
    c0 = cpu()
    subprocess.run([f"{binp}/bbm-simulate", scene, "--out", run, "--threads", str(t), "--quiet"], check=True)
    return cpu() - c0, json.load(open(f"{run}/summary.json"))

def rates(c1, s1, c2, s2):
    """bbm's rates from the two runs: block-block only and with the plate contacts, each from the
    difference of the runs and from the longer run's stage loops alone (nan without loop_cpu_s)."""
    d_cpu = c2 - c1
    d_cs = s2["contact_steps"] - s1["contact_steps"]
    d_all = d_cs + s2["wall_contact_steps"] - s1["wall_contact_steps"]
    lc = s2.get("loop_cpu_s") or float("nan")
    return {"bb": d_cs / d_cpu, "all": d_all / d_cpu,
            "bb_loop": s2["contact_steps"] / lc, "all_loop": (s2["contact_steps"] + s2["wall_contact_steps"]) / lc}

def pair(t, fix=False):
    """The two run lengths whose difference gives bbm's rates: (cpu, summary) of each, flattened."""
    c1, s1 = bbm(t, steps // 4, fix)
    c2, s2 = bbm(t, steps + steps // 4, fix)
    return c1, s1, c2, s2

res = {}
for t in threads:
    c1, s1, c2, s2 = pair(t)
    d_cpu, d_cs = c2 - c1, s2["contact_steps"] - s1["contact_steps"]
    d_wall = s2["wall_time_s"] - s1["wall_time_s"]
    r = rates(c1, s1, c2, s2)
    res[t] = (r, 1e3 * d_cpu / steps, 1e3 * d_wall / steps, s2)
    bonds = s2["bonds"]["bonds_created"] if s2.get("bonds") else 0
    walls = (s2["wall_contact_steps"] - s1["wall_contact_steps"]) / steps
    print(f"bbm-sim threads={t} linear_on_bonded_faces={lob}: {nb} blocks, {bonds} bonds, {d_cs / steps:.0f} contact evaluations/step, "
          f"{1e3 * d_cpu / steps:.3f} ms cpu/step, {1e3 * d_wall / steps:.3f} ms wall/step, "
          f"{r['bb']:.3e} block-block interaction-steps per cpu-s ({1e9 / r['bb']:.0f} ns each), dt {s2['dt_s']:.3e} s; "
          f"with the {walls:.0f} active plate contacts per step: {r['all']:.3e} per cpu-s; "
          f"the {steps + steps // 4}-step run's stage loops alone: {r['bb_loop']:.3e} and {r['all_loop']:.3e} per cpu-s")
    f1, g1, f2, g2 = pair(t, True)
    rf = rates(f1, g1, f2, g2)
    r.update(fix=rf["bb"], fix_loop=rf["bb_loop"])
    print(f"bbm-sim threads={t}, no walls (fixity): {(f2 - f1) * 1e3 / steps:.3f} ms cpu/step, {rf['bb']:.3e} bond-steps per cpu-s; "
          f"stage loops alone {rf['bb_loop']:.3e}")
# YADE: a near-cubic lattice nx*ny*nz >= nb holding the first nb sites (an exact factorisation can be a
# column: 6,471 = 3 x 3 x 719), the same number of bonds
nx = ny = max(1, round(nb ** (1 / 3)))
nz = -(-nb // (nx * ny))
bonds = res[threads[0]][3]["bonds"]["bonds_created"]
def yade(n, mode):
    """mode (yade_bonded.py's PLATES): "1" two plates, "0" a velocity field and no walls, "fix" fixed
    bottom and moving top layers."""
    p = subprocess.run(["yade", "-n", "-j1", "-x", "bench/sim/yade_bonded.py", str(nx), str(ny), str(nz), str(bonds), str(n), str(nb),
                        mode],
                       env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True)
    line = [l for l in p.stdout.splitlines() if l.startswith("yade bonded")]
    if not line:
        sys.exit("yade failed:\n" + p.stdout[-2000:] + p.stderr[-2000:])
    print(line[0] + {"1": " [with plates]", "0": " [no plates]", "fix": " [no walls: fixity]"}[mode])
    return float(re.search(r"([0-9.e+]+) interaction-steps per cpu-s", line[0]).group(1))
y_all, y_bb, y_fix = yade(ysteps, "1"), yade(ysteps, "0"), yade(ysteps, "fix")
for t, (r, ms, wms, s2) in res.items():
    print(f"ratio bbm threads={t} / YADE per cpu-s, every interaction (plates on both sides): {r['all'] / y_all:.2f}x; "
          f"stage loops alone {r['all_loop'] / y_all:.2f}x")
    print(f"ratio bbm threads={t} / YADE per cpu-s, block-block only against YADE without plates: {r['bb'] / y_bb:.2f}x; "
          f"stage loops alone {r['bb_loop'] / y_bb:.2f}x")
    print(f"ratio bbm threads={t} / YADE per cpu-s, the same scene without walls (fixity) in both: {r['fix'] / y_fix:.2f}x; "
          f"stage loops alone {r['fix_loop'] / y_fix:.2f}x")
rounds = int(os.environ.get("ROUNDS", "1"))
if rounds > 1:
    # Paired rounds: bbm (1 thread) and YADE (with and without plates) alternate, each round's ratios kept.
    keys = ["all", "all_loop", "bb", "bb_loop", "fix", "fix_loop"]
    ratios = {k: [] for k in keys}
    # each tool's rates per comparison, for fastest to fastest (each tool at its least disturbed)
    best = {k: ([], []) for k in ("all", "bb", "fix")}
    for rd in range(rounds):
        r = rates(*pair(1))
        ya, yb = yade(ysteps, "1"), yade(ysteps, "0")
        rf = rates(*pair(1, True))
        yf = yade(ysteps, "fix")
        q = {"all": r["all"] / ya, "all_loop": r["all_loop"] / ya, "bb": r["bb"] / yb, "bb_loop": r["bb_loop"] / yb,
             "fix": rf["bb"] / yf, "fix_loop": rf["bb_loop"] / yf}
        for k in keys:
            ratios[k].append(q[k])
        for k, (b, y) in {"all": (r["all"], ya), "bb": (r["bb"], yb), "fix": (rf["bb"], yf)}.items():
            best[k][0].append(b)
            best[k][1].append(y)
        print(f"round {rd + 1}: every interaction: bbm {r['all']:.3e}, YADE {ya:.3e}: {q['all']:.2f}x (loops alone {q['all_loop']:.2f}x); "
              f"block-block only: bbm {r['bb']:.3e}, YADE {yb:.3e}: {q['bb']:.2f}x (loops alone {q['bb_loop']:.2f}x); "
              f"no walls: bbm {rf['bb']:.3e}, YADE {yf:.3e}: {q['fix']:.2f}x (loops alone {q['fix_loop']:.2f}x)")
    def median(v):
        v = sorted(v)
        return v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2])
    names = {"all": "every interaction, plates on both sides", "all_loop": "every interaction, stage loops alone",
             "bb": "block-block only, YADE without plates", "bb_loop": "block-block only, stage loops alone",
             "fix": "no walls in either (fixity), bonds only", "fix_loop": "no walls, stage loops alone"}
    for k, (b, y) in best.items():
        print(f"paired rounds ({rounds}), {names[k]}: fastest to fastest {max(b):.3e} / {max(y):.3e} = {max(b) / max(y):.2f}x")
    for k in keys:
        v = [x for x in ratios[k] if x == x]
        if v:
            print(f"paired rounds ({rounds}), {names[k]}: bbm 1 thread / YADE per cpu-s median {median(v):.2f}x "
                  f"(range {min(v):.2f}-{max(v):.2f}, {sum(x >= 5 for x in v)} of {len(v)} >= 5x)")
print(f"load at the end: {open('/proc/loadavg').read().split()[:3]}")
PY
