"""`training fit` as a library: `fit(...)` checks everything (`plan_fit`), then builds the
Lightning trainer from the settings and runs it (`run_fit`); it returns a `FitResult` or raises
`ConfigError` / `FitError` (bad input, before any work), `FitStopped` (a fault after training
began) or `mapf.interrupts.Interrupted` (stopped at once), and never exits the process."""

from __future__ import annotations

import errno
import logging
import sys
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger

from mapf.config import items
from mapf.interrupts import Interrupted
from mapf.io_util import output_folder_problem
from storage import ShardError, StorageError
from storage.manifest import load_all
from storage.reader import check_future_labels
from storage.shards import check_present
from training.callbacks import ClosedLoopSuccess, ConsoleProgress, LastCheckpoint, Throughput
from training.data import ShardDataModule, dataset_identity
from training.module import LCMAPFModule
from training.precision import resolve_precision
from training.checkpoint_io import AtomicCheckpointIO
from training.config import ClosedLoopConfig, FitConfig, load_settings
from training.runs import Examined, RunTarget, newest_checkpoint, resolve_run, version_dirs
from training.versions import (CHECKPOINT_KEY, IncompatibleCheckpoint, check_compatible, dataset_neighbours,
                               read_checkpoint, run_metadata)

# What must agree between a checkpoint and the run that resumes it (the rest of the config,
# e.g. max_steps or the learning rate, may change): formats, the network, the data stream.
RESUME_MUST_MATCH = ("tokenizer_version", "schema_version", "dataset_manifest_id", "config.model",
                     "config.data.num_workers", "config.seed")
INIT_MUST_MATCH = ("tokenizer_version", "config.model")  # fine-tuning: only the network's shape and inputs


class FitError(ValueError):
    """Something found before training starts (bad data folder, checkpoint); one-line message."""


class FitStopped(RuntimeError):
    """Training began and stopped on a fault (a damaged shard, a full disk); the checkpoints
    written before are whole. One line: what happened and how to continue."""


@dataclass(frozen=True)
class FitResult:
    checkpoint: Path  # the run's last.ckpt (or the reused finished run's final checkpoint)
    version_dir: Path
    steps: int  # the optimizer step that checkpoint holds
    finished: bool  # steps reached trainer.max_steps (False: stopped early by SIGTERM / Ctrl-C)


@dataclass(frozen=True)
class FitPlan:
    config: FitConfig
    target: RunTarget
    metadata: dict[str, Any]
    train_rows: int = 0  # agent rows of the training split(s)
    val_rows: int = 0
    # How a user continues a run stopped early (the console's last line): a command that runs
    # fits of its own (pipeline dagger) names itself instead.
    continue_hint: str = "the same command with --resume auto (it picks this unfinished run)"


def plan_fit(config: FitConfig, resume: str | None) -> FitPlan:
    """Every check that needs no training: the dataset opens, the run folder and the resume
    checkpoint are found, and that checkpoint is compatible."""
    data_path = config.data.path
    try:
        manifest_id, schema_version = dataset_identity(data_path)
        manifests = load_all(data_path if isinstance(data_path, list) else [data_path])
        check_present(manifests, config.data.format)
        if len(config.loss.future_actions) > 1:
            check_future_labels([Path(p) for p in items(data_path)], manifests, config.data.format)
        neighbours = dataset_neighbours(manifests)  # the network learns, and later plays, this observation
    except (StorageError, OSError) as error:
        raise FitError(f"dataset {' + '.join(data_path) if isinstance(data_path, list) else data_path}: {error}") from None
    problem = output_folder_problem(config.run_dir, "run_dir")
    if problem:
        raise FitError(problem)
    metadata = run_metadata(config.to_dict(), manifest_id, schema_version, neighbours)
    try:
        target = resolve_run(config.run_dir, config.name, resume, lambda path: _examine(path, metadata))
    except FileNotFoundError as error:
        raise FitError(str(error)) from None
    if target.resume_from is not None:
        _check_checkpoint(target.resume_from, metadata, RESUME_MUST_MATCH, "checkpoint")
    elif config.init_from is not None:
        _check_checkpoint(config.init_from, metadata, INIT_MUST_MATCH, "init_from")
    rows = {split: sum(int(m.totals["splits"][split]["agent_rows"]) for m in manifests) for split in ("train", "val")}
    return FitPlan(config, target, metadata, rows["train"], rows["val"])


def _examine(path: Path, metadata: dict[str, Any]) -> Examined:
    """A checkpoint's step (None: it does not load) and why `--resume auto` must not continue
    from it (None: it may): a finished run is never extended silently, and only a run of the
    same data and network is continued."""
    try:
        checkpoint = read_checkpoint(path)
    except IncompatibleCheckpoint as error:
        return None, str(error).split(": ", 1)[-1]
    step = int(checkpoint.get("global_step", 0))
    saved = checkpoint.get(CHECKPOINT_KEY)
    try:
        check_compatible(saved, metadata, str(path), RESUME_MUST_MATCH)
    except IncompatibleCheckpoint as error:
        return step, f"cannot be continued ({str(error).split(': ', 1)[-1]})"
    planned = saved["config"]["trainer"]["max_steps"]
    return step, f"{FINISHED} (step {step} of {planned})" if step >= planned else None


