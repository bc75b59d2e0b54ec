"""The policy the package ships (training/pretrained/, docs/RESULTS.md section 6): it loads by
name, says how it was made, and solves small instances that greedy does not."""

from __future__ import annotations

import json

import pytest

from evaluation.baseline_policies import GreedyPolicy
from evaluation.held_out import held_out_instances, success_rate
from training.policy import ModelPolicy, Policy
from training.support import PRETRAINED_DIR, checkpoint_file

RECIPE = PRETRAINED_DIR / "lcmapf-cpu.json"


def test_the_pretrained_policy_ships_with_its_recipe() -> None:
    assert checkpoint_file("pretrained").stat().st_size < 2_000_000  # weights only
    recipe = json.loads(RECIPE.read_text())
    assert recipe["commit"] != "unknown" and recipe["settings"]["name"] == "cpu-recipe"
    assert 0.0 < recipe["result"]["held_out_success"] <= 1.0


@pytest.mark.heavy
def test_the_pretrained_policy_solves_small_instances() -> None:
    # Held-out random maps (seeds no training map used) with 8 agents: the shipped policy,
    # sampling as in the field's protocol, solves most; greedy (each agent's shortest-path move,
    # blind to the others) solves fewer.
    instances = held_out_instances("random", count=8, agents=8, seed=5)
    learned = success_rate(ModelPolicy(Policy.load("pretrained"), sample=True), instances)
    greedy = success_rate(GreedyPolicy(), instances)
    assert learned >= 0.75 and learned > greedy, (learned, greedy)
