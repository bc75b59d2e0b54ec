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
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402
import held_out  # noqa: E402
from training.support import checkpoint_file  # noqa: E402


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

    variants = {f"{t:g}": {"checkpoint": str(checkpoint), "sample": True, "temperature": t} for t in temperatures}
    rows, wall = held_out.score(variants, agent_counts, args.instances, args.seed, args.workers)
    for row, temperature in zip(rows, (t for t in temperatures for _ in agent_counts)):
        row["temperature"] = temperature
    info = benchlib.machine()
    print(f"machine: {benchlib.machine_text(info)}, {info['date']}, commit {benchlib.commit()}, "
          f"load average {info['load_average_1min']:.1f}; {checkpoint.name}, "
          f"{len(rows) * 2 * args.instances} episodes in {wall:.0f} s")
    held_out.print_rows(rows, "T")
    out = benchlib.write_results("sampling_temperature", {
        "checkpoint": str(checkpoint), "seed": args.seed, "instances_per_cell": args.instances,
        "wall_seconds": wall, "rows": rows}, info=info, out=args.out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
