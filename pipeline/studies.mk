# The studies: each sets the parameters of its stage chain.

# --- demo: column3, coarse blocks, density scaling 1e4 and a 0.5 m/s plate so it finishes in
# about a minute on 2 cores (the paper's 0.035 m/s with real density is the column3 target).
DEMO_EDGE_UM ?= 150
# The paper's 4.95 µm voxels (bbm-phantom's default; the remesh handles coarse targets on them
# since this session). `DEMO_PHANTOM_ARGS=--voxel-um 10` is the faster setting the test uses.
DEMO_PHANTOM_ARGS ?=
DEMO_SCENE_ARGS ?=
$(OUT)/demo/%: PHANTOM_ARGS = column3 --seed 1 $(DEMO_PHANTOM_ARGS)
$(OUT)/demo/%: MESH_ARGS = --edge-um $(DEMO_EDGE_UM)
$(OUT)/demo/%: SCENE_ARGS = --mold-radius-um 500 --max-displacement-um 150 --density-scaling 1e4 --plate-speed-m-per-s 0.5 \
	--settle-steps 200 --overlap-tolerance-um 40 $(DEMO_SCENE_ARGS)
demo: $(OUT)/demo/report.html

# --- column3 / column3-spheres: the paper's three-grain columns (Fig. 6, Tables 3-4). The paper used
# 60 um blocks at 0.035 m/s with real density; that is ~10^5 steps of ~10^4 blocks, hours here, so the
# default is 100 um blocks, density scaling 1e4 and a 0.5 m/s plate (override COLUMN3_* to go finer).
COLUMN3_EDGE_UM ?= 100
COLUMN3_PHANTOM_ARGS ?=
COLUMN3_SCENE_ARGS ?= --density-scaling 1e4 --plate-speed-m-per-s 0.5 --settle-steps 200
$(OUT)/column3/%: PHANTOM_ARGS = column3 --seed 1 $(COLUMN3_PHANTOM_ARGS)
$(OUT)/column3/%: MESH_ARGS = --edge-um $(COLUMN3_EDGE_UM)
$(OUT)/column3/%: SCENE_ARGS = --mold-radius-um 500 --max-displacement-um 150 --overlap-tolerance-um 40 $(COLUMN3_SCENE_ARGS)
column3: $(OUT)/column3/report.html

$(OUT)/column3-spheres/%: PHANTOM_ARGS = column3 --seed 1 $(COLUMN3_PHANTOM_ARGS)
$(OUT)/column3-spheres/%: MESH_ARGS = --edge-um $(COLUMN3_EDGE_UM) --shape sphere
# Equal-volume spheres at the grains' centroids overlap where the grains are not spheres (49 µm
# between grains 0 and 1 at seed 1), more than remeshed grains do: a wider start tolerance.
$(OUT)/column3-spheres/%: SCENE_ARGS = --mold-radius-um 500 --max-displacement-um 150 --overlap-tolerance-um 60 $(COLUMN3_SCENE_ARGS)
column3-spheres: $(OUT)/column3-spheres/report.html

# --- grain: one rough grain between plates (Fig. 2b, Table 2).
$(OUT)/grain/%: PHANTOM_ARGS = grain --seed 1
$(OUT)/grain/%: MESH_ARGS = --edge-um 80
$(OUT)/grain/%: SCENE_ARGS = --max-displacement-um 120 --density-scaling 1e4 --plate-speed-m-per-s 0.5 --settle-steps 200
grain: $(OUT)/grain/report.html

# --- cube: the calibration cube is filled from its exact surface, not a scan (Fig. 2a, Table 2).
# CUBE_MESH_ARGS: how bbm-mesh fills it (CUBE_BLOCKS tetrahedra by default; "--blocks 11000 --merge"
# gives about 6,750 convex polyhedra, docs/results.md "The mesh").
CUBE_BLOCKS ?= 6600
CUBE_MESH_ARGS ?= --blocks $(CUBE_BLOCKS)
$(OUT)/cube/phantom/cube.stl: $(PHANTOM)
	@mkdir -p $(@D)
	$(PHANTOM) cube --out $(@D) --quiet
