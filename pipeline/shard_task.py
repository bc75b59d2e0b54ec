"""One shard task: (map type, shard id) -> maps -> instances -> expert -> plans -> one shard.

Plain Python (the driver wraps it in a Ray task), so it runs and is tested without Ray.
Instances are drawn one after another from the shard's seed sequence (attempt 0, 1, 2, ...);
each is solved by the expert (a plan longer than the episode is dropped or cut: `too_long`),
its moves go through the wait cap (each instance alone, or pooled with the next instances of
the task until the pool holds `wait_cap_pool` timesteps: `wait_cap_scope`), and its plan is
written with ShardWriter.add_plan, which tokenizes the kept steps where the shard stores tokens
(schema 1, or webdataset records) and nothing for schema 2 in zarr alone; this goes on until
the shard holds its target of samples or kept instances. The last instance of a samples shard
is subsampled to land exactly on the target; the rest of a pool is then left unwritten.
Everything follows from the shard's seeds, so a shard is the same whenever it is made.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import expert
import mapf
import storage
from pipeline.config import GenerateConfig
from pipeline.faults import Fault, InjectedFault
from pipeline.filters import pooled_timesteps, subsample_timesteps
from pipeline.shard_plan import ShardSpec
from pipeline.seeds import InstanceSeeds, instance_seed
from pipeline.stats import ShardStats
from mapf.io_util import TMP_MARK
from storage.writer import shard_paths

# Exceptions worth a retry: the file system or memory may do better next time. Anything else
# (ShardStalled, a ValueError from a bug) fails the same way again from the same seeds. Crashed
# and killed workers are always retried by Ray.
TRANSIENT_ERRORS = (OSError, MemoryError, InjectedFault)

# A file in the dataset folder that tells its shard tasks to stop (an interrupted driver's
# request; see driver._Run._stop): checked before each instance, so a task ends within one
# instance and removes its temporary files itself.
STOP_FLAG = ".stop-requested"


class ShardStopped(Exception):
    """The driver asked this run's shard tasks to stop (STOP_FLAG): not a failure of the shard."""


def stop_flag(dataset_dir: str | Path) -> Path:
    return Path(dataset_dir) / STOP_FLAG


# A shard whose instances keep failing (an expert budget too small for the agent counts, say)
# stops after this many draws in a row without a kept instance, instead of looping forever.
MAX_DRAWS_WITHOUT_KEEP = 200


class ShardStalled(RuntimeError):
    """A shard task drew MAX_DRAWS_WITHOUT_KEEP instances in a row and kept none."""


@dataclass(frozen=True)
class ShardJob:
    """Everything a worker needs to make one shard (pickled into the Ray task)."""

    spec: ShardSpec
    config: GenerateConfig
    dataset_dir: str
    shard_attrs: dict[str, Any]
    fault: Fault | None = None
    relabel: Any = None  # a pipeline.relabel.RelabelSettings: `pipeline relabel` instead of `generate`


