"""Benchmark of the expert (LaCAM*/PIBT): quality against lower bounds, time to a first plan,
what each engineering feature buys, and large instances.

    python bench/expert_bench.py                 # full run, several minutes
    python bench/expert_bench.py --quick         # a smoke run: few seeds, short budgets

Prints markdown tables and writes bench/results/expert.json (machine, date, commit, rows).
Budgets are wall clock on a shared machine: each row also reports the CPU share the solver got
(process CPU time / wall time), so loaded runs are visible as such.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

import expert
import mapf
from evaluation.baselines import load_published, REFERENCE_ALGORITHM
from evaluation.suites import default_benchmark_dir, load_suite

REPO = Path(__file__).resolve().parents[1]
BENCHMARK = default_benchmark_dir()


@dataclass
class Case:
    instance: mapf.Instance
    reference_soc: float | None = None  # LaCAM.json of the POGEMA benchmark, same instance


def random_20x20(num_agents: int, seeds: int) -> list[Case]:
    out = []
    for seed in range(seeds):
        grid = mapf.generate_map("random", seed, height=20, width=20, density=0.2)
        starts, goals = mapf.sample_instance(grid, num_agents, seed)
        out.append(Case(mapf.Instance(grid, starts, goals, suite=f"random20-{num_agents}", scenario=f"seed{seed}")))
    return out


def pogema(folder: str, num_agents: int, count: int) -> list[Case]:
    suite = load_suite(BENCHMARK, folder)
    published = load_published(suite)
    out = []
    for scenario in suite.select(count):
        instance = suite.instance(scenario, num_agents)
        reference = published.metrics(REFERENCE_ALGORITHM, instance)
        out.append(Case(replace(instance, suite=f"{folder}-{num_agents}"),
                        reference["SoC"] if reference else None))
    return out


def run(case: Case, budget: float, options: expert.SolverOptions, seed: int = 0, mode: str = "lacam*",
        iterations: int | None = None) -> dict:
    wall, cpu = time.perf_counter(), time.process_time()
    inst = case.instance
    sol = expert.solve(inst.grid, inst.starts, inst.goals, time_limit=budget, seed=seed, mode=mode, options=options,
                       max_iterations=iterations)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    row = {"suite": inst.suite, "instance": inst.scenario, "agents": inst.agents, "budget_s": budget,
           "mode": mode, "solved": sol.solved, "lower_bound": sol.lower_bound, "soc": sol.soc,
           "sum_of_loss": sol.sum_of_loss, "initial_sum_of_loss": sol.initial_sum_of_loss,
           "first_solution_ms": sol.first_solution_ms, "total_ms": sol.total_ms, "wall_ms": 1000 * wall,
           "cpu_share": cpu / wall, "cpu_ms": 1000 * cpu, "iterations": sol.iterations, "distance_mb": sol.distance_bytes / 2**20, "reference_soc": case.reference_soc}
    if sol.solved:
        row["soc_over_lb"] = sol.soc / sol.lower_bound
        row["loss_over_lb"] = sol.sum_of_loss / sol.lower_bound
        row["initial_loss_over_lb"] = sol.initial_sum_of_loss / sol.lower_bound
    return row


def mean(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return statistics.fmean(values) if values else None


def fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def summary(rows: list[dict]) -> dict:
    solved = [r for r in rows if r["solved"]]
    ref = [r for r in solved if r["reference_soc"]]
    return {
        "instances": len(rows), "solved": len(solved),
        "soc": mean(solved, "soc"), "sum_of_loss": mean(solved, "sum_of_loss"), "lower_bound": mean(solved, "lower_bound"),
        "soc_over_lb": mean(solved, "soc_over_lb"), "loss_over_lb": mean(solved, "loss_over_lb"),
        "initial_loss_over_lb": mean(solved, "initial_loss_over_lb"),
        "soc_over_lacam_json": statistics.fmean(r["soc"] / r["reference_soc"] for r in ref) if ref else None,
        "first_solution_ms": mean(solved, "first_solution_ms"),
        "first_solution_ms_median": statistics.median(r["first_solution_ms"] for r in solved) if solved else None,
        "cpu_share": mean(rows, "cpu_share"), "cpu_ms": mean(rows, "cpu_ms"), "distance_mb": mean(rows, "distance_mb"),
    }


def print_quality(title: str, groups: dict[str, list[dict]]) -> None:
    print(f"\n### {title}\n")
    print("| case | solved | SoC | sum of loss | lower bound | SoC / LB | loss / LB | SoC / LaCAM.json "
          "| first solution ms (mean / median) | first solution loss / LB | CPU share |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, rows in groups.items():
        s = summary(rows)
        print(f"| {name} | {s['solved']}/{s['instances']} | {fmt(s['soc'], '.1f')} | {fmt(s['sum_of_loss'], '.1f')} "
              f"| {fmt(s['lower_bound'], '.1f')} | {fmt(s['soc_over_lb'], '.4f')} | {fmt(s['loss_over_lb'], '.4f')} "
              f"| {fmt(s['soc_over_lacam_json'], '.4f')} | {fmt(s['first_solution_ms'], '.1f')} / "
              f"{fmt(s['first_solution_ms_median'], '.1f')} | {fmt(s['initial_loss_over_lb'], '.4f')} "
              f"| {fmt(s['cpu_share'], '.2f')} |")


ABLATIONS: dict[str, dict] = {
    "defaults": {},
    "no swap technique": {"swap": False},
    "Monte-Carlo: 10 PIBT runs": {"pibt_runs": 10},
    "no scatter guidance": {"scatter": False},
    "scatter: 10 rounds": {"scatter_rounds": 10},
    "no random insertion": {"random_insert_init": 0.0, "random_insert_open": 0.0},
    "no refiner (LaCAM* search only)": {"refiner": False},
    "refiner: random groups only (lacam3)": {"adaptive_neighbourhoods": False},
    "refine share 0.5": {"refine_share": 0.5},
    "refiner: SoC first, then loss": {"soc_first": True},
}


FIRST_SOLUTION_ABLATIONS: dict[str, dict] = {
    "defaults": {},
    "no swap technique": {"swap": False},
    "Monte-Carlo: 10 PIBT runs": {"pibt_runs": 10},
    "no scatter guidance": {"scatter": False},
}


def large(num_agents: int, budget: float) -> dict:
    """One large instance in a fresh process, so its peak memory is its own."""
    code = ("import json,sys,time,resource; sys.path.insert(0, %r); import bench.expert_bench as b; "
            "print(json.dumps(b.large_here(%d, %r)))" % (str(REPO), num_agents, budget))
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def large_here(num_agents: int, budget: float) -> dict:
    grid = mapf.generate_map("random", 0, height=256, width=256, density=0.1)
    starts, goals = mapf.sample_instance(grid, num_agents, 0)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    row = run(Case(mapf.Instance(grid, starts, goals, suite="random256-10%", scenario="seed0")), budget,
              expert.SolverOptions(), mode="lacam")
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    row["rss_before_mb"] = before / 1024
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few seeds and short budgets (a smoke run)")
    parser.add_argument("--seeds", type=int, default=10, help="random 20x20 instances per agent count")
    parser.add_argument("--scenarios", type=int, default=5, help="POGEMA scenarios per set")
    parser.add_argument("--long-seeds", type=int, default=3, help="instances run with the 10 s budget")
    parser.add_argument("--ablation-seeds", type=int, default=20, help="random 20x20 instances (64 agents) per ablation row")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "expert.json")
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.scenarios, args.long_seeds, args.ablation_seeds = 2, 1, 0, 2
    budgets = [0.1, 1.0] + ([10.0] if args.long_seeds else [])
    defaults = expert.SolverOptions()
    rows: list[dict] = []

    suites = {f"random 20x20 (20%), {n} agents": random_20x20(n, args.seeds) for n in (32, 64)}
    suites["POGEMA mazes, 64 agents"] = pogema("02-mazes", 64, args.scenarios)
    suites["POGEMA warehouse, 192 agents"] = pogema("03-warehouse", 192, args.scenarios)
    suites["POGEMA city tiles, 256 agents"] = pogema("04-movingai", 256, args.scenarios)
    groups: dict[str, list[dict]] = {}
    for budget in budgets:
        for name, instances in suites.items():
            chosen = instances if budget < 10 else instances[: args.long_seeds]
            if not chosen:
                continue
            batch = [run(inst, budget, defaults) for inst in chosen]
            for r in batch:
                r["section"] = "quality"
            rows += batch
            groups[f"{name}, {budget:g} s"] = batch
            print(f"done: {name}, {budget:g} s", file=sys.stderr, flush=True)
    info = benchlib.machine()
    print(f"# expert benchmark ({benchlib.machine_text(info)}, {info['date'][:10]}, commit {benchlib.commit()})")
    print_quality("Quality and time to first solution (lacam*, default options)", groups)

    ablation_groups = {}
    ablation_set = random_20x20(64, args.ablation_seeds)
    for name, change in ABLATIONS.items():
        batch = [run(inst, 1.0, replace(defaults, **change)) for inst in ablation_set]
        for r in batch:
            r["section"], r["ablation"] = "ablation", name
        rows += batch
        ablation_groups[name] = batch
        print(f"done: ablation {name}", file=sys.stderr, flush=True)
    print(f"\n### Deterministic budgets (independent of the machine's load): random 20x20, 64 agents, "
          f"{len(ablation_set)} instances\n")
    print("| iterations | solved | SoC / LB | loss / LB | CPU ms per instance (mean) |")
    print("|---|---|---|---|---|")
    for iterations in (1_500, 15_000):
        batch = [run(inst, 1.0, defaults, iterations=iterations) for inst in ablation_set]
        for r in batch:
            r["section"] = "deterministic"
        rows += batch
        s = summary(batch)
        print(f"| {iterations} | {s['solved']}/{s['instances']} | {fmt(s['soc_over_lb'], '.4f')} | "
              f"{fmt(s['loss_over_lb'], '.4f')} | {fmt(s['cpu_ms'], '.0f')} |")

    print_quality(f"What each feature buys: random 20x20, 64 agents ({len(ablation_set)} instances), 1 s "
                  "(one change from the defaults per row)",
                  ablation_groups)

    first_groups = {}
    for suite_name, instances in suites.items():
        for name, change in FIRST_SOLUTION_ABLATIONS.items():
            batch = [run(inst, 10.0, replace(defaults, **change), mode="lacam") for inst in instances]
            for r in batch:
                r["section"], r["ablation"] = "first-solution ablation", name
            rows += batch
            first_groups[f"{suite_name}: {name}"] = batch
    print_quality("First solutions (lacam mode, budget 10 s): what each feature buys before refinement",
                  first_groups)

    print("\n### Large instances: random 256x256 (10%), lacam (first solution), budget 10 s\n")
    print("| agents | solved | first solution ms | wall ms | CPU share | SoC / LB | distance tables MB | peak RSS MB |")
    print("|---|---|---|---|---|---|---|---|")
    for n in ([1000] if args.quick else [1000, 5000]):
        r = large(n, 10.0)
        r["section"] = "large"
        rows.append(r)
        print(f"| {n} | {r['solved']} | {fmt(r['first_solution_ms'], '.0f')} | {r['wall_ms']:.0f} | "
              f"{r['cpu_share']:.2f} | {fmt(r.get('soc_over_lb'), '.4f')} | {r['distance_mb']:.0f} | "
              f"{r['peak_rss_mb']:.0f} |")

    benchlib.write_results("expert", {"options": asdict(defaults), "rows": rows}, info=info, out=args.out)
    print(f"\nwrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
