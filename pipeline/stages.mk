# Stage rules shared by every study. A study sets the variables of its folder, e.g.
#   out/demo/phantom/volume.tif: PHANTOM_ARGS = column3 --seed 1
# and the pattern rules below make the chain under out/<study>/.

# phantom -> volume.tif, truth.tif, phantom.json
$(OUT)/%/phantom/volume.tif: $(PHANTOM)
	@mkdir -p $(@D)
	$(PHANTOM) $(PHANTOM_ARGS) --out $(@D) --quiet

# segment -> labels.tif, segment.json (accuracy against truth.tif)
$(OUT)/%/segment/labels.tif: $(OUT)/%/phantom/volume.tif $(SEGMENT)
	@mkdir -p $(@D)
	$(SEGMENT) $< --out $(@D) --truth $(<D)/truth.tif --threads $(THREADS) --quiet $(SEGMENT_ARGS)

# mesh -> surfaces/, blocks.json, blocks.vtu, mesh.json
$(OUT)/%/mesh/blocks.json: $(OUT)/%/segment/labels.tif $(MESH)
	@mkdir -p $(@D)
	$(MESH) $< --out $(@D) --threads $(THREADS) --quiet $(MESH_ARGS)

# scene -> scene.json (plates on the blocks' extremes)
$(OUT)/%/scene/scene.json: $(OUT)/%/mesh/blocks.json $(SCENE)
	@mkdir -p $(@D)
	$(SCENE) $< --out $(@D) $(SCENE_ARGS)

# simulate -> history.csv, summary.json, frames/, run.pvd, force_displacement.svg
$(OUT)/%/sim/summary.json: $(OUT)/%/scene/scene.json $(SIMULATE)
	@mkdir -p $(@D)
	$(SIMULATE) $< --out $(@D) --threads $(THREADS) --quiet $(SIM_ARGS)

# report -> report.html, and the headline figures on the terminal
$(OUT)/%/report.html: $(OUT)/%/sim/summary.json $(REPORT)
	$(REPORT) $(OUT)/$* --out $(OUT)/$*