$(OUT)/cube/mesh/blocks.json: $(OUT)/cube/phantom/cube.stl $(MESH)
	@mkdir -p $(@D)
	$(MESH) $< --out $(@D) $(CUBE_MESH_ARGS) --threads $(THREADS) --quiet
# CUBE_PARAMS: Table 1 values (bond Ē 70 GPa, σc = τc 290 MPa; plates at the blocks' 70 GPa) with
# PFC's parallel-bond radius rule R̄ = λ·min(R_A, R_B): on the 6,471 tetrahedra 1,324.5 N, −19.3% of the
# paper's BBM (−16.3% on the mean of eight mesh seeds; −4.6% with CUBE_MESH_ARGS="--blocks 11000 --merge"),
# stiffness −45% (docs/results.md "The cube with Table 1 values" and "The mesh"). The face-area
# rule's calibration (`make calibrate`, 600 blocks, linear part off on bonded faces) is
# CUBE_PARAMS="--plate-modulus-gpa 814.4 --bond-modulus-gpa 431.0 --bond-strength-mpa 1151.0", or
# CUBE_PARAMS="$$(cat out/calibrate/scene-args.txt)" for a fresh one; `make calibrate` from Table 1 +
# min_enclosing (577 blocks) gave "--plate-modulus-gpa 273.2 --bond-modulus-gpa 126.6 --bond-strength-mpa 367.6
# --bond-radius-rule min-enclosing" (docs/results.md). Loading: quasi-static at the paper's 0.035 m/s
# to a 50% post-peak drop (or 80 µm), density scaling 10³ (peak within 1.4% of 10²) with per-body
# density scaling to the median block's critical step (--body-dt-floor-fraction 1: the sliver
# blocks that set the step get the median's; 23,588 steps instead of 63,260, peak +0.01%;
# docs/results.md "Density scaling"). The former default was 10⁴ at 0.05 m/s to 80% of the peak
# or 60 µm (peak 8% higher from inertia). With much stiffer plates the impact transient is an early
# "peak" that the force-drop rule stops on: use --stop-fraction 0 there.
CUBE_PARAMS ?= --plate-modulus-gpa 70 --bond-modulus-gpa 70 --bond-strength-mpa 290 --bond-radius-rule min-enclosing
CUBE_SCENE_ARGS ?= --max-displacement-um 80 --density-scaling 1e3 --body-dt-floor-fraction 1 \
	--plate-speed-m-per-s 0.035 --settle-steps 100 --stop-fraction 0.5 --history-every 20
$(OUT)/cube/%: SCENE_ARGS = $(CUBE_SCENE_ARGS) $(CUBE_PARAMS)
$(OUT)/cube/report.html: $(OUT)/cube/sim/summary.json $(REPORT)
	$(REPORT) $(OUT)/cube --out $(OUT)/cube
cube: $(OUT)/cube/report.html

# --- cube-meshes: how much of the cube's peak is the mesh. The cube of `make cube` filled as it does
# (CUBE_MESH_ARGS) once per lattice jitter in MESH_JITTERS (bbm-mesh --lattice-jitter: 0.04 is the default's
# near-regular lattice, 0.25 an unstructured tiling) and seed in MESH_SEEDS, each loaded with the cube's
# scene (CUBE_PARAMS, CUBE_SCENE_ARGS) to MESH_MAX_UM, past the peak (about 28 µm), so the peaks are
# the ones `make cube` would give (another CUBE_MESH_ARGS needs another OUT). Prints each run's peak
# and, per jitter, the mean, standard deviation and range; one chart of the curves
# (out/cube-meshes/curves.svg). docs/results.md, "The mesh".
MESH_JITTERS ?= 0.04 0.25
MESH_SEEDS ?= 1 2 3 4
MESH_MAX_UM ?= 40
cm := $(OUT)/cube-meshes
cm_runs := $(foreach j,$(MESH_JITTERS),$(foreach s,$(MESH_SEEDS),j$(j)-s$(s)))
# a run folder j<jitter>-s<seed>: its stem holds both
$(cm)/j%/mesh/blocks.json: $(OUT)/cube/phantom/cube.stl $(MESH)
	@mkdir -p $(@D)
	stem='$*'; $(MESH) $< --out $(@D) $(CUBE_MESH_ARGS) --lattice-jitter "$${stem%-s*}" --seed "$${stem##*-s}" \
	  --threads $(THREADS) --quiet
