# The CPU recipe's second phase (docs/RESULTS.md, section 6): more DAgger rounds from the first
# phase's policy (configs/dagger/cpu-recipe.yaml), now relabelling at every density of the
# benchmark (16-64 agents: the first phase drew 16-32 and fails from 32 on), each round
# fine-tuning on its own and the previous round's relabelled data (one dense round alone
# forgot mazes at 24 agents), the pick made on held-out maps at 32 agents.
#   pipeline dagger --config configs/dagger/cpu-recipe.yaml --workers 2 --threads 2
#   pipeline dagger --config configs/dagger/cpu-recipe-dense.yaml --workers 2 --threads 2
name: cpu-recipe-dense
out: runs/dagger/cpu-recipe-dense
seed: 100
init:
  checkpoint: runs/dagger/cpu-recipe/policy.ckpt
train:
  config: configs/train/quick.yaml
  settings: {validation.every_n_steps: 0}
rounds: 5
round:
  mode: fine_tune
  window: 2
  steps: 1200
  settings: {optim.lr: 1.0e-3, optim.min_lr: 1.0e-4, optim.warmup_steps: 20}
relabel:
  instances: 800
  settings:
    maps: [random, mazes]
    mix: [0.5, 0.5]
    agents: [16, 24, 32, 48, 64]
    expert: {max_iterations: 2000}
    max_wait_fraction: 0.3
    shard_instances: 20
    format: [zarr]
    seed: 50000
  every: 4
  horizon: 4
  stuck: 0
  sample: true
select:
  candidates: 3
  map_types: [random, mazes]
  agents: 32
  instances: 16
  seed: 11
  sample: true
