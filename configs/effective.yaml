# Effective modes from the dynamics (issue 14): below what energy per particle do the modes
# of the average packing — K ê = ω² C ê from the covariances of constant-energy runs — match
# the harmonic ones?  jamcli run configs/effective.yaml -d out/effective   (< 1 min)
# Thermal runs keep only the running sums Σu, Σuuᵀ, Σvvᵀ (2 × 8 (2N′)² bytes each), never
# a trajectory; `effective` solves K ê = ω² C ê per run and compares with the harmonic modes.
pack:
  N: 32
  dphi: 1.0e-3
  potential: spring
  packings: 2
  seed: 1
modes:
  select: all          # thermal starts excite every mode: all are needed
deltac:
  form: true           # E* = ⟨ω_k² δ_c²⟩ of each packing, for the energy ratios
perturb:
  initial: thermal     # every mode at equal energy, random phases
  energy: {ratio: [1.0e-3, 1.0e-2, 1.0e-1, 1.0, 1.0e+1, 1.0e+2, 1.0e+3]}  # total E / E*
  repeats: 3           # random phases per (packing, energy): the error bar
  oscillations: 50     # run length in periods of the slowest mode (error ∝ 1/n)
  contact: one-sided
effective: {}
