# The CPU recipe (configs/dagger/cpu-recipe.yaml) with the authors' DDG instead of today's
# relabelling (docs/pipeline.md, "DDG"): the same expert data, round 0, rounds, steps and
# held-out picks, but each round's policy plays whole episodes, the window of the largest
# makespan jump of a fast expert (400 iterations) is relabelled with 32 expert steps from its
# start, and every fit reads the expert data with all relabelled data so far at 25 % of every
# batch (round.mode aggregate) instead of fine-tuning on the relabelled data alone.
#   python bench/loop_study.py --study ddg --workers 2 --threads 2   # this loop beside cpu-recipe.yaml's: hours
#   pipeline dagger --config configs/dagger/cpu-recipe-ddg.yaml --workers 2 --threads 2   # this loop alone
name: cpu-recipe-ddg
out: runs/dagger/cpu-recipe-ddg
seed: 0
expert:
  settings:
    maps: [mazes, random, house]
    mix: [0.4, 0.4, 0.2]
    agents: [8, 16, 24, 32, 48, 64]
    instances: 3000
    shard_instances: 50
    max_wait_fraction: 0.2
    expert: {max_iterations: 2000}
    format: [zarr]
    seed: 7
train:
  config: configs/train/quick.yaml
  settings: {validation.every_n_steps: 0, optim.warmup_steps: 100}
  steps: 2000
rounds: 6
round:
  mode: aggregate
  steps: 1200
  settings: {optim.lr: 1.0e-3, optim.min_lr: 1.0e-4, optim.warmup_steps: 20}
relabel:
  instances: 800
  settings:
    maps: [random, mazes]
    mix: [0.5, 0.5]
    agents: [16, 24, 32]
    expert: {max_iterations: 2000}
    max_wait_fraction: 0.3
    shard_instances: 20
    format: [zarr]
  mode: ddg
  window: 16
  jump: 3
  expert_steps: 32
  fast_iterations: 400
  share: 0.25
  sample: true
select:
  candidates: 3
  map_types: [random, mazes]
  agents: 24
  instances: 16
  seed: 11
  sample: true
