# Quickstart scene: one small packing, end to end in well under a minute.
# Run it with `make demo` (or `jamcli run configs/quickstart.yaml -d demo-out`).
# Each section names a stage to run; leave a section out and that stage is not run.
pack:
  N: 12            # disks: round(N/3) of diameter 1.4σ, the rest σ
  dphi: 1.0e-5     # Δφ = φ − φ_J
  potential: spring
  packings: 1
  seed: 1