FINISHED = "finished"


def finished_run(plan: FitPlan) -> Path | None:
    """The final checkpoint of the newest finished run of this plan's name, data and network,
    if any (what `--resume auto` passes over: a loop that re-runs a stage uses it instead)."""
    for version_dir in version_dirs(plan.config.run_dir, plan.config.name):
        found, problem, _ = newest_checkpoint(version_dir / "checkpoints", lambda path: _examine(path, plan.metadata))
        if found is not None and (problem or "").startswith(FINISHED):
            return found
    return None


# The settings that shape the learning-rate curve: a resume may change them (e.g. --max-steps,
# which decay_steps follows by default), but not silently.
SCHEDULE = ("lr", "min_lr", "warmup_steps", "decay_steps")


def _check_checkpoint(path: str | Path, metadata: dict[str, Any], keys: tuple[str, ...], what: str) -> None:
    try:
        saved = read_checkpoint(path).get(CHECKPOINT_KEY)
        check_compatible(saved, metadata, f"{what} {path}", keys)
    except (IncompatibleCheckpoint, FileNotFoundError) as error:
        raise FitError(str(error)) from None
    if what == "checkpoint":
        then, now = saved["config"]["optim"], metadata["config"]["optim"]
        changed = [f"optim.{key} {then.get(key)} -> {now[key]}" for key in SCHEDULE if then.get(key) != now[key]]
        if changed:
            print(f"warning: resuming with another learning-rate schedule ({', '.join(changed)}): the run "
                  "continues on the new curve from its step", file=sys.stderr)


def closed_loop_instances(settings: ClosedLoopConfig) -> list[Any]:
    """The held-out instances of the periodic closed-loop check."""
    from evaluation.held_out import held_out_instances

    return held_out_instances(settings.map_type, count=settings.instances, agents=settings.agents, seed=settings.seed)


def build_trainer(plan: FitPlan) -> L.Trainer:
    config, target = plan.config, plan.target
    trainer, validation = config.trainer, config.validation
    accumulate = trainer.accumulate_grad_batches
    callbacks: list[L.Callback] = [
        ModelCheckpoint(dirpath=target.checkpoint_dir, filename="step-{step:08d}", auto_insert_metric_name=False,
                        every_n_train_steps=config.checkpoint.every_n_steps, save_top_k=-1, save_last=True,
                        enable_version_counter=False),  # LastCheckpoint writes last.ckpt too: overwrite, no last-v1
        LastCheckpoint(target.last_checkpoint, config.checkpoint.last_every_n_steps),
        Throughput(),
        ConsoleProgress(target.last_checkpoint, plan.train_rows, plan.continue_hint),
    ]
    closed_loop = config.closed_loop
    if closed_loop.every_n_steps:
        callbacks.append(ClosedLoopSuccess(closed_loop.every_n_steps, lambda: closed_loop_instances(closed_loop),
                                           sample=closed_loop.sample))
    if validation.every_n_steps and not plan.val_rows:
        print(f"note: {config.data.path} has no validation shards; validation is off", file=sys.stderr)
    if validation.every_n_steps and plan.val_rows:
        # Lightning counts validation intervals in micro-batches.
        schedule = {"val_check_interval": validation.every_n_steps * accumulate, "check_val_every_n_epoch": None,
                    "limit_val_batches": validation.batches}
    else:
        schedule = {"limit_val_batches": 0}
    return L.Trainer(
        max_steps=trainer.max_steps,
        max_epochs=-1,
        accumulate_grad_batches=accumulate,
        precision=resolve_precision(str(trainer.precision), trainer.accelerator),
        accelerator=trainer.accelerator,
        devices=trainer.devices,
        strategy=trainer.strategy,
        num_nodes=trainer.num_nodes,
        gradient_clip_val=trainer.gradient_clip_val,
        gradient_clip_algorithm="norm",
        logger=TensorBoardLogger(config.run_dir, name=config.name, version=target.version, default_hp_metric=False),
        callbacks=callbacks,
        plugins=[AtomicCheckpointIO()],
        log_every_n_steps=trainer.log_every_n_steps,
        num_sanity_val_steps=0,
        enable_progress_bar=False,  # ConsoleProgress: one bar over optimizer steps, with its total
        enable_model_summary=False,
        use_distributed_sampler=False,  # the stream splits shards across ranks itself
        **schedule,
    )


