# The paper's figures from the CLI stages. Runs that cross δ_c use velocity Verlet (the
# 4th-order bm4 loses its order, and can blow up, once contacts break: docs/benchmarks.md).
# Stores are targets: `make -j2` runs independent packings in parallel and a rerun redoes only what changed (a scene file is a prerequisite).
#
#   make -C examples            all figures at the small sizes (≈ 1 h on 2 cores)
#   make -C examples SIZE=paper the paper's sizes (N up to 1920; ≈ 10 h on 2 quiet cores)
#   make -C examples fig1b fig1c fig2 fig3
#   make -C examples SIZE=paper fig3-data fig2c-data onset smooth potentials-data \
#                               effective-threshold effective-convergence
#                               the tables of docs/reproduction.md (docs/data/*.csv, one target
#                               each; every row carries the jamcli_version that made it)
#   make -C examples check-data [QUICK=1]
#                               remake the cheapest row of each table and compare (check_data.py)
#
JAMCLI ?= $(abspath ../.venv/bin/jamcli)
CONFIGS := $(abspath ../configs)
OUT ?= out
SIZE ?= small

ifeq ($(SIZE),paper)
  # Fig. 3a: N = 60, 240, 1920 × Δφ = 1e-2, 1e-4, 1e-7 (≥ 10 packings); the inset all six Δφ.
  # Packings per N (what docs/reproduction.md ran on the shared 2-core machine: PACKINGS_1920 = 5
  # at 1e-7, 1e-4, 1e-2 and 4 at the other Δφ; give more where the machine allows).
  NS := 60 120 240 480 960 1920
  DPHIS := 1e-7 1e-6 1e-5 1e-4 1e-3 1e-2
  PACKINGS := 10
  PACKINGS_60 := 100
  PACKINGS_240 := 12
  PACKINGS_480 := 5
  PACKINGS_960 := 4
  PACKINGS_1920 := 5
  NLONG := 10000
  FIG2C_NS := 1 100 1000 10000
  FIG2C_MODES := all
  # onset at N = 1920 (packing 0 of the Fig. 3a groups): every 20th mode, 1 … 3661; at
  # Δφ = 1e-7 from mode 21 (ω_max/ω_1 = 5069 there: the 16-lane batch that holds mode 1 would
  # take ~25× the rest of the cell)
  ONSET_1920 := 1920_1e-7 1920_1e-4 1920_1e-2
  MODES1920 := [$(shell seq -s, 1 20 3676)]
  MODES1920_1e-7 := [$(shell seq -s, 21 20 3676)]
  # Hertz and rLJ: ⟨δ_c⟩ against N, packings per N
  POT_NS := 60 240 960 1920
  POT_PACKINGS_240 := 10
  POT_PACKINGS_960 := 4
  POT_PACKINGS_1920 := 4
  # issue 25: N = 960 and 1920 as one store per packing (seed shards), 10 seeds each
  POT_SHARD_NS := 960 1920
  POT_SEEDS := 10
else
  NS := 30 60 120 240
  DPHIS := 1e-7 1e-5 1e-3 1e-2
  PACKINGS := 6
  NLONG := 1000
  FIG2C_NS := 1 100 1000
  FIG2C_MODES := [2,10,20,30,40,50,60,70,80,90,100]
  POT_NS := 60 240
endif
PACKINGS_OF = $(or $(PACKINGS_$(1)),$(PACKINGS))
PY := $(abspath ../.venv/bin/python)
DOCDATA ?= $(abspath ../docs/data)

# stems are N_DPHI, e.g. 60_1e-5
N_of = $(word 1,$(subst _, ,$(1)))
D_of = $(word 2,$(subst _, ,$(1)))
RUN = $(JAMCLI)

