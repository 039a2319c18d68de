# Quickstart scene: one small packing end to end in well under a minute.
#   make demo            (or: jamcli run configs/quickstart.yaml -d demo-out)
# Each section names a stage to run; a stage without a section is not run, and nothing a
# scene does not ask for is computed or stored (trajectories only because of `spectrum`).
pack:
  N: 12            # disks: round(N/3) of diameter 1.4σ, the rest σ
  dphi: 1.0e-5     # Δφ = φ − φ_J
  potential: spring
  packings: 1
  seed: 1
modes:
  select: all      # all 2N'−2 modes (needed for δ_c statistics)
deltac:
  form: true       # also look for new contacts forming first
perturb:
  modes: [6]       # the mode of the paper's Fig. 1b
  delta: {from: 1.0e-8, to: 1.0e-2, num: 49}   # δ [σ], log-spaced across δ_c
  oscillations: 170
  contact: one-sided
spectrum:
  window: hann     # taper before the transform (line heights kept, leakage suppressed)
