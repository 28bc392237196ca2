# bbm pipeline: the reference paper's specimens as file-based make targets.
#
#   make demo            column3 phantom -> segment -> mesh -> simulate -> report (the README's command)
#   make cube            1 mm calibration cube, ~6,600 bonded blocks, unconfined 1D compression
#   make grain           one rough grain between plates
#   make column3         three grains in the frictionless mold (real shapes)
#   make column3-spheres the same with equal-volume spheres
#   make cube-meshes     the cube's peak over mesh realisations (lattice jitter x seed)
#   make convergence     peak load against block edge length (paper Fig. 5)
#   make sensitivity     one parameter at a time on a coarse cube (paper Fig. 3)
#   make calibrate       fit plate modulus, bond modulus and strength to the cube experiment (Fig. 4)
#   make tradeoff        accuracy against wall time per stage and for the whole chain (Pareto fronts)
#   make stability       failure maps of every stage on one page
#   make report          HTML pages of every run present under out/
#
# Outputs go to out/<target>/{phantom,segment,mesh,scene,sim}/ and out/<target>/report.html.
# Every rule depends on its inputs and the binary that makes it, so only what changed reruns;
# `make -j2` is safe (no two rules write the same file). Override any variable on the command line,
# e.g. `make demo DEMO_EDGE_UM=120`.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DELETE_ON_ERROR:

ROOT := $(abspath ..)
# Where cargo puts the release binaries: $CARGO_TARGET_DIR when it is set (relative to the
# repository root, where the build below runs), else target/.
TARGET_DIR := $(if $(CARGO_TARGET_DIR),$(abspath $(if $(filter /%,$(CARGO_TARGET_DIR)),,$(ROOT)/)$(CARGO_TARGET_DIR)),$(ROOT)/target)
BIN := $(TARGET_DIR)/release
OUT := out
CARGO ?= cargo
THREADS ?= 2
# BUILD=0 uses the binaries already in BIN (the cross-stage test points BIN at its own build).
BUILD ?= 1

PHANTOM := $(BIN)/bbm-phantom
SEGMENT := $(BIN)/bbm-segment
MESH := $(BIN)/bbm-mesh
SIMULATE := $(BIN)/bbm-simulate
SCENE := $(BIN)/bbm-scene
REPORT := $(BIN)/bbm-report
TOOLS := $(PHANTOM) $(SEGMENT) $(MESH) $(SIMULATE) $(SCENE) $(REPORT)

.PHONY: all demo cube cube-meshes grain column3 column3-spheres convergence sensitivity calibrate tradeoff stability report tools clean help
all: demo

help:
	@sed -n '3,18p' Makefile

# One cargo call builds every binary; cargo itself decides whether anything changed, and leaves
# the files untouched when nothing did, so the stage rules below rerun only on real changes.
tools:
ifeq ($(BUILD),1)
	@echo "building the release binaries (the first time takes several minutes)..."
	@cd $(ROOT) && $(CARGO) build --release --quiet -p bbm-phantom -p bbm-segment -p bbm-mesh -p bbm-sim -p bbm-report
endif
$(TOOLS): tools ;

include stages.mk
include studies.mk

# Keep every stage output (pattern-rule intermediates are results here, not scratch): .PRECIOUS
# takes the rules' target patterns literally. Not `.SECONDARY:` with no prerequisites: that makes
# every target intermediate, and a missing one (a variant newly added to a study grid) is then not
# made when the study's chart is newer than its inputs.
.PRECIOUS: $(OUT)/%/phantom/volume.tif $(OUT)/%/segment/labels.tif $(OUT)/%/mesh/blocks.json \
	$(OUT)/%/scene/scene.json $(OUT)/%/sim/summary.json $(OUT)/%/report.html \
	$(OUT)/convergence/e%/segment/labels.tif $(OUT)/convergence/e%/mesh/blocks.json $(sens)/%/mesh/blocks.json $(cm)/j%/mesh/blocks.json \
	$(trade)/surface/%/segment/labels.tif $(trade)/blocks/%/segment/labels.tif $(trade)/sim/%/mesh/blocks.json \
	$(stab)/dem/%/mesh/blocks.json $(stab)/dem/%/sim.done

clean:
	rm -rf $(OUT)
