"""Why a policy's episodes fail: at the end of every unsolved episode, each agent still off its
goal is classed by its last `--window` steps: frozen (it did not move), stalled (it moved but
got no closer to its goal: waiting games, oscillation, detours) or progressing (it got closer:
it only ran out of time). Also how far the unsolved agents still were from their goals.

    python bench/failures.py --checkpoint pretrained --suite mazes --agents 32 --max-instances 32

Decentralised, no shield, sampling unless --argmax; episodes seeded as `training evaluate`
seeds them. Prints a table and writes bench/results/failures.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

import mapf  # noqa: E402
from evaluation.episode import run_episode  # noqa: E402
from evaluation.runner import episode_seed  # noqa: E402
from evaluation.shield import obstacles_of  # noqa: E402
from evaluation.suites import default_benchmark_dir, load_suite  # noqa: E402
from training.policy import ModelPolicy, Policy  # noqa: E402

CLASSES = ("frozen", "stalled", "progressing")


def classify(instance: mapf.Instance, trajectory: np.ndarray, window: int) -> dict[str, list[int]]:
    """Each off-goal agent's class at the end of `trajectory` [T+1, N, 2], and its distance left."""
    distances = mapf.DistanceTable(obstacles_of(instance.grid), instance.goals)
    end, before = trajectory[-1], trajectory[max(0, len(trajectory) - 1 - window)]
    recent = trajectory[-window - 1:]
    found: dict[str, list[int]] = {name: [] for name in CLASSES}
    for agent in np.flatnonzero((end != instance.goals).any(axis=1)):
        left = distances.distance(int(agent), *map(int, end[agent]))
        if (recent[:, agent] == end[agent]).all():
            found["frozen"].append(left)
        elif left < distances.distance(int(agent), *map(int, before[agent])):
            found["progressing"].append(left)
        else:
            found["stalled"].append(left)
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="pretrained")
    parser.add_argument("--suite", default="mazes")
    parser.add_argument("--agents", type=int, default=32)
    parser.add_argument("--max-instances", type=int, default=32)
    parser.add_argument("--window", type=int, default=16, help="last steps that decide an agent's class")
    parser.add_argument("--argmax", action="store_true", help="most likely action instead of sampling")
    parser.add_argument("--seed", type=int, default=0, help="base seed, as training evaluate's --seed")
    args = parser.parse_args()

    suite = load_suite(default_benchmark_dir(), args.suite)
    instances = [suite.instance(scenario, args.agents) for scenario in suite.select(args.max_instances)]
    player = ModelPolicy(Policy.load(args.checkpoint), sample=not args.argmax)
    counts = {name: 0 for name in CLASSES}
    left: dict[str, list[int]] = {name: [] for name in CLASSES}
    unsolved = 0
    for instance in instances:
        seed = episode_seed(args.seed, suite.name, instance.scenario, args.agents)
        episode = run_episode(player, instance, seed, record=True)
        if episode.metrics["CSR"] == 1.0:
            continue
        unsolved += 1
        for name, distances in classify(instance, episode.trajectory, args.window).items():
            counts[name] += len(distances)
            left[name] += distances
    stuck = sum(counts.values())
    info = benchlib.machine()
    print(f"# {args.suite}, {args.agents} agents, {len(instances)} episodes, {'argmax' if args.argmax else 'sampled'}"
          f" ({benchlib.machine_text(info)}): {unsolved} unsolved, {stuck} agents off their goal at the end")
    print("| class (last %d steps) | agents | share | mean distance left |" % args.window)
    print("|---|---:|---:|---:|")
    for name in CLASSES:
        share = counts[name] / stuck if stuck else 0.0
        mean = float(np.mean(left[name])) if left[name] else float("nan")
        print(f"| {name} | {counts[name]} | {share:.2f} | {mean:.1f} |")
    path = benchlib.write_results("failures", {
        "settings": vars(args), "episodes": len(instances), "unsolved": unsolved, "off_goal_agents": stuck,
        "counts": counts, "distance_left": left}, info=info)
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
