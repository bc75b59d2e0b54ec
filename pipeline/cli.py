"""`pipeline` command line: generate, inspect and verify datasets.

    pipeline generate --maps mazes,random,house [--out DIR] [--samples N | --instances N] ...
    pipeline relabel --checkpoint CKPT --out DIR [--every K] [--horizon H] [generate's flags]
    pipeline dagger [--config configs/dagger/cpu-recipe.yaml] [--set KEY=VALUE] [--out DIR]
    pipeline inspect DIR [--json]
    pipeline verify DIR [--allow-partial]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from typing import Any

from mapf.cli_util import EXIT_USAGE, fail
from pipeline.config import EXPERT_MODES, FIELD_NAMES, ConfigError, GenerateConfig, load_config

DEFAULTS = GenerateConfig()

# `pipeline verify`'s exit codes, besides EXIT_USAGE (2): not a dataset folder, or a bad flag.
VERIFY_OK, VERIFY_DAMAGED, VERIFY_INCOMPLETE = 0, 1, 3
VERIFY_EXIT_CODES = (f"exit codes: {VERIFY_OK} complete and valid (or partial and valid, with --allow-partial); "
                     f"{VERIFY_DAMAGED} damaged (each error is listed); {EXIT_USAGE} not a dataset folder, or a "
                     f"bad flag; {VERIFY_INCOMPLETE} valid but incomplete: shards its config plans are missing "
                     "(an interrupted or failed run; re-run its command to finish it)")


def _add_generate_flags(p: argparse.ArgumentParser) -> None:
    # Every default is None: "not given", so that the config file's value (or the embedded
    # default, shown in the help) applies.
    def flag(name: str, help: str, **kwargs: Any) -> None:
        default = getattr(DEFAULTS, name.lstrip("-").replace("-", "_"))
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        p.add_argument(name, default=None, help=f"{help} (default: {shown})", **kwargs)

    flag("--maps", "map types, comma-separated", metavar="A,B,...")
    flag("--out", "dataset folder", metavar="DIR")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--samples", default=None, metavar="N",
                      help=f"target size in samples, one per timestep of an instance (default: {DEFAULTS.samples})")
    size.add_argument("--instances", default=None, metavar="N", help="target size in kept instances instead")
    flag("--mix", "share of each map type, in --maps order, summing to 1", metavar="W,W,...")
    flag("--agents", "agent counts an instance draws from", metavar="N,N,...")
    flag("--expert", f"expert mode: {', '.join(EXPERT_MODES)}")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--max-iterations", default=None, metavar="K",
                        help=f"expert budget in planner iterations, deterministic (default: {DEFAULTS.max_iterations})")
    budget.add_argument("--time-limit", default=None, metavar="S", help="expert budget in wall-clock seconds instead")
    flag("--max-episode-steps", "the episode length: longer plans are dropped or cut (--too-long)", metavar="T")
    flag("--too-long", "a plan longer than the episode: drop, or cut (its first --max-episode-steps steps kept)")
    flag("--max-wait-fraction", "cap on the share of wait actions (per instance, or pooled)", metavar="F")
    flag("--wait-cap-scope", "the wait cap's scope: instance, or pooled over several instances' timesteps")
    flag("--wait-cap-pool", "pooled: the timesteps a pool gathers before the cap applies", metavar="N")
    flag("--format", "shard formats: zarr, webdataset", metavar="F,F")
    flag("--schema", "storage schema: 1 (tokens) or 2 (plans, tokens regenerated on read)", metavar="V")
    flag("--shard-size", "samples per shard", metavar="N")
    flag("--shard-instances", "kept instances per shard (with --instances)", metavar="N")
    flag("--seed", "dataset seed", metavar="S")
    flag("--benchmark", "folder of evaluation maps never to generate ('none': no check)", metavar="DIR")
    flag("--workers", "Ray CPUs to use (all when not given)", metavar="K")
    flag("--address", "join this Ray cluster instead of starting a local one", metavar="ADDR")
    flag("--retries", "Ray retries of a failing shard task", metavar="N")
    p.add_argument("--config", default=None, metavar="FILE", help="YAML with any of the settings above; flags override it")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting of the config, e.g. --set max_wait_fraction=0.2 (repeatable)")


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
    rel.add_argument("--checkpoint", required=True, metavar="CKPT", help="a `training fit` checkpoint")
    rel.add_argument("--every", type=int, default=4, metavar="K", help="policy steps between relabel points (default: 4)")
    rel.add_argument("--horizon", type=int, default=4, metavar="H",
                     help="expert steps written and played from each point (default: 4)")
    rel.add_argument("--stuck", type=int, default=0, metavar="S",
                     help="also a relabel point as soon as an agent off its goal has not moved for S steps "
                          "(1..5; default: 0, off)")
    rel.add_argument("--mode", default="periodic", metavar="M",
                     help="periodic (the expert every K policy steps, above) or ddg (the authors' DDG: the window "
                          "of the largest makespan jump) (default: periodic)")
    rel.add_argument("--window", type=int, default=16, metavar="W",
                     help="ddg: steps between the fast expert's solves (default: 16)")
    rel.add_argument("--jump", type=int, default=3, metavar="J",
                     help="ddg: relabel the worst window when its makespan jump exceeds J (default: 3)")
    rel.add_argument("--expert-steps", type=int, default=32, metavar="N",
                     help="ddg: expert steps written and played from the window's start (default: 32)")
    rel.add_argument("--fast-iterations", type=int, default=400, metavar="K",
                     help="ddg: the fast expert's budget in planner iterations (default: 400)")
    rel.add_argument("--share", type=float, default=None, metavar="F",
                     help="share of every training batch this dataset takes beside datasets without one "
                          "(the authors' DDG: 0.25; default: none, read as one stream with the others)")
    choice = rel.add_mutually_exclusive_group()
    choice.add_argument("--sample", dest="sample", action="store_true", default=True,
                        help="the policy samples its actions (default)")
    choice.add_argument("--argmax", dest="sample", action="store_false", help="the policy takes its likeliest action")
    _add_generate_flags(rel)
    rel.set_defaults(run=run_relabel)
    dag = sub.add_parser("dagger", help="the whole DAgger loop: expert data, fit, rounds of relabel + fit",
                         description="Expert data -> fit -> for each round: relabel the policy's states with the "
                                     "expert, fit on the aggregate (or fine-tune), pick the checkpoint on generated "
                                     "held-out maps. Every stage is resumable: re-run the same command after a "
                                     "kill (see pipeline/dagger.py, docs/pipeline.md).")
    dag.add_argument("--config", default=None, metavar="FILE",
                     help="YAML loop config, e.g. configs/dagger/cpu-recipe.yaml (default: the small embedded one)")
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


def config_from_args(args: argparse.Namespace) -> tuple[GenerateConfig, frozenset[str]]:
    """The resolved config (defaults <- --config <- --set <- flags) and the settings given;
    ConfigError on any bad value."""
    return load_config(args.config, {k: v for k, v in vars(args).items() if k in FIELD_NAMES}, args.overrides)


def run_generate(args: argparse.Namespace) -> int:
    return _run(args, relabel=None)


def run_relabel(args: argparse.Namespace) -> int:
    from pipeline.relabel import RelabelSettings

    try:
        settings = RelabelSettings.create(args.checkpoint, args.every, args.horizon, args.sample, args.stuck,
                                          mode=args.mode, window=args.window, jump=args.jump,
                                          expert_steps=args.expert_steps, fast_iterations=args.fast_iterations,
                                          share=args.share)
    except ConfigError as e:
        fail(str(e))
    return _run(args, relabel=settings)


def _run(args: argparse.Namespace, relabel: Any) -> int:
    try:
        config, given = config_from_args(args)
        if relabel is not None and "out" not in given:
            fail("pipeline relabel needs --out DIR (or `out` in --config): the relabelled data is a dataset of its own")
        if relabel is not None and "neighbours" not in given:  # tokenized as the policy observes (its training data)
            from training.policy import load_checkpoint

            config = dataclasses.replace(config, neighbours=load_checkpoint(relabel.checkpoint).neighbours)
        from pipeline.validate import prepare  # imports the native parts only when needed

        prepared = prepare(config, relabel)
    except ConfigError as e:
        fail(str(e))
    from pipeline.driver import generate

    return generate(prepared).exit_code


def run_dagger(args: argparse.Namespace) -> int:
    from pipeline import dagger

    try:
        plan = dagger.load_plan(args.config, args.overrides,
                                {"out": args.out, "workers": args.workers, "threads": args.threads})
    except ConfigError as e:
        fail(str(e))
    try:
        rows = dagger.Loop(plan).run()
    except dagger.Interrupted as e:
        print(f"interrupted: {e}; finished stages are kept in {plan.out}: re-run the same command to continue",
              file=sys.stderr)
        return 130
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
    try:
        return args.run(args)
    except BrokenPipeError:  # output piped into e.g. `head`, which closed it: not a failure
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