.PHONY: all fig1b fig1c fig2 fig3 fig3-data fig2c-data convention onset new-contacts smooth \
	potentials-data effective effective-threshold effective-convergence check-data clean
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
# Fig. 2c at energy_tol 1e-2 (ω_max dt ≈ 0.2): ⟨A_k^k⟩ and δ* − δ_c agree with energy_tol 1e-4
# (n = 100) and 1e-3 (n = 1000) far inside their own errors at 3–10× fewer steps
# (`python -m benchmarks.fig2c`, docs/benchmarks.md §1e).
$(OUT)/fig2/c-n%.zarr: $(OUT)/fig2/perturb.zarr
	$(RUN) perturb $(OUT)/fig2/modes.zarr --deltac $(OUT)/fig2/deltac.zarr -c $(CONFIGS)/fig2.yaml \
	  --set perturb.bisect=false --set perturb.oscillations=$* --set "perturb.modes=$(FIG2C_MODES)" \
	  --set perturb.energy_tol=1e-2 \
	  --set "perturb.delta={offset: [1e-10, 3e-10, 1e-9, 3e-9, 1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4]}" \
	  -q -o $@ --force
FIG2C := $(foreach n,$(FIG2C_NS),$(OUT)/fig2/c-n$(n).zarr)
fig2: $(OUT)/fig2/a.zarr $(FIG2C)
	$(RUN) plot $(OUT)/fig2/a.zarr -o $(OUT)/fig2a.png
	$(RUN) plot $(OUT)/fig2/perturb.zarr -o $(OUT)/fig2b.png
	$(PY) delta_star.py $(FIG2C) --png $(OUT)/fig2c.png --csv $(OUT)/fig2/fig2c.csv | tee $(OUT)/fig2/delta_star.txt
# docs/data/fig2c.csv (SIZE=paper: n = 1, 1e2, 1e3, 1e4 over every mode)
fig2c-data: $(FIG2C)
	@mkdir -p $(DOCDATA)
	$(PY) delta_star.py $^ --csv $(DOCDATA)/fig2c.csv

# ---- Fig. 3: δ_c statistics over N and Δφ ------------------------------------------------
$(OUT)/fig3/pack_%.zarr: $(CONFIGS)/fig3.yaml
	@mkdir -p $(OUT)/fig3
	$(RUN) pack -c $< --set pack.N=$(call N_of,$*) --set pack.dphi=$(call D_of,$*) \
	  --set pack.packings=$(call PACKINGS_OF,$(call N_of,$*)) -q -o $@ --force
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

# ---- Tables of docs/reproduction.md ------------------------------------------------------
# One row per (N, Δφ) group; the λ/β convention test; the onset δ_c^a against δ_c and δ_c^(2)
# (bisection, rtol 1e-6, packing 0, at Δφ = 1e-7 … 1e-2 for N = 60, every 4th mode at 240 and,
# SIZE=paper, every 20th at 1920);
# new contacts first; the smooth nonlinearity of each potential below δ_c.
fig3-data: $(DELTAC)
	@mkdir -p $(DOCDATA)
	$(PY) fig3_groups.py $^ --csv $(DOCDATA)/fig3_groups.csv
convention: $(DELTAC)
	$(PY) convention.py $^ --nmin 60 --nmax 1920 --json $(OUT)/fig3/convention.json
new-contacts: $(DELTAC)
	$(PY) new_contacts.py fractions $^
	$(PY) new_contacts.py check $(OUT)/fig3/modes_$(lastword $(NS))_1e-2.zarr \
	  $(OUT)/fig3/deltac_$(lastword $(NS))_1e-2.zarr

ONSET_CELLS := $(foreach D,$(DPHIS),60_$(D)) $(foreach D,1e-7 1e-4 1e-2,240_$(D)) $(ONSET_1920)
MODES240 := [$(shell seq -s, 1 4 440)]
$(OUT)/onset/dca_%.zarr: $(OUT)/fig3/deltac_%.zarr
	@mkdir -p $(OUT)/onset
	$(RUN) perturb $(OUT)/fig3/modes_$*.zarr --deltac $< --set perturb.packings=[0] \
	  --set perturb.modes=$(or $(MODES$*),$(MODES$(call N_of,$*)),all) --set perturb.bisect=true \
	  --set perturb.bisect_rtol=1e-6 --set "perturb.delta={ratio: [0.5]}" \
	  --set perturb.oscillations=1 -q -o $@ --force