def run_shard(job: ShardJob, benchmark_hashes: frozenset[str]) -> dict[str, Any]:
    """Make the shard; return its manifest entry with "map_type", "shard_id" and "stats" added.

    `benchmark_hashes`: hashes of the maps never to generate (a separate argument so that Ray
    ships the set once for all tasks).
    """
    started, cpu_started = time.perf_counter(), time.process_time()
    spec, config = job.spec, job.config
    stats = ShardStats()
    discard_leftovers(job.dataset_dir, spec.name)
    writer = storage.ShardWriter(job.dataset_dir, spec.name, formats=config.format, attrs=job.shard_attrs,
                                 schema_version=config.schema)
    make = expert_episode if job.relabel is None else job.relabel.episode_maker()
    pool = WaitCapPool(config)
    try:
        collected = 0  # samples or kept instances, as spec.unit says
        attempt = dropped_in_a_row = 0
        while collected < spec.target:
            if stop_flag(job.dataset_dir).exists():
                raise ShardStopped(spec.name)
            if dropped_in_a_row >= MAX_DRAWS_WITHOUT_KEEP:
                raise ShardStalled(
                    f"shard {spec.name} (dataset seed {config.seed}): {dropped_in_a_row} instances in a row "
                    f"were dropped ({_drop_reasons(stats)}); raise the expert budget or lower the agent counts"
                )
            seeds = InstanceSeeds.from_seed(instance_seed(config.seed, spec.map_type, spec.shard_id, attempt))
            attempt += 1
            episode = make(spec.map_type, seeds, config, benchmark_hashes, stats)
            if episode is None:
                dropped_in_a_row += 1
                continue
            for episode, keep in pool.add(episode, stats):  # in the pool until it is full (scope pooled)
                if collected >= spec.target:
                    break  # the shard is full: the rest of the pool is not written
                samples_left = spec.target - collected if spec.unit == "samples" else None
                written = write_capped(writer, episode, keep, samples_left, stats)
                if not written:
                    dropped_in_a_row += 1
                    continue
                if collected == 0 and job.fault is not None:
                    job.fault.strike()  # after the first instance: a crash leaves a half-written shard
                collected += written if spec.unit == "samples" else 1
                dropped_in_a_row = 0
        t0 = time.perf_counter()
        entry = dict(writer.close())
        stats.write_seconds += time.perf_counter() - t0
    except BaseException:
        writer.abort()
        raise
    stats.task_seconds = time.perf_counter() - started
    stats.cpu_seconds = time.process_time() - cpu_started
    entry.update(map_type=spec.map_type, shard_id=spec.shard_id, stats=stats.to_dict())
    return entry


@dataclass(frozen=True)
class DrawnInstance:
    """One instance of a shard task (`mapf.Instance`), where it comes from, and the distance
    table to its goals (shared by the expert and the tokenizer)."""

    instance: mapf.Instance
    map_type: str
    seeds: InstanceSeeds
    map_hash: str
    distances: mapf.DistanceTable

    @property
    def agents(self) -> int:
        return self.instance.agents

    def row(self, solution: expert.Solution) -> dict[str, Any]:
        """Its row of the shard's instance table, with the cost of the expert's `solution`."""
        return {
            "map_type": self.map_type,
            "map_hash": self.map_hash,
            "seed": self.seeds.seed,
            "agents": self.agents,
            "cost": int(solution.soc),
            "lower_bound": int(solution.lower_bound),
            "makespan": int(solution.makespan),
            "solve_ms": float(solution.total_ms),
            "optimal": bool(solution.optimal),
        }


def draw_instance(map_type: str, seeds: InstanceSeeds, config: GenerateConfig, benchmark_hashes: frozenset[str],
                  stats: ShardStats) -> DrawnInstance | None:
    """The map and agents of one instance seed, or None (counted) when the map is a benchmark
    map or cannot hold the drawn agent count."""
    stats.drawn += 1
    t0 = time.perf_counter()
    grid = mapf.generate_map(map_type, seeds.map_seed, **config.map_params.get(map_type, {}))
    map_hash = mapf.map_hash(grid)
    t1 = time.perf_counter()
    stats.map_seconds += t1 - t0
    if map_hash in benchmark_hashes:
        stats.benchmark_maps += 1
        return None
    try:
        starts, goals = mapf.sample_instance(grid, seeds.agents(config.agents), seeds.sample_seed)
    except ValueError:  # the map cannot hold this many agents
        stats.too_small += 1
        return None
    instance = mapf.Instance(grid, np.asarray(starts, dtype=np.int64), np.asarray(goals, dtype=np.int64),
                             config.max_episode_steps, suite=map_type, scenario=str(seeds.seed),
                             map_name=map_hash[:16])
    drawn = DrawnInstance(instance, map_type, seeds, map_hash, mapf.DistanceTable(grid.obstacles, goals))
    stats.instance_seconds += time.perf_counter() - t1
    return drawn


