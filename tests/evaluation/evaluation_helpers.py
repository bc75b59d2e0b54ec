"""Helpers of the evaluation tests: instances from arrays, a tiny trained model, checkpoints."""

from __future__ import annotations

from typing import Any

import numpy as np

import mapf


def make_instance(grid: Any, starts: Any, goals: Any, max_episode_steps: int = 64, name: str = "s") -> mapf.Instance:
    return mapf.Instance(grid=grid, starts=np.asarray(starts, dtype=np.int64), goals=np.asarray(goals, dtype=np.int64),
                         max_episode_steps=max_episode_steps, suite="test", scenario=name, map_name=name)


class ScriptedPolicy:
    """Plays fixed joint actions and records the history it was shown."""

    name = "scripted"

    def __init__(self, actions: list[list[int]]) -> None:
        self.actions = actions
        self.seen: list[np.ndarray] = []

    def reset(self, instance, seed: int) -> None:
        self.seen = []

    def act(self, positions: np.ndarray, history: np.ndarray) -> np.ndarray:
        self.seen.append(history.copy())
        return np.array(self.actions[len(self.seen) - 1])

    def episode_info(self) -> dict:
        return {"scripted": True}


def evaluate_main(argv: list[str]) -> int:
    """`training evaluate ARGV` in this process."""
    from training.cli import main

    return main(["evaluate", *argv])


def expert_samples(instances: int, agents: int, seed: int) -> list[dict[str, np.ndarray]]:
    """Training samples (one per timestep, all agents) from expert plans on random maps."""
    import expert
    import mapf
    import tokenizer

    samples = []
    for index in range(instances):
        grid = mapf.generate_map("random", seed + index)
        starts, goals = mapf.sample_instance(grid, agents, seed + index)
        solution = expert.solve(grid, starts, goals, time_limit=0.2, seed=index, mode="lacam")
        tokens, adjacency, actions = tokenizer.Context(grid, goals).tokenize_trajectory(solution.paths)
        samples += [{"obs": o, "adj": a, "action": y} for o, a, y in zip(tokens, adjacency, actions)]
    return samples


def train_tiny_model(samples: list[dict[str, np.ndarray]], steps: int, seed: int) -> tuple[Any, list[float]]:
    """A small LC-MAPF (3 rounds: two hear messages) fitted for `steps` AdamW steps on batches of 4 `samples`, and
    its loss on 8 of them before and after. A few steps suffice for its actions to follow
    the expert's more than chance while its messages still weigh in its decisions."""
    import torch

    from storage import collate
    from training.config import ModelConfig
    from training.model import LCMAPF

    torch.manual_seed(seed)
    config = ModelConfig(width=32, heads=2, head_dim=16, encoder_layers=1, latent_tokens=4, latent_width=32,
                         decoder_layers=1, rounds=3, mlp_ratio=2)
    model = LCMAPF(config)
    optimizer = torch.optim.AdamW(model.parameters(), lr=3e-3)
    probe = collate(samples[:: max(1, len(samples) // 8)][:8])

    def loss_on(batch: dict) -> torch.Tensor:
        return torch.nn.functional.cross_entropy(model(batch["obs"], batch["adj"]), batch["action"])

    with torch.no_grad():
        losses = [float(loss_on(probe))]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        loss = loss_on(collate([samples[i] for i in rng.choice(len(samples), size=4, replace=False)]))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        losses.append(float(loss_on(probe)))
    return model.eval(), losses


def write_checkpoint(model: Any, path: Any) -> None:
    """A checkpoint of `model` that `training.Policy.load` reads."""
    from training import Policy

    Policy(model).save(path)
