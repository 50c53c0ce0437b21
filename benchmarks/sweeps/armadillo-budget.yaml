# How ARMadillo's return grows with the simulation budget (deterministic: same seeds, same
# episodes on any machine and backend), both worlds, 20 seeded episodes per cell.
#   .venv/bin/rospomdp sweep benchmarks/sweeps/armadillo-budget.yaml [--backend ray]
models:
  - {path: ../../examples/armadillo, name: w1, world: 1}
  - {path: ../../examples/armadillo, name: w2, world: 2}
planners: [pomcp]
settings:
  sims: [1000, 5000, 20000]
  root_particles: 1000
seeds: 20
