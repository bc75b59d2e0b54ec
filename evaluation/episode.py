"""One closed-loop episode: a policy acting in `mapf.Simulator` until success or time-out.

The loop is the same for every policy: each step the policy sees the current positions and
every agent's last five moves (what the observation tokens need), returns one action per
agent, and the simulator applies POGEMA's collision rules. Moves in the history are the
ACTUAL position changes, so an action cancelled by a collision is remembered as a wait (the
paper's text; `history="intended"` keeps the action each agent chose instead, as the LC-MAPF
authors' environment wrapper does).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

import mapf
from tokenizer.history import empty_history, push_history

# What an agent's history holds: the move it made ("executed", the default) or the action it
# chose, whether or not a collision cancelled it ("intended").
HISTORIES = ("executed", "intended")


class EvalPolicy(Protocol):
    """What the episode loop needs of a policy: `evaluation.baseline_policies` has the expert,
    greedy and random ones; `training.ModelPolicy` plays a trained checkpoint."""

    name: str

    def reset(self, instance: mapf.Instance, seed: int) -> None:
        """Prepare for a new episode (plan, distance tables, random generator)."""

    def act(self, positions: np.ndarray, history: np.ndarray) -> np.ndarray:
        """One action per agent (int64 [N]) from positions [N,2] and history int8 [N,5]."""

    def episode_info(self) -> dict[str, Any]:
        """Extra per-episode fields for the results row (e.g. whether the expert solved it)."""


@dataclass
class Episode:
    metrics: dict[str, Any]  # the simulator's metrics (CSR, ISR, SoC, makespan, ...)
    runtime: float  # seconds for the whole episode (policy decisions and simulation)
    decision_time: float  # seconds the policy spent in reset() and act()
    info: dict[str, Any]  # the policy's episode_info()
    trajectory: np.ndarray | None  # positions int64 [T+1, N, 2] when recorded


def run_episode(policy: EvalPolicy, instance: mapf.Instance, seed: int, *, record: bool = False,
                history: str = "executed") -> Episode:
    """Play one episode of `instance` with `policy`; deterministic for a given seed. `history`:
    what the policy sees as each agent's last moves (HISTORIES)."""
    if history not in HISTORIES:
        raise ValueError(f"history must be one of {', '.join(HISTORIES)}, got {history!r}")
    intended = history == "intended"
    start_time = time.perf_counter()
    sim = mapf.Simulator(instance.grid, instance.starts, instance.goals, max_episode_steps=instance.max_episode_steps)
    recent = empty_history(instance.agents)
    decision_time = 0.0
    positions = np.array(sim.positions, dtype=np.int64)
    trajectory = [positions] if record else None
    tic = time.perf_counter()
    policy.reset(instance, seed)
    decision_time += time.perf_counter() - tic
    while not sim.done:
        tic = time.perf_counter()
        actions = np.asarray(policy.act(positions, recent), dtype=np.int64)
        decision_time += time.perf_counter() - tic
        after = np.array(sim.step(actions), dtype=np.int64)
        recent = push_history(recent, actions if intended else mapf.moves_between(positions, after))
        positions = after
        if trajectory is not None:
            trajectory.append(positions)
    return Episode(
        metrics=dict(sim.metrics()),
        runtime=time.perf_counter() - start_time,
        decision_time=decision_time,
        info=policy.episode_info(),
        trajectory=None if trajectory is None else np.stack(trajectory),
    )
