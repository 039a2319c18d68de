# Fig. 1c: as Fig. 1b for N = 58 at Δφ = 1e-5, mode 40, 150 oscillations.
#   jamcli run configs/fig1c.yaml -d out/fig1c
pack:
  N: 58
  dphi: 1.0e-5
  potential: spring
  packings: 1
  seed: 1
modes:
  select: all
deltac:
  form: true
perturb:
  modes: [40]
  delta: {from: 1.0e-9, to: 1.0e-2, num: 71}
  oscillations: 150
  contact: one-sided
spectrum:
  window: hann
