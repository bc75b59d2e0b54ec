"""CPU-recipe DAgger loops that differ in one choice, every pick on the same held-out episodes
(issue 27): `pipeline dagger` once per variant, then each loop's chosen checkpoint plays the
same held-out episodes.

    python bench/loop_study.py --study ddg --workers 2 --threads 2       # relabel.mode: periodic vs ddg
    python bench/loop_study.py --study options --set rounds=2 --workers 2 --threads 2   # the authors' options
    python bench/loop_study.py --study options --variants base,future_actions ...      # some of a study's loops

Studies (each variant: a loop config, and settings added to its `train.settings`, which the fits
of round 0 and of every round read):
- `ddg`: configs/dagger/cpu-recipe.yaml (relabel.mode periodic, fine-tuning on each round's
  relabelled data alone) against configs/dagger/cpu-recipe-ddg.yaml (the authors' DDG, its data
  at 25 % of every batch beside the expert data);
- `options`: configs/dagger/cpu-recipe.yaml as it is (`base`), with the authors' three action
  heads (`future_actions`: loss.future_actions [4, 2, 1]) and with their head norm over the
  sequence (`head_norm_sequence`).

A loop whose expert data would be the first loop's (the same generate settings: both studies'
loops) reads the first one's instead of making it again. A loop whose round 0 would be the
first loop's too (also the same seed, round-0 fit and selection: the ddg study's DDG loop)
starts from the first loop's round-0 pick (`init.checkpoint`) instead of fitting round 0 again,
so the two loops differ only from round 1 on, in what the study compares.

Each loop runs in OUT/<variant> and resumes like the command does: re-run the same command
after a kill, finished loops and stages are read back. The loops pick their checkpoints on the
same generated held-out maps (the configs' identical `select` settings); at the end each
loop's chosen checkpoint plays the same held-out episodes (bench/held_out.py: random and mazes
at --agents, sampled, decentralised). Prints every round's held-out success of every loop and
the episodes' success with 95 % intervals; writes bench/results/<study>_study.json (machine,
date, commit).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402
import held_out  # noqa: E402
from mapf.config import ConfigError  # noqa: E402
from pipeline import dagger  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RECIPE = REPO / "configs" / "dagger" / "cpu-recipe.yaml"
# study -> variant -> (loop config, settings added to its train.settings)
STUDIES: dict[str, dict[str, tuple[Path, dict]]] = {
    "ddg": {"periodic": (RECIPE, {}), "ddg": (REPO / "configs" / "dagger" / "cpu-recipe-ddg.yaml", {})},
    "options": {"base": (RECIPE, {}), "future_actions": (RECIPE, {"loss.future_actions": [4, 2, 1]}),
                "head_norm_sequence": (RECIPE, {"model.head_norm": "sequence"})},
}


def variant_overrides(config: Path, fit_settings: dict, common: list[str], flags: dict) -> list[str]:
    """The overrides of one variant's loop: the common ones, then its fit settings added to the
    config's own `train.settings` (which every round's fit starts from, `round.settings` on top)."""
    if not fit_settings:
        return list(common)
    base = dagger.load_plan(str(config), common, flags, check_state=False).settings.train.settings  # not its loop's
    return [*common, f"train.settings={json.dumps({**base, **fit_settings})}"]


def _same_dataset(config: Any, other: Any) -> bool:
    """Whether two loops generate the same expert data (their generate configs' content: where
    and how fast it is made aside), so that the later loop can read the first one's."""
    return config is not None and other is not None and config.content() == other.content()


def _same_round_zero(plan: Any, first: Any) -> bool:
    """Whether a loop's round 0 (its expert data, seed, fit and selection) is the first loop's,
    so that its round-0 pick would be too."""
    mine, theirs = plan.settings, first.settings
    return (_same_dataset(plan.expert_config, first.expert_config) and plan.init_checkpoint is None
            and first.init_checkpoint is None and (mine.seed, mine.train, mine.select) == (theirs.seed, theirs.train, theirs.select))


