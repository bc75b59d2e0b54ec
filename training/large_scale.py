"""`training scale`: LC-MAPF's large-scale experiment (256 x 256 random maps, thousands of agents).

    training scale                                   # the embedded default: CPU, a few minutes
    training scale --config configs/scale/paper.yaml --device cuda --checkpoint CKPT

A checkpoint (default `pretrained`, the policy the package ships) plays decentralised episodes
through evaluation's own loop (`evaluation.episode.run_episode`, `training.ModelPolicy`) on
random maps made by `mapf.generate_map("random", ...)` at each obstacle density, with
`mapf.sample_instance` starts and goals, every seed derived from the `seed` setting. An episode
ends when every agent stands on its goal or at the step cap (`max_steps`; the paper's 2,048).

Outputs in `out`: `episodes.jsonl` (one row per finished episode, appended as one flushed line:
an interrupted run resumes per episode, a torn last line is played again), `summary.json` and
`table.md`: the makespan table in the paper's shape (rows: obstacle density; columns: agents;
the step cap = unsolved), the share of agents on their goals, and seconds per step split into
the network's forward pass and the rest (tokenizer, simulator, history), with peak memory (the
process's peak RSS on CPU; `torch.cuda.max_memory_allocated` on CUDA). A progress line goes to
stderr every `progress_every` steps. Bad input is one line on stderr, exit 2, before any episode.
"""

from __future__ import annotations

import argparse
from typing import Any, Sequence

import numpy as np

from evaluation.episode import HISTORIES
from mapf import config
from mapf.cli_util import config_help, fail
from tokenizer.vocab import NEIGHBOUR_RULES

SUITE = "large-scale"
EPISODES_FILE = "episodes.jsonl"
# The fields that name an episode: a row whose fields differ (another checkpoint, step cap or
# sampling) is another episode, kept in the file and not reused.
KEY_FIELDS = ("size", "density", "agents", "map", "seed", "max_steps", "sampling", "neighbours", "history",
              "checkpoint_sha256")

