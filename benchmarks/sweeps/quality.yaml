# RockSample(7,8), RockSample(11,11) and Tag at 1 s per move with the settings of the README's
# table (RockSample(7,8) with prior_states 16), 100 seeded episodes each, as a sweep:
#   .venv/bin/rospomdp sweep benchmarks/sweeps/quality.yaml [--backend ray --address ADDR]
# benchmarks/quality.py builds the same kind of sweep from its flags (its printed table, with
# the published figures and pomdp_py side by side, comes from the sweep's results table):
#   .venv/bin/python benchmarks/quality.py --domain rocksample_7_8 tag --output DIR [--backend ray]
models:
  - {path: ../domains/rocksample_7_8, name: "RockSample(7,8)", prior_states: 16}
  - {path: ../domains/rocksample_11_11, name: "RockSample(11,11)"}
  - {path: ../domains/tag, name: Tag}
planners: [pomcp]
settings:
  time: 1.0
seeds: 100