onset: $(foreach c,$(ONSET_CELLS),$(OUT)/onset/dca_$(c).zarr)
	@mkdir -p $(DOCDATA)
	$(PY) onset.py $^ --second-order --csv $(DOCDATA)/onset.csv

# Hertz and repulsive LJ beside the spring: ⟨δ_c⟩ against N (POT_NS; SIZE=paper up to 1920) at
# Δφ = 1e-2, 1e-5, and A_k^k
# below δ_c (δ/δ_c = 0.5, 0.1, 0.01; n = 100; N = 60, packing 0, every mode).
POTS := spring hertz rlj
POT_PACKINGS_60 := 10
POT_PACKINGS_OF = $(or $(POT_PACKINGS_$(1)),6)
$(OUT)/pot/pack_%.zarr: $(CONFIGS)/fig3.yaml
	@mkdir -p $(OUT)/pot
	$(RUN) pack -c $< --set pack.potential=$(word 1,$(subst _, ,$*)) \
	  --set pack.N=$(word 2,$(subst _, ,$*)) --set pack.dphi=$(word 3,$(subst _, ,$*)) \
	  --set pack.packings=$(call POT_PACKINGS_OF,$(word 2,$(subst _, ,$*))) -q -o $@ --force
$(OUT)/pot/modes_%.zarr: $(OUT)/pot/pack_%.zarr
	$(RUN) modes $< -q -o $@ --force
$(OUT)/pot/deltac_%.zarr: $(OUT)/pot/modes_%.zarr
	$(RUN) deltac $< -q -o $@ --force
$(OUT)/pot/smooth_%.zarr: $(OUT)/pot/deltac_%.zarr
	$(RUN) perturb $(OUT)/pot/modes_$*.zarr --deltac $< --set perturb.packings=[0] \
	  --set "perturb.delta={ratio: [0.5, 0.1, 0.01]}" --set perturb.oscillations=100 -q -o $@ --force
POT_DELTAC := $(foreach P,$(POTS),$(foreach N,$(POT_NS),$(foreach D,1e-2 1e-5,$(OUT)/pot/deltac_$(P)_$(N)_$(D).zarr)))
SMOOTH := $(foreach P,$(POTS),$(foreach D,1e-2 1e-5,$(OUT)/pot/smooth_$(P)_60_$(D).zarr))
smooth: $(SMOOTH)
	@mkdir -p $(DOCDATA)
	$(PY) smooth.py $^ --csv $(DOCDATA)/smooth.csv

# One store per packing (issue 25): stem POT_N_DPHI_sSEED, e.g. hertz_1920_1e-2_s3 is seed 3 alone,
# so an ensemble grows a seed at a time and a sweep stopped midway keeps every finished packing
# (fig3_groups.py pools the shards of a group). One worker per stage: run lanes with make -j.
word_of = $(word $(2),$(subst _, ,$(1)))
$(OUT)/seed/pack_%.zarr: $(CONFIGS)/fig3.yaml
	@mkdir -p $(OUT)/seed
	$(RUN) pack -c $< --set pack.potential=$(call word_of,$*,1) --set pack.N=$(call word_of,$*,2) \
	  --set pack.dphi=$(call word_of,$*,3) --set pack.seed=$(patsubst s%,%,$(call word_of,$*,4)) \
	  --set pack.packings=1 --set pack.workers=1 -q -o $@ --force
$(OUT)/seed/modes_%.zarr: $(OUT)/seed/pack_%.zarr
	$(RUN) modes $< --set modes.workers=1 -q -o $@ --force
$(OUT)/seed/deltac_%.zarr: $(OUT)/seed/modes_%.zarr
	$(RUN) deltac $< --set deltac.workers=1 -q -o $@ --force

# docs/data/potentials.csv (one row per group), potentials_packings.csv (per packing: ⟨δ_c⟩, the
# form-first fraction) and potential_fits.csv (λ_T, scaled errors, the difference from the
# spring with its significance): N in POT_SHARD_NS as seed shards, the smaller N as one store.
# EXISTING=1 writes the tables from the stores that exist (what a stopped sweep finished).
POT_SEED_LIST := $(shell seq 0 $$(( $(or $(POT_SEEDS),1) - 1 )))
POT_WANT := $(foreach P,$(POTS),$(foreach D,1e-2 1e-5,\
  $(foreach N,$(filter-out $(POT_SHARD_NS),$(POT_NS)),$(OUT)/pot/deltac_$(P)_$(N)_$(D).zarr) \
  $(foreach N,$(POT_SHARD_NS),$(foreach s,$(POT_SEED_LIST),$(OUT)/seed/deltac_$(P)_$(N)_$(D)_s$(s).zarr))))
