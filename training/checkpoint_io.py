"""Atomic checkpoint files: Lightning's CheckpointIO plugin, so every checkpoint the trainer
writes (ModelCheckpoint's `step-*.ckpt` and `last.ckpt`, LastCheckpoint's `last.ckpt`) goes to
a temporary name in the same folder, is flushed to disk and renamed into place. A kill or a
full disk during the write leaves the file of the same name as it was, never a truncated one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO

from mapf import faults
from mapf.io_util import TMP_MARK, atomic_path

FAULT_POINT = "checkpoint"  # mapf.faults: tests kill or fill the disk during a checkpoint write


class AtomicCheckpointIO(TorchCheckpointIO):
    """TorchCheckpointIO whose save is a write to `.NAME.tmp-PID` + fsync + os.replace (loading
    and removing are TorchCheckpointIO's)."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: str | Path, storage_options: Any = None) -> None:
        if storage_options is not None:
            raise TypeError(f"{type(self).__name__} takes no storage_options")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # Temporaries of this name left by a killed writer: a checkpoint's size each, on a disk
        # that may be the reason it died.
        for stale in path.parent.glob(f".{path.name}{TMP_MARK}*"):
            stale.unlink(missing_ok=True)
        with atomic_path(path) as temporary, open(temporary, "wb") as file:
            torch.save(checkpoint, faults.writer(FAULT_POINT, file))
