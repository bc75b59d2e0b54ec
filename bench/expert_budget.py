"""What the expert's budget buys: one DAgger loop per budget, then every loop's pick on the same
held-out episodes (issue 16: choose the budget by the closed-loop success of a model trained on
its labels, not by plan cost alone).

    python bench/expert_budget.py --config configs/dagger/cpu-recipe.yaml --budgets 1000,3000,10000 \
        --set rounds=2 --workers 2 --threads 2          # the CPU recipe, two rounds: hours per budget
    python bench/expert_budget.py --budgets 300,1000    # the small embedded loop: minutes per budget

Every loop is `pipeline dagger` of --config with its --set overrides and `expert.max_iterations: B` in
both the expert data's and the relabelling's generate settings; loop B lives in
OUT/iterations-B and resumes like the command does (re-run the same command after a kill:
finished loops and stages are read back, so the study can span sessions). Then each loop's
chosen checkpoint plays the same held-out episodes (bench/held_out.py: random and mazes at
--agents, sampled, decentralised). Prints per budget the expert data (kept agent rows, SoC over
the lower bound, generation wall time), the loop's held-out pick and the success with 95%
intervals; writes bench/results/expert_budget.json (machine, date, commit).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402
import held_out  # noqa: E402
from mapf.config import ConfigError, resolve  # noqa: E402
from pipeline import dagger  # noqa: E402
from pipeline.dagger_settings import RENAMED  # noqa: E402
from storage import Manifest  # noqa: E402

BUDGET_KEY = "expert.max_iterations"


def with_budget(settings: dict, budget: int) -> dict:
    """A stage's generate settings with the expert's budget set to `budget` iterations (any
    iteration or time budget they named is replaced)."""
    kept = {key: value for key, value in settings.items() if key not in (BUDGET_KEY, "expert.time_limit")}
    return {**kept, BUDGET_KEY: budget}


def loop_plan(config: str | None, overrides: list[str], budget: int, out: Path, flags: dict) -> dagger.Plan:
    # The loop's settings alone (no Plan: that would check the config's own `out` folder)
    base = resolve(dagger.SCHEMA, path=config, overrides=overrides, renamed=RENAMED)
    if base["expert.data"] is not None or base["init.checkpoint"] is not None:
        raise ConfigError("the loop must generate its expert data and train round 0 (no expert.data, "
                          "no init.checkpoint): the budget is what is compared")
    budgeted = [f"{key}={json.dumps(with_budget(base[key], budget))}" for key in ("expert.settings", "relabel.settings")]
    return dagger.load_plan(config, [*overrides, *budgeted], {**flags, "out": str(out / f"iterations-{budget}")})


def expert_summary(loop: dict) -> dict:
    """Kept agent rows, SoC / lower bound and wall time of a finished loop's expert data."""
    stage = loop["stages"]["expert"]
    statistics = Manifest.load(stage["path"]).statistics.values()
    cost, bound = sum(s["cost"] for s in statistics), sum(s["lower_bound"] for s in statistics)
    return {"agent_rows": sum(s["agent_rows"] for s in statistics), "soc_over_lb": cost / bound,
            "generation_wall_s": stage["wall_s"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--budgets", default="1000,3000,10000", help="planner iterations, comma list")
    parser.add_argument("--config", default=None,
                        help="the loop's YAML, e.g. configs/dagger/cpu-recipe.yaml (default: the small embedded loop)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a loop setting for every budget (repeatable), e.g. rounds=2")
    parser.add_argument("--out", type=Path, default=Path("runs/bench/expert-budget"))
    parser.add_argument("--threads", type=int, default=None, help="torch threads of every fit")
    held_out.add_episode_arguments(parser, "16,24")
    args = parser.parse_args()
    try:
        budgets = [int(b) for b in args.budgets.split(",") if b]
    except ValueError:
        parser.error("--budgets is a comma list of integers")
    if not budgets or min(budgets) < 1:
        parser.error("budgets must be positive")
    agent_counts = held_out.agent_counts(parser, args)
    flags = {"workers": args.workers, "threads": args.threads}
    try:  # every loop's settings checked before any work
        plans = {b: loop_plan(args.config, args.overrides, b, args.out, flags) for b in budgets}
    except ConfigError as error:
        parser.error(str(error))

    loops = {}
    for budget, plan in plans.items():
        print(f"== expert budget {budget:,} iterations: {plan.out}", flush=True)
        try:
            dagger.Loop(plan).run()
        except dagger.Interrupted as error:
            raise SystemExit(f"interrupted: {error}; re-run the same command to continue") from None
        loops[budget] = dagger.read_state(plan.out)

    chosen = {budget: loop["result"]["chosen"] for budget, loop in loops.items()}
    variants = {f"{b:,}": {"checkpoint": chosen[b], "sample": True} for b in budgets}
    rows, wall = held_out.score(variants, agent_counts, args.instances, args.seed, args.workers)
    info = benchlib.machine()
    summaries = {b: expert_summary(loops[b]) for b in budgets}
    print(f"machine: {benchlib.machine_text(info)}, {info['date']}, commit {benchlib.commit()}, "
          f"load average {info['load_average_1min']:.1f}; held-out episodes in {wall:.0f} s")
    print(f"{'budget':>8} {'expert rows':>12} {'SoC/LB':>7} {'generation':>11}  chosen")
    for b in budgets:
        s = summaries[b]
        print(f"{b:>8,} {s['agent_rows']:>12,} {s['soc_over_lb']:>7.3f} {s['generation_wall_s']:>10.0f}s  {chosen[b]}")
    held_out.print_rows(rows, "budget")
    out = benchlib.write_results("expert_budget", {
        "config": args.config, "overrides": args.overrides, "seed": args.seed,
        "instances_per_cell": args.instances, "loops": {str(b): {**summaries[b], "chosen": chosen[b],
                                                                 "stages": loops[b]["stages"]} for b in budgets},
        "rows": rows}, info=info)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