# Defaults: the embedded CPU run (docs/RESULTS.md section 7). configs/scale/paper.yaml
# holds the paper's sizes.
SCHEMA: dict[str, config.Setting] = {
    "checkpoint": config.Setting("pretrained", config.text()),
    "size": config.Setting(256, config.integer(minimum=8)),
    "densities": config.Setting((0.0, 0.1, 0.2, 0.3), config.list_of(config.number(0.0, 0.9), unique=True)),
    "agents": config.Setting((1000,), config.list_of(config.integer(minimum=1), unique=True)),
    "maps": config.Setting(1, config.integer(minimum=1)),
    "max_steps": config.Setting(32, config.integer(minimum=1)),
    "seed": config.Setting(0, config.integer(minimum=0)),
    "sample": config.Setting(True, config.boolean()),
    # As in `training evaluate`: the tokenizer's neighbour rule (the checkpoint's own by default)
    # and what the move history holds.
    "neighbours": config.Setting("checkpoint", config.choice(("checkpoint", *NEIGHBOUR_RULES), what="neighbour rule")),
    "history": config.Setting("executed", config.choice(HISTORIES, what="history")),
    "device": config.Setting("cpu", config.text()),
    "bf16": config.Setting(False, config.boolean()),
    "compile": config.Setting(False, config.boolean()),
    "threads": config.Setting(1, config.integer(minimum=1)),
    "progress_every": config.Setting(8, config.integer(minimum=1)),
    "out": config.Setting("outputs/large-scale", config.text()),
}
FLAGS = {key: f"--{key.replace('_', '-')}" for key in SCHEMA}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of `training scale`; each is a raw string checked by SCHEMA (the same one line
    as a bad value in a file)."""
    parser.add_argument("--config", metavar="FILE|NAME", help=config_help("scale", "any of these settings"))
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one setting, e.g. --set progress_every=32 (repeatable)")
    parser.add_argument("--checkpoint", help="a training checkpoint, or `pretrained` (default: the shipped policy)")
    parser.add_argument("--size", help="map side (default 256)")
    parser.add_argument("--densities", help="comma list of obstacle densities (default 0,0.1,0.2,0.3)")
    parser.add_argument("--agents", help="comma list of agent counts (default 1000)")
    parser.add_argument("--maps", help="maps per density (default 1)")
    parser.add_argument("--max-steps", help="step cap of an episode: the makespan of an unsolved one "
                                            "(default 32; the paper's 2048)")
    parser.add_argument("--seed", help="base seed of the maps, instances and sampling (default 0)")
    sampling = parser.add_mutually_exclusive_group()
    sampling.add_argument("--sample", dest="sample", action="store_const", const=True,
                          help="sample each action from the policy (default)")
    sampling.add_argument("--argmax", dest="sample", action="store_const", const=False, help="most likely action")
    parser.add_argument("--neighbours", help="the tokenizer's neighbour rule: checkpoint (default: the one it was "
                                             "trained on), path (MAPF-GPT's) or manhattan (the LC-MAPF authors')")
    parser.add_argument("--history", help="what each agent's last five moves hold: executed (default: the moves "
                                          "made) or intended (the actions chosen, the authors' wrapper)")
    parser.add_argument("--device", help="torch device of the network (default cpu; cuda for the paper's sizes)")
    parser.add_argument("--bf16", help="true: the network in bfloat16 autocast (default false)")
    parser.add_argument("--compile", help="true: torch.compile the network (default false: on the 2-core CPU "
                                          "here it did not pay at 1,000 agents)")
    parser.add_argument("--threads", help="torch threads (default 1)")
    parser.add_argument("--progress-every", help="steps between progress lines (default 8)")
    parser.add_argument("--out", help="output folder (default outputs/large-scale)")


def resolve_values(args: argparse.Namespace) -> config.Values:
    """The settings of a `training scale` command line: defaults <- --config <- --set <- flags."""
    flags = {key: (flag, getattr(args, key, None)) for key, flag in FLAGS.items()}
    return config.resolve(SCHEMA, path=getattr(args, "config", None), overrides=getattr(args, "overrides", []),
                          flags=flags, kind="scale")


def summarize(rows: Sequence[dict[str, Any]], values: config.Values) -> dict[str, Any]:
    """Per (density, agents): makespan and share of agents on goal averaged over the maps;
    per agent count: seconds per step (over every density's episodes) and peak memory."""
    cells = []
    for density in values["densities"]:
        for agents in sorted(values["agents"]):
            mine = [r for r in rows if r["density"] == density and r["agents"] == agents]
            cells.append({"density": density, "agents": agents, "maps": len(mine),
                          "solved": sum(int(r["CSR"]) for r in mine),
                          "makespan": float(np.mean([r["makespan"] for r in mine])),
                          "ISR": float(np.mean([r["ISR"] for r in mine]))})
    timing = []
    for agents in sorted(values["agents"]):
        mine = [r for r in rows if r["agents"] == agents]
        steps = sum(r["steps"] for r in mine)

        def per_step(field: str) -> float:
            return sum(r[field] * r["steps"] for r in mine) / steps  # weighted by steps: time over steps

        cuda = [r["peak_cuda_mib"] for r in mine if r.get("peak_cuda_mib") is not None]
        timing.append({"agents": agents, "episodes": len(mine), "steps": steps, "step_s": per_step("step_s"),
                       "model_s": per_step("model_s_per_step"), "rest_s": per_step("rest_s_per_step"),
                       "cpu_s": per_step("cpu_s_per_step"),
                       "setup_s": float(np.mean([r["setup_s"] for r in mine])),
                       "peak_rss_mib": max(r["peak_rss_mib"] for r in mine),
                       "peak_cuda_mib": max(cuda) if cuda else None})
    return {"size": values["size"], "max_steps": values["max_steps"], "maps": values["maps"],
            "sampling": "sample" if values["sample"] else "argmax", "checkpoint": values["checkpoint"],
            "neighbours": values["neighbours"], "history": values["history"],
            "device": values["device"], "cells": cells, "timing": timing}


def format_table(summary: dict[str, Any]) -> str:
    """Markdown: makespan and share on goal (rows density, columns agents), then the timing."""
    agents = sorted({c["agents"] for c in summary["cells"]})
    densities = list(dict.fromkeys(c["density"] for c in summary["cells"]))
    by = {(c["density"], c["agents"]): c for c in summary["cells"]}
    cap, size = summary["max_steps"], summary["size"]
    lines = [f"{size}x{size} random maps, {summary['maps']} map(s) per density, step cap {cap}, "
             f"{summary['sampling']}, checkpoint {summary['checkpoint']} (neighbours {summary['neighbours']}, history "
             f"{summary['history']}), {summary['device']}", ""]
    header = "| obstacles | " + " | ".join(f"{n:,}" for n in agents) + " |"
    rule = "|---|" + "---:|" * len(agents)
    for title, cell_text in (
            (f"Makespan ({cap} = unsolved)", lambda c: f"{c['makespan']:g}"),
            ("Agents on their goals at the end (ISR)", lambda c: f"{c['ISR']:.3f}")):
        lines += [title, "", header, rule]
        lines += ["| " + f"{d:.0%} | " + " | ".join(cell_text(by[(d, n)]) for n in agents) + " |" for d in densities]
        lines.append("")
    memory = "peak CUDA memory MiB" if summary["timing"] and summary["timing"][0]["peak_cuda_mib"] is not None \
        else "peak RSS MiB"
    lines += ["Seconds per step (all densities)", "",
              f"| agents | steps | s/step | model | rest (tokenizer, simulator) | CPU s/step | setup s | {memory} |",
              "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for t in summary["timing"]:
        peak = t["peak_cuda_mib"] if t["peak_cuda_mib"] is not None else t["peak_rss_mib"]
        lines.append(f"| {t['agents']:,} | {t['steps']} | {t['step_s']:.3f} | {t['model_s']:.3f} | {t['rest_s']:.3f} "
                     f"| {t['cpu_s']:.3f} | {t['setup_s']:.3f} | {peak:,.0f} |")
    return "\n".join(lines) + "\n"


def main(args: argparse.Namespace) -> int:
    """Entry point of `training scale`: 0, or 2 for bad input (nothing played); Ctrl-C raises
    `Interrupted` (training.cli: exit 130)."""
    try:
        values = resolve_values(args)  # a bad setting is refused before torch loads
        from training.large_scale_play import prepare, run

        settings = prepare(values)
    except config.ConfigError as error:
        fail("; ".join(line.strip() for line in str(error).splitlines() if line.strip()))
    run(settings)
    return 0
