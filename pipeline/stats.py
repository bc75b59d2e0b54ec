"""Counts and timings of shard tasks, summed per map type, and the summary table.

A shard task returns its `ShardStats` inside its manifest entry (key "stats"), so the manifest
alone gives the statistics of a dataset, including shards made by earlier, interrupted runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any


@dataclass
class ShardStats:
    # instances, in the order a task meets them
    drawn: int = 0  # instance seeds drawn
    benchmark_maps: int = 0  # maps rejected because they equal an evaluation map
    too_small: int = 0  # maps that cannot hold the drawn agent count
    # The expert's solves, and those that found a plan: one per instance in `generate`, one per
    # relabel point in `relabel` (an episode has several). "tried" is the name every manifest stores.
    tried: int = 0
    solved: int = 0
    too_long: int = 0  # solved, but the plan is longer than max_episode_steps
    cut: int = 0  # solved, longer than max_episode_steps, and cut to it (too_long: cut)
    no_jump: int = 0  # `relabel` mode ddg: no window's makespan jump passed the threshold
    duplicates: int = 0  # `relabel` mode ddg: relabelled samples dropped as repeats of one before
    all_waits: int = 0  # solved, but the wait cap left no timestep
    kept: int = 0  # instances with samples in the shard
    optimal: int = 0  # kept and proven optimal
    # samples of kept instances
    samples: int = 0
    agent_rows: int = 0
    wait_rows: int = 0  # agent rows whose action is wait
    capped_samples: int = 0  # timesteps of solved instances that the wait cap dropped
    agents: int = 0  # sum of agent counts of kept instances
    soc: int = 0  # sums over kept instances
    lower_bound: int = 0
    # seconds spent, by stage
    map_seconds: float = 0.0
    instance_seconds: float = 0.0
    expert_seconds: float = 0.0
    tokenizer_seconds: float = 0.0
    policy_seconds: float = 0.0  # `pipeline relabel`: the policy's turns, the simulator and its tokens
    write_seconds: float = 0.0
    task_seconds: float = 0.0  # wall clock of the whole task
    cpu_seconds: float = 0.0  # CPU time of the worker process during the task

    def add(self, other: ShardStats) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ShardStats:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names})

    @property
    def soc_over_lower_bound(self) -> float:
        return self.soc / self.lower_bound if self.lower_bound else float("nan")

    @property
    def mean_agents(self) -> float:
        return self.agents / self.kept if self.kept else float("nan")

    @property
    def expert_ms_per_instance(self) -> float:
        """Per solve (so per instance in `generate`)."""
        return 1000 * self.expert_seconds / self.tried if self.tried else float("nan")

    @property
    def wait_fraction(self) -> float:
        return self.wait_rows / self.agent_rows if self.agent_rows else float("nan")


def stats_by_map_type(entries: list[dict[str, Any]]) -> dict[str, ShardStats]:
    """Per map type, the sum of the stats of manifest shard entries (in first-seen order)."""
    totals: dict[str, ShardStats] = {}
    for entry in entries:
        totals.setdefault(entry["map_type"], ShardStats()).add(ShardStats.from_dict(entry.get("stats", {})))
    return totals


def total(by_type: dict[str, ShardStats]) -> ShardStats:
    result = ShardStats()
    for stats in by_type.values():
        result.add(stats)
    return result


SUMMARY_COLUMNS = (
    ("map type", lambda name, s: name),
    ("solves", lambda name, s: f"{s.tried:,}"),
    ("solved", lambda name, s: f"{s.solved:,}"),
    ("kept", lambda name, s: f"{s.kept:,}"),
    ("samples", lambda name, s: f"{s.samples:,}"),
    ("agent rows", lambda name, s: f"{s.agent_rows:,}"),
    ("mean agents", lambda name, s: f"{s.mean_agents:.1f}"),
    ("waits", lambda name, s: f"{100 * s.wait_fraction:.1f}%"),
    ("SoC/LB", lambda name, s: f"{s.soc_over_lower_bound:.3f}"),
    ("expert ms", lambda name, s: f"{s.expert_ms_per_instance:.0f}"),
)


def summary_table(by_type: dict[str, ShardStats]) -> str:
    """A plain-text table: one row per map type and a total row."""
    rows = [[fmt(name, s) for _, fmt in SUMMARY_COLUMNS] for name, s in by_type.items()]
    if len(by_type) > 1:
        rows.append([fmt("total", total(by_type)) for _, fmt in SUMMARY_COLUMNS])
    header = [title for title, _ in SUMMARY_COLUMNS]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])
