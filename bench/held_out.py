"""Closed-loop success of several policies on the same generated held-out episodes (random and
mazes maps from `evaluation.held_out`, never the benchmark), decentralised, no shield: how the
bench scripts compare settings before the benchmark is run. Used by sampling_temperature.py and
expert_budget.py."""

from __future__ import annotations

import time

from evaluation.held_out import held_out_instances
from evaluation.intervals import proportion_interval
from evaluation.runner import EpisodeRunner, Job
from evaluation.variants import PolicySpec, should_compile

MAP_TYPES = ("random", "mazes")


def score(variants: dict[str, dict], agent_counts: list[int], instances: int, seed: int,
          workers: int) -> tuple[list[dict], float]:
    """`variants`: label -> PolicySpec fields (kind "model", checkpoint, sample, ...). Every
    variant plays the same episodes: `instances` per map type and agent count. Returns one row
    per (variant, agents) with success and a 95% Wilson interval per map type and overall, and
    the wall seconds; prints progress every tenth of the episodes."""
    from training.policy import build_model_policy  # the model variants' builder

    episodes = [(map_type, agents, instance) for agents in agent_counts for map_type in MAP_TYPES
                for instance in held_out_instances(map_type, count=instances, agents=agents, seed=seed)]
    compile_network = should_compile("auto", len(episodes) * len(variants), workers)
    jobs, keys = [], []
    for label, fields in variants.items():
        spec = PolicySpec(**{"kind": "model", "compile": compile_network, "model_builder": build_model_policy,
                             **fields})
        for i, (map_type, agents, instance) in enumerate(episodes):
            jobs.append(Job(index=len(jobs), policy=spec, instance=instance, seed=seed + i))
            keys.append((label, map_type, agents))
    solved: dict[tuple, list[float]] = {}
    start = time.perf_counter()
    with EpisodeRunner(workers=workers) as runner:
        for result in runner.run(jobs):
            if result.row is None:
                raise SystemExit(f"episode {result.index} failed: {result.error}")
            solved.setdefault(keys[result.index], []).append(float(result.row["CSR"]))
            done = sum(len(v) for v in solved.values())
            if done % max(1, len(jobs) // 10) == 0 or done == len(jobs):
                print(f"{done}/{len(jobs)} episodes, {time.perf_counter() - start:.0f} s", flush=True)
    rows = []
    for label in variants:
        for agents in agent_counts:
            cells = {m: solved[(label, m, agents)] for m in MAP_TYPES}
            everything = [x for values in cells.values() for x in values]
            row = {"variant": label, "agents": agents, "episodes": len(everything)}
            for name, values in [*cells.items(), ("mean", everything)]:
                rate, low, high = proportion_interval(int(sum(values)), len(values))
                row[name] = {"success": rate, "low": low, "high": high}
            rows.append(row)
    return rows, time.perf_counter() - start


def print_rows(rows: list[dict], heading: str) -> None:
    """The rows of `score` as a table, the variant's label under `heading`."""
    width = max(len(heading), *(len(str(row["variant"])) for row in rows))
    print(f"{heading:>{width}} {'agents':>6} " + " ".join(f"{name:>20}" for name in (*MAP_TYPES, "mean")))
    for row in rows:
        cells = " ".join(f"{row[n]['success']:>5.2f} [{row[n]['low']:.2f}, {row[n]['high']:.2f}]".rjust(20)
                         for n in (*MAP_TYPES, "mean"))
        print(f"{row['variant']:>{width}} {row['agents']:>6} {cells}")
