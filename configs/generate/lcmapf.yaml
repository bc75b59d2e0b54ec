# The paper-scale dataset of LC-MAPF: ~23.5 M samples (one sample = one timestep of one
# instance with all its agents; ~750-870 M agent rows), maps mixed 0.6 : 0.2 : 0.2 from mazes,
# random and house, waits capped at 20 % of the labels.
#
#   pipeline generate --config configs/generate/lcmapf.yaml --address <head>:6379 --out /nfs/lcmapf
#
# The folder must be on a file system every Ray node sees. What it costs (measured, see
# docs/benchmarks/pipeline.md): ~820 M agent rows; at this expert budget, 3,000 planner
# iterations, the pipeline keeps ~2,550 agent rows per worker-second under the 20 % wait cap
# (a quiet Intel Xeon; ~4,100 per CPU-second on an AMD EPYC family 26), so ~90 core-hours
# (about 1.4 hours on a 64-core cluster). The budget was chosen by training a policy on each
# budget's labels (docs/benchmarks/pipeline.md, "What the expert's budget buys"): 3,000 and
# 10,000 iterations train policies that solve alike, 1,000 a worse one; 10,000 costs 2.8x the
# solving. A dataset started with the earlier default continues with --set max_iterations=10000.
# On disk: ~5,700 shards of 4,096 samples; the uncompressed webdataset tars ~310 GB (415 B per
# agent row), the zarr shards of schema 2 (plans, the default) ~2.4 GB (3.2 B per row; schema 1's
# tokens ~57 GB): docs/BENCHMARKS.md, "Paper scale".

maps: [mazes, random, house]
mix: [0.6, 0.2, 0.2]
samples: 23500000
instances: null
agents: [32]                 # the authors' dataset generator: 32 agents (750 M pairs / 23.5 M samples)
expert: lacam*
max_iterations: 3000
time_limit: null
max_episode_steps: 256        # the authors' episodes: 256 steps ...
too_long: cut                 # ... a longer plan cut there, its prefix kept
max_wait_fraction: 0.2
wait_cap_scope: pooled        # the cap over the timesteps of several instances (the authors' buffer) ...
wait_cap_pool: 2000           # ... of at least 2,000 timesteps
format: [zarr, webdataset]
neighbours: manhattan         # the authors' generator's slots: nearest by |drow|+|dcol|, reachable or not
shard_size: 4096
shard_instances: 16
seed: 0
map_params: {}
benchmark: default

out: ./data/lcmapf
workers: null
address: null
retries: 3
