"""The LightningModule: imitation loss over agent rows, AdamW with warm-up + cosine, metrics."""

from __future__ import annotations

import math
from typing import Any

import lightning as L
import torch
import torch.nn.functional as F
from lightning.pytorch.strategies import Strategy
from torchmetrics.classification import MulticlassAccuracy

from mapf.grid import ACTION_NAMES
from training.config import LossConfig, ModelConfig, OptimConfig
from training.model import NUM_ACTIONS, LCMAPF
from training.versions import CHECKPOINT_KEY


def warmup_cosine_lr(step: int, lr: float, min_lr: float, warmup_steps: int, decay_steps: int) -> float:
    """Learning rate at optimizer step `step`: linear warm-up, cosine to `min_lr`, then flat."""
    if step < warmup_steps:
        return lr * (step + 1) / (warmup_steps + 1)
    if step >= decay_steps:
        return min_lr
    progress = (step - warmup_steps) / (decay_steps - warmup_steps)
    return min_lr + 0.5 * (1.0 + math.cos(math.pi * progress)) * (lr - min_lr)


# Parameters that are vectors here but 2-D or more in the authors' code ((1, heads, 1, 1) and an
# Embedding(1, width)), so that their rule "decay every tensor of 2 or more dimensions" decays them.
AUTHORS_2D = ("lambdas", "initial_message")


def parameter_groups(model: torch.nn.Module, weight_decay: float, decay: str = "matrices") -> list[dict[str, Any]]:
    """Weight decay on matrices (linear weights, embeddings, learned query tables) only, or with
    `decay="all_2d"` also on AUTHORS_2D: every parameter but the norms' gains and biases."""
    def decayed(name: str, parameter: torch.nn.Parameter) -> bool:
        return parameter.ndim >= 2 or decay == "all_2d" and name.rsplit(".", 1)[-1] in AUTHORS_2D

    params = [(name, p) for name, p in model.named_parameters() if p.requires_grad]
    return [
        {"params": [p for name, p in params if decayed(name, p)], "weight_decay": weight_decay},
        {"params": [p for name, p in params if not decayed(name, p)], "weight_decay": 0.0},
    ]


