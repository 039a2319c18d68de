# Fig. 2: harmonicity A_k^k and ΔN_c against δ (2a), the measured onset δ_c^a against the
# analytic δ_c for every mode (2b), and A_k^k against δ − δ_c for n = 1, 1e2, 1e4 (2c);
# N = 58, Δφ = 1e-5. examples/Makefile runs the perturb stage of this scene several times
# with --set (a δ grid per panel, n per curve); `jamcli run` gives the bisection of 2b.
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
  modes: all
  delta: {ratio: [0.999, 1.001]}   # just below / above δ_c(k) of each mode
  oscillations: 100
  contact: one-sided
  bisect: true                     # δ_c^a(k): the network changes within n_b oscillations
  bisect_oscillations: 2
  bisect_rtol: 1.0e-4