$(cm)/%: SCENE_ARGS = $(CUBE_SCENE_ARGS) $(CUBE_PARAMS) --max-displacement-um $(MESH_MAX_UM)
$(cm)/curves.svg: $(foreach r,$(cm_runs),$(cm)/$(r)/sim/summary.json) $(CURVES)
	$(CURVES) $(foreach r,$(cm_runs),$(cm)/$(r)) --out $@ --title "the cube's force–displacement, by lattice jitter and seed"
.PHONY: cube-meshes
cube-meshes: $(cm)/curves.svg
	@for r in $(cm_runs); do printf '%s %s\n' "$$r" "$$(grep -m1 '"peak_load_n"' $(cm)/$$r/sim/summary.json | sed 's/.*: *//; s/,.*//')"; done \
	  | awk '{ j = $$1; sub(/-s.*/, "", j); n[j]++; s[j] += $$2; q[j] += $$2 * $$2; \
	      if (!(j in lo) || $$2 < lo[j]) lo[j] = $$2; if (!(j in hi) || $$2 > hi[j]) hi[j] = $$2; \
	      printf "%-14s peak %.2f N\n", $$1, $$2 } \
	    END { for (j in n) { m = s[j] / n[j]; v = n[j] > 1 ? (q[j] - n[j] * m * m) / (n[j] - 1) : 0; \
	      printf "%s: %d meshes, peak mean %.1f N, sd %.1f N (%.1f%%), range %.1f-%.1f N\n", \
	        j, n[j], m, sqrt(v > 0 ? v : 0), 100 * sqrt(v > 0 ? v : 0) / m, lo[j], hi[j] } }'
	@echo "chart: $(cm)/curves.svg"

# --- convergence: peak load against block edge for the rough grain (Fig. 5).
CONV_EDGES_UM ?= 150 120 100 80 60
conv_summaries := $(foreach e,$(CONV_EDGES_UM),$(OUT)/convergence/e$(e)/sim/summary.json)
$(OUT)/convergence/e%/segment/labels.tif: $(OUT)/grain/segment/labels.tif
	@mkdir -p $(@D)
	cp $< $@
$(OUT)/convergence/e%/mesh/blocks.json: $(OUT)/convergence/e%/segment/labels.tif $(MESH)
	@mkdir -p $(@D)
	$(MESH) $< --out $(@D) --edge-um $* --threads $(THREADS) --quiet
$(OUT)/convergence/%: SCENE_ARGS = --max-displacement-um 120 --density-scaling 100
$(OUT)/convergence/convergence.json: $(conv_summaries) $(REPORT)
	$(BIN)/bbm-report $(OUT)/convergence --out $(OUT)/convergence --quiet
	@echo "convergence: $(conv_summaries)"
convergence: $(OUT)/convergence/convergence.json