def quiet_lightning() -> None:
    """Keep Lightning's informational lines (accelerator report, advertisements, "max_steps
    reached"), one deprecation inside Lightning itself and its note that a resumed run's
    checkpoint folder is not empty off the console; its other warnings stay."""
    logging.getLogger("lightning.pytorch.utilities.rank_zero").setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", message=r"`isinstance\(treespec, LeafSpec\)` is deprecated")
    warnings.filterwarnings("ignore", message=r"Checkpoint directory .* exists and is not empty")


def run_fit(plan: FitPlan) -> L.Trainer:
    """Train (or continue) the planned run; returns the finished trainer."""
    config = plan.config
    quiet_lightning()
    torch.set_float32_matmul_precision("high")  # TF32 matmuls on GPUs that have them
    L.seed_everything(config.seed, workers=True, verbose=False)
    module = LCMAPFModule(config.model, config.optim, config.loss, threads=config.trainer.threads,
                          compile=config.trainer.compile, metadata=plan.metadata)
    if plan.target.resume_from is None and config.init_from is not None:
        from training.policy import model_from_checkpoint

        module.model.load_state_dict(model_from_checkpoint(config.init_from).state_dict())
    datamodule = ShardDataModule(config.data, config.seed, len(config.loss.future_actions) - 1)
    trainer = build_trainer(plan)
    try:
        trainer.fit(module, datamodule=datamodule, ckpt_path=plan.target.resume_from)
    except SystemExit:
        # Lightning ends a Ctrl-C or SIGTERM inside fit (before the run's own handler takes over
        # at the first step, or a second Ctrl-C) with sys.exit(1), the other ranks stopped.
        if not trainer.interrupted:
            raise
        raise Interrupted(f"training fit of {plan.target.version_dir} before its next checkpoint "
                          f"(continue: {plan.continue_hint})") from None
    return trainer


def fit(config: FitConfig | str | Path | None = None, *, overrides: Iterable[str] = (),
        data: str | list[str] | None = None, run_dir: str | Path | None = None, max_steps: int | str | None = None,
        init_from: str | Path | None = None, resume: str | None = None, reuse_finished: bool = False,
        continue_hint: str | None = None) -> FitResult:
    """Train LC-MAPF: `training fit` as a function.

    `config`: a YAML file, or settings already resolved (None: the defaults); `overrides` are
    `--set`'s `key=value`s and the keywords its flags, both applied on top. `resume`: None (a new
    version), "auto" or a checkpoint path, as `--resume`. `reuse_finished`: the newest finished
    run of this name, data and network is the result instead of a new one (a loop re-running a
    stage). `continue_hint`: how the caller's user continues a run stopped early (default: the
    `training fit` command's). Prints the run folder, then Lightning's and the run's lines."""
    flags = {flag: str(value) if isinstance(value, Path) else value for flag, value in
             {"data": data, "run_dir": run_dir, "max_steps": max_steps, "init_from": init_from}.items()}
    if isinstance(config, FitConfig):
        settings = load_settings(None, overrides, flags, mapping=config.to_dict())
    else:
        settings = load_settings(config, overrides, flags)
    plan = plan_fit(settings, resume)
    if continue_hint is not None:
        plan = replace(plan, continue_hint=continue_hint)
    target = plan.target
    if reuse_finished and target.resume_from is None and (done := finished_run(plan)) is not None:
        print(f"run folder: {done.parent.parent} (finished earlier: {done.name})")
        return FitResult(done, done.parent.parent, int(read_checkpoint(done)["global_step"]), True)
    print(_run_folder_line(target))
    steps = _train(plan).global_step
    return FitResult(target.last_checkpoint, target.version_dir, steps, steps >= settings.trainer.max_steps)


def _train(plan: FitPlan) -> L.Trainer:
    """`run_fit`, with the faults that stop training once it began raised as `FitStopped`."""
    try:
        return run_fit(plan)
    except ShardError as error:
        # A shard damaged after it was written (its checksum, checked as it is read): stop rather
        # than train on it. In a loader worker torch re-raises it with the worker's traceback
        # before the message, so the message is the last line.
        message = str(error).strip().splitlines()[-1].split("ShardError: ", 1)[-1]
        raise FitStopped(f"{message}; training stopped, the checkpoints written before are whole: repair or "
                         "regenerate the shard (a re-run of its `pipeline generate` command remakes it), then run "
                         f"{plan.continue_hint}") from None
    except OSError as error:
        if error.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        # Checkpoints are atomic (training.checkpoint_io): the one being written is dropped whole.
        raise FitStopped(f"{error}; training stopped, the checkpoints written before are whole: free space and "
                         f"run {plan.continue_hint}") from None


def _run_folder_line(target: RunTarget) -> str:
    if target.resume_from:
        return (f"run folder: {target.version_dir} (resuming from {target.resume_from}"
                + (f": {target.reason})" if target.reason else ")"))
    return f"run folder: {target.version_dir} (new run" + (f"; --resume auto: {target.reason})" if target.reason else ")")
