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
import hashlib
import json
import os
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

import mapf
# evaluation's own reader of an episodes log (whole lines only: a torn last line is no row)
from evaluation.outputs import read_episodes
from evaluation.episode import HISTORIES, run_episode
from evaluation.runner import episode_seed
from evaluation.settings import EvaluationInputError
from evaluation.variants import checkpoint_problem
from mapf import config
from mapf.cli_util import fail
from mapf.io_util import atomic_write_text
from tokenizer.vocab import NEIGHBOUR_RULES
from training.policy import ModelPolicy, Policy
from training.support import checkpoint_file

SUITE = "large-scale"
EPISODES_FILE = "episodes.jsonl"
EXIT_INTERRUPTED = 130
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
    parser.add_argument("--config", help="YAML file with any of these settings (flags override it), e.g. "
                                         "configs/scale/paper.yaml")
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


@dataclass(frozen=True)
class Cell:
    """One episode to play: a density's map, an agent count, the instance and its seed."""

    density: float
    agents: int
    map: int
    instance: mapf.Instance
    seed: int  # the episode's sampling seed


@dataclass
class Settings:
    values: config.Values
    checkpoint: Path
    checkpoint_sha256: str
    policy: "TimedPolicy"
    cells: list[Cell]
    out: Path

    def key(self, cell: Cell) -> tuple:
        v = self.values
        return (v["size"], cell.density, cell.agents, cell.map, cell.seed, v["max_steps"], self.sampling,
                v["neighbours"], v["history"], self.checkpoint_sha256)

    @property
    def sampling(self) -> str:
        return "sample" if self.values["sample"] else "argmax"


def _seed(*words: int) -> int:
    return int(np.random.SeedSequence(list(words)).generate_state(1)[0])


def make_cells(values: config.Values) -> list[Cell]:
    """Every episode, density by density; one map per (density, index), shared by the agent
    counts. Raises ConfigError or EvaluationInputError when the agents do not fit on a map."""
    size, cells = values["size"], []
    for density in values["densities"]:
        free = size * size - int(size * size * density)
        if max(values["agents"]) > free:
            raise values.error("agents", f"{max(values['agents'])} agents do not fit on a {size}x{size} map with "
                                         f"{density:.0%} obstacles ({free} free cells)")
        permille = round(density * 1000)
        for index in range(values["maps"]):
            map_seed = _seed(values["seed"], size, permille, index)
            grid = mapf.generate_map("random", map_seed, height=size, width=size, density=density)
            for agents in sorted(values["agents"]):
                try:
                    starts, goals = mapf.sample_instance(grid, agents, _seed(map_seed, agents))
                except ValueError as error:
                    raise EvaluationInputError(f"{size}x{size} map with {density:.0%} obstacles: {error}") from None
                name = f"random-{size}-{permille:03d}-{index}"
                instance = mapf.Instance(grid, starts, goals, max_episode_steps=values["max_steps"], suite=SUITE,
                                         scenario=f"{name}-{agents}", map_name=name)
                seed = episode_seed(values["seed"], SUITE, instance.scenario, agents)
                cells.append(Cell(density, agents, index, instance, seed))
    return cells


def check_device(values: config.Values) -> None:
    try:
        device = torch.device(values["device"])
    except RuntimeError as error:
        raise values.error("device", str(error).split("\n")[0]) from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise values.error("device", f"{values['device']}: torch sees no CUDA device here")


def resolve_settings(args: argparse.Namespace) -> Settings:
    """Every check that can fail (settings, device, checkpoint, instances, --out), before any
    episode runs."""
    flags = {key: (flag, getattr(args, key, None)) for key, flag in FLAGS.items()}
    values = config.resolve(SCHEMA, path=getattr(args, "config", None), overrides=getattr(args, "overrides", []),
                            flags=flags, kind="scale")
    check_device(values)
    out = Path(values["out"])
    if out.exists() and not out.is_dir():
        raise values.error("out", f"{out} exists and is not a folder")
    read_episodes(out / EPISODES_FILE)  # a damaged file fails here, not after the first episode
    checkpoint = checkpoint_file(values["checkpoint"]).resolve()
    if not checkpoint.is_file():
        raise values.error("checkpoint", f"{checkpoint}: checkpoint not found")
    torch.set_num_threads(values["threads"])
    try:
        policy = TimedPolicy.load(checkpoint, device=values["device"], bf16=values["bf16"],
                                  compile=values["compile"])
    except Exception as error:  # any failure to load means: not a usable checkpoint
        raise EvaluationInputError(checkpoint_problem(str(checkpoint), error)) from None
    with open(checkpoint, "rb") as file:
        sha256 = hashlib.file_digest(file, "sha256").hexdigest()
    return Settings(values, checkpoint, sha256, policy, make_cells(values), out)


