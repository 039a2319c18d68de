# Fig. 1b of Schreck et al. (PRL 2011): power spectrum against δ along mode 6 of an N = 12
# packing at Δφ = 1e-5 after 170 oscillations (one-sided springs). The inset (two-sided
# springs) is the same scene with --set perturb.contact=two-sided.
#   jamcli run configs/fig1b.yaml -d out/fig1b
pack:
  N: 12
  dphi: 1.0e-5
  potential: spring
  packings: 1
  seed: 1
modes:
  select: all
deltac:
  form: true
perturb:
  modes: [6]
  delta: {from: 1.0e-9, to: 3.0e-2, num: 76}   # δ [σ]: 10 points per decade
  oscillations: 170
  contact: one-sided
spectrum:
  window: hann
