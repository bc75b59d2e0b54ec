"""`training fit` that also records what every rank trained on, for the DDP tests:

    python ddp_record.py RECORD_DIR fit --config ... (the `training` command's arguments)

Lightning's DDP launcher starts the other ranks with this same command line, so each rank
writes RECORD_DIR/rank-<r>.json: per micro-batch, the optimizer step it counted towards, its
agent rows, its loss and a fingerprint of each sample (the SHA-1 of its observation bytes).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import lightning as L

import training.fitting
from training.cli import main


def fingerprint(obs: Any) -> str:
    return hashlib.sha1(obs.tobytes()).hexdigest()


class RecordBatches(L.Callback):
    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.batches: list[dict[str, Any]] = []

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        obs, ptr = batch["obs"].numpy(), batch["sample_ptr"].tolist()
        self.batches.append({"step": trainer.global_step, "rows": len(obs), "loss": float(outputs["loss"]),
                             "samples": [fingerprint(obs[a:b]) for a, b in zip(ptr, ptr[1:])]})

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / f"rank-{trainer.global_rank}.json").write_text(json.dumps(self.batches))


if __name__ == "__main__":
    folder, arguments = Path(sys.argv[1]), sys.argv[2:]
    build_trainer = training.fitting.build_trainer

    def recording_trainer(plan: training.fitting.FitPlan) -> L.Trainer:
        trainer = build_trainer(plan)
        trainer.callbacks.append(RecordBatches(folder))
        return trainer

    training.fitting.build_trainer = recording_trainer
    raise SystemExit(main(arguments))