report:
	@for d in $(OUT)/*/; do [ -d "$$d" ] && $(REPORT) "$$d" --out "$$d" --quiet && echo "report: $$d/report.html" || true; done

# --- sensitivity: the paper's Fig. 3, one parameter at a time on a coarse cube. One specimen
# (cube.stl filled with SENS_BLOCKS blocks) is copied into every variant folder
# out/sensitivity/<name>/mesh/, so each variant only redoes scene and sim. A variant is the base
# scene with one flag changed, named <parameter>-<value>; each parameter gets one chart
# out/sensitivity/<parameter>.svg (base, low and high force–displacement curves, via bbm-curves).
# The plate stiffness default is modulus-based (kn = A·E/R per block, about 2e7 N/m for one face
# of a 600-block cube's tetrahedron flat on the plate), so its variants bracket that.
CURVES ?= $(BIN)/bbm-curves
$(CURVES): tools ;
SENS_BLOCKS ?= 600
# Quasi-static: the paper's 0.035 m/s with density scaling 1e3 (the cube's peak is within 1.4% of 1e2
# there, docs/results.md), to 50 µm with no force-drop stop. At the former 0.5 m/s and 1e4 (393 load
# steps) the peaks were inertial: bond strengths 200 and 400 MPa gave the same 858 N, and the stiff
# constant-kn plates' impact transient at 1–3 µm was their "peak" (2,183 and 4,653 N).
SENS_SCENE_ARGS ?= --density-scaling 1e3 --plate-speed-m-per-s 0.035 --settle-steps 100 --max-displacement-um 50 \
	--stop-fraction 0 --history-every 50
SENS_PARAMS := bond-strength bond-kappa bond-modulus friction radius plate-kn
SENS_bond-strength := 200 400
SENS_bond-strength_FLAG := --bond-strength-mpa
SENS_bond-strength_TITLE := bond strength (MPa; base 290)
SENS_bond-kappa := 1.5 3
SENS_bond-kappa_FLAG := --bond-kappa
SENS_bond-kappa_TITLE := bond normal-to-shear stiffness ratio (base 2)
SENS_bond-modulus := 50 90
SENS_bond-modulus_FLAG := --bond-modulus-gpa
SENS_bond-modulus_TITLE := bond modulus (GPa; base 70)
SENS_friction := 0.3 0.7
SENS_friction_FLAG := --friction
SENS_friction_TITLE := friction coefficient (base 0.5)
SENS_radius := 0.8 1.0
SENS_radius_FLAG := --bond-radius-multiplier
SENS_radius_TITLE := bond radius multiplier (base 1)
SENS_plate-kn := 1e7 5e7
SENS_plate-kn_FLAG := --plate-stiffness-n-per-m
SENS_plate-kn_TITLE := plate stiffness (N/m; base modulus-based)
sens := $(OUT)/sensitivity
$(sens)/specimen/cube.stl: $(PHANTOM)
	@mkdir -p $(@D)
	$(PHANTOM) cube --out $(@D) --quiet
$(sens)/specimen/mesh/blocks.json: $(sens)/specimen/cube.stl $(MESH)
	@mkdir -p $(@D)
	$(MESH) $< --out $(@D) --blocks $(SENS_BLOCKS) --threads $(THREADS) --quiet
$(sens)/%/mesh/blocks.json: $(sens)/specimen/mesh/blocks.json
	@mkdir -p $(@D)
	cp $< $@
$(sens)/base/%: SCENE_ARGS = $(SENS_SCENE_ARGS)
# sens_param,PARAM: the variants' scene flags and the chart rule of one parameter.
define sens_param
$(foreach v,$(SENS_$(1)),$(eval $(sens)/$(1)-$(v)/%: SCENE_ARGS = $(SENS_SCENE_ARGS) $(SENS_$(1)_FLAG) $(v)))
$(sens)/$(1).svg: $(sens)/base/sim/summary.json $(foreach v,$(SENS_$(1)),$(sens)/$(1)-$(v)/sim/summary.json) $(CURVES)
	$(CURVES) $(sens)/base $(foreach v,$(SENS_$(1)),$(sens)/$(1)-$(v)) --out $$@ --title "$(SENS_$(1)_TITLE)"
endef
$(foreach p,$(SENS_PARAMS),$(eval $(call sens_param,$(p))))
sens_runs := base $(foreach p,$(SENS_PARAMS),$(foreach v,$(SENS_$(p)),$(p)-$(v)))
.PHONY: sensitivity
sensitivity: $(foreach p,$(SENS_PARAMS),$(sens)/$(p).svg)
	@for r in $(sens_runs); do printf '%-20s %s\n' "$$r" "$$(grep -m1 '"peak_load_n"' $(sens)/$$r/sim/summary.json | tr -d ' ,')"; done
	@echo "charts: $(foreach p,$(SENS_PARAMS),$(sens)/$(p).svg)"

# convergence, final step: peak load against block edge, and the coarsest edge within 2% of the finest.
$(OUT)/convergence/peaks.svg: $(conv_summaries) $(CURVES)
	$(CURVES) $(foreach e,$(CONV_EDGES_UM),$(OUT)/convergence/e$(e)) --out $@ --peaks-against "block edge (µm)"
convergence: $(OUT)/convergence/peaks.svg

# --- calibrate: the paper's Fig. 4 as one command (bbm-calibrate). Fits the plate modulus, the bond
# modulus and the bond strength of a coarse cube (CAL_BLOCKS blocks from the exact cube.stl) to the
# experiment's peak load and average stiffness (CAL_TARGET, row CAL_ROW), in at most CAL_MAX_RUNS
# simulations, and reports the calibrated run against the paper's BBM too. Quasi-static enough to
# mean something: the plate's impact force ρ·c·v·A (density scaling s multiplies ρ, c ∝ 1/√s) is
# about 70 N (4% of the target peak) at s = 1e4 and 0.05 m/s; at the other targets' 0.5 m/s it is
# ~700 N, which is most of their "peak". Outputs: out/calibrate/calibrate.json, calibrate.svg,
# scene-args.txt (the calibrated parameters as bbm-scene flags) and run-N/ per simulation.
CALIBRATE := $(BIN)/bbm-calibrate
$(CALIBRATE): tools ;
CAL_BLOCKS ?= 600
CAL_TARGET ?= $(ROOT)/fixtures/calibration/cube.csv
CAL_ROW ?= experiment
CAL_MAX_RUNS ?= 5
CAL_PLATE_KNOB ?= modulus
CAL_SCENE_ARGS ?= --density-scaling 1e4 --plate-speed-m-per-s 0.05 --settle-steps 100 --max-displacement-um 66 \
	--stop-fraction 0.8 --history-every 20
# CAL_PARAMS: the starting point, Table 1 values with PFC's bond radius rule (as CUBE_PARAMS). The search keeps
# Ē at this base value and fits the plates first (the paper's order); it raises Ē only when the cube alone is
# softer than the target. CAL_PARAMS="" starts from the scene defaults (face-area rule) as before.
CAL_PARAMS ?= --plate-modulus-gpa 70 --bond-modulus-gpa 70 --bond-strength-mpa 290 --bond-radius-rule min-enclosing
CAL_ARGS ?=
cal := $(OUT)/calibrate
$(cal)/phantom/cube.stl: $(PHANTOM)
	@mkdir -p $(@D)
	$(PHANTOM) cube --out $(@D) --quiet
$(cal)/mesh/blocks.json: $(cal)/phantom/cube.stl $(MESH)
	@mkdir -p $(@D)
	$(MESH) $< --out $(@D) --blocks $(CAL_BLOCKS) --threads $(THREADS) --quiet
$(cal)/%: SCENE_ARGS = $(CAL_SCENE_ARGS) $(CAL_PARAMS)
$(cal)/calibrate.json: $(cal)/scene/scene.json $(CAL_TARGET) $(CALIBRATE) $(SIMULATE)
	$(CALIBRATE) $< --target $(CAL_TARGET) --target-row $(CAL_ROW) --compare-row paper-bbm --simulate $(SIMULATE) \
		--out $(@D) --max-runs $(CAL_MAX_RUNS) --plate-knob $(CAL_PLATE_KNOB) --threads $(THREADS) $(CAL_ARGS)
.PHONY: calibrate
calibrate: $(cal)/calibrate.json

# --- tradeoff: what each setting costs in wall time against what it buys in accuracy, one chart per
# stage (out/tradeoff/<stage>.svg + .json, via bbm-tradeoff: labelled points, Pareto front) and one for
# the whole chain. Every point is a run folder out/tradeoff/<stage>/<setting>/ made by the stage rules.
#   segment  column3 phantom: voxel size (phantom voxel) × diffusion iterations; 1 − Dice vs truth
#   surface  column3 at 10 µm, 150 µm blocks: surface edge; volume/area vs the analytic grains
#   blocks   grain at 10 µm: block edge and grading; peak load and breakage energy vs the finest (e100)
#   sim      grain e150 blocks: density scaling × dt factor; peak and breakage energy vs ds1e3-dt0.8
#   pipeline grain: voxel, iterations and block edge together; vs the finest chain
TRADEOFF := $(BIN)/bbm-tradeoff
$(TRADEOFF): tools ;
trade := $(OUT)/tradeoff
TRADE_SEG ?= vox10-it10 vox15-it10 vox20-it10 vox10-it0 vox10-it3 vox10-it20
# se70 is left out: bbm-mesh fails on grain 2 there ("point 384 duplicates another vertex"; reported)
TRADE_SURF ?= se150 se100 se80 se60 se50
TRADE_BLOCKS ?= e100 e120 e150 e120-grade
TRADE_SIMS ?= ds1e3-dt0.8 ds3e3-dt0.8 ds1e4-dt0.8 ds1e4-dt0.4
TRADE_CHAINS ?= vox10-it10-e100 vox15-it10-e120 vox20-it3-e150
TRADE_SIM_ARGS ?= --max-displacement-um 100 --density-scaling 1e4 --plate-speed-m-per-s 0.5 --settle-steps 100 --history-every 20
# field N of a dash-separated setting name without its letter prefix: vox15-it10 -> 15, 10
tfield = $(shell echo '$(word $(2),$(subst -, ,$(1)))' | sed 's/^[a-z]*//')

