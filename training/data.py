"""The LightningDataModule over a dataset folder: train / val streams of the manifest's splits.

Resuming exactly: Lightning prefetches one batch ahead of training, so the loader has always
handed out one batch more than the model has seen. The training loader therefore attaches the
stream position after each batch to the batch itself, the DataModule reads it off when the
trainer takes the batch for a step (`on_before_batch_transfer`), and the loader's
`state_dict()` (which Lightning stores in every checkpoint) is that consumed position: under
DDP every rank's (StreamLoader gathers them), each rank resuming from its own.
"""

from __future__ import annotations

import signal
import sys
import warnings
from pathlib import Path
from typing import Any, Iterator

import lightning as L
import torch

from storage import MixedStream, ShardStream, StorageError, StreamLoader
from storage.manifest import load_all
from training.config import DataConfig

STREAM_STATE = "stream_state"  # batch key: the stream position once this batch is consumed


class TrainLoader(StreamLoader):
    """An endless training stream whose state is the position of the last consumed batch."""

    def __init__(self, stream: ShardStream, batch_size: int, num_workers: int, **kwargs: Any) -> None:
        super().__init__(stream, batch_size=batch_size, num_workers=num_workers, **kwargs)
        self._consumed: dict | None = None

    def __iter__(self) -> Iterator[dict[str, Any]]:
        for batch in super().__iter__():
            batch[STREAM_STATE] = self.stream.state_dict()
            yield batch

    def consumed(self, state: dict) -> None:
        self._consumed = state

    def rank_state_dict(self) -> dict:
        return self._consumed if self._consumed is not None else self.stream.state_dict()

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self._consumed = self.stream.state_dict()  # this rank's part of `state`


class ValidationLoader(StreamLoader):
    """The validation split from its start on every pass, so every validation sees the
    same (seeded) batches and the curves are comparable."""

    def __iter__(self) -> Iterator[dict[str, Any]]:
        self.stream.rewind()
        return super().__iter__()


def _ignore_stop_signals(worker_id: int) -> None:
    """DataLoader workers leave SIGTERM and Ctrl-C to the trainer: sent to the whole process
    group (a terminal, a cluster's job stop), they would otherwise kill the workers before the
    trainer stops on a step boundary (training.callbacks.LastCheckpoint). The workers still
    end with their loader, or with the trainer's process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def batch_shares(paths: list[str]) -> dict[str, float | None]:
    """Each dataset folder's share of every batch, from its manifest (`relabel.share`: pipeline
    relabel's), or None."""
    return {path: manifest.config.get("relabel", {}).get("share") for path, manifest in zip(paths, load_all(paths))}


def dataset_identity(path: str | Path | list[str]) -> tuple[str, int | list[int]]:
    """The dataset's manifest id (the hash of its generation config; several folders: their
    ids joined by '+') and shard schema version (several folders of different versions: the
    list of them, folder by folder)."""
    manifests = load_all(path if isinstance(path, list) else [path])
    versions = [m.schema_version for m in manifests]
    return "+".join(m.config_hash for m in manifests), versions[0] if len(set(versions)) == 1 else versions


class ShardDataModule(L.LightningDataModule):
    """Batches of `data.batch_size` samples from the dataset folder(s) `data.path`."""

    def __init__(self, data: DataConfig, seed: int, future_steps: int = 0) -> None:
        """future_steps: the expert's next actions to label every row with (`loss.future_actions`)."""
        super().__init__()
        self.data = data
        self.seed = seed
        self.future_steps = future_steps
        self.train_stream: ShardStream | MixedStream | None = None
        self.val_stream: ShardStream | None = None
        self._train_loader: TrainLoader | None = None

    def _stream(self, split: str, epochs: int | None, paths: Any = None, seed_offset: int = 0) -> ShardStream:
        return ShardStream(self.data.path if paths is None else paths, split=split, format=self.data.format,
                           shuffle_buffer=self.data.shuffle_buffer, seed=self.seed + seed_offset, epochs=epochs,
                           future_steps=self.future_steps)

    def setup(self, stage: str) -> None:
        if self.train_stream is None:
            self.train_stream = self._train_stream()

    def _train_stream(self) -> ShardStream | MixedStream:
        """The training split of every folder as one stream; but when some folders ask for a share
        of every batch (`pipeline relabel --share`, DDG) beside others that do not, those give
        that share of every batch and the others the rest (storage.MixedStream)."""
        paths = self.data.path if isinstance(self.data.path, list) else [self.data.path]
        shares = batch_shares(paths)
        mixed = [path for path in paths if shares[path] is not None]
        plain = [path for path in paths if shares[path] is None]
        if not mixed or not plain:
            return self._stream("train", epochs=None)
        share = shares[mixed[0]]
        if any(shares[path] != share for path in mixed):
            raise StorageError("the datasets ask for different shares of every batch ("
                               + ", ".join(f"{path}: {shares[path]:g}" for path in mixed) + "); give one share")
        print(f"training data: {', '.join(mixed)} at {share:.0%} of every batch, {', '.join(plain)} the rest",
              file=sys.stderr)
        return MixedStream(self._stream("train", None, plain), self._stream("train", None, mixed, 1), share)

    def _validation_stream(self) -> ShardStream | None:
        """The validation split, opened on first use (None when the data has none)."""
        if self.val_stream is None:
            try:
                self.val_stream = self._stream("val", epochs=1)
            except StorageError:
                warnings.warn(f"{self.data.path}: no validation shards; validation is skipped", stacklevel=2)
        return self.val_stream

    def _loader_options(self) -> dict[str, Any]:
        on_gpu = self.trainer is not None and self.trainer.strategy.root_device.type == "cuda"
        return {"batch_size": self.data.batch_size, "num_workers": self.data.num_workers,
                "pin_memory": on_gpu, "worker_init_fn": _ignore_stop_signals}

    def train_dataloader(self) -> TrainLoader:
        self._train_loader = TrainLoader(self.train_stream, **self._loader_options())
        return self._train_loader

    def val_dataloader(self) -> ValidationLoader | list:
        stream = self._validation_stream()
        return [] if stream is None else ValidationLoader(stream, **self._loader_options())

    def on_before_batch_transfer(self, batch: dict[str, Any], dataloader_idx: int) -> dict[str, Any]:
        state = batch.pop(STREAM_STATE, None)
        if state is not None and self._train_loader is not None:
            self._train_loader.consumed(state)
        return batch

    def transfer_batch_to_device(self, batch: dict[str, Any], device: torch.device, dataloader_idx: int) -> dict:
        return {key: value.to(device, non_blocking=True) for key, value in batch.items()}
