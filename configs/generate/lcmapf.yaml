# The paper-scale dataset of LC-MAPF: ~23.5 M samples (one sample = one timestep of one
# instance with all its agents; 32 agents: ~752 M agent rows), maps mixed 0.6 : 0.2 : 0.2 from
# mazes, random and house, waits capped at 20 % of the labels. Where the paper is silent, the
# authors' code (MAPF-GPT-DDG, dataset_generator/): 32 agents, 256-step episodes (a longer
# plan cut there), the cap pooled over >= 2,000 timesteps: docs/pipeline.md, "The LC-MAPF recipe".
#
#   pipeline generate --config configs/generate/lcmapf.yaml --address <head>:6379 --out /nfs/lcmapf
#
# The folder must be on a file system every Ray node sees. What it costs: at these settings
# the pipeline keeps ~2,600 agent rows per CPU-second (8,192 samples on a shared AMD EPYC
# family 25, 2026-12-24; no plan of 656 needed the cut), so ~80 core-hours for 752 M rows. The
# expert's 3,000 planner iterations label better than the authors' 10 s lacam0 (SoC / LB 1.256
# against 1.414 on 24 of these instances: docs/benchmarks/pipeline.md, "Labels against the
# authors' expert") and train as well as 10,000 ("What the expert's budget buys"; 1,000 trains
# worse). A dataset started with the earlier recipe (agents 16-64, 128 steps dropped, the cap per
# instance) continues with --set agents=16,24,32,48,64 --set max_episode_steps=128 --set
# too_long=drop --set wait_cap_scope=instance (and --set expert.max_iterations=10000 before issue 16).
# On disk (measured at the earlier agent counts: docs/BENCHMARKS.md, "Paper scale"): ~415 B
# per agent row in the uncompressed webdataset tars, ~3.2 B in the zarr shards of schema 2.

maps: [mazes, random, house]
mix: [0.6, 0.2, 0.2]
samples: 23500000
instances: null
agents: [32]                 # the authors' dataset generator: 32 agents (750 M pairs / 23.5 M samples)
expert:
  mode: lacam*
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
