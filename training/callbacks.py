"""Trainer callbacks: throughput, last checkpoint (also on SIGTERM / Ctrl-C), closed-loop check,
and what the console shows of a run."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable

import lightning as L
import torch
from tqdm import tqdm

from evaluation.held_out import success_rate
from training.policy import ModelPolicy, Policy
from training.versions import neighbours_of


class Throughput(L.Callback):
    """Logs agent rows/s and samples/s of all ranks together, and seconds per optimizer step."""

    def __init__(self) -> None:
        self._rows = self._samples = 0
        self._since: float | None = None

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        if self._since is None:
            self._since = time.perf_counter()
        self._rows += batch["obs"].shape[0]
        self._samples += batch["sample_ptr"].shape[0] - 1

    def on_before_optimizer_step(self, trainer: L.Trainer, pl_module: L.LightningModule,
                                 optimizer: torch.optim.Optimizer) -> None:
        now = time.perf_counter()
        elapsed = max(now - self._since, 1e-9)
        # The ranks step together (the gradient all-reduce), so this rank's time is the step's.
        counts = torch.tensor([self._rows, self._samples], device=pl_module.device)
        rows, samples = trainer.strategy.reduce(counts, reduce_op="sum")
        pl_module.log_dict({
            "perf/agent_rows_per_s": rows / elapsed,
            "perf/samples_per_s": samples / elapsed,
            "perf/step_time_s": elapsed,
        }, on_step=True, on_epoch=False)
        self._rows = self._samples = 0
        self._since = now


class _OnOptimizerStep(L.Callback):
    """Calls `after_optimizer_step(trainer, pl_module)` once per optimizer step (at the
    first batch end that sees a new `global_step`, whatever the accumulation or epoch layout)."""

    _seen_step = -1

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._seen_step = trainer.global_step

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        if trainer.global_step != self._seen_step:
            self._seen_step = trainer.global_step
            self.after_optimizer_step(trainer, pl_module)

    def after_optimizer_step(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        raise NotImplementedError


class LastCheckpoint(_OnOptimizerStep):
    """Writes `last_path` every `every_n_steps` optimizer steps (0: never on its own), when
    training ends, and on SIGTERM or a first Ctrl-C: then the current optimizer step is
    finished, the checkpoint saved and training stopped.

    Lightning's own SIGTERM handling stops after any micro-batch, in the middle of gradient
    accumulation; here the checkpoint is always taken on an optimizer-step boundary, so a
    resumed run repeats nothing and skips nothing. A second Ctrl-C interrupts at once.
    """

    def __init__(self, last_path: Path, every_n_steps: int = 0) -> None:
        self.last_path = last_path
        self.every_n_steps = every_n_steps
        self.requested: str | None = None
        self._previous: dict[int, Any] = {}
        self._saved_step = -1

    def _save(self, trainer: L.Trainer) -> None:
        if self._saved_step != trainer.global_step:
            trainer.save_checkpoint(self.last_path, weights_only=False)
            self._saved_step = trainer.global_step

    def _request(self, signum: int, _frame: Any) -> None:
        if signum == signal.SIGINT and self.requested is not None:
            raise KeyboardInterrupt
        self.requested = signal.Signals(signum).name

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        super().on_train_start(trainer, pl_module)
        # Installed after Lightning registered its handlers, so they are replaced, not chained.
        for signum in (signal.SIGTERM, signal.SIGINT):
            try:
                self._previous[signum] = signal.signal(signum, self._request)
            except ValueError:  # not the main thread (e.g. some launchers): keep Lightning's
                pass

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._restore()
        self._save(trainer)

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        self._restore()

    def _restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def after_optimizer_step(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        stop = trainer.strategy.reduce_boolean_decision(self.requested is not None, all=False)
        if stop:
            self._save(trainer)
            if trainer.is_global_zero:
                tqdm.write(f"{self.requested or 'stop'} received: saved {self.last_path} at step {trainer.global_step}",
                           file=sys.stderr)
            trainer.should_stop = True
        elif self.every_n_steps and trainer.global_step % self.every_n_steps == 0:
            self._save(trainer)


class ClosedLoopSuccess(_OnOptimizerStep):
    """Every `every_n_steps` optimizer steps: the closed-loop success rate of the model being
    trained on a few held-out instances (`evaluation.held_out`), logged under `closed_loop/`
    as `success_rate`, or `success_rate_sampled` with `sample` (agents draw their actions
    instead of taking the likeliest). `make_instances()` is called once, on first use."""

    def __init__(self, every_n_steps: int, make_instances: Callable[[], list[Any]], sample: bool = False) -> None:
        self.every_n_steps = every_n_steps
        self.make_instances = make_instances
        self.sample = sample
        self._instances: list[Any] | None = None

    def after_optimizer_step(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        step = trainer.global_step
        if step % self.every_n_steps != 0 or not trainer.is_global_zero:
            return
        if self._instances is None:
            self._instances = self.make_instances()
        was_training = pl_module.training
        pl_module.eval()
        with torch.no_grad():
            policy = Policy(pl_module.model, device=pl_module.device, neighbours=neighbours_of(pl_module.metadata))
            player = ModelPolicy(policy, sample=self.sample)
            rate = success_rate(player, self._instances)
        pl_module.train(was_training)
        if trainer.logger is not None:
            name = "success_rate_sampled" if self.sample else "success_rate"
            trainer.logger.log_metrics({f"closed_loop/{name}": float(rate)}, step=step)


class ConsoleProgress(_OnOptimizerStep):
    """What the console shows of a run (global rank 0 only): one bar over optimizer steps with
    its total and ETA (from the resumed step on), the latest loss and rows/s beside it, and a
    closing summary: where the run stopped, the last train and validation figures, the
    checkpoint, and how to continue a run that was stopped early."""

    def __init__(self, last_checkpoint: Path, train_rows: int,
                 continue_hint: str = "the same command with --resume auto") -> None:
        self.last_checkpoint = last_checkpoint
        self.train_rows = train_rows  # agent rows of the training split, for the start line
        self.continue_hint = continue_hint
        self._bar: tqdm | None = None
        self._started = 0.0
        self._first_step = 0

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        super().on_train_start(trainer, pl_module)
        if not trainer.is_global_zero:
            return
        self._started, self._first_step = time.monotonic(), trainer.global_step
        parameters = sum(p.numel() for p in pl_module.parameters())
        passes = pl_module.model.config.rounds  # the paper's R
        print(f"training {parameters:,} parameters ({passes} decoder pass{'es' if passes > 1 else ''}: R = {passes}) "
              f"on {self.train_rows:,} agent rows, steps {trainer.global_step:,} -> {trainer.max_steps:,}",
              file=sys.stderr)
        self._bar = tqdm(total=trainer.max_steps, initial=trainer.global_step, desc="steps", unit="step",
                         dynamic_ncols=True, file=sys.stderr)

    def after_optimizer_step(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._bar is None:
            return
        metrics = trainer.callback_metrics
        shown = {"loss": "train/loss", "acc": "train/accuracy", "rows/s": "perf/agent_rows_per_s"}
        self._bar.set_postfix({k: f"{float(metrics[v]):.3g}" for k, v in shown.items() if v in metrics}, refresh=False)
        self._bar.update(trainer.global_step - self._bar.n)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._bar is None:
            return
        self._bar.close()
        self._bar = None
        print(self.summary(trainer), file=sys.stderr)

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        if self._bar is not None:  # closed now, so its last redraw does not follow the error line
            self._bar.close()
            self._bar = None

    def summary(self, trainer: L.Trainer) -> str:
        step, total = trainer.global_step, trainer.max_steps
        minutes = (time.monotonic() - self._started) / 60
        done = step >= total
        lines = [f"{'finished' if done else 'stopped'} at step {step:,} of {total:,} "
                 f"({step - self._first_step:,} steps in {minutes:.1f} min)"]
        metrics = trainer.callback_metrics
        figures = [f"{name} {float(metrics[key]):.4g}" for name, key in (
            ("train loss", "train/loss"), ("train accuracy", "train/accuracy"), ("val loss", "val/loss"),
            ("val accuracy", "val/accuracy"), ("agent rows/s", "perf/agent_rows_per_s")) if key in metrics]
        if figures:
            lines.append("  " + ", ".join(figures))
        lines.append(f"  checkpoint: {self.last_checkpoint}")
        if not done:
            lines.append(f"  continue: {self.continue_hint}")
        return "\n".join(lines)
