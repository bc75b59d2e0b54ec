"""DDG against today's relabelling in the CPU recipe (issue 27): the loop of
configs/dagger/cpu-recipe.yaml (relabel.mode periodic, fine-tuning on each round's relabelled
data alone) beside configs/dagger/cpu-recipe-ddg.yaml (the authors' DDG, its data at 25 % of
every batch beside the expert data), then each loop's pick on the same held-out episodes.

    python bench/ddg_study.py --workers 2 --threads 2           # hours of CPU: both loops, then the episodes
    python bench/ddg_study.py --set rounds=2 --workers 2        # shorter: two rounds each

Each loop is `pipeline dagger` of its config (with the --set overrides) in OUT/<mode> and
resumes like the command does: re-run the same command after a kill, finished loops and
stages are read back. Both loops pick their checkpoints on the same generated held-out maps
(the configs' identical `select` settings); at the end each loop's chosen checkpoint plays the
same held-out episodes (bench/held_out.py: random and mazes at --agents,
sampled, decentralised). Prints every round's held-out success of both loops and the episodes'
success with 95 % intervals; writes bench/results/ddg_study.json (machine, date, commit).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402
import held_out  # noqa: E402
from mapf.config import ConfigError  # noqa: E402
from pipeline import dagger  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
LOOPS = {"periodic": REPO / "configs" / "dagger" / "cpu-recipe.yaml",
         "ddg": REPO / "configs" / "dagger" / "cpu-recipe-ddg.yaml"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a loop setting for both loops (repeatable), e.g. rounds=2")
    parser.add_argument("--out", type=Path, default=Path("runs/bench/ddg-study"))
    parser.add_argument("--workers", type=int, default=2, help="Ray CPUs of the loops, and episode workers")
    parser.add_argument("--threads", type=int, default=None, help="torch threads of every fit")
    parser.add_argument("--agents", default="16,24,32", help="held-out agent counts (default 16,24,32)")
    parser.add_argument("--instances", type=int, default=32, help="per map type and agent count (default 32)")
    parser.add_argument("--seed", type=int, default=101, help="held-out seed (default 101)")
    args = parser.parse_args()
    try:
        agent_counts = [int(a) for a in args.agents.split(",") if a]
    except ValueError:
        parser.error("--agents is a comma list of integers")
    if not agent_counts or min(agent_counts) < 1 or args.instances < 1:
        parser.error("agent counts and instances must be positive")
    flags = {"workers": args.workers, "threads": args.threads}
    try:  # both loops' settings checked before any work
        plans = {mode: dagger.load_plan(str(config), args.overrides, {**flags, "out": str(args.out / mode)})
                 for mode, config in LOOPS.items()}
    except ConfigError as error:
        parser.error(str(error))

    loops = {}
    for mode, plan in plans.items():
        print(f"== relabel.mode {mode}: {plan.out}", flush=True)
        try:
            dagger.Loop(plan).run()
        except dagger.Interrupted as error:
            raise SystemExit(f"interrupted: {error}; re-run the same command to continue") from None
        except dagger.DaggerError as error:
            raise SystemExit(f"error: {error}") from None
        loops[mode] = dagger.read_state(plan.out)["result"]

    variants = {mode: {"checkpoint": result["chosen"], "sample": True} for mode, result in loops.items()}
    rows, wall = held_out.score(variants, agent_counts, args.instances, args.seed, args.workers)
    info = benchlib.machine()
    print(f"machine: {benchlib.machine_text(info)}, {info['date']}, commit {benchlib.commit()}, "
          f"load average {info['load_average_1min']:.1f}; held-out episodes in {wall:.0f} s")
    print(f"{'round':>5} " + " ".join(f"{mode + ' (loop pick)':>20}" for mode in loops))
    for k in range(max(len(result["rounds"]) for result in loops.values())):
        cells = [f"{result['rounds'][k]['held_out_success']:>20.3f}" if k < len(result["rounds"]) else f"{'':>20}"
                 for result in loops.values()]
        print(f"{k:>5} " + " ".join(cells))
    held_out.print_rows(rows, "relabel.mode")
    out = benchlib.write_results("ddg_study", {
        "configs": {mode: str(path.relative_to(REPO)) for mode, path in LOOPS.items()}, "overrides": args.overrides,
        "seed": args.seed, "instances_per_cell": args.instances, "loops": loops, "rows": rows}, info=info)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