define trade_seg
$(trade)/segment/$(1)/%: PHANTOM_ARGS = column3 --seed 1 --voxel-um $(call tfield,$(1),1)
$(trade)/segment/$(1)/%: SEGMENT_ARGS = --iterations $(call tfield,$(1),2)
endef
$(foreach s,$(TRADE_SEG),$(eval $(call trade_seg,$(s))))
$(trade)/segment.svg: $(foreach s,$(TRADE_SEG),$(trade)/segment/$(s)/segment/labels.tif) $(TRADEOFF)
	$(TRADEOFF) --stage segment $(foreach s,$(TRADE_SEG),$(trade)/segment/$(s)) --out $@ \
		--title "segmentation (column3): 1 − Dice against wall time"

# surface: one segmentation (the segment grid's vox10-it10), copied with its phantom.json.
$(trade)/surface/%/segment/labels.tif: $(trade)/segment/vox10-it10/segment/labels.tif
	@mkdir -p $(@D) $(@D)/../phantom
	cp $< $@
	cp $(trade)/segment/vox10-it10/phantom/phantom.json $(@D)/../phantom/phantom.json
$(foreach s,$(TRADE_SURF),$(eval $(trade)/surface/$(s)/%: MESH_ARGS = --edge-um 150 --surface-edge-um $(call tfield,$(s),1)))
$(trade)/surface.svg: $(foreach s,$(TRADE_SURF),$(trade)/surface/$(s)/mesh/blocks.json) $(TRADEOFF)
	$(TRADEOFF) --stage surface $(foreach s,$(TRADE_SURF),$(trade)/surface/$(s)) --out $@ \
		--title "surface (column3, 150 µm blocks): area error against wall time"

