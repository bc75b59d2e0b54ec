"""Label quality of our expert at a few iteration budgets against the LC-MAPF authors' expert
(lacam0 of aandreychuk/MAPF-GPT-DDG, anytime LaCAM* with a 10 s clock and the sum-of-costs
objective, as their dataset_generator/gt_data_collectoy.py runs it), on the same instances:
those `configs/generate/lcmapf.yaml` draws (its map types and mix, 32 agents, its seeds).

    python bench/expert_vs_authors.py --authors-lacam0 /tmp/ddg/lacam0 [--instances 24] [--budgets 1000,3000,10000]
    python bench/expert_vs_authors.py --authors-lacam0 DIR --instances 8 --budgets 3000 --authors-seconds 40

`--authors-lacam0 DIR`: a folder holding the authors' pybind11 module `lacam_py` built from their
lacam0/ (lacam_py.cpp and src/, C++17 -O3, as their cppimport header sets); nothing of theirs is
in this repository. Both experts' plans are checked with mapf.validate_plan and scored the same
way: SoC (each agent's last arrival on its goal, summed: POGEMA's and the authors' objective) and
sum of loss (our planner's objective), over the sum of start-goal distances (LB). The clock of
the authors' expert is wall time on a shared machine: the table reports the CPU seconds and the
CPU share its solves got, and `--authors-seconds` gives it a longer clock, so that on a loaded
machine it still gets the CPU time a quiet one gives it in 10 s. Prints a table and writes
bench/results/expert_vs_authors.json (expert_vs_authors_<S>s.json for another clock).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

import expert
import mapf
from pipeline.config import load_config
from pipeline.seeds import InstanceSeeds, instance_seed
from pipeline.shard_task import DrawnInstance, draw_instance
from pipeline.stats import ShardStats

REPO = Path(__file__).resolve().parents[1]
AUTHORS_SECONDS = 10.0  # LaCAM0InferenceConfig(time_limit=10) in their dataset generator


def instances(count: int) -> list[DrawnInstance]:
    """The first `count` instances lcmapf.yaml's shard 0 of each map type draws, in mix order."""
    config, _ = load_config(REPO / "configs" / "generate" / "lcmapf.yaml")
    per_type = {m: round(count * w) for m, w in zip(config.maps, config.mix)}
    per_type[config.maps[0]] += count - sum(per_type.values())
    drawn = []
    for map_type, wanted in per_type.items():
        attempt, got = 0, 0
        while got < wanted:
            seeds = InstanceSeeds.from_seed(instance_seed(config.seed, map_type, 0, attempt))
            attempt += 1
            one = draw_instance(map_type, seeds, config, frozenset(), ShardStats())
            if one is not None:
                drawn.append(one)
                got += 1
    return drawn


def scores(drawn: DrawnInstance, paths: np.ndarray) -> dict:
    instance = drawn.instance
    mapf.validate_plan(instance.grid, instance.starts, instance.goals, paths)
    lower_bound = int(mapf.start_distances(instance.grid, instance.starts, instance.goals).sum())
    return {"soc": mapf.soc(paths, instance.goals), "sum_of_loss": mapf.sum_of_loss(paths, instance.goals),
            "makespan": mapf.makespan(paths, instance.goals), "lower_bound": lower_bound}


def ours(drawn: DrawnInstance, budget: int) -> dict:
    instance = drawn.instance
    t0, c0 = time.perf_counter(), time.process_time()
    solution = expert.solve(instance.grid, instance.starts, instance.goals, seed=drawn.seeds.expert_seed,
                            mode="lacam*", max_iterations=budget, distances=drawn.distances)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if not solution.solved:
        return {"solved": False, "wall_s": wall, "cpu_s": cpu}
    return {"solved": True, "wall_s": wall, "cpu_s": cpu, **scores(drawn, np.asarray(solution.paths))}


