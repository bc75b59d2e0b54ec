"""Act with a trained LC-MAPF network on any instance: `Policy.load(ckpt).act(...)`.

One step costs one tokenizer call (all agents) and one forward pass. For whole episodes keep
the tokenizer context (goals and their distance tables) with `Policy.episode(grid, goals)`;
`ModelPolicy` plays a `Policy` in evaluation's episode loop (`training evaluate`, the
closed-loop check of `training fit`, `pipeline relabel`).
"""

from __future__ import annotations

import hashlib
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch

import mapf
from evaluation.shield import check_shield, make_shield, obstacles_of
from evaluation.variants import PolicySpec
from storage.schema import DEFAULT_NEIGHBOURS
from training.config import ModelConfig
from training.model import LCMAPF
from training.support import checkpoint_file
from training.versions import CHECKPOINT_KEY, check_compatible, neighbours_of, read_checkpoint, tokenizer_version

ENCODER_CHUNK_ROWS = 4096  # agent rows encoded at once: bounds activation memory on big maps
# On CPU a chunk this small keeps its activations in cache: the shipped policy encodes 1,000
# agents in 1.8x less CPU time than in one chunk, the same bits (docs/RESULTS.md section 7).
CPU_ENCODER_CHUNK_ROWS = 128


def network_from_checkpoint(path: str | Path) -> tuple[LCMAPF, dict[str, Any]]:
    """The network stored in a `training fit` checkpoint and the checkpoint's metadata, after
    checking the tokenizer version."""
    checkpoint = read_checkpoint(path)
    saved = checkpoint.get(CHECKPOINT_KEY)
    check_compatible(saved, {"tokenizer_version": tokenizer_version()}, str(path), keys=("tokenizer_version",))
    model = LCMAPF(ModelConfig.from_dict(saved["config"]["model"]))
    prefix = "model."
    weights = {k[len(prefix):]: v for k, v in checkpoint["state_dict"].items() if k.startswith(prefix)}
    model.load_state_dict(weights)
    return model, saved


def model_from_checkpoint(path: str | Path) -> LCMAPF:
    """The network stored in a `training fit` checkpoint, after checking the tokenizer version."""
    return network_from_checkpoint(path)[0]


class Policy:
    """A trained network acting for every agent of an instance (decentralised: each agent's
    action depends on its own observation and the messages of its adjacency only)."""

    def __init__(self, model: LCMAPF, device: str | torch.device = "cpu", bf16: bool = False,
                 compile: bool = False, neighbours: str = DEFAULT_NEIGHBOURS) -> None:
        """`compile`: `torch.compile` the network for any number of agents (dynamic shapes): the
        first steps of a process take seconds to compile (~10 s with torch's on-disk cache warm,
        ~30 s cold), then a step runs ~1.6x faster on CPU (docs/benchmarks/rollout.md); worth it
        for many episodes. The outputs equal the eager network's to float rounding.
        `neighbours`: the tokenizer's neighbour rule of the observations it was trained on
        ('path' or 'manhattan'; `load` takes the checkpoint's), used by `episode`."""
        self.neighbours = neighbours
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.bf16 = bf16
        self.compiled = compile
        if compile:
            self.model.compile(dynamic=True)

    @classmethod
    def load(cls, ckpt_path: str | Path, device: str | torch.device = "cpu", bf16: bool = False,
             compile: bool = False) -> "Policy":
        """The network of a checkpoint file, or of `"pretrained"`: the policy the package ships,
        observing with the neighbour rule it was trained on."""
        model, saved = network_from_checkpoint(checkpoint_file(ckpt_path))
        return cls(model, device, bf16, compile, neighbours=neighbours_of(saved))

    def save(self, path: str | Path) -> None:
        """A weights-only checkpoint (no optimizer or data-stream state, a fraction of the size)
        that `Policy.load`, `training evaluate` and `training fit --init-from` read."""
        from mapf.io_util import atomic_path
        from training.versions import run_metadata

        weights = {f"model.{k}": v.cpu() for k, v in self.model.state_dict().items()}
        metadata = run_metadata({"model": self.model.config.to_dict()}, None, neighbours=self.neighbours)
        with atomic_path(path) as temporary:  # read back later: never a torn file under its name
            torch.save({"state_dict": weights, CHECKPOINT_KEY: metadata}, temporary)

    def episode(self, grid: Any, goals: np.ndarray, distances: Any = None,
                neighbours: str | None = None) -> "PolicyEpisode":
        """Bound to one instance; `neighbours` overrides the policy's own neighbour rule."""
        import tokenizer

        rule = self.neighbours if neighbours is None else neighbours
        return PolicyEpisode(self, tokenizer.Context(grid, goals, distances=distances, neighbours=rule))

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
        try:
            logits = self._logits(obs, adj, rounds, message_failure, neighbor_limit, generator)
        except Exception as error:
            # What a failed torch.compile raises at the first call (BackendCompilerFailed,
            # InductorError: e.g. no working C++ compiler) comes from these two packages.
            if not self.compiled or not type(error).__module__.startswith(("torch._dynamo", "torch._inductor")):
                raise
            warnings.warn(f"torch.compile failed, the policy runs uncompiled ({type(error).__name__})")
            eager = LCMAPF(self.model.config).to(self.device).eval()
            eager.load_state_dict(self.model.state_dict())
            self.model, self.compiled = eager, False
            logits = self._logits(obs, adj, rounds, message_failure, neighbor_limit, generator)
        return torch.softmax(logits.double(), dim=1).cpu().numpy()

    def _logits(self, obs: torch.Tensor, adj: torch.Tensor, rounds: int | None, message_failure: float,
                neighbor_limit: int | None, generator: torch.Generator | None) -> torch.Tensor:
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            rows = CPU_ENCODER_CHUNK_ROWS if self.device.type == "cpu" else ENCODER_CHUNK_ROWS
            latents = torch.cat([self.model.encoder(chunk.long()) for chunk in obs.split(rows)])
            return self.model.communicate(latents, adj, rounds, message_failure, neighbor_limit, generator)[0][-1]


