"""The LC-MAPF data recipe's settings: a plan longer than the episode dropped or cut, the wait
cap per instance or pooled over several instances' timesteps (deterministic per shard and seed),
configs made before the settings keep their identity, and lcmapf.yaml / lcmapf-3m.yaml agree."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import storage
from pipeline.config import ConfigError, ExpertSettings, GenerateConfig, load_config
from pipeline.filters import WAIT, balanced_timesteps, pooled_timesteps
from pipeline.seeds import InstanceSeeds, instance_seed
from pipeline.shard_task import ShardJob, WaitCapPool, expert_episode, run_shard
from pipeline.stats import ShardStats

from pipeline_helpers import REPO, SMALL, shard_contents

RANDOM = GenerateConfig(maps=("random",), mix=(1.0,), agents=(8,), expert=ExpertSettings(max_iterations=300), seed=3)


def _episode(config: GenerateConfig, attempt: int = 0, stats: ShardStats | None = None):
    seeds = InstanceSeeds.from_seed(instance_seed(config.seed, "random", 0, attempt))
    return expert_episode("random", seeds, config, frozenset(), stats if stats is not None else ShardStats())


def test_a_longer_plan_is_dropped_or_its_prefix_kept():
    full = _episode(RANDOM)
    length = len(full.moves)
    assert length > 6
    dropped, cut = ShardStats(), ShardStats()
    short = dataclasses.replace(RANDOM, max_episode_steps=length - 3)
    assert _episode(short, stats=dropped) is None and dropped.too_long == 1
    prefix = _episode(dataclasses.replace(short, too_long="cut"), stats=cut)
    assert cut.cut == 1 and cut.too_long == 0
    np.testing.assert_array_equal(prefix.moves, full.moves[:length - 3])
    assert prefix.steps.tolist() == list(range(length - 3))
    cost = ("cost", "lower_bound", "makespan")  # the whole plan's (solve_ms is measured)
    assert [r[k] for r in prefix.rows for k in cost] == [r[k] for r in full.rows for k in cost]


def _labels(steps: int, agents: int, waits_per_step: list[int]) -> np.ndarray:
    labels = np.ones((steps, agents), dtype=np.uint8)
    for t, waits in enumerate(waits_per_step):
        labels[t, :waits] = WAIT
    return labels


def test_the_pooled_cap_holds_over_the_pool_and_keeps_what_one_instance_alone_would_lose():
    # A short instance whose steps are half waits beside a long one with few: alone, the first
    # loses steps to a cap of 0.25; pooled, the second's moves pay for its waits.
    dense, sparse = _labels(4, 4, [2, 2, 2, 2]), _labels(12, 4, [0] * 12)
    alone = [balanced_timesteps(x, 0.25) for x in (dense, sparse)]
    pooled = pooled_timesteps([dense, sparse], 0.25)
    assert len(alone[0]) < 4 and pooled[0].tolist() == [0, 1, 2, 3] and pooled[1].tolist() == list(range(12))
    # A pool that must drop: the share over what it keeps is within the cap, and the instances'
    # own indices come back.
    rng = np.random.default_rng(0)
    parts = [(rng.random((n, a)) < 0.5).astype(np.uint8) for n, a in ((9, 4), (5, 6), (7, 3))]
    keeps = pooled_timesteps(parts, 0.3)
    kept = [p[k] for p, k in zip(parts, keeps)]
    assert sum((k == WAIT).sum() for k in kept) <= 0.3 * sum(k.size for k in kept)
    assert all(len(k) and k.max() < len(p) for p, k in zip(parts, keeps))
    assert sum(len(k) for k in keeps) < sum(len(p) for p in parts)
    # with one instance, pooling is the per-instance cap
    assert pooled_timesteps(parts[:1], 0.3)[0].tolist() == balanced_timesteps(parts[0], 0.3).tolist()


def test_the_pool_hands_out_episodes_once_it_holds_enough_timesteps():
    episodes = [_episode(RANDOM, attempt) for attempt in range(3)]
    lengths = [len(e.steps) for e in episodes]
    instance = WaitCapPool(dataclasses.replace(RANDOM, max_wait_fraction=0.2))
    assert all(len(instance.add(e, ShardStats())) == 1 for e in episodes)
    pooled = WaitCapPool(dataclasses.replace(RANDOM, max_wait_fraction=0.2, wait_cap_scope="pooled",
                                             wait_cap_pool=lengths[0] + lengths[1]))
    stats = ShardStats()
    assert pooled.add(episodes[0], stats) == []
    ready = pooled.add(episodes[1], stats)
    assert [e for e, _ in ready] == episodes[:2]
    assert stats.capped_samples == sum(lengths[:2]) - sum(len(k) for _, k in ready)
    assert pooled.add(episodes[2], stats) == []  # a new pool


def test_a_pooled_shard_is_the_same_every_time_and_within_the_cap(tmp_path):
    from pipeline.cli import build_parser, config_from_args
    from pipeline.validate import prepare

    def make(out: Path) -> dict:
        config, _ = config_from_args(build_parser().parse_args(
            ["generate", *SMALL, "--out", str(out), "--max-wait-fraction", "0.2", "--wait-cap-scope", "pooled",
             "--wait-cap-pool", "60", "--max-episode-steps", "12", "--too-long", "cut", "--format", "zarr"]))
        prepared = prepare(config)
        spec = prepared.shards[0]
        manifest = storage.Manifest.create(out, prepared.content, val_fraction=0.0, schema_version=config.schema)
        attrs = {"config_hash": manifest.config_hash, "tokenizer_version": prepared.content["tokenizer_version"],
                 "map_type": spec.map_type, "shard_id": spec.shard_id}
        entry = run_shard(ShardJob(spec, config, str(out), attrs), prepared.benchmark_hashes)
        manifest.add_shard({k: v for k, v in entry.items() if k not in ("map_type", "shard_id", "stats")})
        return entry

    first, second = make(tmp_path / "a"), make(tmp_path / "b")
    assert first["stats"]["cut"] > 0 and first["stats"]["kept"] == 2
    assert shard_contents(tmp_path / "a") == shard_contents(tmp_path / "b")
    actions = np.concatenate([storage.open_dataset(tmp_path / "a")[i]["action"]
                              for i in range(first["samples"])])
    assert (actions == WAIT).mean() <= 0.2


def test_settings_added_later_leave_older_configs_as_they_were():
    content = GenerateConfig().content()
    assert not {"too_long", "wait_cap_scope", "wait_cap_pool"} & set(content)
    changed = GenerateConfig(too_long="cut", wait_cap_scope="pooled").content()
    assert changed["too_long"] == "cut" and changed["wait_cap_scope"] == "pooled" and "wait_cap_pool" not in changed
    with pytest.raises(ConfigError, match="unknown wait_cap_scope 'global'"):
        load_config(None, {"wait_cap_scope": "global"})
    with pytest.raises(ConfigError, match="unknown too_long 'trim'"):
        load_config(None, {"too_long": "trim"})


def test_the_lcmapf_recipe_and_its_training_config_read_the_same_dataset():
    from training import load_settings

    config, _ = load_config(REPO / "configs" / "generate" / "lcmapf.yaml")
    assert (config.agents, config.max_episode_steps, config.too_long) == ((32,), 256, "cut")
    assert (config.max_wait_fraction, config.wait_cap_scope, config.wait_cap_pool) == (0.2, "pooled", 2000)
    training = load_settings(REPO / "configs" / "train" / "lcmapf-3m.yaml")
    assert Path(training.data.path) == Path(config.out)
