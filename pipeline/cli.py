"""`pipeline` command line: generate, inspect and verify datasets.

    pipeline generate --maps mazes,random,house [--out DIR] [--samples N | --instances N] ...
    pipeline relabel --checkpoint CKPT --out DIR [--every K] [--set relabel.horizon=H] [generate's flags]
    pipeline dagger [--config configs/dagger/cpu-recipe.yaml] [--set KEY=VALUE] [--out DIR]
    pipeline inspect DIR [--json]
    pipeline verify DIR [--allow-partial]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from mapf.cli_util import EXIT_USAGE, config_help, fail
from mapf.interrupts import run_interruptible
from pipeline.config import EXPERT_MODES, ConfigError, flag_name
from pipeline.relabel_settings import SCHEMA as RELABEL_SCHEMA  # generate's settings and relabel's

# `pipeline verify`'s exit codes, besides EXIT_USAGE (2): not a dataset folder, or a bad flag.
VERIFY_OK, VERIFY_DAMAGED, VERIFY_INCOMPLETE = 0, 1, 3
VERIFY_EXIT_CODES = (f"exit codes: {VERIFY_OK} complete and valid (or partial and valid, with --allow-partial); "
                     f"{VERIFY_DAMAGED} damaged (each error is listed); {EXIT_USAGE} not a dataset folder, or a "
                     f"bad flag; {VERIFY_INCOMPLETE} valid but incomplete: shards its config plans are missing "
                     "(an interrupted or failed run; re-run its command to finish it)")


def _setting_flag(p: argparse.ArgumentParser | argparse._MutuallyExclusiveGroup, key: str, help: str,
                  **kwargs: Any) -> None:
    """A flag that sets `key`, its default None ("not given": the config file's value, or the
    schema's default, shown in the help, applies)."""
    default = RELABEL_SCHEMA[key].default
    shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
    p.add_argument(flag_name(key), dest=key, default=None, help=f"{help} (default: {shown})", **kwargs)


def _add_generate_flags(p: argparse.ArgumentParser) -> None:
    _setting_flag(p, "maps", "map types, comma-separated", metavar="A,B,...")
    _setting_flag(p, "out", "dataset folder", metavar="DIR")
    size = p.add_mutually_exclusive_group()
    _setting_flag(size, "samples", "target size in samples, one per timestep of an instance", metavar="N")
    _setting_flag(size, "instances", "target size in kept instances instead", metavar="N")
    _setting_flag(p, "mix", "share of each map type, in --maps order, summing to 1", metavar="W,W,...")
    _setting_flag(p, "agents", "agent counts an instance draws from", metavar="N,N,...")
    _setting_flag(p, "expert.mode", f"expert mode: {', '.join(EXPERT_MODES)}", metavar="MODE")
    budget = p.add_mutually_exclusive_group()
    _setting_flag(budget, "expert.max_iterations", "expert budget in planner iterations, deterministic", metavar="K")
    _setting_flag(budget, "expert.time_limit", "expert budget in wall-clock seconds instead", metavar="S")
    _setting_flag(p, "max_episode_steps", "the episode length: longer plans are dropped or cut (--too-long)",
                  metavar="T")
    _setting_flag(p, "too_long", "a plan longer than the episode: drop, or cut (its first --max-episode-steps steps "
                                 "kept)", metavar="HOW")
    _setting_flag(p, "max_wait_fraction", "cap on the share of wait actions (per instance, or pooled)", metavar="F")
    _setting_flag(p, "wait_cap_scope", "the wait cap's scope: instance, or pooled over several instances' timesteps",
                  metavar="SCOPE")
    _setting_flag(p, "wait_cap_pool", "pooled: the timesteps a pool gathers before the cap applies", metavar="N")
    _setting_flag(p, "format", "shard formats: zarr, webdataset", metavar="F,F")
    _setting_flag(p, "schema", "storage schema: 1 (tokens) or 2 (plans, tokens regenerated on read)", metavar="V")
    _setting_flag(p, "shard_size", "samples per shard", metavar="N")
    _setting_flag(p, "shard_instances", "kept instances per shard (with --instances)", metavar="N")
    _setting_flag(p, "seed", "dataset seed", metavar="S")
    _setting_flag(p, "benchmark", "folder of evaluation maps never to generate ('none': no check)", metavar="DIR")
    _setting_flag(p, "workers", "Ray CPUs to use (all when not given)", metavar="K")
    _setting_flag(p, "address", "join this Ray cluster instead of starting a local one", metavar="ADDR")
    _setting_flag(p, "retries", "Ray retries of a failing shard task", metavar="N")
    p.add_argument("--config", default=None, metavar="FILE|NAME", help=config_help("generate", "any of the settings above"))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting of the config, e.g. --set max_wait_fraction=0.2 or "
                        "--set expert.max_iterations=2000 (repeatable)")