def solve(drawn: DrawnInstance, starts: np.ndarray, config: GenerateConfig, seed: int,
          stats: ShardStats) -> expert.Solution:
    """The expert's plan from `starts` to the instance's goals, under the config's budget."""
    t0 = time.perf_counter()
    solution = expert.solve(
        drawn.instance.grid, starts, drawn.instance.goals,
        time_limit=config.expert.time_limit,
        seed=seed,
        mode=config.expert.mode,
        max_iterations=config.expert.max_iterations,
        distances=drawn.distances,
    )  # fmt: skip
    stats.expert_seconds += time.perf_counter() - t0
    stats.tried += 1
    stats.solved += int(solution.solved)
    return solution


@dataclass(frozen=True)
class Episode:
    """One instance's plan before the wait cap. `steps`: the rising timesteps that may become
    samples (their labels are the moves played, the expert's); `rows`: the instance-table row of
    each expert solution they come from, `step_rows[i]` the one of steps[i]."""

    drawn: DrawnInstance
    moves: np.ndarray  # uint8 [T, N]: agent a moves by moves[t, a] from step t to t + 1
    steps: np.ndarray  # int64 [S]
    rows: list[dict[str, Any]]
    step_rows: np.ndarray  # int64 [S]

    @property
    def labels(self) -> np.ndarray:
        return self.moves[self.steps]

    def row(self, keep: np.ndarray) -> dict[str, Any]:
        """The instance row of the steps `steps[keep]`: the sums over the solutions they come
        from (costs and lower bounds, so that SoC / LB stays a ratio)."""
        points = [self.rows[k] for k in sorted(set(self.step_rows[keep].tolist()))]
        row = dict(points[0])
        row.update(cost=sum(p["cost"] for p in points), lower_bound=sum(p["lower_bound"] for p in points),
                   makespan=max(p["makespan"] for p in points), solve_ms=sum(p["solve_ms"] for p in points),
                   optimal=all(p["optimal"] for p in points))
        return row


def expert_episode(map_type: str, seeds: InstanceSeeds, config: GenerateConfig, benchmark_hashes: frozenset[str],
                   stats: ShardStats) -> Episode | None:
    """Draw and solve one instance: its expert plan as an episode, or None (counted) when dropped.
    A plan longer than the episode is dropped, or cut to its first max_episode_steps steps; the
    row keeps the whole plan's cost."""
    drawn = draw_instance(map_type, seeds, config, benchmark_hashes, stats)
    if drawn is None:
        return None
    solution = solve(drawn, drawn.instance.starts, config, seeds.expert_seed, stats)
    if not solution.solved:
        return None
    paths = solution.paths
    if len(paths) - 1 > config.max_episode_steps:
        if config.too_long == "drop":
            stats.too_long += 1
            return None
        stats.cut += 1
        paths = paths[:config.max_episode_steps + 1]
    t0 = time.perf_counter()
    moves = mapf.actions_from_paths(paths).astype(np.uint8)  # expert data: label = executed move
    stats.tokenizer_seconds += time.perf_counter() - t0
    return Episode(drawn, moves, np.arange(len(moves)), [drawn.row(solution)], np.zeros(len(moves), np.int64))


class WaitCapPool:
    """Episodes waiting for the wait cap: each alone (`wait_cap_scope: instance`), or gathered
    until they hold `wait_cap_pool` timesteps, then capped together (`pooled`)."""

    def __init__(self, config: GenerateConfig) -> None:
        self.fraction = config.max_wait_fraction
        self.size = config.wait_cap_pool if config.wait_cap_scope == "pooled" else 1
        self.episodes: list[Episode] = []
        self.steps = 0

    def add(self, episode: Episode, stats: ShardStats) -> list[tuple[Episode, np.ndarray]]:
        """The episodes the cap has been applied to, each with the indices of its kept steps
        (into episode.steps): none while the pool fills."""
        self.episodes.append(episode)
        self.steps += len(episode.steps)
        if self.steps < self.size:
            return []
        t0 = time.perf_counter()
        episodes, self.episodes, self.steps = self.episodes, [], 0
        keeps = pooled_timesteps([e.labels for e in episodes], self.fraction)
        for e, keep in zip(episodes, keeps):
            stats.capped_samples += len(e.steps) - len(keep)
        stats.tokenizer_seconds += time.perf_counter() - t0
        return list(zip(episodes, keeps))


