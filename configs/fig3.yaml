# Fig. 3: distribution and scaling of δ_c over ensembles. One (N, Δφ) per run: examples/
# Makefile sweeps pack.N and pack.dphi with --set and fits them with `jamcli scaling`.
pack:
  N: 60
  dphi: 1.0e-5
  potential: spring
  packings: 10
  seed: 0
modes:
  select: all
deltac:
  form: true
  bins: 24