def _add_relabel_flags(p: argparse.ArgumentParser) -> None:
    """`relabel.*` (pipeline/relabel_settings.py): also `relabel:` in --config, `--set relabel.every=8`."""
    _setting_flag(p, "relabel.checkpoint", "a `training fit` checkpoint, the policy that plays", metavar="CKPT")
    _setting_flag(p, "relabel.every", "policy steps between relabel points", metavar="K")
    _setting_flag(p, "relabel.horizon", "expert steps written and played from each point", metavar="H")
    _setting_flag(p, "relabel.stuck", "also a relabel point as soon as an agent off its goal has not moved for S "
                                      "steps (1..5; 0: off)", metavar="S")
    _setting_flag(p, "relabel.mode", "periodic (the expert every K policy steps, above) or ddg (the authors' DDG: "
                                     "the window of the largest makespan jump)", metavar="M")
    _setting_flag(p, "relabel.window", "ddg: steps between the fast expert's solves", metavar="W")
    _setting_flag(p, "relabel.jump", "ddg: relabel the worst window when its makespan jump exceeds J", metavar="J")
    _setting_flag(p, "relabel.expert_steps", "ddg: expert steps written and played from the window's start",
                  metavar="N")
    _setting_flag(p, "relabel.fast_iterations", "ddg: the fast expert's budget in planner iterations", metavar="K")
    _setting_flag(p, "relabel.share", "share of every training batch this dataset takes beside datasets without "
                                      "one (the authors' DDG: 0.25; none: one stream with the others)", metavar="F")
    choice = p.add_mutually_exclusive_group()
    choice.add_argument("--sample", dest="relabel.sample", action="store_const", const=True, default=None,
                        help="the policy samples its actions (default)")
    choice.add_argument("--argmax", dest="relabel.sample", action="store_const", const=False,
                        help="the policy takes its likeliest action instead")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pipeline", description="Generate, inspect and verify LC-MAPF datasets.")
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="make a dataset (or continue one) on Ray")
    _add_generate_flags(gen)
    gen.set_defaults(run=run_generate)
    rel = sub.add_parser("relabel", help="expert actions on the states a trained policy reaches (DAgger)",
                         description="Play a checkpoint on generated instances and write the expert's actions "
                                     "from the states it reaches as a dataset (see pipeline/relabel.py); "
                                     "instances, budget, wait cap and shards as for generate.")
    _add_relabel_flags(rel)
    _add_generate_flags(rel)
    rel.set_defaults(run=run_relabel)
    dag = sub.add_parser("dagger", help="the whole DAgger loop: expert data, fit, rounds of relabel + fit",
                         description="Expert data -> fit -> for each round: relabel the policy's states with the "
                                     "expert, fit on the aggregate (or fine-tune), pick the checkpoint on generated "
                                     "held-out maps. Every stage is resumable: re-run the same command after a "
                                     "kill (see pipeline/dagger.py, docs/pipeline.md).")
    dag.add_argument("--config", default=None, metavar="FILE|NAME",
                     help=config_help("dagger", "the loop (default: the small embedded one)"))
    dag.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override one setting, e.g. --set rounds=3 (repeatable)")
    dag.add_argument("--out", default=None, metavar="DIR", help="the loop's folder (default: runs/dagger)")
    dag.add_argument("--workers", default=None, metavar="K", help="Ray CPUs for generation, relabelling, selection")
    dag.add_argument("--threads", default=None, metavar="T", help="torch threads of every fit (a re-run may change it)")
    dag.set_defaults(run=run_dagger)
    ins = sub.add_parser("inspect", help="print a dataset's statistics")
    ins.add_argument("dataset", metavar="DIR")
    ins.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ins.set_defaults(run=run_inspect)
    ver = sub.add_parser("verify", help="check every checksum and schema invariant, and that no planned shard is "
                                        "missing (exit 0 ok, 1 damaged, 2 not a dataset, 3 incomplete)",
                         description="Check the manifest, every checksum and schema invariant of every shard, "
                                     "and that the dataset holds every shard its config plans.",
                         epilog=VERIFY_EXIT_CODES)
    ver.add_argument("dataset", metavar="DIR")
    ver.add_argument("--allow-partial", action="store_true",
                     help="accept a valid dataset that lacks planned shards (exit 0 instead of 3)")
    ver.set_defaults(run=run_verify)
    return parser


