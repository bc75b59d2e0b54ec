"""Closed-loop success of a checkpoint at several sampling temperatures, on generated held-out
instances (never the benchmark: this is how a temperature is chosen before the benchmark is run).

    python bench/sampling_temperature.py --checkpoint pretrained --temperatures 0.5,0.7,1.0 \\
        --agents 32 --instances 16 --workers 2

Each temperature plays the same episodes (maps from `evaluation.held_out`, random and mazes, with
the same seeds), decentralised, no shield; actions are drawn from the policy's probabilities to
the power 1/T (training evaluate --sample --temperature T). Prints success per map type with a
95% Wilson interval and writes bench/results/sampling_temperature.json (machine, date, commit).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402
from evaluation.held_out import held_out_instances  # noqa: E402
from evaluation.intervals import proportion_interval  # noqa: E402
from evaluation.runner import EpisodeRunner, Job  # noqa: E402
from evaluation.variants import PolicySpec, should_compile  # noqa: E402
from training.policy import build_model_policy, checkpoint_file  # noqa: E402

MAP_TYPES = ("random", "mazes")


def numbers(text: str, kind=float) -> list:
    return [kind(x) for x in text.split(",") if x]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", default="pretrained", help="a .ckpt, or pretrained (default)")
    parser.add_argument("--temperatures", default="0.5,0.7,0.85,1.0", help="comma list (default 0.5,0.7,0.85,1.0)")
    parser.add_argument("--agents", default="32", help="comma list of agent counts (default 32)")
    parser.add_argument("--instances", type=int, default=16, help="per map type and agent count (default 16)")
    parser.add_argument("--seed", type=int, default=101, help="held-out seed (default 101)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    temperatures, agent_counts = numbers(args.temperatures), numbers(args.agents, int)
    if not temperatures or min(temperatures) <= 0 or not agent_counts or args.instances < 1:
        parser.error("temperatures must be positive, with at least one agent count and instance")
    checkpoint = checkpoint_file(args.checkpoint).resolve()
    if not checkpoint.is_file():
        parser.error(f"{checkpoint}: checkpoint not found")

    instances = [(map_type, agents, instance) for agents in agent_counts for map_type in MAP_TYPES
                 for instance in held_out_instances(map_type, count=args.instances, agents=agents, seed=args.seed)]
    compile_network = should_compile("auto", len(instances) * len(temperatures), args.workers)
    jobs, keys = [], []
    for temperature in temperatures:
        spec = PolicySpec(kind="model", checkpoint=str(checkpoint), sample=True, temperature=temperature,
                          compile=compile_network, model_builder=build_model_policy)
        for i, (map_type, agents, instance) in enumerate(instances):
            jobs.append(Job(index=len(jobs), policy=spec, instance=instance, seed=args.seed + i))
            keys.append((temperature, map_type, agents))
    solved: dict[tuple, list[float]] = {}
    start = time.perf_counter()
    with EpisodeRunner(workers=args.workers) as runner:
        for result in runner.run(jobs):
            if result.row is None:
                raise SystemExit(f"episode {result.index} failed: {result.error}")
            solved.setdefault(keys[result.index], []).append(float(result.row["CSR"]))
            done = sum(len(v) for v in solved.values())
            if done % max(1, len(jobs) // 10) == 0 or done == len(jobs):
                print(f"{done}/{len(jobs)} episodes, {time.perf_counter() - start:.0f} s", flush=True)
    wall = time.perf_counter() - start

    info = benchlib.machine()
    rows = []
    for temperature in temperatures:
        for agents in agent_counts:
            cells = {m: solved[(temperature, m, agents)] for m in MAP_TYPES}
            everything = [x for values in cells.values() for x in values]
            row = {"temperature": temperature, "agents": agents, "episodes": len(everything)}
            for name, values in [*cells.items(), ("mean", everything)]:
                rate, low, high = proportion_interval(int(sum(values)), len(values))
                row[name] = {"success": rate, "low": low, "high": high}
            rows.append(row)
    print(f"machine: {benchlib.machine_text(info)}, {info['date']}, commit {benchlib.commit()}, "
          f"load average {info['load_average_1min']:.1f}; {checkpoint.name}, {len(jobs)} episodes in {wall:.0f} s")
    print(f"{'T':>5} {'agents':>6} " + " ".join(f"{name:>20}" for name in (*MAP_TYPES, "mean")))
    for row in rows:
        cells = " ".join(f"{row[n]['success']:>5.2f} [{row[n]['low']:.2f}, {row[n]['high']:.2f}]".rjust(20)
                         for n in (*MAP_TYPES, "mean"))
        print(f"{row['temperature']:>5g} {row['agents']:>6} {cells}")
    out = benchlib.write_results("sampling_temperature", {
        "checkpoint": str(checkpoint), "seed": args.seed, "instances_per_cell": args.instances,
        "wall_seconds": wall, "rows": rows}, info=info, out=args.out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
