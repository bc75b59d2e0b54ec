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

That is `mode: periodic`. `mode: ddg` is the authors' DDG (MAPF-GPT-DDG's finetuning/): the
policy plays the whole episode; a fast expert (`fast_iterations`) solves from every `window`-th
step; the window whose end raises the fast expert's makespan the most over its start's is
relabelled when that jump exceeds `jump`: the expert (the dataset's budget) solves from the
window's start, and its first `expert_steps` steps become samples (played from there, with the
policy's own history in the tokens), repeats of a sample before dropped by their hash.
`share` (either mode) asks a training run that reads the dataset beside datasets without one
to give it that share of every batch (training/data.py), the authors' <= 25 %.

An episode is one plan of the shard (schema 1 stores its tokens, schema 2 the plan itself).
Instances, seeds, the wait cap, shards, the manifest and resuming are those of
`pipeline generate`; the checkpoint's SHA-256 and these settings are part of the dataset config.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

import mapf
import storage
from mapf.config import Assignment, build
from pipeline.config import ConfigError, GenerateConfig, resolve_values
from pipeline.filters import WAIT, distinct_samples
from pipeline.seeds import InstanceSeeds
from pipeline.shard_task import DrawnInstance, Episode, draw_instance, solve, write_alone
from pipeline.stats import ShardStats
from storage.plans import Plan, tokenize
from storage.writer import file_sha256
from evaluation.variants import checkpoint_problem
from pipeline.relabel_settings import SCHEMA, SECTION, RelabelSettings
from tokenizer.history import empty_history, push_history


def load_relabel(path: str | None, flags: dict[str, Any],
                 overrides: list[str | Assignment]) -> tuple[GenerateConfig, Relabelling]:
    """`pipeline relabel`'s settings, checked (ConfigError naming each value's source), and its
    policy: generate's defaults <- `--config` <- `--set` <- flags ({key: value}, None: not given)."""
    values = resolve_values(SCHEMA, path, flags, overrides)
    for key, how in (("out", "--out DIR (or `out` in --config): the relabelled data is a dataset of its own"),
                     ("relabel.checkpoint", "--checkpoint CKPT (or relabel.checkpoint in --config)")):
        if key not in values.given:
            raise ConfigError(f"pipeline relabel needs {how}")
    relabelling = Relabelling.create(values["relabel.checkpoint"], build(RelabelSettings, values, SECTION),
                                     values.origin("relabel.checkpoint"))
    config = build(GenerateConfig, values)
    if "neighbours" not in values.given:  # tokenized as the policy observes (its training data)
        from training import load_checkpoint

        config = dataclasses.replace(config, neighbours=load_checkpoint(relabelling.checkpoint).neighbours)
    return config, relabelling


@dataclass(frozen=True)
class Relabelling:
    """What `pipeline relabel` adds to a generation config: its settings and the policy."""

    checkpoint: str  # absolute path (workers may run elsewhere)
    checkpoint_sha256: str
    settings: RelabelSettings = dataclasses.field(default_factory=RelabelSettings)
    compile: bool = False  # torch.compile the policy (decided by the driver from the episodes per worker)

    @classmethod
    def create(cls, checkpoint: str | Path, settings: RelabelSettings, flag: str = "--checkpoint") -> Relabelling:
        """Raises ConfigError (exit 2) for a missing or unusable checkpoint, named by `flag`."""
        from training import checkpoint_file

        path = checkpoint_file(checkpoint).absolute()
        if not path.is_file():
            raise ConfigError(f"{flag} {checkpoint}: no such file")
        from training import load_checkpoint

        try:
            load_checkpoint(str(path))
        except Exception as error:  # any reason it cannot be loaded: one line, before any work
            raise ConfigError(f"{flag} {checkpoint_problem(str(path), error)}") from None
        return cls(str(path), file_sha256(path), settings)

    def content(self) -> dict[str, Any]:
        """The settings that decide the data (the checkpoint by its bytes, not its path); those
        added later are absent at their defaults, so that datasets made before them keep their
        config."""
        s = self.settings
        content: dict[str, Any] = {"checkpoint_sha256": self.checkpoint_sha256, "sample": s.sample}
        if s.mode == "ddg":
            content.update(mode=s.mode, window=s.window, jump=s.jump, expert_steps=s.expert_steps,
                           fast_iterations=s.fast_iterations)
        else:
            content.update(every=s.every, horizon=s.horizon)
            if s.stuck:
                content["stuck"] = s.stuck
        if s.share is not None:
            content["share"] = s.share
        return content

    def is_stuck(self, positions: np.ndarray, history: np.ndarray, goals: np.ndarray) -> bool:
        """Whether an agent off its goal has not moved for the last `stuck` steps."""
        stuck = self.settings.stuck
        if not stuck:
            return False
        unmoved = (history[:, -stuck:] == WAIT).all(axis=1)
        return bool((unmoved & (positions != goals).any(axis=1)).any())

    def episode_maker(self) -> Callable[..., Episode | None]:
        """A shard task's episode maker (see `pipeline.shard_task.run_shard`), for relabelling."""
        return functools.partial(ddg_episode if self.settings.mode == "ddg" else periodic_episode, relabelling=self)


def _policy(checkpoint: str, sample: bool, compile: bool) -> Any:
    """An episode's ModelPolicy; its Policy is one per checkpoint content in a worker process
    (training's load_checkpoint; Ray reuses workers across shard tasks)."""
    import torch

    from training import ModelPolicy, load_checkpoint

    torch.set_num_threads(1)  # one Ray CPU per task; a step's batch is small
    return ModelPolicy(load_checkpoint(checkpoint, compile=compile), sample=sample)


@contextlib.contextmanager
def policy_clock(stats: ShardStats) -> Iterator[None]:
    """Adds the time spent inside to `stats.policy_seconds`, less the expert's solving in it
    (which `solve` adds to `stats.expert_seconds`): the relabel's own time split."""
    start, expert_before = time.perf_counter(), stats.expert_seconds
    try:
        yield
    finally:
        stats.policy_seconds += time.perf_counter() - start - (stats.expert_seconds - expert_before)


class _Play:
    """One episode in mapf.Simulator: positions, move history and every executed move."""

    def __init__(self, drawn: DrawnInstance, seed: int, relabelling: Relabelling) -> None:
        instance = drawn.instance
        self.player = _policy(relabelling.checkpoint, relabelling.settings.sample, relabelling.compile)
        self.player.reset(instance, seed)
        self.sim = mapf.Simulator(instance.grid, instance.starts, instance.goals,
                                  max_episode_steps=instance.max_episode_steps)
        self.positions, self.history = instance.starts.copy(), empty_history(instance.agents)
        self.played: list[np.ndarray] = []

    def step(self, actions: np.ndarray) -> np.ndarray:
        after = np.asarray(self.sim.step(actions), dtype=np.int64)
        moves = mapf.moves_between(self.positions, after)
        self.positions, self.history = after, push_history(self.history, moves)
        self.played.append(moves)
        return moves

    def policy_step(self) -> np.ndarray:
        return self.step(np.asarray(self.player.act(self.positions, self.history), dtype=np.int64))

    def expert_steps(self, paths: np.ndarray, count: int, seed: int) -> list[int]:
        """Play the first `count` steps of an expert plan (fewer when the episode ends); the
        steps they were played at."""
        steps = []
        for j in range(min(count, len(paths) - 1)):
            if self.sim.done:
                break
            steps.append(self.sim.t)
            labels = mapf.moves_between(paths[j], paths[j + 1])
            if not np.array_equal(self.step(labels.astype(np.int64)), labels):
                raise RuntimeError(f"instance seed {seed}: the simulator changed a collision-free expert step")
        return steps

    def moves(self) -> np.ndarray:
        return np.stack(self.played).astype(np.uint8)


def periodic_episode(map_type: str, seeds: InstanceSeeds, config: GenerateConfig, benchmark_hashes: frozenset[str],
                     stats: ShardStats, *, relabelling: Relabelling) -> Episode | None:
    """Play one instance with the policy, the expert taking over `horizon` steps after every
    `every` policy steps (or once an agent is `stuck`); None when nothing was relabelled.

    The episode's moves are the policy's and the expert's; the relabelled steps are its
    candidate samples (their label is the expert's move, which is the move played), each with
    the row of the expert's plan from its relabel point."""
    drawn = draw_instance(map_type, seeds, config, benchmark_hashes, stats)
    if drawn is None:
        return None
    settings = relabelling.settings
    labelled: list[int] = []  # every relabelled step
    points: list[int] = []  # the relabel point (index into rows) of each
    rows: list[dict[str, Any]] = []  # instance-table row of each relabel point
    with policy_clock(stats):
        play = _Play(drawn, seeds.expert_seed, relabelling)
        while not play.sim.done:
            for _ in range(settings.every):
                if play.sim.done:
                    break
                play.policy_step()
                if relabelling.is_stuck(play.positions, play.history, drawn.instance.goals):
                    break
            if play.sim.done:
                break
            solution = solve(drawn, play.positions, config, seeds.expert_seed + 1 + len(rows), stats)
            if not solution.solved:
                continue  # no plan from here within the budget: the policy plays on
            rows.append(drawn.row(solution))
            steps = play.expert_steps(np.asarray(solution.paths, dtype=np.int64), settings.horizon, seeds.seed)
            labelled += steps
            points += [len(rows) - 1] * len(steps)
    if not labelled:
        return None
    return Episode(drawn, play.moves(), np.asarray(labelled, np.int64), rows, np.asarray(points, np.int64))


def ddg_episode(map_type: str, seeds: InstanceSeeds, config: GenerateConfig, benchmark_hashes: frozenset[str],
                stats: ShardStats, *, relabelling: Relabelling) -> Episode | None:
    """DDG on one instance: the policy plays the whole episode; the window with the largest
    makespan jump of the fast expert, if above `jump`, is replayed with the expert's first
    `expert_steps` steps from its start (repeated samples dropped); None when no window is
    relabelled (counted: no_jump, or unsolved)."""
    drawn = draw_instance(map_type, seeds, config, benchmark_hashes, stats)
    if drawn is None:
        return None
    settings = relabelling.settings
    with policy_clock(stats):
        play = _Play(drawn, seeds.expert_seed, relabelling)
        trajectory = [play.positions]
        while not play.sim.done:
            play.policy_step()
            trajectory.append(play.positions)
    if not play.played:
        return None  # every agent started on its goal
    policy_moves = play.moves()

    # The fast expert's makespan from every window's start, counted from the episode's start
    # (a plan that ends past the episode, or none, counts as the episode's length, as the
    # authors' truncated episodes do).
    limit = drawn.instance.max_episode_steps
    fast = dataclasses.replace(config, expert=dataclasses.replace(config.expert, max_iterations=settings.fast_iterations,
                                                                  time_limit=None))
    makespans = []
    for k, t in enumerate(range(0, len(policy_moves), settings.window)):
        solution = solve(drawn, trajectory[t], fast, seeds.expert_seed + 1 + k, stats)
        makespans.append(min(t + int(solution.makespan), limit) if solution.solved else limit)
    start = worst_window(makespans, settings.window, settings.jump)
    if start is None:
        stats.no_jump += 1
        return None

    solution = solve(drawn, trajectory[start], config, seeds.expert_seed, stats)
    if not solution.solved:
        return None
    with policy_clock(stats):
        replay = _Play(drawn, seeds.expert_seed, relabelling)  # the policy's steps up to the window, replayed
        for moves in policy_moves[:start]:
            replay.step(moves.astype(np.int64))
        steps = np.asarray(replay.expert_steps(np.asarray(solution.paths, dtype=np.int64), settings.expert_steps,
                                               seeds.seed), dtype=np.int64)
        moves = replay.moves()
        instance = drawn.instance
        # repeats are judged on the tokens the dataset stores: those of its neighbour rule
        obs, adj = tokenize(Plan(instance.grid.obstacles, instance.starts, instance.goals, moves), steps,
                            config.neighbours)
        distinct = distinct_samples(obs, adj)
    stats.duplicates += len(steps) - len(distinct)
    steps = steps[distinct]
    return Episode(drawn, moves, steps, [drawn.row(solution)], np.zeros(len(steps), np.int64))


def worst_window(makespans: list[int], window: int, jump: int) -> int | None:
    """The start step of the window over which the makespan from its start grows most (the
    first of equals), or None when no window's growth exceeds `jump`. makespans[k]: the fast
    expert's, counted from the episode's start, from step k x window."""
    jumps = np.diff(np.asarray(makespans, dtype=np.int64))
    if len(jumps) == 0 or jumps.max() <= jump:
        return None
    return window * int(np.argmax(jumps))


def relabel_instance(
    writer: storage.ShardWriter,
    map_type: str,
    seeds: InstanceSeeds,
    config: GenerateConfig,
    benchmark_hashes: frozenset[str],
    sample_budget: int | None,
    stats: ShardStats,
    *,
    relabelling: Relabelling,
) -> int:
    """Play, relabel, cap (this episode alone) and write one instance; the samples written.

    The episode is written as one plan (`ShardWriter.add_plan`): its executed moves, the
    policy's and the expert's, and the relabelled steps as the kept ones. Its instance row sums
    the costs of the expert's plans from the kept relabel points (and their lower bounds, so
    SoC / LB stays a ratio)."""
    episode = relabelling.episode_maker()(map_type, seeds, config, benchmark_hashes, stats)
    return write_alone(writer, episode, config, sample_budget, stats)