def authors(module, drawn: DrawnInstance, seconds: float) -> dict:
    """lacam0 as LaCAM0Inference calls it (anytime, swap, hindrance, SoC objective, seed 0)."""
    instance = drawn.instance
    solver = module.LaCAM()
    solver.init(instance.grid.obstacles.astype(int).tolist(), [tuple(map(int, p)) for p in instance.starts],
                [tuple(map(int, p)) for p in instance.goals], time_limit_sec=seconds,
                multi_thread_dist_init=False, anytime=True, pibt_swap=True, pibt_hindrance=True, verbose=0,
                makespan_objective=False)
    t0, c0 = time.perf_counter(), time.process_time()
    trajectories = solver.get_solution()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if not trajectories or not trajectories[0]:
        return {"solved": False, "wall_s": wall, "cpu_s": cpu}
    paths = np.asarray(trajectories, dtype=np.int64).transpose(1, 0, 2)  # [N, T+1, 2] -> [T+1, N, 2]
    if not (paths[-1] == instance.goals).all():
        return {"solved": False, "wall_s": wall, "cpu_s": cpu}
    return {"solved": True, "wall_s": wall, "cpu_s": cpu, **scores(drawn, paths)}


def summary(rows: list[dict]) -> dict:
    solved = [r for r in rows if r["solved"]]
    total = lambda key: sum(r[key] for r in solved)  # noqa: E731
    return {"solved": len(solved), "instances": len(rows),
            "soc_over_lb": total("soc") / total("lower_bound") if solved else None,
            "sum_of_loss_over_lb": total("sum_of_loss") / total("lower_bound") if solved else None,
            "mean_wall_s": sum(r["wall_s"] for r in rows) / len(rows),
            "mean_cpu_s": sum(r["cpu_s"] for r in rows) / len(rows),
            "cpu_share": sum(r["cpu_s"] for r in rows) / max(1e-9, sum(r["wall_s"] for r in rows))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--authors-lacam0", required=True, metavar="DIR", help="folder with the built lacam_py module")
    parser.add_argument("--instances", type=int, default=24)
    parser.add_argument("--budgets", default="1000,3000,10000,30000", help="our planner iterations, comma-separated")
    parser.add_argument("--authors-seconds", type=float, default=AUTHORS_SECONDS, metavar="S",
                        help=f"the authors' clock (default: theirs, {AUTHORS_SECONDS:g} s)")
    args = parser.parse_args()
    folder = Path(args.authors_lacam0)
    if not folder.is_dir():
        print(f"--authors-lacam0 {folder}: no such folder", file=sys.stderr)
        sys.exit(2)
    sys.path.insert(0, str(folder))
    try:
        module = importlib.import_module("lacam_py")
    except ImportError as error:
        print(f"--authors-lacam0 {folder}: cannot import lacam_py ({error})", file=sys.stderr)
        sys.exit(2)
    budgets = [int(b) for b in args.budgets.split(",")]
    info = benchlib.machine()
    drawn = instances(args.instances)
    per_instance: dict[str, list[dict]] = {f"ours {b:,} iterations": [] for b in budgets}
    theirs = f"authors' lacam0, {args.authors_seconds:g} s"
    per_instance[theirs] = []
    for i, one in enumerate(drawn):
        for budget in budgets:
            per_instance[f"ours {budget:,} iterations"].append({"seed": one.seeds.seed, **ours(one, budget)})
        per_instance[theirs].append({"seed": one.seeds.seed, **authors(module, one, args.authors_seconds)})
        print(f"instance {i + 1}/{len(drawn)} ({one.map_type}) done", file=sys.stderr, flush=True)
    table = {name: summary(rows) for name, rows in per_instance.items()}
    print(f"## Expert labels against the authors' (lcmapf.yaml's instances, {drawn[0].agents} agents; "
          f"{benchlib.machine_text(info)}, load {info['load_average_1min']:.1f})\n")
    print("| expert | solved | SoC / LB | sum of loss / LB | s per instance (wall) | CPU s per instance | CPU share |")
    print("|---|---|---|---|---|---|---|")
    for name, s in table.items():
        ratio = lambda v: "-" if v is None else f"{v:.4f}"  # noqa: E731
        print(f"| {name} | {s['solved']}/{s['instances']} | {ratio(s['soc_over_lb'])} | "
              f"{ratio(s['sum_of_loss_over_lb'])} | {s['mean_wall_s']:.3f} | {s['mean_cpu_s']:.3f} | {s['cpu_share']:.2f} |")
    name = "expert_vs_authors" + ("" if args.authors_seconds == AUTHORS_SECONDS else f"_{args.authors_seconds:g}s")
    out = benchlib.write_results(name, {
        "instances": [{"map_type": d.map_type, "seed": d.seeds.seed, "agents": d.agents} for d in drawn],
        "authors_seconds": args.authors_seconds, "budgets": budgets, "summary": table, "per_instance": per_instance},
        info=info)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
