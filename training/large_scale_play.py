"""The episodes of `training scale` (`training.large_scale`: its settings, command and tables):
the cells to play, the timed policy, one episode's row, and the run that resumes per episode.
Imported once the settings are resolved: it loads torch and the network."""

from __future__ import annotations

import hashlib
import json
import os
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

import mapf
from evaluation.episode import run_episode
# evaluation's own reader of an episodes log (whole lines only: a torn last line is no row)
from evaluation.outputs import read_episodes
from evaluation.runner import episode_seed
from evaluation.settings import EvaluationInputError
from evaluation.variants import checkpoint_problem
from mapf import config
from mapf.interrupts import Interrupted
from mapf.io_util import atomic_write_text
from training.large_scale import EPISODES_FILE, KEY_FIELDS, SUITE, format_table, summarize
from training.policy import ModelPolicy, Policy
from training.support import checkpoint_file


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
    counts. Raises ConfigError when the agents do not fit on a map."""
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
                    raise values.error("agents", f"{size}x{size} map with {density:.0%} obstacles: {error}") from None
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


def prepare(values: config.Values) -> Settings:
    """Every check of resolved settings that can fail (device, checkpoint, instances, --out),
    before any episode runs."""
    check_device(values)
    out = Path(values["out"])
    if out.exists() and not out.is_dir():
        raise values.error("out", f"{out} exists and is not a folder")
    try:
        read_episodes(out / EPISODES_FILE)  # a damaged file fails here, not after the first episode
    except EvaluationInputError as error:
        raise values.error("out", str(error)) from None
    checkpoint = checkpoint_file(values["checkpoint"]).resolve()
    if not checkpoint.is_file():
        raise values.error("checkpoint", f"{checkpoint}: checkpoint not found")
    torch.set_num_threads(values["threads"])
    try:
        policy = TimedPolicy.load(checkpoint, device=values["device"], bf16=values["bf16"],
                                  compile=values["compile"])
    except Exception as error:  # any failure to load means: not a usable checkpoint
        raise values.error("checkpoint", checkpoint_problem(str(checkpoint), error)) from None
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
        raise Interrupted(f"{sum(key in done for key in keys)} of {len(keys)} episodes are in {path}") from None
    played = [done[key] for key in keys]
    summary = summarize(played, settings.values)
    text = format_table(summary)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "table.md", text)
    print(text)
    return played