class TimedPolicy(Policy):
    """`training.Policy` whose forward passes are timed (synchronised on CUDA): a step's network
    time told from its tokenizer time without touching either."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.model_seconds = 0.0

    def probabilities(self, *args: Any, **kwargs: Any) -> np.ndarray:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        tic = time.perf_counter()
        result = super().probabilities(*args, **kwargs)  # ends with .cpu(): synchronised
        self.model_seconds += time.perf_counter() - tic
        return result


class Watched:
    """An `EvalPolicy` around `training.ModelPolicy` that prints a progress line every
    `every` steps (agents on their goals, seconds per step and the network's share)."""

    name = "model"

    def __init__(self, player: ModelPolicy, timed: TimedPolicy, cell: Cell, every: int, max_steps: int) -> None:
        self.player, self.timed, self.cell, self.every, self.max_steps = player, timed, cell, every, max_steps
        self.steps = 0
        self.reset_seconds = 0.0
        self._mark: tuple[float, float] = (0.0, 0.0)  # (clock, model seconds) at the last line

    def reset(self, instance: mapf.Instance, seed: int) -> None:
        tic = time.perf_counter()
        self.player.reset(instance, seed)
        self.reset_seconds = time.perf_counter() - tic
        self._mark = (time.perf_counter(), self.timed.model_seconds)

    def act(self, positions: np.ndarray, history: np.ndarray) -> np.ndarray:
        if self.steps and self.steps % self.every == 0:
            self._progress(positions)
        self.steps += 1
        return self.player.act(positions, history)

    def _progress(self, positions: np.ndarray) -> None:
        clock, model = time.perf_counter(), self.timed.model_seconds
        at_goal = int(np.all(positions == self.cell.instance.goals, axis=1).sum())
        steps = self.every
        print(f"density {self.cell.density:.0%} agents {self.cell.agents} map {self.cell.map}: step "
              f"{self.steps}/{self.max_steps}, {at_goal} at goal, {(clock - self._mark[0]) / steps:.3f} s/step "
              f"(model {(model - self._mark[1]) / steps:.3f})", file=sys.stderr, flush=True)
        self._mark = (clock, model)

    def episode_info(self) -> dict[str, Any]:
        return self.player.episode_info()


def peak_rss_mib() -> float:
    """This process's peak resident memory so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def play_cell(settings: Settings, cell: Cell) -> dict[str, Any]:
    """One episode; its results row."""
    policy, values = settings.policy, settings.values
    on_cuda = policy.device.type == "cuda"
    if on_cuda:
        torch.cuda.reset_peak_memory_stats(policy.device)
    rule = None if values["neighbours"] == "checkpoint" else values["neighbours"]
    player = Watched(ModelPolicy(policy, sample=values["sample"], neighbours=rule), policy, cell,
                     values["progress_every"], values["max_steps"])
    model_before = policy.model_seconds
    cpu_before = time.process_time()
    episode = run_episode(player, cell.instance, cell.seed, history=values["history"])
    cpu = time.process_time() - cpu_before  # a shared machine's load inflates the wall clock, not this
    metrics = {k: v.item() if isinstance(v, np.generic) else v for k, v in episode.metrics.items()}
    steps = metrics["ep_length"]
    model = policy.model_seconds - model_before
    play = episode.runtime - player.reset_seconds  # the steps: tokenizer, network, simulator, history
    row = dict(zip(KEY_FIELDS, settings.key(cell)))
    row.update(metrics)
    row.update({
        # The paper's makespan: the step cap stands for an unsolved episode.
        "makespan": metrics["makespan"] if metrics["CSR"] else values["max_steps"],
        "steps": steps, "setup_s": player.reset_seconds, "model_s_per_step": model / steps,
        "rest_s_per_step": (play - model) / steps, "step_s": play / steps, "cpu_s_per_step": cpu / steps,
        "peak_rss_mib": peak_rss_mib(),
        "peak_cuda_mib": torch.cuda.max_memory_allocated(policy.device) / 2**20 if on_cuda else None,
        "device": values["device"], "torch_threads": torch.get_num_threads(), "load_1min": os.getloadavg()[0],
    })
    return row


def run(settings: Settings) -> list[dict[str, Any]]:
    """Play every episode `out` does not hold yet (each row appended as it finishes), then
    write the summary and the table; returns this run's rows."""
    out = settings.out
    out.mkdir(parents=True, exist_ok=True)
    path = out / EPISODES_FILE
    rows, whole = read_episodes(path)
    if path.exists() and path.stat().st_size > whole:  # a torn last line: that episode plays again
        with open(path, "r+b") as file:
            file.truncate(whole)
    done = {tuple(row.get(f) for f in KEY_FIELDS): row for row in rows}
    keys = [settings.key(cell) for cell in settings.cells]
    pending = [cell for cell, key in zip(settings.cells, keys) if key not in done]
    if len(pending) < len(keys):
        print(f"{out}: {len(keys) - len(pending)} of {len(keys)} episodes already played, {len(pending)} to go",
              file=sys.stderr)
    try:
        with open(path, "a") as log:
            for cell in pending:
                row = play_cell(settings, cell)
                log.write(json.dumps(row) + "\n")
                log.flush()
                done[settings.key(cell)] = row
                print(f"density {cell.density:.0%} agents {cell.agents} map {cell.map}: makespan {row['makespan']}, "
                      f"{row['ISR']:.3f} at goal, {row['step_s']:.3f} s/step (model {row['model_s_per_step']:.3f}, "
                      f"rest {row['rest_s_per_step']:.3f})", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        finished = sum(key in done for key in keys)
        print(f"interrupted: {finished} of {len(keys)} episodes are in {path}; run the same command again to resume",
              file=sys.stderr)
        raise
    played = [done[key] for key in keys]
    summary = summarize(played, settings.values)
    text = format_table(summary)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "table.md", text)
    print(text)
    return played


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
    """Entry point of `training scale`: 0, 2 for bad input (nothing played), 130 on Ctrl-C."""
    try:
        settings = resolve_settings(args)
    except (EvaluationInputError, config.ConfigError) as error:
        fail("; ".join(line.strip() for line in str(error).splitlines() if line.strip()))
    try:
        run(settings)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    return 0
