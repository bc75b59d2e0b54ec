"""Tokenizer throughput: observations per second on one core, and per-step time on large maps.

    .venv/bin/python bench/tokenizer_bench.py [--quick]

Cases (issue 4): 21x21 maps with 20% obstacles and 64 agents -- per-step calls on a warm
context, the trajectory call on a warm and on a fresh context (what the pipeline does once
per instance), the steps call on a fresh context for one step in five (what a schema v2 read
does: a plan's kept steps, the rest unvisited), and the one-off `tokenize()`; and 256x256 maps (20% obstacles) with 1,000 and
5,000 agents -- per-step time on a warm context, the first step (which builds the goal
tables) and the memory the tables take. Agents walk at random (collision-free), so the
windows and neighbour sets change every step as they would along a plan.

Times are CPU seconds of this (single-threaded) process, so they count per core even when
other processes share the machine (caches are still shared: prefer ratios between rows of
one run); the small-map rows take the best of several repeats. Prints a table, writes
bench/results/tokenizer.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import mapf
import tokenizer

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

MOVES = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]])
MAPF_GPT_OBS_PER_S = 7_000  # its training generator, per core (issue 4; quoted, not measured here)


def random_grid(rng: np.random.Generator, side: int, density: float) -> np.ndarray:
    """Exactly int(side * side * density) obstacle cells, uniformly placed."""
    cells = np.zeros(side * side, dtype=bool)
    cells[rng.choice(side * side, int(side * side * density), replace=False)] = True
    return cells.reshape(side, side)


def random_walk(rng: np.random.Generator, grid: np.ndarray, starts: np.ndarray, steps: int) -> np.ndarray:
    """Paths [steps + 1, N, 2]: each step, agents in random order wait or step to a free cell
    nobody holds yet."""
    height, width = grid.shape
    occupied = np.zeros(grid.shape, dtype=bool)
    occupied[tuple(starts.T)] = True
    paths = [starts.copy()]
    for _ in range(steps):
        now = paths[-1].copy()
        for a, move in zip(rng.permutation(len(now)), rng.integers(0, 5, size=len(now))):
            r, c = now[a] + MOVES[move]
            if 0 <= r < height and 0 <= c < width and not grid[r, c] and not occupied[r, c]:
                occupied[tuple(now[a])] = False
                occupied[r, c] = True
                now[a] = (r, c)
        paths.append(now)
    return np.stack(paths)


def histories(paths: np.ndarray) -> np.ndarray:
    """History [T, N, 5] of every step, from the moves (as tokenize_trajectory derives it)."""
    steps, agents = paths.shape[0] - 1, paths.shape[1]
    delta = paths[1:] - paths[:-1]
    actions = np.argmax((delta[:, :, None, :] == MOVES[None, None]).all(axis=3), axis=2)
    padded = np.concatenate([np.full((5, agents), -1), actions]).astype(np.int8)
    return np.stack([padded[t : t + 5].T for t in range(steps)])


def best_seconds(run, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        run()
        best = min(best, time.process_time() - start)
    return best


def small_maps(rng: np.random.Generator, instances: int, steps: int, repeats: int) -> list[dict]:
    """21x21, 20% obstacles, 64 agents."""
    cases = []
    for _ in range(instances):
        grid = random_grid(rng, 21, 0.2)
        starts, goals = mapf.sample_instance(grid, 64, seed=int(rng.integers(2**31)))
        paths = random_walk(rng, grid, starts, steps)
        cases.append((grid, goals, paths, histories(paths)))
    observations = instances * steps * 64
    kept = np.arange(0, steps, 5)

    def warm_contexts(store: str) -> list:
        contexts = [tokenizer.Context(grid, goals, goal_tables=store) for grid, goals, _, _ in cases]
        for context, (_, _, paths, _) in zip(contexts, cases):
            context.tokenize_trajectory(paths)  # builds the goal tables and window distances
        return contexts

    warm, warm_compact = warm_contexts("auto"), warm_contexts("compact")
    assert all(context.goal_tables == "dense" for context in warm)

    def per_step():
        for context, (_, _, paths, history) in zip(warm, cases):
            for t in range(steps):
                context.tokenize(paths[t], history[t])

    def trajectory_warm(contexts):
        for context, (_, _, paths, _) in zip(contexts, cases):
            context.tokenize_trajectory(paths)

    def trajectory_fresh():
        for grid, goals, paths, _ in cases:
            tokenizer.Context(grid, goals).tokenize_trajectory(paths)

    def steps_fresh():
        for grid, goals, paths, _ in cases:
            tokenizer.Context(grid, goals).tokenize_steps(paths, kept)

    def one_off():
        for grid, goals, paths, history in cases[:4]:
            for t in range(steps):
                tokenizer.tokenize(grid, paths[t], goals, history[t])

    rows = []
    for name, run, count in [
        ("per-step calls, warm context", per_step, observations),
        ("trajectory call, warm context", lambda: trajectory_warm(warm), observations),
        ("trajectory call, warm context, compact tables", lambda: trajectory_warm(warm_compact), observations),
        ("trajectory call, fresh context per instance", trajectory_fresh, observations),
        ("steps call, 1 step in 5, fresh context (v2 reads)", steps_fresh, len(cases) * len(kept) * 64),
        ("one-off tokenize() per step", one_off, 4 * steps * 64),
    ]:
        seconds = best_seconds(run, repeats)
        rows.append({"case": f"21x21 x 64, {name}", "observations": count, "seconds": seconds,
                     "obs_per_s": count / seconds, "mapf_gpt_ratio": count / seconds / MAPF_GPT_OBS_PER_S})
    return rows


def large_maps(rng: np.random.Generator, agent_counts: list[int], steps: int, stores: list[str]) -> list[dict]:
    """256x256, 20% obstacles: per-step time (warm), first step, goal-table memory."""
    grid = random_grid(rng, 256, 0.2)
    rows = []
    for agents in agent_counts:
        starts, goals = mapf.sample_instance(grid, agents, seed=int(rng.integers(2**31)))
        paths = random_walk(rng, grid, starts, steps)
        history = histories(paths)
        for store in stores:
            context = tokenizer.Context(grid, goals, goal_tables=store)
            start = time.process_time()
            context.tokenize(paths[0], history[0])
            first = time.process_time() - start
            times = []
            for t in range(1, steps):
                start = time.process_time()
                context.tokenize(paths[t], history[t])
                times.append(time.process_time() - start)
            rows.append({
                "case": f"256x256 x {agents}, {store} goal tables, per step",
                "agents": agents, "store": store,
                "ms_per_step_median": 1e3 * float(np.median(times)),
                "ms_per_step_best": 1e3 * float(np.min(times)),
                "ms_first_step": 1e3 * first,
                "obs_per_s": agents / float(np.median(times)),
                "goal_table_mib": context.goal_table_bytes / 2**20,
                "window_distance_mib": context.window_distance_bytes / 2**20,
            })
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer instances and steps")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)

    info, revision = benchlib.machine(), benchlib.commit()
    small = small_maps(rng, instances=4 if args.quick else 16, steps=64, repeats=3 if args.quick else 5)
    large = large_maps(rng, [1000, 5000], steps=6 if args.quick else 16, stores=["compact"])
    large += large_maps(rng, [1000], steps=6 if args.quick else 16, stores=["dense"])

    print(f"machine: {benchlib.machine_text(info)}, {info['date']}, commit {revision}, "
          f"load average {info['load_average_1min']:.1f}")
    print(f"{'case':<70} {'obs/s':>11} {'x MAPF-GPT':>11}")
    for row in small:
        print(f"{row['case']:<70} {row['obs_per_s']:>11,.0f} {row['mapf_gpt_ratio']:>11.0f}")
    print(f"\n{'case':<50} {'ms/step':>8} {'best':>6} {'first ms':>9} {'goal MiB':>9} {'window MiB':>11}")
    for row in large:
        print(f"{row['case']:<50} {row['ms_per_step_median']:>8.2f} {row['ms_per_step_best']:>6.2f} "
              f"{row['ms_first_step']:>9.0f} {row['goal_table_mib']:>9.1f} {row['window_distance_mib']:>11.1f}")

    out = benchlib.write_results("tokenizer", {"small_maps": small, "large_maps": large}, info=info)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