# blocks: one grain segmentation, copied; each edge (and grading) meshed and simulated.
$(trade)/grain/%: PHANTOM_ARGS = grain --seed 1 --voxel-um 10
$(trade)/blocks/%/segment/labels.tif: $(trade)/grain/segment/labels.tif
	@mkdir -p $(@D)
	cp $< $@
$(foreach s,$(TRADE_BLOCKS),$(eval $(trade)/blocks/$(s)/%: MESH_ARGS = --edge-um $(call tfield,$(s),1) $(if $(findstring grade,$(s)),--grade)))
$(trade)/blocks/%: SCENE_ARGS = $(TRADE_SIM_ARGS)
$(trade)/blocks.svg: $(foreach s,$(TRADE_BLOCKS),$(trade)/blocks/$(s)/sim/summary.json) $(TRADEOFF)
	$(TRADEOFF) --stage blocks $(foreach s,$(TRADE_BLOCKS),$(trade)/blocks/$(s)) --out $@ \
		--title "blocks (grain): peak load error against wall time, vs $(firstword $(TRADE_BLOCKS))"

# sim: the e150 grain blocks, copied; density scaling and dt factor.
$(trade)/sim/%/mesh/blocks.json: $(trade)/blocks/e150/mesh/blocks.json
	@mkdir -p $(@D)
	cp $< $@
