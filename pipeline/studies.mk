# The studies: each sets the parameters of its stage chain.

# --- demo: column3, coarse blocks, density scaling 1e4 and a 0.5 m/s plate so it finishes in
# about a minute on 2 cores (the paper's 0.035 m/s with real density is the column3 target).
DEMO_EDGE_UM ?= 150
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
COLUMN3_SCENE_ARGS ?= --density-scaling 1e4 --plate-speed-m-per-s 0.5 --settle-steps 200
$(OUT)/column3/%: PHANTOM_ARGS = column3 --seed 1
$(OUT)/column3/%: MESH_ARGS = --edge-um $(COLUMN3_EDGE_UM)
$(OUT)/column3/%: SCENE_ARGS = --mold-radius-um 500 --max-displacement-um 150 --overlap-tolerance-um 40 $(COLUMN3_SCENE_ARGS)
column3: $(OUT)/column3/report.html

$(OUT)/column3-spheres/%: PHANTOM_ARGS = column3 --seed 1
$(OUT)/column3-spheres/%: MESH_ARGS = --edge-um $(COLUMN3_EDGE_UM) --shape sphere
$(OUT)/column3-spheres/%: SCENE_ARGS = --mold-radius-um 500 --max-displacement-um 150 --overlap-tolerance-um 40 $(COLUMN3_SCENE_ARGS)
column3-spheres: $(OUT)/column3-spheres/report.html

# --- grain: one rough grain between plates (Fig. 2b, Table 2).
$(OUT)/grain/%: PHANTOM_ARGS = grain --seed 1
$(OUT)/grain/%: MESH_ARGS = --edge-um 80
$(OUT)/grain/%: SCENE_ARGS = --max-displacement-um 120 --density-scaling 1e4 --plate-speed-m-per-s 0.5 --settle-steps 200
grain: $(OUT)/grain/report.html

# --- cube: the calibration cube is filled from its exact surface, not a scan (Fig. 2a, Table 2).
CUBE_BLOCKS ?= 6600
$(OUT)/cube/phantom/cube.stl: $(PHANTOM)
	@mkdir -p $(@D)
	$(PHANTOM) cube --out $(@D) --quiet
$(OUT)/cube/mesh/blocks.json: $(OUT)/cube/phantom/cube.stl $(MESH)
	@mkdir -p $(@D)
	$(MESH) $< --out $(@D) --blocks $(CUBE_BLOCKS) --threads $(THREADS) --quiet
$(OUT)/cube/%: SCENE_ARGS = --max-displacement-um 40 --density-scaling 100
$(OUT)/cube/report.html: $(OUT)/cube/sim/summary.json $(REPORT)
	$(REPORT) $(OUT)/cube --out $(OUT)/cube
cube: $(OUT)/cube/report.html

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
