# RockSample(7,8), RockSample(11,11) and Tag at 1 s per move with the settings of the README's
# table (RockSample(7,8) with prior_states 16), 100 seeded episodes each, as a sweep:
#   .venv/bin/rospomdp sweep benchmarks/sweeps/quality.yaml [--backend ray --address ADDR]
# benchmarks/quality.py remains the side-by-side run against pomdp_py (same seeds and true rock
# qualities there); this file gives rospomdp's own rows, report and resumable chunks.
models:
  - {path: ../domains/rocksample_7_8, name: "RockSample(7,8)", prior_states: 16}
  - {path: ../domains/rocksample_11_11, name: "RockSample(11,11)"}
  - {path: ../domains/tag, name: Tag}
planners: [pomcp]
settings:
  time: 1.0
seeds: 100
