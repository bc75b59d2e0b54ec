"""`training` command line: `fit` (train LC-MAPF), `evaluate` (closed-loop rollouts) and `scale`
(the paper's large-scale experiment)."""

from __future__ import annotations

import argparse
import sys

from mapf.cli_util import config_help, fail
from mapf.interrupts import run_interruptible

EXIT_FAILED = 1  # stopped by the machine (a full disk) after training began, not by bad input


def _fill_fit(fit: argparse.ArgumentParser) -> None:
    fit.description = ("Train LC-MAPF with Lightning; TensorBoard logs and checkpoints go to "
                       "RUN_DIR/<name>/version_<k>/.")
    fit.add_argument("--config", required=True, metavar="FILE|NAME", help=config_help("train", "the training settings"))
    fit.add_argument("--data", help="dataset folder, or several comma-separated read as one stream "
                                    "(e.g. expert data and relabelled rounds; overrides data.path)")
    fit.add_argument("--run-dir", help="folder of the runs (overrides run_dir; default runs)")
    fit.add_argument("--max-steps", help="optimizer steps to train to (overrides trainer.max_steps)")
    fit.add_argument("--resume", metavar="auto|PATH",
                     help="auto: continue the newest run of this name from its last.ckpt (or start one); "
                          "PATH: continue from that checkpoint")
    fit.add_argument("--init-from", metavar="CKPT",
                     help="fine-tune: start a new run from this checkpoint's weights (overrides init_from)")
    fit.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a config value, e.g. --set trainer.precision=32-true (repeatable)")
    fit.set_defaults(run=run_fit)


def run_fit(args: argparse.Namespace) -> int:
    from training.config import ConfigError
    from training.fitting import FitError, FitStopped, fit

    try:
        fit(args.config, overrides=args.overrides, data=args.data, run_dir=args.run_dir, max_steps=args.max_steps,
            init_from=args.init_from, resume=args.resume)
    except (ConfigError, FitError) as error:
        fail(str(error))
    except FitStopped as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _fill_evaluate(evaluate: argparse.ArgumentParser) -> None:
    from evaluation import cli as evaluation

    evaluation.add_arguments(evaluate)
    evaluate.set_defaults(run=run_evaluate)


def run_evaluate(args: argparse.Namespace) -> int:
    from evaluation import cli as evaluation
    from training.support import MODEL_SUPPORT  # the network's code (torch) loads when a policy is built

    return evaluation.run(args, MODEL_SUPPORT)


def _fill_scale(scale: argparse.ArgumentParser) -> None:
    from training import large_scale

    scale.description = large_scale.__doc__.split("\n\n")[0]
    large_scale.add_arguments(scale)
    scale.set_defaults(run=large_scale.main)


# Each subcommand's one-line help and the function that adds its arguments.
SUBCOMMANDS = {
    "fit": ("train LC-MAPF on a dataset folder", _fill_fit),
    "evaluate": ("closed-loop rollouts of a checkpoint on benchmark suites", _fill_evaluate),
    "scale": ("the paper's large-scale experiment: 256x256 random maps, 1,000+ agents", _fill_scale),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with the arguments of `command` (None: of every subcommand). Describing
    evaluate's or scale's arguments imports evaluation and torch, which `training fit --help`
    or a usage error should not wait for, so `main` builds the named subcommand's alone."""
    parser = argparse.ArgumentParser(prog="training", description="Train and evaluate LC-MAPF policies.")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (help, fill) in SUBCOMMANDS.items():
        subparser = sub.add_parser(name, help=help)
        if command in (None, name):
            fill(subparser)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = argv[0] if argv and argv[0] in SUBCOMMANDS else ""  # "": the subcommands' names only
    args = build_parser(command).parse_args(argv)
    # An interrupt at any moment: one line, exit 130. training fit's first Ctrl-C or SIGTERM
    # during training is its own: the step finishes, last.ckpt is saved, exit 0 (callbacks.py).
    return run_interruptible(lambda: args.run(args), f"training {args.command}")


if __name__ == "__main__":
    raise SystemExit(main())
