# The paper's figures from the CLI stages. Runs that cross δ_c use velocity Verlet (the
# 4th-order bm4 loses its order, and can blow up, once contacts break: docs/benchmarks.md).
# Stores are targets: `make -j2` runs independent packings in parallel and a rerun redoes only what changed (a scene file is a prerequisite).
#
#   make -C examples            all figures at the small sizes (≈ 1 h on 2 cores)
#   make -C examples SIZE=paper the paper's sizes (N up to 1920, larger ensembles: days)
#   make -C examples fig1b fig1c fig2 fig3
#
JAMCLI ?= $(abspath ../.venv/bin/jamcli)
CONFIGS := $(abspath ../configs)
OUT ?= out
SIZE ?= small

ifeq ($(SIZE),paper)
  NS := 60 120 240 480 960 1920
  DPHIS := 1e-7 1e-6 1e-5 1e-4 1e-3 1e-2
  PACKINGS := 100
  NLONG := 10000
  FIG2C_MODES := all
else
  NS := 30 60 120 240
  DPHIS := 1e-7 1e-5 1e-3 1e-2
  PACKINGS := 6
  NLONG := 1000
  FIG2C_MODES := [2,10,20,30,40,50,60,70,80,90,100]
endif

# stems are N_DPHI, e.g. 60_1e-5
N_of = $(word 1,$(subst _, ,$(1)))
D_of = $(word 2,$(subst _, ,$(1)))
RUN = $(JAMCLI)

.PHONY: all fig1b fig1c fig2 fig3 clean
.SECONDARY:

all: fig1b fig1c fig2 fig3

$(OUT):
	mkdir -p $@

# ---- Fig. 1: spectra against δ, one- and two-sided -------------------------------------
$(OUT)/fig1b/spectrum.zarr: $(CONFIGS)/fig1b.yaml | $(OUT)
	$(RUN) run $< -d $(OUT)/fig1b -q --force
$(OUT)/fig1b-two/spectrum.zarr: $(CONFIGS)/fig1b.yaml | $(OUT)
	$(RUN) run $< -d $(OUT)/fig1b-two -q --force --set perturb.contact=two-sided \
	  --set "perturb.delta={from: 1.0e-9, to: 0.3, num: 86}"
$(OUT)/fig1b/compare.zarr: $(OUT)/fig1b/spectrum.zarr $(OUT)/fig1b-two/spectrum.zarr
	$(RUN) spectrum $(OUT)/fig1b/perturb.zarr --reference $(OUT)/fig1b-two/spectrum.zarr \
	  -o $@ --force
fig1b: $(OUT)/fig1b/compare.zarr
	$(RUN) plot $(OUT)/fig1b-two/spectrum.zarr -o $(OUT)/fig1b-two.png
	$(RUN) info $< | grep -E "onset|reference"

$(OUT)/fig1c/spectrum.zarr: $(CONFIGS)/fig1c.yaml | $(OUT)
	$(RUN) run $< -d $(OUT)/fig1c -q --force
fig1c: $(OUT)/fig1c/spectrum.zarr

# ---- Fig. 2: harmonicity, δ_c^a against δ_c, decay against δ − δ_c -------------------
$(OUT)/fig2/perturb.zarr: $(CONFIGS)/fig2.yaml | $(OUT)
	$(RUN) run $< -d $(OUT)/fig2 -q --force
$(OUT)/fig2/a.zarr: $(OUT)/fig2/perturb.zarr
	$(RUN) perturb $(OUT)/fig2/modes.zarr --deltac $(OUT)/fig2/deltac.zarr -c $(CONFIGS)/fig2.yaml \
	  --set perturb.modes=[5,40,80,106] --set perturb.bisect=false \
	  --set "perturb.delta={from: 1.0e-8, to: 1.0e-3, num: 41}" \
	  --set perturb.oscillations=$(NLONG) -q -o $@ --force
$(OUT)/fig2/c-n%.zarr: $(OUT)/fig2/perturb.zarr
	$(RUN) perturb $(OUT)/fig2/modes.zarr --deltac $(OUT)/fig2/deltac.zarr -c $(CONFIGS)/fig2.yaml \
	  --set perturb.bisect=false --set perturb.oscillations=$* --set "perturb.modes=$(FIG2C_MODES)" \
	  --set "perturb.delta={offset: [1e-10, 3e-10, 1e-9, 3e-9, 1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4]}" \
	  -q -o $@ --force
FIG2C := $(OUT)/fig2/c-n1.zarr $(OUT)/fig2/c-n100.zarr $(OUT)/fig2/c-n$(NLONG).zarr
fig2: $(OUT)/fig2/a.zarr $(FIG2C)
	$(RUN) plot $(OUT)/fig2/a.zarr -o $(OUT)/fig2a.png
	$(RUN) plot $(OUT)/fig2/perturb.zarr -o $(OUT)/fig2b.png
	$(abspath ../.venv/bin/python) delta_star.py $(FIG2C) --png $(OUT)/fig2c.png | tee $(OUT)/fig2/delta_star.txt

# ---- Fig. 3: δ_c statistics over N and Δφ ------------------------------------------------
$(OUT)/fig3/pack_%.zarr: $(CONFIGS)/fig3.yaml
	@mkdir -p $(OUT)/fig3
	$(RUN) pack -c $< --set pack.N=$(call N_of,$*) --set pack.dphi=$(call D_of,$*) \
	  --set pack.packings=$(PACKINGS) -q -o $@ --force
$(OUT)/fig3/modes_%.zarr: $(OUT)/fig3/pack_%.zarr
	$(RUN) modes $< -q -o $@ --force
$(OUT)/fig3/deltac_%.zarr: $(OUT)/fig3/modes_%.zarr
	$(RUN) deltac $< -q -o $@ --force > $(OUT)/fig3/deltac_$*.txt
DELTAC := $(foreach N,$(NS),$(foreach D,$(DPHIS),$(OUT)/fig3/deltac_$(N)_$(D).zarr))
$(OUT)/fig3/scaling.zarr: $(DELTAC)
	$(RUN) scaling $^ -o $@ --force | tee $(OUT)/fig3/scaling.txt
fig3: $(OUT)/fig3/scaling.zarr
	$(RUN) plot $(DELTAC) -o $(OUT)/fig3a.png
	$(RUN) plot $< -o $(OUT)/fig3b.png

clean:
	rm -rf $(OUT)