def future_action_loss(logits: list[torch.Tensor], labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per head the mean cross-entropy over the rows whose label is known (-1: past the plan's
    end, or a relabelled row), as the authors' ignore_index=-1 (0 for a head with none), and
    whether the head had any known label (float 1 / 0)."""
    losses, known = [], []
    for head, head_logits in enumerate(logits):
        targets = labels[:, head]
        count = (targets >= 0).sum()
        total = F.cross_entropy(head_logits.float(), targets, ignore_index=-1, reduction="sum")
        losses.append(total / count.clamp(min=1))
        known.append((count > 0).float())
    return torch.stack(losses), torch.stack(known)


class _StepTally:
    """Loss and per-action hits summed over the micro-batches of one optimizer step (on device)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.loss_sum: torch.Tensor | float = 0.0
        self.hits: torch.Tensor | float = 0.0
        self.counts: torch.Tensor | float = 0.0

    def add(self, loss: torch.Tensor, logits: torch.Tensor, actions: torch.Tensor) -> None:
        rows = actions.numel()
        correct = (logits.argmax(dim=1) == actions).float()
        self.loss_sum = self.loss_sum + loss.detach().float() * rows
        self.hits = self.hits + torch.zeros(NUM_ACTIONS, device=actions.device).index_add_(0, actions, correct)
        self.counts = self.counts + torch.bincount(actions, minlength=NUM_ACTIONS).float()

    def sum_over_ranks(self, strategy: Strategy) -> None:
        """Replaces the tallies by their sums over all ranks (one collective; in one process
        nothing changes), so the metrics cover every agent row of the global step."""
        packed = strategy.reduce(torch.cat([self.loss_sum.reshape(1), self.hits, self.counts]), reduce_op="sum")
        self.loss_sum, self.hits, self.counts = packed[0], packed[1:1 + NUM_ACTIONS], packed[1 + NUM_ACTIONS:]

    def metrics(self, prefix: str) -> dict[str, torch.Tensor]:
        rows = self.counts.sum()
        values = {f"{prefix}/loss": self.loss_sum / rows, f"{prefix}/accuracy": self.hits.sum() / rows}
        for index, name in enumerate(ACTION_NAMES):
            # NaN when the step saw no such action: TensorBoard shows a gap, not a fake 0.
            values[f"{prefix}/accuracy_{name}"] = self.hits[index] / self.counts[index]
        return values


class LCMAPFModule(L.LightningModule):
    """Trains `LCMAPF` on collated batches `{obs, action, adj, sample_ptr}` (storage.collate)."""

    def __init__(self, model: ModelConfig, optim: OptimConfig, loss: LossConfig, *, threads: int | None = None,
                 compile: bool = False, metadata: dict[str, Any] | None = None) -> None:
        """`threads`: torch CPU threads (None: torch's); `compile`: torch.compile the network;
        `metadata`: what every checkpoint records (`training.versions.run_metadata`), its full
        config also the logged hyperparameters."""
        super().__init__()
        self.metadata = metadata or {}
        self.save_hyperparameters({"config": self.metadata.get("config", {})})
        self.optim, self.loss = optim, loss
        self.threads, self.compile_model = threads, compile
        self.model = LCMAPF(model)
        self.val_accuracy = MulticlassAccuracy(NUM_ACTIONS, average="micro")
        self.val_action_accuracy = MulticlassAccuracy(NUM_ACTIONS, average=None)
        self._tally = _StepTally()

    def setup(self, stage: str) -> None:
        # Here rather than before fit: Lightning's DDP launchers set their own thread count as
        # they start (unless OMP_NUM_THREADS is set), and another count changes the float results.
        if self.threads:
            torch.set_num_threads(self.threads)

    def configure_model(self) -> None:
        if self.compile_model:
            # In place, so parameter names (and checkpoints) stay those of the plain model; the
            # number of agent rows changes every batch, hence dynamic shapes.
            self.model.compile(dynamic=True)

    def forward(self, obs: torch.Tensor, adj: torch.Tensor, **options: Any) -> torch.Tensor:
        return self.model(obs, adj, **options)

    def _loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """The loss, and the logits of a_t after the last round (for the metrics)."""
        actions = batch["action"].long()
        per_round, features = self.model.communicate(self.model.encoder(batch["obs"].long()), batch["adj"])
        if self.loss.every_round:
            loss = torch.stack([F.cross_entropy(logits.float(), actions) for logits in per_round]).mean()
        else:
            loss = F.cross_entropy(per_round[-1].float(), actions)
        weights = self.loss.future_actions
        if len(weights) > 1:
            # The authors' multi-action loss, sum_h w_h CE_h / sum_h w_h over a_t, a_{t+1}, ...,
            # the sums over the heads with labels in this batch (a relabelled batch has none for
            # the future heads: its a_t loss keeps its scale).
            future, known = future_action_loss(self.model.future_logits(features), batch["future_action"].long())
            future_weights = future.new_tensor(weights[1:]) * known
            loss = (weights[0] * loss + (future * future_weights).sum()) / (weights[0] + future_weights.sum())
        return loss, per_round[-1]

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        loss, logits = self._loss(batch)
        self._tally.add(loss, logits, batch["action"].long())
        return loss

    def on_before_optimizer_step(self, optimizer: torch.optim.Optimizer) -> None:
        # Called once per optimizer step, after the last micro-batch's backward, before clipping.
        grads = [p.grad for p in self.parameters() if p.grad is not None]
        self._tally.sum_over_ranks(self.trainer.strategy)
        metrics = self._tally.metrics("train")
        metrics["train/grad_norm"] = torch.nn.utils.get_total_norm(grads)
        metrics["train/lr"] = torch.tensor(optimizer.param_groups[0]["lr"])
        self.log_dict(metrics, on_step=True, on_epoch=False)
        self._tally.reset()

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        loss, logits = self._loss(batch)
        actions = batch["action"].long()
        self.log("val/loss", loss, on_step=False, on_epoch=True, batch_size=actions.numel(), sync_dist=True)
        self.val_accuracy.update(logits, actions)
        self.val_action_accuracy.update(logits, actions)

    def on_validation_epoch_end(self) -> None:
        if self.val_accuracy.update_count == 0:
            return
        self.log("val/accuracy", self.val_accuracy.compute())
        for name, value in zip(ACTION_NAMES, self.val_action_accuracy.compute()):
            self.log(f"val/accuracy_{name}", value)
        self.val_accuracy.reset()
        self.val_action_accuracy.reset()

    def configure_optimizers(self) -> dict[str, Any]:
        optim = self.optim
        on_cuda = self.device.type == "cuda"
        optimizer = torch.optim.AdamW(parameter_groups(self.model, optim.weight_decay, optim.decay), lr=optim.lr,
                                      betas=tuple(optim.betas), fused=on_cuda)

        def factor(step: int) -> float:
            return warmup_cosine_lr(step, optim.lr, optim.min_lr, optim.warmup_steps, optim.decay_steps) / optim.lr

        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint[CHECKPOINT_KEY] = self.metadata
