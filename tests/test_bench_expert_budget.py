"""bench/expert_budget.py compares loops that differ in the expert's budget and nothing else."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import expert_budget  # noqa: E402
from mapf.config import ConfigError  # noqa: E402


def test_each_loop_labels_with_its_budget_in_generation_and_relabelling(tmp_path):
    # the config's own folder holding a loop of other settings does not matter: each budget has its own
    occupied = tmp_path / "recipe"
    (occupied / "expert").mkdir(parents=True)
    plans = {b: expert_budget.loop_plan("configs/dagger/cpu-recipe.yaml", ["rounds=1", f"out={occupied}"], b,
                                        tmp_path, {}) for b in (1000, 3000)}
    for budget, plan in plans.items():
        assert plan.expert_config.expert.max_iterations == budget == plan.relabel_config.expert.max_iterations
        assert plan.out == tmp_path / f"iterations-{budget}"
        assert plan.settings.rounds == 1 and plan.expert_config.max_wait_fraction == 0.2  # the rest as configured
    assert plans[1000].identity != plans[3000].identity
    assert expert_budget.with_budget({"a": 1, "expert.time_limit": 2, "expert.max_iterations": 9}, 5) == {
        "a": 1, "expert.max_iterations": 5}


def test_a_loop_that_generates_no_expert_data_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="init.checkpoint"):
        expert_budget.loop_plan(None, ["init.checkpoint=pretrained"], 1000, tmp_path, {})