potentials-data: $(if $(EXISTING),$(wildcard $(POT_WANT)),$(POT_WANT))
	@mkdir -p $(DOCDATA)
	$(PY) potentials.py groups $^ --csv $(DOCDATA)/potentials.csv \
	  --packings-csv $(DOCDATA)/potentials_packings.csv
	$(PY) potentials.py fits $(DOCDATA)/potentials.csv --csv $(DOCDATA)/potential_fits.csv

# Past the paper (issue 14): effective modes K ê = ω² C ê of thermal runs against the harmonic
# ones, E/E* = 1e-3 … 1e3 (N = 32, Δφ = 1e-3, one- and two-sided springs; < 1 min each).
$(OUT)/effective/effective.zarr: $(CONFIGS)/effective.yaml | $(OUT)
	$(RUN) run $< -d $(OUT)/effective -q --force
$(OUT)/effective-two/effective.zarr: $(CONFIGS)/effective.yaml | $(OUT)
	$(RUN) run $< -d $(OUT)/effective-two -q --force --set perturb.contact=two-sided
effective: $(OUT)/effective/effective.zarr $(OUT)/effective-two/effective.zarr
	$(RUN) info $(OUT)/effective/effective.zarr | grep -E "median_(overlap|frequency)"
	$(RUN) info $(OUT)/effective-two/effective.zarr | grep -E "median_(overlap|frequency)"
# ε_m (median best overlap through 0.9) against N = 16 … 256 and Δφ = 1e-5 … 1e-2 against E*
# per particle (docs/reproduction.md's last section; ≈ 2 h of CPU, one core).
effective-threshold:
	@mkdir -p $(DOCDATA) $(OUT)/eff
	for d in 1e-5 1e-4 1e-3 1e-2; do \
	  $(PY) effective_threshold.py run --N 16 --N 32 --N 64 --N 128 --dphi $$d -o $(OUT)/eff; done
	$(PY) effective_threshold.py run --N 256 --dphi 1e-3 --dphi 1e-2 -o $(OUT)/eff
	$(PY) effective_threshold.py analyse $(OUT)/eff/*.csv --csv $(DOCDATA)/effective_threshold.csv \
	  --png $(abspath ../docs/figures)/effective_threshold.png
# ε_m/E*_p against run length (10, 50, 250 periods of the slowest mode) and energy grid (16
# points per decade over ε_p/E*_p = 0.1 … 10, read also at 4 and 1 per decade), N = 16,
# Δφ = 1e-3, packings from seeds 0–4 (issue 25; docs/data/effective_convergence.csv).
EFF_CONV_PERIODS ?= 10 50 250
EFF_CONV := $(foreach P,$(EFF_CONV_PERIODS),$(OUT)/effconv/P$(P)/runs_N16_dphi0.001.csv)
$(OUT)/effconv/P%/runs_N16_dphi0.001.csv:
	$(PY) effective_threshold.py run --N 16 --dphi 1e-3 --packings 5 --seed 0 --periods $* \
	  --per-decade 16 --ratio-from 0.1 --ratio-to 10 -o $(OUT)/effconv/P$*
effective-convergence: $(if $(EXISTING),$(wildcard $(EFF_CONV)),$(EFF_CONV))
	@mkdir -p $(DOCDATA)
	$(PY) effective_threshold.py convergence $^ --per-decade 16 --per-decade 4 \
	  --per-decade 1 --csv $(DOCDATA)/effective_convergence.csv

# every table's cheapest row remade with this jamcli and compared (QUICK=1: the seconds-long
# ones, what `make test` runs)
check-data:
	$(PY) check_data.py $(if $(QUICK),--quick)

clean:
	rm -rf $(OUT)