def tempered(probabilities: np.ndarray, temperature: float) -> np.ndarray:
    """Probabilities to the power 1 / temperature, renormalised per row (computed in log space,
    so a low temperature cannot underflow a whole row)."""
    if temperature == 1.0:
        return probabilities
    logits = np.log(np.maximum(probabilities, 1e-300)) / temperature
    weights = np.exp(logits - logits.max(axis=1, keepdims=True))
    return weights / weights.sum(axis=1, keepdims=True)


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


def load_checkpoint(path: str | Path, device: str = "cpu", compile: bool = False) -> Policy:
    """The `Policy` of a checkpoint file (or `pretrained`), shared while the file's bytes stay the
    same: every variant of a sweep plays one policy, compiled once; a file rewritten at the same
    path loads anew (hashing costs a fraction of loading: 0.5 ms for the shipped 0.4 MB policy)."""
    file = checkpoint_file(path)
    digest = None
    if file.is_file():  # else Policy.load says what is missing
        with open(file, "rb") as handle:
            digest = hashlib.file_digest(handle, "sha256").hexdigest()
    return _load_policy(str(file), digest, str(device), compile)


@lru_cache(maxsize=4)
def _load_policy(path: str, sha256: str | None, device: str, compile: bool) -> Policy:
    return Policy.load(path, device=device, compile=compile)


class ModelPolicy:
    """A `Policy` played by every agent in closed loop (evaluation's `EvalPolicy` protocol),
    decentralised, with the ablation knobs of the paper: communication rounds R, message
    failure p (a neighbour's message arrives as noise), neighbour limit k, sampling instead of
    argmax (at a temperature), and the CS-PIBT shield (PIBT with each agent's candidate order given by the
    policy's probabilities; a centralised collision resolver, so with it the system is no
    longer strictly decentralised)."""

    name = "model"

    def __init__(
        self,
        policy: Any,
        *,
        comm_rounds: int | None = None,
        message_failure: float = 0.0,
        neighbor_limit: int | None = None,
        shield: str | None = None,
        sample: bool = False,
        temperature: float = 1.0,
        neighbours: str | None = None,
    ) -> None:
        """`neighbours`: the tokenizer's neighbour rule, None for the policy's own (the one it
        was trained on)."""
        check_shield(shield)
        if not temperature > 0:
            raise ValueError(f"temperature must be positive, got {temperature}")
        self.policy = policy
        self.options = dict(rounds=comm_rounds, message_failure=message_failure, neighbor_limit=neighbor_limit)
        self.shield = shield
        self.sample = sample
        self.temperature = temperature
        self.neighbours = neighbours
        self._rng = np.random.default_rng(0)
        self._episode: Any = None
        self._distances: Any = None
        self._shield: Any = None

    def reset(self, instance: mapf.Instance, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        # The shield needs goal distances too: then one table serves both. Without it the
        # tokenizer keeps its own (compact on large maps: a dense table per agent would not fit).
        self._distances = self._shield = None
        if self.shield is not None:
            self._distances = mapf.DistanceTable(obstacles_of(instance.grid), instance.goals)
            self._shield = make_shield(instance, seed, self._distances)
        self._episode = self.policy.episode(instance.grid, instance.goals, distances=self._distances,
                                            neighbours=self.neighbours)

    def probabilities(self, positions: np.ndarray, history: np.ndarray) -> np.ndarray:
        """Every agent's action probabilities float [N, 5] at this step."""
        return self._episode.probabilities(positions, history, rng=self._rng, **self.options)

    def act(self, positions: np.ndarray, history: np.ndarray) -> np.ndarray:
        probabilities = self.probabilities(positions, history)
        if self.sample:
            probabilities = tempered(probabilities, self.temperature)
        if self.shield is None:
            return choose_actions(probabilities, self._rng, argmax=not self.sample)
        return self._shielded(positions, probabilities)

    def _shielded(self, positions: np.ndarray, probabilities: np.ndarray) -> np.ndarray:
        preferences = probabilities
        if self.sample:
            # Log-probabilities plus Gumbel noise: ranking by them draws an order of the actions
            # from the policy's distribution without replacement (the Plackett-Luce model).
            preferences = np.log(np.maximum(probabilities, 1e-30)) + self._rng.gumbel(size=probabilities.shape)
        return self._shield.step(positions, preferences)

    def episode_info(self) -> dict[str, Any]:
        return {}


def build_model_policy(spec: PolicySpec) -> ModelPolicy:
    """The `PolicySpec.model_builder` of `training evaluate`: the spec's checkpoint and options."""
    return ModelPolicy(load_checkpoint(spec.checkpoint, spec.device, spec.compile), comm_rounds=spec.comm_rounds,
                       message_failure=spec.message_failure, neighbor_limit=spec.neighbor_limit,
                       shield=spec.shield, sample=spec.sample, temperature=spec.temperature,
                       neighbours=spec.neighbours)

