# The ARMadillo headline of README.md ("How well it plans") as a sweep: both worlds, 1 s per
# decision, 1000 root particles, 200 seeded episodes each.
#   .venv/bin/rospomdp sweep benchmarks/sweeps/armadillo.yaml                   # local processes
#   .venv/bin/rospomdp sweep benchmarks/sweeps/armadillo.yaml --backend ray     # a local Ray
# Writes benchmarks/sweeps/armadillo/{results.csv,results.json,report.html}; rerun to resume.
models:
  - {path: ../../examples/armadillo, name: world 1 (corridor), world: 1}
  - {path: ../../examples/armadillo, name: world 2 (outside lab 211), world: 2}
planners: [pomcp]
settings:
  time: 1.0
  root_particles: 1000
  particles: 80
seeds: 200
backend: local
