"""Closed-loop success of several policies on the same generated held-out episodes (random and
mazes maps from `evaluation.held_out`, never the benchmark), decentralised, no shield: how the
bench scripts compare settings before the benchmark is run. Used by sampling_temperature.py and
expert_budget.py; run alone, it compares checkpoints (sampled, T = 1), e.g. a candidate against
the shipped policy before it replaces it:

    python bench/held_out.py --checkpoints pretrained,runs/dagger/x/policy.ckpt --agents 24,40 \
        --instances 32 --seed 101 --workers 2

Prints success per map type with 95% Wilson intervals, and every policy against the first on
the episodes only one of the two solved (the exact sign test: the same episodes make the
comparison paired); writes bench/results/held_out.json with every episode's outcome.
"""

from __future__ import annotations

import argparse
import time

from evaluation.held_out import held_out_instances
from evaluation.intervals import proportion_interval, sign_test
from evaluation.runner import EpisodeRunner, Job
from evaluation.variants import PolicySpec, should_compile

MAP_TYPES = ("random", "mazes")


def add_episode_arguments(parser: argparse.ArgumentParser, agents: str) -> None:
    """The held-out episodes' flags of every script that scores on them (`agents`: the default
    comma list); `agent_counts` reads them back."""
    parser.add_argument("--agents", default=agents, help=f"held-out agent counts, comma list (default {agents})")
    parser.add_argument("--instances", type=int, default=32, help="per map type and agent count (default 32)")
    parser.add_argument("--seed", type=int, default=101, help="held-out seed (default 101)")
    parser.add_argument("--workers", type=int, default=2, help="episode workers (and Ray CPUs of any loop run)")


def agent_counts(parser: argparse.ArgumentParser, args: argparse.Namespace) -> list[int]:
    """--agents as positive integers, with --instances positive; else the usage error (exit 2)."""
    try:
        counts = [int(a) for a in args.agents.split(",") if a]
    except ValueError:
        parser.error("--agents is a comma list of integers")
    if not counts or min(counts) < 1 or args.instances < 1:
        parser.error("agent counts and instances must be positive")
    return counts


def score(variants: dict[str, dict], agent_counts: list[int], instances: int, seed: int,
          workers: int) -> tuple[list[dict], float]:
    """`variants`: label -> PolicySpec fields (kind "model", checkpoint, sample, ...). Every
    variant plays the same episodes: `instances` per map type and agent count. Returns one row
    per (variant, agents) with success and a 95% Wilson interval per map type and overall, and
    each episode's outcome (`solved`: per map type, in the same episode order for every
    variant), and the wall seconds; prints progress every tenth of the episodes."""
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
    outcomes: dict[int, int] = {}  # job index -> solved (results arrive in any order)
    start = time.perf_counter()
    with EpisodeRunner(workers=workers) as runner:
        for result in runner.run(jobs):
            if result.row is None:
                raise SystemExit(f"episode {result.index} failed: {result.error}")
            outcomes[result.index] = int(result.row["CSR"])
            if len(outcomes) % max(1, len(jobs) // 10) == 0 or len(outcomes) == len(jobs):
                print(f"{len(outcomes)}/{len(jobs)} episodes, {time.perf_counter() - start:.0f} s", flush=True)
    solved: dict[tuple, list[int]] = {}
    for index, key in enumerate(keys):  # in job order: every variant's cell lists the same episodes
        solved.setdefault(key, []).append(outcomes[index])
    rows = []
    for label in variants:
        for agents in agent_counts:
            cells = {m: solved[(label, m, agents)] for m in MAP_TYPES}
            everything = [x for values in cells.values() for x in values]
            row = {"variant": label, "agents": agents, "episodes": len(everything)}
            for name, values in [*cells.items(), ("mean", everything)]:
                rate, low, high = proportion_interval(sum(values), len(values))
                row[name] = {"success": rate, "low": low, "high": high}
            row["solved"] = cells
            rows.append(row)
    return rows, time.perf_counter() - start


def paired(rows: list[dict], baseline: str) -> list[dict]:
    """Every other variant against `baseline` over all their episodes (rows of `score`): the
    episodes only it solved (wins), only the baseline solved (losses), and the sign test's p."""
    def outcomes(label: str) -> list[int]:
        return [x for row in rows if row["variant"] == label for m in MAP_TYPES for x in row["solved"][m]]

    base = outcomes(baseline)
    compared = []
    for label in dict.fromkeys(row["variant"] for row in rows):
        if label == baseline:
            continue
        mine = outcomes(label)
        wins = sum(a > b for a, b in zip(mine, base))
        losses = sum(a < b for a, b in zip(mine, base))
        compared.append({"variant": label, "baseline": baseline, "episodes": len(mine), "solved": sum(mine),
                         "baseline_solved": sum(base), "wins": wins, "losses": losses, "p": sign_test(wins, losses)})
    return compared


def print_paired(compared: list[dict]) -> None:
    """The rows of `paired`: what each variant solved that its baseline did not, and back."""
    for c in compared:
        print(f"{c['variant']} vs {c['baseline']}: {c['solved']} vs {c['baseline_solved']} of {c['episodes']} solved; "
              f"only one solved: {c['wins']} vs {c['losses']} episodes (sign test p = {c['p']:.3f})")


def print_rows(rows: list[dict], heading: str) -> None:
    """The rows of `score` as a table, the variant's label under `heading`."""
    width = max(len(heading), *(len(str(row["variant"])) for row in rows))
    print(f"{heading:>{width}} {'agents':>6} " + " ".join(f"{name:>20}" for name in (*MAP_TYPES, "mean")))
    for row in rows:
        cells = " ".join(f"{row[n]['success']:>5.2f} [{row[n]['low']:.2f}, {row[n]['high']:.2f}]".rjust(20)
                         for n in (*MAP_TYPES, "mean"))
        print(f"{row['variant']:>{width}} {row['agents']:>6} {cells}")


def main() -> None:
    parser = argparse.ArgumentParser(description="Checkpoints compared on the same held-out episodes.")
    parser.add_argument("--checkpoints", required=True, help="comma list of .ckpt files (or pretrained)")
    add_episode_arguments(parser, "24,40")
    args = parser.parse_args()
    import benchlib
    from training.support import checkpoint_file

    counts = agent_counts(parser, args)
    checkpoints = [checkpoint_file(c).resolve() for c in args.checkpoints.split(",") if c]
    missing = [str(c) for c in checkpoints if not c.is_file()]
    if missing or not checkpoints:
        parser.error(f"checkpoints not found: {', '.join(missing)}" if missing else "give checkpoints")
    labels = [f"{i}: {c.parent.name}/{c.name}" for i, c in enumerate(checkpoints)]
    variants = {label: {"checkpoint": str(c), "sample": True} for label, c in zip(labels, checkpoints)}
    rows, wall = score(variants, counts, args.instances, args.seed, args.workers)
    info = benchlib.machine()
    print(f"machine: {benchlib.machine_text(info)}, {info['date']}, commit {benchlib.commit()}, "
          f"load average {info['load_average_1min']:.1f}; {len(rows) * 2 * args.instances} episodes in {wall:.0f} s")
    print_rows(rows, "checkpoint")
    compared = paired(rows, labels[0])
    print_paired(compared)
    out = benchlib.write_results("held_out", {
        "checkpoints": [str(c) for c in checkpoints], "seed": args.seed, "instances_per_cell": args.instances,
        "wall_seconds": wall, "rows": rows, "paired": compared}, info=info)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
