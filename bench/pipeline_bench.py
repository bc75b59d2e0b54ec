"""End-to-end generation throughput: expert-labelled agent rows per core-second, 1 vs 2 workers.

For each expert budget and worker count, a fresh dataset is generated on a local Ray that was
started (and warmed up) beforehand, so the clock sees only the run. Reports agent rows per
core-second (rows / (wall seconds x workers)) and per CPU-second of the workers (robust to
other load on the machine), the speed-up of 2 workers over 1, the expert's quality (SoC over
the lower bound) and where the worker time went. Then the expert's quality at each budget on
the reference instances of docs/design.md 10 (random 20x20, 20% obstacles, 64 agents;
lacam3 at 1 s: sum of loss ~1030 over a lower bound of 934, a ratio of ~1.10).

    python bench/pipeline_bench.py                      # the default dataset (4096 samples, 10000 iterations); 1 and 2 workers
    python bench/pipeline_bench.py --budgets 3000,10000,1s --samples 3072
    python bench/pipeline_bench.py --config configs/generate/lcmapf.yaml --budgets 1000,3000,10000 --workers 1   # the LC-MAPF recipe (20% wait cap)

A budget is a number of planner iterations (deterministic) or seconds with an `s`.
Prints a table and writes bench/results/pipeline.json (machine, date, commit).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import ray

from pipeline.config import load_config
from pipeline.driver import generate
from pipeline.stats import stats_by_map_type, total
from pipeline.validate import prepare
from storage import Manifest

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

MIN_ROWS_PER_WORKER_S = 2000  # issue 16: kept agent rows per worker-second, on the default and the LC-MAPF recipe


def warm_up(workers: int) -> None:
    """Start every worker process before timing (Ray starts them lazily, ~1 s each)."""

    @ray.remote(num_cpus=1)
    def ready() -> int:
        import expert, tokenizer, storage  # noqa: F401, E401  (the imports a shard task pays once)

        time.sleep(0.5)
        return os.getpid()

    ray.get([ready.remote() for _ in range(workers)])


def budget_flags(budget: str) -> dict[str, str]:
    return {"expert.time_limit": budget[:-1]} if budget.endswith("s") else {"expert.max_iterations": budget}


def one_run(args: argparse.Namespace, budget: str, workers: int, folder: Path) -> dict:
    flags = {
        "maps": args.maps, "samples": str(args.samples), "shard_size": str(args.shard_size), **budget_flags(budget),
        "expert.mode": args.expert, "workers": str(workers), "seed": str(args.seed), "out": str(folder / f"{budget}-w{workers}"),
    }  # fmt: skip
    config, _ = load_config(args.config, {name: value for name, value in flags.items() if value is not None})
    prepared = prepare(config)
    with open(os.devnull, "w") as quiet:
        started = time.perf_counter()
        report = generate(prepared, log=quiet, out=quiet)
        wall = time.perf_counter() - started
    assert report.exit_code == 0, report.failed
    s = total(stats_by_map_type(Manifest.load(prepared.config.out).shards))
    inside = s.task_seconds or 1.0
    return {
        "budget": budget, "workers": workers, "wall_s": round(wall, 2), "cpu_s": round(s.cpu_seconds, 2),
        "samples": s.samples,
        "agent_rows": s.agent_rows, "instances_tried": s.tried, "solved_fraction": round(s.solved / s.tried, 4),
        "soc_over_lower_bound": round(s.soc_over_lower_bound, 4), "mean_agents": round(s.mean_agents, 1),
        "rows_per_core_second": round(s.agent_rows / (wall * workers), 1),
        "rows_per_cpu_second": round(s.agent_rows / s.cpu_seconds, 1),
        "time_share": {
            "expert": round(s.expert_seconds / inside, 4), "tokenizer": round(s.tokenizer_seconds / inside, 4),
            "writing": round(s.write_seconds / inside, 4),
            "maps_instances": round((s.map_seconds + s.instance_seconds) / inside, 4),
            "ray_overhead_of_wall": round(report.ray_overhead_seconds / (wall * workers), 4),
            "idle_of_wall": round(max(wall * workers - s.task_seconds - report.ray_overhead_seconds, 0) / (wall * workers), 4),
        },
    }  # fmt: skip


def table(rows: list[dict]) -> str:
    head = ("budget", "workers", "wall s", "agent rows", "rows/core-s", "rows/CPU-s", "speed-up", "SoC/LB", "solved",
            "expert", "tokenizer", "writing", "ray+idle")  # fmt: skip
    lines = []
    for r in rows:
        single = next((x for x in rows if x["budget"] == r["budget"] and x["workers"] == 1), None)
        speedup = (r["agent_rows"] / r["wall_s"]) / (single["agent_rows"] / single["wall_s"]) if single else float("nan")
        t = r["time_share"]
        lines.append((r["budget"], str(r["workers"]), f"{r['wall_s']:.1f}", f"{r['agent_rows']:,}",
                      f"{r['rows_per_core_second']:,.0f}", f"{r['rows_per_cpu_second']:,.0f}", f"{speedup:.2f}x",
                      f"{r['soc_over_lower_bound']:.3f}",
                      f"{100 * r['solved_fraction']:.0f}%", f"{100 * t['expert']:.0f}%", f"{100 * t['tokenizer']:.1f}%",
                      f"{100 * t['writing']:.1f}%",
                      f"{100 * (t['ray_overhead_of_wall'] + t['idle_of_wall']):.1f}%"))  # fmt: skip
        r["speedup_vs_1_worker"] = round(speedup, 3)
    widths = [max(len(x[i]) for x in [head, *lines]) for i in range(len(head))]
    fmt = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    return "\n".join([fmt(head), fmt(["-" * w for w in widths]), *map(fmt, lines)])


def target_lines(rows: list[dict], config: str | None, wait_cap: float | None) -> list[str]:
    """Every run against issue 16's rate target, per worker-second of wall time (the target's
    unit) and per CPU-second of the workers (what a loaded machine still measures fairly)."""
    lines = [f"against issue 16's target (>= {MIN_ROWS_PER_WORKER_S:,} kept agent rows per worker-second), "
             f"config {config or 'the default'}, wait cap {wait_cap if wait_cap is not None else 'none'}:"]
    for r in rows:
        r["target"] = {"per_worker_second": benchlib.against_target(r["rows_per_core_second"], MIN_ROWS_PER_WORKER_S),
                       "per_cpu_second": benchlib.against_target(r["rows_per_cpu_second"], MIN_ROWS_PER_WORKER_S)}
        lines.append(f"  budget {r['budget']}, {r['workers']} workers: {r['rows_per_core_second']:,.0f} per worker-s "
                     f"{r['target']['per_worker_second']}, {r['rows_per_cpu_second']:,.0f} per CPU-s "
                     f"{r['target']['per_cpu_second']}")
    return lines


def reference_quality(budget: str, instances: int = 6) -> dict:
    """The expert at this budget on docs/design.md 10's reference instances: sum of loss over the lower bound."""
    import expert
    import mapf

    loss = bound = solved = 0
    cpu = 0.0
    for k in range(instances):
        grid = mapf.generate_map("random", 1000 + k, height=20, width=20, density=0.2)
        starts, goals = mapf.sample_instance(grid, 64, 77 + k)
        started = time.process_time()
        flags = budget_flags(budget)
        solution = expert.solve(grid, starts, goals, seed=1, time_limit=float(flags.get("expert.time_limit", 1.0)),
                                max_iterations=int(flags["expert.max_iterations"]) if "expert.max_iterations" in flags
                                else None)
        cpu += time.process_time() - started
        if solution.solved:
            solved += 1
            loss += solution.sum_of_loss
            bound += solution.lower_bound
    return {"budget": budget, "instances": instances, "solved": solved, "sum_of_loss": loss / max(solved, 1),
            "lower_bound": bound / max(solved, 1), "ratio": round(loss / max(bound, 1), 4),
            "cpu_s_per_instance": round(cpu / instances, 3)}  # fmt: skip