def _settings_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The flags that set a key, by key (None: not given)."""
    return {key: value for key, value in vars(args).items() if key in RELABEL_SCHEMA}


def config_from_args(args: argparse.Namespace) -> tuple[Any, frozenset[str]]:
    """generate's resolved config (defaults <- --config <- --set <- flags) and the keys given."""
    from pipeline.config import load_config

    return load_config(args.config, _settings_flags(args), args.overrides)


def run_generate(args: argparse.Namespace) -> int:
    try:
        config, _ = config_from_args(args)
        from pipeline.validate import prepare  # imports the native parts only when needed

        prepared = prepare(config)
    except ConfigError as e:
        fail(str(e))
    return _generate(prepared)


def run_relabel(args: argparse.Namespace) -> int:
    from pipeline.relabel import load_relabel

    try:
        config, relabelling = load_relabel(args.config, _settings_flags(args), args.overrides)
        from pipeline.validate import prepare

        prepared = prepare(config, relabelling)
    except ConfigError as e:
        fail(str(e))
    return _generate(prepared)


def _generate(prepared: Any) -> int:
    from pipeline.driver import generate

    try:
        return generate(prepared).exit_code
    except ConfigError as e:  # a Ray cluster that cannot be joined
        fail(str(e))


def run_dagger(args: argparse.Namespace) -> int:
    from pipeline import dagger

    try:
        plan = dagger.load_plan(args.config, args.overrides,
                                {"out": args.out, "workers": args.workers, "threads": args.threads})
    except ConfigError as e:
        fail(str(e))
    try:
        rows = dagger.Loop(plan).run()
    except dagger.DaggerError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(dagger.format_rounds(rows, plan.out))
    chosen = plan.out / dagger.STATE
    print(f"chosen checkpoint: {dagger.read_state(plan.out)['result']['chosen']} (all results: {chosen})")
    print(f"policy: {plan.out / dagger.POLICY} (weights only; how it was made: {plan.out / dagger.RECIPE})")
    return 0


def run_inspect(args: argparse.Namespace) -> int:
    from pipeline.report import inspect_dataset

    try:
        summary, text = inspect_dataset(args.dataset)
    except ValueError as e:
        fail(str(e))
    print(json.dumps(summary, indent=2) if args.json else text)
    return 0


def run_verify(args: argparse.Namespace) -> int:
    from pipeline.report import verify_dataset

    try:
        verification = verify_dataset(args.dataset)
    except ValueError as e:
        fail(str(e))
    head, *findings = verification.lines(args.allow_partial)
    print(head)
    if findings:  # what is wrong goes where errors go, the verdict stays on stdout for scripts
        print("\n".join(findings), file=sys.stderr)
    if not verification.report.ok:
        return VERIFY_DAMAGED
    return VERIFY_OK if verification.complete or args.allow_partial else VERIFY_INCOMPLETE


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:  # an interrupt at any moment: one line, exit 130
        return run_interruptible(lambda: args.run(args), f"pipeline {args.command}")
    except BrokenPipeError:  # output piped into e.g. `head`, which closed it: not a failure
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
