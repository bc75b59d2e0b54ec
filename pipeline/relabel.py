"""`pipeline relabel`: the expert's actions on the states a trained policy reaches (DAgger).

A policy trained on expert trajectories meets, in closed loop, states the expert never shows it,
and errs there: the LC-MAPF models of docs/RESULTS.md stall head-on, both agents waiting. Expert
relabelling (DAgger, Ross et al. 2011; MAPF-GPT-DDG fine-tunes on the expert's way out of the
model's deadlocks) plays the policy on generated instances and asks the expert what to do from
where it got to. One episode, for every instance a shard task draws:

    the policy plays `every` steps (decentralised, in mapf.Simulator, with POGEMA's rules), or
       fewer with `stuck` = k: until an agent off its goal has not moved for k steps
    -> the expert (the dataset's LaCAM* budget) solves from the reached positions
    -> its first `horizon` steps become samples: the observation tokens carry the policy's own
       move history, the labels are the expert's moves; those steps are played
    -> the policy plays on ... until every agent is on its goal or the episode ends.

An episode is one plan of the shard (schema 1 stores its tokens, schema 2 the plan itself).
Instances, seeds, the wait cap, shards, the manifest and resuming are those of
`pipeline generate`; the checkpoint's SHA-256 and these settings are part of the dataset config.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

import mapf
import storage
from pipeline.config import ConfigError, GenerateConfig
from pipeline.filters import WAIT
from pipeline.seeds import InstanceSeeds
from pipeline.shard_task import count_kept, draw_instance, kept_timesteps, solve
from pipeline.stats import ShardStats
from storage.writer import file_sha256
from evaluation.cli import checkpoint_problem
from evaluation.episode import HISTORY_LENGTH, empty_history, push_history


@dataclass(frozen=True)
class RelabelSettings:
    """What `pipeline relabel` adds to a generation config."""

    checkpoint: str  # absolute path (workers may run elsewhere)
    checkpoint_sha256: str
    every: int = 4  # policy steps between relabel points
    horizon: int = 4  # expert steps kept (and played) from each point
    sample: bool = True  # the policy samples its actions (else argmax)
    stuck: int = 0  # > 0: a relabel point also as soon as an agent off its goal has not moved for this many steps
    compile: bool = False  # torch.compile the policy (decided by the driver from the episodes per worker)

    @classmethod
    def create(cls, checkpoint: str | Path, every: int, horizon: int, sample: bool,
               stuck: int = 0) -> "RelabelSettings":
        """Checked settings: ConfigError (exit 2) for a missing or unusable checkpoint or bad counts."""
        for name, value in (("--every", every), ("--horizon", horizon)):
            if value < 1:
                raise ConfigError(f"{name} must be at least 1, got {value}")
        if not 0 <= stuck <= HISTORY_LENGTH:
            raise ConfigError(f"--stuck must be in 0..{HISTORY_LENGTH} (the steps a history holds), got {stuck}")
        from training.policy import checkpoint_file

        path = checkpoint_file(checkpoint).absolute()
        if not path.is_file():
            raise ConfigError(f"--checkpoint {checkpoint}: no such file")
        from training.policy import load_checkpoint

        try:
            load_checkpoint(str(path))
        except Exception as error:  # any reason it cannot be loaded: one line, before any work
            raise ConfigError(f"--checkpoint {checkpoint_problem(str(path), error)}") from None
        return cls(str(path), file_sha256(path), every, horizon, sample, stuck)

    def content(self) -> dict[str, Any]:
        """The settings that decide the data (the checkpoint by its bytes, not its path)."""
        content = {"checkpoint_sha256": self.checkpoint_sha256, "every": self.every, "horizon": self.horizon,
                   "sample": self.sample}
        if self.stuck:  # absent when off, so that datasets made before the option keep their config
            content["stuck"] = self.stuck
        return content

    def is_stuck(self, positions: np.ndarray, history: np.ndarray, goals: np.ndarray) -> bool:
        """Whether an agent off its goal has not moved for the last `stuck` steps."""
        if not self.stuck:
            return False
        unmoved = (history[:, -self.stuck:] == WAIT).all(axis=1)
        return bool((unmoved & (positions != goals).any(axis=1)).any())

    def instance_maker(self) -> Callable[..., int]:
        """`make_instance` of a shard task, for relabelling (see `pipeline.shard_task.run_shard`)."""
        return functools.partial(relabel_instance, settings=self)


@functools.lru_cache(maxsize=2)
def _policy(checkpoint: str, sample: bool, compile: bool) -> Any:
    """One ModelPolicy per worker process (Ray reuses workers across shard tasks)."""
    import torch

    from training.policy import ModelPolicy, load_checkpoint

    torch.set_num_threads(1)  # one Ray CPU per task; a step's batch is small
    return ModelPolicy(load_checkpoint(checkpoint, compile=compile), sample=sample)


def relabel_instance(
    writer: storage.ShardWriter,
    map_type: str,
    seeds: InstanceSeeds,
    config: GenerateConfig,
    benchmark_hashes: frozenset[str],
    sample_budget: int | None,
    stats: ShardStats,
    *,
    settings: RelabelSettings,
) -> int:
    """Play one instance with the policy, relabel it, filter and write; return the samples written.

    The episode is written as one plan (`ShardWriter.add_plan`): its executed moves, the
    policy's and the expert's, and the relabelled steps as the kept ones (their label is the
    expert's move, which is the move played). Its instance row sums the costs of the expert's
    plans from the kept relabel points (and their lower bounds, so SoC / LB stays a ratio).
    """
    drawn = draw_instance(map_type, seeds, config, benchmark_hashes, stats)
    if drawn is None:
        return 0
    t0 = time.perf_counter()
    player = _policy(settings.checkpoint, settings.sample, settings.compile)
    instance = drawn.instance
    player.reset(instance, seeds.expert_seed)
    sim = mapf.Simulator(instance.grid, instance.starts, instance.goals, max_episode_steps=instance.max_episode_steps)
    positions, history = instance.starts.copy(), empty_history(instance.agents)
    played: list[np.ndarray] = []  # the executed moves of every step
    labelled: list[tuple[int, int]] = []  # (step, relabel point) of every relabelled step
    rows: list[dict[str, Any]] = []  # instance-table row of each relabel point

    def play(actions: np.ndarray) -> np.ndarray:
        nonlocal positions, history
        after = np.asarray(sim.step(actions), dtype=np.int64)
        moves = mapf.moves_between(positions, after)
        positions, history = after, push_history(history, moves)
        played.append(moves)
        return moves

    expert_before = stats.expert_seconds
    while not sim.done:
        for _ in range(settings.every):
            if sim.done:
                break
            play(np.asarray(player.act(positions, history), dtype=np.int64))
            if settings.is_stuck(positions, history, instance.goals):
                break
        if sim.done:
            break
        solution = solve(drawn, positions, config, seeds.expert_seed + 1 + len(rows), stats)
        if not solution.solved:
            continue  # no plan from here within the budget: the policy plays on
        rows.append(drawn.row(solution))
        paths = np.asarray(solution.paths, dtype=np.int64)
        for j in range(min(settings.horizon, len(paths) - 1)):
            if sim.done:
                break
            labelled.append((sim.t, len(rows) - 1))
            labels = mapf.moves_between(paths[j], paths[j + 1])
            if not np.array_equal(play(labels.astype(np.int64)), labels):
                raise RuntimeError(f"instance seed {seeds.seed}: the simulator changed a collision-free expert step")
    stats.policy_seconds += time.perf_counter() - t0 - (stats.expert_seconds - expert_before)
    if not labelled:
        return 0

    t1 = time.perf_counter()
    moves = np.stack(played).astype(np.uint8)
    steps = np.array([t for t, _ in labelled])
    keep = steps[kept_timesteps(moves[steps], config, sample_budget, seeds, stats)]
    if len(keep) == 0:
        return 0
    kept = set(keep.tolist())
    points = sorted({point for t, point in labelled if t in kept})
    writer.add_plan(instance.grid.obstacles, instance.starts, instance.goals, moves, moves, keep,
                    _episode_row([rows[k] for k in points]))
    stats.write_seconds += time.perf_counter() - t1
    count_kept(drawn, moves[keep], stats)
    stats.soc += sum(rows[k]["cost"] for k in points)
    stats.lower_bound += sum(rows[k]["lower_bound"] for k in points)
    return len(keep)


def _episode_row(points: list[dict[str, Any]]) -> dict[str, Any]:
    """One instance row for an episode, from the rows of its kept relabel points."""
    row = dict(points[0])
    row.update(cost=sum(p["cost"] for p in points), lower_bound=sum(p["lower_bound"] for p in points),
               makespan=max(p["makespan"] for p in points), solve_ms=sum(p["solve_ms"] for p in points),
               optimal=all(p["optimal"] for p in points))
    return row
