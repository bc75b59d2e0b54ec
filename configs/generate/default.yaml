# The small default dataset: `pipeline generate --maps mazes,random,house` uses exactly these
# values (they are also the embedded defaults, so the command works from any folder; a test
# keeps the two equal). About 4 k samples / 160 k agent rows in 9 shards; a few minutes on 2 cores.
# Every setting can be overridden by its flag (--shard-size for shard_size, and so on).

# --- what the dataset contains (stored in manifest.json; a re-run must keep these) ---
maps: [mazes, random, house]
mix: [0.6, 0.2, 0.2]          # share of each map type, in `maps` order (LC-MAPF's mix)
samples: 4096                 # one sample = one timestep of one instance, with all its agents
instances: null               # or a target in kept instances (then set samples: null)
agents: [16, 24, 32, 48, 64]  # each instance draws its agent count from this list
expert:
  mode: lacam*                # lacam* (anytime), lacam (first solution) or pibt
  max_iterations: 10000       # budget per instance in planner iterations: deterministic (same
                              # seed -> identical shards on any machine); ~lacam3 at 1 s quality
  time_limit: null            # or a wall-clock budget in seconds (then set max_iterations: null)
max_episode_steps: 128        # the episode length: a longer plan is dropped or cut (too_long)
too_long: drop                # drop, or cut: keep its first max_episode_steps steps
max_wait_fraction: null       # e.g. 0.2: drop the most wait-heavy timesteps until waits <= 20%
wait_cap_scope: instance      # the cap per instance, or pooled over several instances' timesteps
wait_cap_pool: 2000           # pooled: timesteps a pool gathers before the cap applies
format: [zarr, webdataset]
schema: 2                     # storage schema: 2 (plans, ~3 B per agent row) or 1 (tokens, ~76 B)
neighbours: path              # the tokenizer's neighbour rule: path (MAPF-GPT's) or manhattan (the LC-MAPF authors')
shard_size: 512               # samples per shard (bounds a worker's memory)
shard_instances: 16           # kept instances per shard, when sized by `instances`
seed: 0
map_params: {}                # per map type, keyword arguments of mapf.generate_map
benchmark: default            # maps never to generate: "default" = the packaged POGEMA benchmark
                              # (or $LCMAPF_POGEMA_BENCHMARK), a folder, or "none"

# --- how it is made (not part of the dataset's identity) ---
out: ./data/default
workers: null                 # Ray CPUs; null = all
address: null                 # host:port of a Ray cluster; null = start a local Ray
retries: 3                    # Ray retries of a failing shard task
