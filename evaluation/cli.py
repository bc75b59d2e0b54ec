"""`training evaluate`: closed-loop rollouts of a policy on the POGEMA benchmark.

    training evaluate --checkpoint runs/quick/version_0/checkpoints/last.ckpt \
        --suite random,mazes --agents 8,16,32 --max-instances 32 --workers 2 --out outputs/eval

Appends each episode's row to `OUT/episodes.jsonl` as it finishes (a re-run of the same
command skips the episodes already there: a crash or Ctrl-C loses nothing finished; an episode
that raises is reported, listed in `OUT/failures.jsonl`, and the others go on), then writes
`OUT/summary.json` (per suite, agents and policy variant: means with 95% intervals),
`OUT/plots/*.png` and, with `--animate`, one episode's GIF; prints the summary table. Every
input is checked before any episode runs; bad input (also an --out holding episodes of other
settings, `OUT/run.json`) is one line on stderr and exit code 2. List flags (`--comm-rounds
1,2,4`) sweep: every combination is one policy variant, evaluated on the same instances with
the same seeds.

This module parses and prints; the work is in evaluation.settings (the settings), .jobs (what
to play), .play (playing it) and .outputs (the output folder).
"""

from __future__ import annotations

import argparse
import sys

from evaluation.cluster import ClusterError
from evaluation.jobs import plan_evaluation
from evaluation.outputs import FAILURES_FILE
from evaluation.play import evaluate
from evaluation.settings import EvaluateSettings, EvaluationInputError, FLAGS, load_settings
from evaluation.suites import BenchmarkError, SUITE_NAMES
from evaluation.summary import format_table
from evaluation.variants import ModelSupport
from expert.solver import MODES as EXPERT_MODES
from mapf import config
from mapf.cli_util import config_help, fail
from tokenizer.vocab import NUM_SLOTS

EXIT_FAILED_EPISODES = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `evaluate` flags (the `training` CLI calls this for its subcommand). Every flag is a
    raw string checked by evaluation.settings, so a bad value gets the same one line as in a file."""
    what = parser.add_argument_group("what to evaluate")
    what.add_argument("--checkpoint", help="a training checkpoint (.ckpt), or `pretrained` (the policy the package "
                                           "ships); implies --policy model")
    what.add_argument("--policy", help="comma list of model (needs --checkpoint), expert, greedy, random (default model)")
    what.add_argument("--config", metavar="FILE|NAME", help=config_help("eval", "any of these settings"))
    what.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="override one setting, e.g. --set expert.time_limit=0.5 (repeatable)")
    where = parser.add_argument_group("where")
    where.add_argument("--benchmark", help="a pogema-benchmark checkout (one folder per set) or a folder of packed "
                       "suites (default $LCMAPF_POGEMA_BENCHMARK, else the packaged POGEMA benchmark)")
    where.add_argument("--suite", help=f"comma list of {','.join(SUITE_NAMES)} (default all)")
    where.add_argument("--agents", help="comma list of agent counts (default: each suite's own)")
    where.add_argument("--max-instances", help="first K scenarios of each suite (default all)")
    model = parser.add_argument_group("model policy (each list flag sweeps its values)")
    model.add_argument("--comm-rounds", help="communication rounds R (default: the checkpoint's)")
    model.add_argument("--message-failure", help="probability a message is replaced by noise (default 0)")
    model.add_argument("--neighbor-limit", help=f"hear only the first k of {NUM_SLOTS} slots (default all)")
    model.add_argument("--shield", help="cs-pibt: resolve the choices of the model (and of greedy) with CS-PIBT; "
                                        "centralised")
    sampling = model.add_mutually_exclusive_group()
    sampling.add_argument("--sample", dest="sample", action="store_const", const=True, help="sample actions")
    sampling.add_argument("--argmax", dest="sample", action="store_const", const=False, help="most likely action (default)")
    model.add_argument("--temperature", help="with --sample: draw from the probabilities to the power 1/T, "
                                             "renormalised (T < 1 sharpens towards argmax; default 1)")
    model.add_argument("--neighbours", help="the tokenizer's neighbour rule: checkpoint (default: the one it was "
                                            "trained on), path (MAPF-GPT's) or manhattan (the LC-MAPF authors')")
    model.add_argument("--history", help="what each agent's last five moves hold: executed (default: the moves "
                                         "made, the paper's text) or intended (the actions chosen, the authors' wrapper)")
    model.add_argument("--device", help="torch device for the model (default cpu)")
    model.add_argument("--compile", help="true, false or auto (default): torch.compile the network; auto when each "
                                         "worker plays at least 16 model episodes (a warm-up of seconds, then ~1.6x "
                                         "faster steps on CPU)")
    run = parser.add_argument_group("running")
    run.add_argument("--seed", help="base seed of every episode (default 0)")
    run.add_argument("--workers", help="parallel Ray workers (default 1: in this process)")
    run.add_argument("--address", help="Ray cluster address (default: a local Ray when --workers > 1)")
    run.add_argument("--threads", help="torch threads per worker (default 1; parallelise with --workers)")
    run.add_argument("--expert-time-limit", help="expert.time_limit: seconds per instance for the expert (default 1)")
    run.add_argument("--expert-mode", help=f"expert.mode: expert search mode, {', '.join(EXPERT_MODES)} "
                                           "(default lacam*)")
    run.add_argument("--expert-iterations", help="expert.max_iterations: a deterministic expert budget instead of "
                                                 "the clock (same plans on any machine)")
    run.add_argument("--reference", help="expert (default): also run our expert on every instance for the SoC "
                                         "ratio; none: do not")
    out = parser.add_argument_group("output")
    out.add_argument("--out", help="output folder (default outputs/eval)")
    out.add_argument("--animate", nargs="?", const="first", metavar="SUITE/SCENARIO/AGENTS",
                     help="write one episode's animation (default: the first episode)")
    out.add_argument("--no-plots", dest="plots", action="store_const", const=False, help="skip the PNG plots")


def settings_of(args: argparse.Namespace) -> EvaluateSettings:
    """The settings these arguments give (`evaluation.settings.load_settings`)."""
    flags = {key: (flag, getattr(args, flag.removeprefix("--no-").removeprefix("--").replace("-", "_"), None))
             for key, flag in FLAGS.items()}
    return load_settings(path=getattr(args, "config", None), overrides=getattr(args, "overrides", []), flags=flags)


def run(args: argparse.Namespace, model: ModelSupport | None = None) -> int:
    """Entry point of `training evaluate` (after `add_arguments`): 0, 1 when an episode failed,
    2 for bad input (nothing run); an interrupt raises `mapf.interrupts.Interrupted` (the finished
    episodes kept), which `training`'s entry point turns into its line and exit 130."""
    try:
        plan = plan_evaluation(settings_of(args), model)
        outcome = evaluate(plan)
    except (EvaluationInputError, config.ConfigError, BenchmarkError, ClusterError) as exc:
        fail("; ".join(line.strip() for line in str(exc).splitlines() if line.strip()))  # one line
    for path in outcome.removed:
        print(f"removed {path} (not an output of this run)", file=sys.stderr)
    print(format_table(outcome.summary))
    for path in outcome.written:
        print(f"wrote {path}", file=sys.stderr)
    if outcome.failures:
        print(f"{len(outcome.failures)} of {outcome.episodes} episodes failed (listed in {plan.out / FAILURES_FILE}) "
              "and are left out of the summary; run the same command again to retry them", file=sys.stderr)
        return EXIT_FAILED_EPISODES
    return 0