def reference_table(reference: list[dict]) -> str:
    lines = ["expert quality on random 20x20 (20% obstacles), 64 agents (lacam3 at 1 s: ~1030 / 934 = 1.10):"]
    for r in reference:
        lines.append(f"  budget {r['budget']}: solved {r['solved']}/{r['instances']}, sum of loss {r['sum_of_loss']:.0f} "
                     f"/ lower bound {r['lower_bound']:.0f} = {r['ratio']:.3f}, {r['cpu_s_per_instance']:.2f} CPU-s per instance")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budgets", default="10000", help="iterations, or seconds with 's' (comma-separated)")
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--shard-size", type=int, default=512)
    parser.add_argument("--config", help="a generate config whose other settings apply (default: generate's defaults)")
    parser.add_argument("--maps", help="map types (default: the config's, else mazes,random,house)")
    parser.add_argument("--expert", help="expert mode (default: the config's, else lacam*)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    budgets = args.budgets.split(",")
    counts = [int(x) for x in args.workers.split(",")]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-pipeline-") as folder:
        for workers in counts:
            ray.init(address="local", num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING)
            warm_up(workers)
            for budget in budgets:
                rows.append(one_run(args, budget, workers, Path(folder)))
                print(f"budget {budget}, {workers} workers: {rows[-1]['rows_per_core_second']:,.0f} rows/core-s",
                      flush=True)  # fmt: skip
            ray.shutdown()
    rows.sort(key=lambda r: (budgets.index(r["budget"]), r["workers"]))
    text = table(rows)
    print(text)
    wait_cap = load_config(args.config, {})[0].max_wait_fraction
    print("\n" + "\n".join(target_lines(rows, args.config, wait_cap)))
    reference = [reference_quality(budget) for budget in budgets]
    print("\n" + reference_table(reference))
    info = benchlib.machine()
    out = benchlib.write_results("pipeline", {
        "benchmark": "pipeline", "settings": vars(args), "rows": rows, "table": text, "reference_quality": reference,
    }, info=info)  # fmt: skip
    print(f"\n{benchlib.machine_text(info)}, load {info['load_average_1min']:.1f}; wrote {out}")


if __name__ == "__main__":
    main()
