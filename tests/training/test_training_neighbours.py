"""The tokenizer's neighbour rule from the dataset to the checkpoint to the policy: a network
plays on the observation it was trained on (docs/tokenizer.md, "Which rule")."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import mapf
import tokenizer
from training.config import load_settings
from training.fitting import FitError, plan_fit
from training.model import LCMAPF
from training.policy import ModelPolicy, Policy
from training.versions import CHECKPOINT_KEY, neighbours_of
from training_synthetic import tiny_model_config, write_dataset


def walled_instance() -> mapf.Instance:
    """Agents on both sides of a wall: the two rules give them different slots."""
    grid = np.zeros((9, 9), dtype=bool)
    grid[:, 4] = True
    grid[8, 4] = False
    starts = np.array([[0, 3], [0, 5], [2, 3], [2, 5], [4, 2], [4, 6]])
    goals = np.array([[8, 0], [8, 8], [7, 1], [7, 7], [6, 0], [6, 8]])
    return mapf.Instance(grid=grid, starts=starts, goals=goals, max_episode_steps=16, suite="test", scenario="wall",
                         map_name="wall")


def test_a_saved_policy_keeps_its_rule_and_an_earlier_checkpoint_means_path(tmp_path):
    instance = walled_instance()
    Policy(LCMAPF(tiny_model_config()), neighbours="manhattan").save(tmp_path / "m.ckpt")
    loaded = Policy.load(tmp_path / "m.ckpt")
    assert loaded.neighbours == "manhattan"
    assert loaded.episode(instance.grid, instance.goals).context.neighbours == "manhattan"
    assert loaded.episode(instance.grid, instance.goals, neighbours="path").context.neighbours == "path"
    checkpoint = torch.load(tmp_path / "m.ckpt", weights_only=True)
    assert checkpoint[CHECKPOINT_KEY]["neighbours"] == "manhattan"
    del checkpoint[CHECKPOINT_KEY]["neighbours"]  # as every checkpoint made before the option
    torch.save(checkpoint, tmp_path / "earlier.ckpt")
    assert Policy.load(tmp_path / "earlier.ckpt").neighbours == "path" == neighbours_of(None)
    assert Policy.load("pretrained").neighbours == "path"


@pytest.mark.parametrize("rule, override", [("manhattan", None), ("path", None), ("manhattan", "path")])
def test_a_model_policy_plays_on_its_rules_tokens(rule, override):
    instance = walled_instance()
    policy = Policy(LCMAPF(tiny_model_config()), neighbours=rule)
    player = ModelPolicy(policy, neighbours=override)
    player.reset(instance, seed=0)
    history = np.full((instance.agents, 5), -1, dtype=np.int8)
    used = override or rule
    tokens, adjacency = tokenizer.Context(instance.grid, instance.goals, neighbours=used).tokenize(instance.starts,
                                                                                                  history)
    other = tokenizer.Context(instance.grid, instance.goals, neighbours="path" if used == "manhattan" else "manhattan")
    assert not np.array_equal(other.tokenize(instance.starts, history)[1], adjacency)  # the rules differ here
    np.testing.assert_array_equal(player.probabilities(instance.starts, history),
                                  policy.probabilities(tokens, adjacency))


def _set_rule(folder, rule: str) -> None:
    """A dataset's manifest as the pipeline writes it with `neighbours: rule`."""
    path = folder / "manifest.json"
    data = json.loads(path.read_text())
    data["config"]["neighbours"] = rule
    path.write_text(json.dumps(data))


def test_fit_records_the_datasets_rule_and_refuses_folders_of_two_rules(tmp_path):
    write_dataset(tmp_path / "authors", train_shards=1, samples_per_shard=4)
    write_dataset(tmp_path / "earlier", train_shards=1, samples_per_shard=4, seed=1)
    _set_rule(tmp_path / "authors", "manhattan")

    def metadata(*folders: str) -> dict:
        config = load_settings(None, [], {"data": ",".join(str(tmp_path / f) for f in folders),
                                        "run_dir": str(tmp_path / "runs")})
        return plan_fit(config, None).metadata

    assert metadata("authors")["neighbours"] == "manhattan"
    assert metadata("earlier")["neighbours"] == "path"  # a manifest without the field
    with pytest.raises(FitError, match="different neighbour rules .*'manhattan'.*'path'"):
        metadata("authors", "earlier")
