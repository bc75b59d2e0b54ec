# The CPU recipe of docs/RESULTS.md (section 6): expert data on the three training map types,
# the 88 k-parameter quick model, then six DAgger rounds, each relabelling the current
# policy's closed-loop states at 16-32 agents and fine-tuning on them alone (an aggregate with
# the expert data drowns the relabelled states: 0.2 M rows beside 1.5 M), each round's
# checkpoint picked on generated held-out random and mazes maps at 24 agents.
#   pipeline dagger --config configs/dagger/cpu-recipe.yaml --workers 2 --threads 2   # ~1 h 50 min
name: cpu-recipe
out: runs/dagger/cpu-recipe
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
  mode: fine_tune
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
  every: 4
  horizon: 4
  stuck: 0
  sample: true
select:
  candidates: 3
  map_types: [random, mazes]
  agents: 24
  instances: 16
  seed: 11
  sample: true