def reused_from_first(plan: Any, first: Any) -> list[str]:
    """The overrides by which a later loop reads what the first loop (which has run) made and
    it would make again: the expert data, and the round-0 pick."""
    reused = []
    if _same_round_zero(plan, first):
        reused.append(f"init.checkpoint={dagger.read_state(first.out)['stages']['round_0/select']['checkpoint']}")
    if _same_dataset(plan.expert_config, first.expert_config):
        reused.append(f"expert.data={first.expert_data}")
    return reused


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--study", choices=sorted(STUDIES), required=True)
    parser.add_argument("--variants", help="comma-separated, the study's by default")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a loop setting for every loop (repeatable), e.g. rounds=2")
    parser.add_argument("--out", type=Path, help="default runs/bench/<study>-study")
    parser.add_argument("--threads", type=int, default=None, help="torch threads of every fit")
    held_out.add_episode_arguments(parser, "16,24,32")
    args = parser.parse_args()
    study = STUDIES[args.study]
    names = args.variants.split(",") if args.variants else list(study)
    unknown = [name for name in names if name not in study]
    if unknown or not names:
        parser.error(f"--variants: {', '.join(unknown) or 'none given'}; the {args.study} study has {', '.join(study)}")
    agent_counts = held_out.agent_counts(parser, args)
    out = args.out or Path("runs/bench") / f"{args.study}-study"
    flags = {"workers": args.workers, "threads": args.threads}
    runs, first = {}, names[0]
    try:  # every loop's settings checked before any work; a later loop's folder when it starts,
        # with what it reuses from the first loop (its state records those settings too)
        for name in names:
            config, fit_settings = study[name]
            loop_flags = {**flags, "out": str(out / name)}
            runs[name] = (config, variant_overrides(config, fit_settings, args.overrides, loop_flags), loop_flags)
            dagger.load_plan(str(config), runs[name][1], loop_flags, check_state=name == first)
    except ConfigError as error:
        parser.error(str(error))

    loops = {}
    first_plan = dagger.load_plan(str(runs[first][0]), runs[first][1], runs[first][2])
    for name, (config, overrides, loop_flags) in runs.items():
        if name != first:
            overrides += reused_from_first(dagger.load_plan(str(config), overrides, loop_flags, check_state=False),
                                           first_plan)
        try:
            plan = dagger.load_plan(str(config), overrides, loop_flags)
        except ConfigError as error:
            parser.error(str(error))
        print(f"== {name}: {plan.out}", flush=True)
        try:
            dagger.Loop(plan).run()
        except dagger.Interrupted as error:
            raise SystemExit(f"interrupted: {error}; re-run the same command to continue") from None
        except dagger.DaggerError as error:
            raise SystemExit(f"error: {error}") from None
        loops[name] = dagger.read_state(plan.out)["result"]

    variants = {name: {"checkpoint": result["chosen"], "sample": True} for name, result in loops.items()}
    rows, wall = held_out.score(variants, agent_counts, args.instances, args.seed, args.workers)
    info = benchlib.machine()
    print(f"machine: {benchlib.machine_text(info)}, {info['date']}, commit {benchlib.commit()}, "
          f"load average {info['load_average_1min']:.1f}; held-out episodes in {wall:.0f} s")
    print(f"{'round':>5} " + " ".join(f"{name + ' (loop pick)':>24}" for name in loops))
    for k in range(max(len(result["rounds"]) for result in loops.values())):
        cells = [f"{result['rounds'][k]['held_out_success']:>24.3f}" if k < len(result["rounds"]) else f"{'':>24}"
                 for result in loops.values()]
        print(f"{k:>5} " + " ".join(cells))
    held_out.print_rows(rows, "loop")
    compared = held_out.paired(rows, first)
    held_out.print_paired(compared)
    written = benchlib.write_results(f"{args.study}_study", {
        "study": args.study, "loops_run": {name: {"config": str(config.relative_to(REPO)), "overrides": overrides}
                                           for name, (config, overrides, _) in runs.items()},
        "seed": args.seed, "instances_per_cell": args.instances, "loops": loops, "rows": rows,
        "paired": compared}, info=info)
    print(f"wrote {written}")


if __name__ == "__main__":
    main()