$(foreach s,$(TRADE_SIMS),$(eval $(trade)/sim/$(s)/%: SCENE_ARGS = $(TRADE_SIM_ARGS) --density-scaling $(call tfield,$(s),1) --dt-factor $(call tfield,$(s),2)))
$(trade)/sim.svg: $(foreach s,$(TRADE_SIMS),$(trade)/sim/$(s)/sim/summary.json) $(TRADEOFF)
	$(TRADEOFF) --stage sim $(foreach s,$(TRADE_SIMS),$(trade)/sim/$(s)) --out $@ \
		--title "simulation (grain, e150): peak load error against wall time, vs $(firstword $(TRADE_SIMS))"

# pipeline: whole chains on the grain.
define trade_chain
$(trade)/pipeline/$(1)/%: PHANTOM_ARGS = grain --seed 1 --voxel-um $(call tfield,$(1),1)
$(trade)/pipeline/$(1)/%: SEGMENT_ARGS = --iterations $(call tfield,$(1),2)
$(trade)/pipeline/$(1)/%: MESH_ARGS = --edge-um $(call tfield,$(1),3)
$(trade)/pipeline/$(1)/%: SCENE_ARGS = $(TRADE_SIM_ARGS)
endef
$(foreach s,$(TRADE_CHAINS),$(eval $(call trade_chain,$(s))))
$(trade)/pipeline.svg: $(foreach s,$(TRADE_CHAINS),$(trade)/pipeline/$(s)/sim/summary.json) $(TRADEOFF)
	$(TRADEOFF) --stage pipeline $(foreach s,$(TRADE_CHAINS),$(trade)/pipeline/$(s)) --out $@ \
		--title "whole pipeline (grain): peak load error against wall time, vs $(firstword $(TRADE_CHAINS))"

.PHONY: tradeoff
tradeoff: $(foreach s,segment surface blocks sim pipeline,$(trade)/$(s).svg)
	@echo "charts: $^" | sed 's| [^ ]*bbm-tradeoff||'

# --- stability: one page of failure maps (out/stability/stability.html, via bbm-stability). The
# segmentation (noise × contact width) and surface (resolution) maps are the ones kept in docs/
# (their examples take minutes: the page says how to regenerate them); the DEM map is run here, a
# sweep of dt factor × density scaling on the sensitivity cube (SENS_BLOCKS blocks), 20 µm at
# 0.5 m/s, each run classified stable / inaccurate (energy balance or peak off by more than 5% of
# the most accurate run) / unstable (the simulator's watchdog stopped it).
STABILITY := $(BIN)/bbm-stability
$(STABILITY): tools ;
stab := $(OUT)/stability
STAB_DTS ?= 0.4 0.8 1.6 2.4 3.2 4.8 9.6
STAB_DSS ?= 1e2 1e3 1e4
STAB_SCENE_ARGS ?= --plate-speed-m-per-s 0.5 --settle-steps 50 --max-displacement-um 20 --history-every 10
stab_runs := $(foreach s,$(STAB_DSS),$(foreach d,$(STAB_DTS),ds$(s)-dt$(d)))
$(stab)/dem/%/mesh/blocks.json: $(sens)/specimen/mesh/blocks.json
	@mkdir -p $(@D)
	cp $< $@
$(foreach r,$(stab_runs),$(eval $(stab)/dem/$(r)/%: SCENE_ARGS = $(STAB_SCENE_ARGS) --density-scaling $(call tfield,$(r),1) --dt-factor $(call tfield,$(r),2)))
# A run that fails is a result here: its error output is kept as sim.err.
$(stab)/dem/%/sim.done: $(stab)/dem/%/scene/scene.json $(SIMULATE)
	rm -rf $(@D)/sim $(@D)/sim.err
	$(SIMULATE) $< --out $(@D)/sim --threads $(THREADS) --quiet 2> $(@D)/sim.err.tmp && rm -f $(@D)/sim.err.tmp || mv $(@D)/sim.err.tmp $(@D)/sim.err
	touch $@
$(stab)/stability.html: $(foreach r,$(stab_runs),$(stab)/dem/$(r)/sim.done) $(STABILITY)
	$(STABILITY) --docs $(ROOT)/docs --out $@ --dem-runs $(foreach r,$(stab_runs),$(stab)/dem/$(r)) \
		--dem-specimen "the $(SENS_BLOCKS)-block cube, $(STAB_SCENE_ARGS)"
.PHONY: stability
stability: $(stab)/stability.html