def write_capped(writer: storage.ShardWriter, episode: Episode, keep: np.ndarray, sample_budget: int | None,
                 stats: ShardStats) -> int:
    """Write the episode's kept steps (indices into episode.steps), no more than the shard still
    needs; return the samples written (0: none kept, counted)."""
    if sample_budget is not None:
        keep = subsample_timesteps(keep, sample_budget, episode.drawn.seeds.truncate_seed)
    if len(keep) == 0:
        stats.all_waits += 1
        return 0
    t0 = time.perf_counter()
    steps, instance = episode.steps[keep], episode.drawn.instance
    row = episode.row(keep)
    writer.add_plan(instance.grid.obstacles, instance.starts, instance.goals, episode.moves, episode.moves, steps, row)
    stats.write_seconds += time.perf_counter() - t0
    count_kept(episode.drawn, episode.moves[steps], stats)
    stats.optimal += int(row["optimal"])
    stats.soc += int(row["cost"])
    stats.lower_bound += int(row["lower_bound"])
    return len(steps)


def write_alone(writer: storage.ShardWriter, episode: Episode | None, config: GenerateConfig,
                sample_budget: int | None, stats: ShardStats) -> int:
    """An episode under the wait cap on its own, written; the samples written."""
    if episode is None:
        return 0
    alone = dataclasses.replace(config, wait_cap_scope="instance")
    ((episode, keep),) = WaitCapPool(alone).add(episode, stats)
    return write_capped(writer, episode, keep, sample_budget, stats)


def count_kept(drawn: DrawnInstance, kept_actions: np.ndarray, stats: ShardStats) -> None:
    """Count a kept instance and the samples [S, N] it gave."""
    stats.kept += 1
    stats.samples += len(kept_actions)
    stats.agent_rows += kept_actions.size
    stats.wait_rows += int((kept_actions == 0).sum())
    stats.agents += drawn.agents


def discard_leftovers(dataset_dir: str | Path, shard: str) -> None:
    """Remove the temporary files an interrupted writer of this shard left behind.

    Only one task makes a given shard at a time, so whatever temporary files carry its name
    belong to a dead attempt (a crashed worker, or an earlier, killed run).
    """
    for final in shard_paths(dataset_dir, shard).values():
        for leftover in final.parent.glob(f".{final.name}{TMP_MARK}*"):
            if leftover.is_dir():
                shutil.rmtree(leftover, ignore_errors=True)
            else:
                leftover.unlink(missing_ok=True)


def _drop_reasons(stats: ShardStats) -> str:
    reasons = {
        "unsolved": stats.tried - stats.solved,
        "too long": stats.too_long,
        "no makespan jump": stats.no_jump,
        "all waits": stats.all_waits,
        "map too small": stats.too_small,
        "benchmark map": stats.benchmark_maps,
    }
    return ", ".join(f"{k} {v}" for k, v in reasons.items() if v) or "none"



def damaged_shards(dataset_dir: str, names: list[str]) -> dict[str, str]:
    """Name -> first problem, for each listed shard whose files fail storage's checks (checksums,
    schema invariants; a missing or unreadable file counts as damaged)."""
    damaged = {}
    for name in names:
        report = storage.verify(dataset_dir, shards=[name])
        own = [e for e in report.errors if f"shard {name!r}" in e]  # not the dataset-wide findings
        if own:
            damaged[name] = own[0]
    return damaged
