"""Act with a trained LC-MAPF network on any instance: `Policy.load(ckpt).act(...)`.

One step costs one tokenizer call (all agents) and one forward pass. For whole episodes keep
the tokenizer context (goals and their distance tables) with `Policy.episode(grid, goals)`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from training.config import ModelConfig
from training.model import LCMAPF
from training.versions import CHECKPOINT_KEY, check_compatible, read_checkpoint, tokenizer_version

ENCODER_CHUNK_ROWS = 4096  # agent rows encoded at once: bounds activation memory on big maps


def model_from_checkpoint(path: str | Path) -> LCMAPF:
    """The network stored in a `training fit` checkpoint, after checking the tokenizer version."""
    checkpoint = read_checkpoint(path)
    saved = checkpoint.get(CHECKPOINT_KEY)
    check_compatible(saved, {"tokenizer_version": tokenizer_version()}, str(path), keys=("tokenizer_version",))
    model = LCMAPF(ModelConfig.from_dict(saved["config"]["model"]))
    prefix = "model."
    weights = {k[len(prefix):]: v for k, v in checkpoint["state_dict"].items() if k.startswith(prefix)}
    model.load_state_dict(weights)
    return model


class Policy:
    """A trained network acting for every agent of an instance (decentralised: each agent's
    action depends on its own observation and the messages of its adjacency only)."""

    def __init__(self, model: LCMAPF, device: str | torch.device = "cpu", bf16: bool = False) -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.bf16 = bf16

    @classmethod
    def load(cls, ckpt_path: str | Path, device: str | torch.device = "cpu", bf16: bool = False) -> "Policy":
        return cls(model_from_checkpoint(ckpt_path), device, bf16)

    def save(self, path: str | Path) -> None:
        """A weights-only checkpoint (no optimizer or data-stream state, a fraction of the size)
        that `Policy.load`, `training evaluate` and `training fit --init-from` read."""
        from training.versions import run_metadata

        weights = {f"model.{k}": v.cpu() for k, v in self.model.state_dict().items()}
        torch.save({"state_dict": weights, CHECKPOINT_KEY: run_metadata({"model": self.model.config.to_dict()}, None)},
                   path)

    def episode(self, grid: Any, goals: np.ndarray, distances: Any = None) -> "PolicyEpisode":
        import tokenizer

        return PolicyEpisode(self, tokenizer.Context(grid, goals, distances=distances))

    def act(self, grid: Any, positions: np.ndarray, goals: np.ndarray, history: np.ndarray,
            rng: np.random.Generator | None = None, argmax: bool = True, **options: Any) -> np.ndarray:
        """Actions int64 [N] for one step; options: rounds, message_failure, neighbor_limit."""
        return self.episode(grid, goals).act(positions, history, rng=rng, argmax=argmax, **options)

    @torch.inference_mode()
    def probabilities(self, tokens: np.ndarray, adjacency: np.ndarray, rounds: int | None = None,
                      message_failure: float = 0.0, neighbor_limit: int | None = None,
                      rng: np.random.Generator | None = None) -> np.ndarray:
        """Action probabilities float64 [N, 5] from tokenizer outputs of one timestep."""
        obs = torch.from_numpy(np.ascontiguousarray(tokens)).to(self.device)
        adj = torch.from_numpy(np.ascontiguousarray(adjacency)).to(self.device)
        generator = None
        if rng is not None and message_failure > 0.0:
            generator = torch.Generator(self.device).manual_seed(int(rng.integers(2**63)))
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            latents = torch.cat([self.model.encoder(chunk.long()) for chunk in obs.split(ENCODER_CHUNK_ROWS)])
            logits = self.model.communicate(latents, adj, rounds, message_failure, neighbor_limit, generator)[-1]
        return torch.softmax(logits.double(), dim=1).cpu().numpy()


def choose_actions(probabilities: np.ndarray, rng: np.random.Generator | None, argmax: bool) -> np.ndarray:
    """Most likely action per agent, or one sampled from each row with `rng`."""
    if argmax:
        return probabilities.argmax(axis=1).astype(np.int64)
    rng = np.random.default_rng() if rng is None else rng
    cumulative = probabilities.cumsum(axis=1)
    draws = rng.random(len(probabilities))[:, None] * cumulative[:, -1:]
    return np.minimum((cumulative < draws).sum(axis=1), probabilities.shape[1] - 1).astype(np.int64)


class PolicyEpisode:
    """A policy bound to one instance's grid and goals (the tokenizer context is reused)."""

    def __init__(self, policy: Policy, context: Any) -> None:
        self.policy = policy
        self.context = context

    def probabilities(self, positions: np.ndarray, history: np.ndarray, rounds: int | None = None,
                      message_failure: float = 0.0, neighbor_limit: int | None = None,
                      rng: np.random.Generator | None = None) -> np.ndarray:
        tokens, adjacency = self.context.tokenize(positions, history)
        return self.policy.probabilities(tokens, adjacency, rounds, message_failure, neighbor_limit, rng)

    def act(self, positions: np.ndarray, history: np.ndarray, rng: np.random.Generator | None = None,
            argmax: bool = True, rounds: int | None = None, message_failure: float = 0.0,
            neighbor_limit: int | None = None) -> np.ndarray:
        probabilities = self.probabilities(positions, history, rounds, message_failure, neighbor_limit, rng)
        return choose_actions(probabilities, rng, argmax)
