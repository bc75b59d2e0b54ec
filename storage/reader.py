"""Readers: random access (open_dataset), a resumable torch stream (ShardStream) and collate.

How ShardStream orders an epoch (the same for both formats, so they give identical batches):
1. Every shard of the split is cut into blocks of `block_samples` consecutive samples (by
   default 2048, fewer on datasets too small to give each consumer 4 blocks).
2. The blocks are permuted with (seed, epoch); consumer c of C = world_size x num_workers
   (c = rank * num_workers + worker) takes blocks c, c + C, c + 2C, ...
3. A consumer groups its blocks, in order, into windows of at least `shuffle_buffer`
   samples, loads one window at a time and yields its samples in a permutation drawn from
   (seed, epoch, consumer, window).
A consumer's position is therefore just (epoch, samples yielded in that epoch): resuming
recomputes the plan, loads the window holding the position and skips into it; nothing is
replayed. Every sample of the split is yielded exactly once per epoch across all consumers.

Resuming with DataLoader workers: DataLoader worker w plays stream role (w + first_role) mod
W, and each sample carries its cursor (role, epoch, count). StreamLoader reads the cursor off
every batch it hands out, so the main process knows exactly how far each role has been
consumed (prefetched batches do not count) and which role the DataLoader would ask next; a
resumed loader gives its worker 0 that role, so the batches continue in the same order. Use
StreamLoader (a torch DataLoader) when num_workers > 0; with num_workers = 0 any DataLoader
works, since the stream then runs in the main process and tracks itself.

With DDP the ranks read blocks of different sizes, so after their first epoch boundary they
stand at different positions: a state_dict() is one rank's. StreamLoader.state_dict() gathers
every rank's ({"ranks": [state of rank 0, ..., rank W-1]}) and load_state_dict() hands each
rank its own. Resumed by another number of ranks, the saved positions cannot be split among
them: every rank starts the first epoch nobody had begun, in the new plan (with a warning).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from storage import schema
from storage.manifest import Manifest, load_all
from storage.schema import StorageError
from storage.shards import Block, ShardError, ZarrShard, check_readable, open_shard

STATE_VERSION = 1
DEFAULT_BLOCK_SAMPLES = 2048


class Dataset:
    """A dataset folder opened for random access to its samples (zarr format)."""

    def __init__(self, path: str | os.PathLike):
        self.dir = Path(path)
        self.manifest = Manifest.load(self.dir)
        self.shards = self.manifest.shards
        self.num_samples = sum(entry["samples"] for entry in self.shards)
        self.num_agent_rows = sum(entry["agent_rows"] for entry in self.shards)
        self._starts = np.cumsum([0] + [entry["samples"] for entry in self.shards])
        self._open: dict[int, ZarrShard] = {}

    def __len__(self) -> int:
        return self.num_samples

    def shard(self, index_or_name: int | str) -> ZarrShard:
        index = index_or_name if isinstance(index_or_name, int) else next(
            (i for i, e in enumerate(self.shards) if e["name"] == index_or_name), None)
        if index is None:
            raise StorageError(f"{self.dir}: no shard named {index_or_name!r}")
        if index not in self._open:
            self._open[index] = ZarrShard(self.dir, self.shards[index])
        return self._open[index]

    def __getitem__(self, index: int) -> dict[str, Any]:
        """Sample `index` (over all shards in manifest order): its rows and provenance."""
        if not -self.num_samples <= index < self.num_samples:
            raise IndexError(f"sample {index} out of range ({self.num_samples} samples)")
        index %= self.num_samples
        shard_index = int(np.searchsorted(self._starts, index, side="right")) - 1
        local = index - int(self._starts[shard_index])
        shard = self.shard(shard_index)
        block = shard.read(local, local + 1)
        instance = int(shard.sample_instance[local])
        return {"obs": block.obs, "action": block.action, "adj": block.adj,
                "shard": shard.name, "sample": local, "t": int(shard.sample_t[local]),
                "instance_index": instance, "instance": shard.instances[instance]}


def open_dataset(path: str | os.PathLike) -> Dataset:
    return Dataset(path)


def collate(samples: list[dict]) -> dict[str, torch.Tensor]:
    """B samples -> agent rows of the batch: obs uint8 [R,256], action int64 [R],
    adj int64 [R,13] re-indexed to batch rows (-1 kept), sample_ptr int64 [B+1]; and when the
    samples have them (ShardStream(future_steps=K)), future_action int8 [R,K]."""
    return unpack_batch(*pack_batch(samples))


def pack_batch(samples: list[dict]) -> tuple[torch.Tensor, int, int, int]:
    """The collated batch in ONE byte buffer (int64 parts first, 8-byte aligned): a worker
    hands one shared-memory tensor to the main process instead of four, half the cost.
    Returns (buffer, rows, samples, future steps)."""
    batch = len(samples)
    future = samples[0]["future_action"].shape[1] if "future_action" in samples[0] else 0
    counts = np.fromiter((len(s["action"]) for s in samples), dtype=np.int64, count=batch)
    rows = int(counts.sum())
    buffer = torch.empty(int(_ends(rows, batch, future)[-1]), dtype=torch.uint8)
    parts = _views(buffer.numpy(), rows, batch, future)
    np.cumsum(counts, out=parts["sample_ptr"][1:])
    parts["sample_ptr"][0] = 0
    np.concatenate([s["action"] for s in samples], out=parts["action"], casting="unsafe")
    np.concatenate([s["obs"] for s in samples], out=parts["obs"])
    if future:
        np.concatenate([s["future_action"] for s in samples], out=parts["future_action"])
    adj = parts["adj"]
    np.concatenate([s["adj"] for s in samples], out=adj, casting="unsafe")
    offsets = np.repeat(parts["sample_ptr"][:-1], counts)[:, None]
    np.add(adj, offsets, out=adj, where=adj >= 0)
    return buffer, rows, batch, future


def unpack_batch(buffer: torch.Tensor, rows: int, batch: int, future: int = 0) -> dict[str, torch.Tensor]:
    """Views of a pack_batch buffer as the collate dict (no copy)."""
    return {name: torch.from_numpy(view)
            for name, view in _views(buffer.numpy(), rows, batch, future).items()}


def _ends(rows: int, batch: int, future: int) -> np.ndarray:
    """Byte offsets of action, adj, sample_ptr, obs and future_action in a packed batch; the
    last is its size."""
    return np.cumsum([0, 8 * rows, 8 * rows * schema.NUM_SLOTS, 8 * (batch + 1),
                      rows * schema.NUM_TOKENS, rows * future])


def _views(buffer: np.ndarray, rows: int, batch: int, future: int) -> dict[str, np.ndarray]:
    ends = _ends(rows, batch, future)
    views = {"obs": buffer[ends[3]:ends[4]].reshape(rows, schema.NUM_TOKENS),
             "action": buffer[ends[0]:ends[1]].view(np.int64),
             "adj": buffer[ends[1]:ends[2]].view(np.int64).reshape(rows, schema.NUM_SLOTS),
             "sample_ptr": buffer[ends[2]:ends[3]].view(np.int64)}
    if future:
        views["future_action"] = buffer[ends[4]:ends[5]].view(np.int8).reshape(rows, future)
    return views


def _pack_with_cursor(samples: list[dict]) -> tuple[tuple[torch.Tensor, int, int], tuple]:
    return pack_batch(samples), samples[-1]["cursor"]


def _world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def check_future_labels(roots: list[Path], manifests: list[Manifest], format: str) -> None:
    """StorageError unless every folder can give future action labels: they come from the
    stored plans, so schema-v2 zarr shards."""
    for root, manifest in zip(roots, manifests):
        if manifest.schema_version != schema.PLANS_VERSION or format != "zarr":
            raise StorageError(f"{root}: future action labels come from the stored plans, which schema-v"
                               f"{schema.PLANS_VERSION} zarr shards have; this is v{manifest.schema_version} {format} "
                               f"(regenerate with `pipeline generate --set schema={schema.PLANS_VERSION}`)")


class ShardStream(IterableDataset):
    """Samples {"obs", "action", "adj", "cursor"} of one split, shuffled and resumable.

    path: a dataset folder, or a list of them read as one (their shards in the order given,
    e.g. expert data plus rounds of `pipeline relabel`: DAgger's aggregated dataset); each keeps
    its own split.
    split: "train", "val" (stable, by shard name: see Manifest) or "all".
    format: "zarr" or "webdataset"; both give the same sequence.
    epochs: epochs per iteration (None: endless, the usual choice for step-based training).
    rank / world_size: default to torch.distributed's when initialised, else 0 / 1.
    skip_broken: a shard that fails to open or decode is skipped with a warning (counted in
    .broken) instead of raising ShardError.
    future_steps: K > 0 adds "future_action" int8 [rows, K], the expert's actions a_{t+1..t+K}
        (the authors' multi-action loss): the plan's moves in a folder whose labels are its moves
        (Manifest.labels_are_moves), -1 past the plan's end and in relabelled folders. Needs
        schema-v2 zarr shards (v1 stores no plans).
    """

    def __init__(self, path: str | os.PathLike | list[str | os.PathLike], split: str = "train", format: str = "zarr",
                 shuffle_buffer: int = 4096, seed: int = 0, *, shuffle: bool = True,
                 epochs: int | None = 1, block_samples: int | None = None,
                 rank: int | None = None, world_size: int | None = None,
                 skip_broken: bool = False, future_steps: int = 0):
        super().__init__()
        self.roots = [Path(p) for p in (path if isinstance(path, (list, tuple)) else [path])]
        if not self.roots:
            raise StorageError("a stream needs at least one dataset folder")
        self.name = " + ".join(map(str, self.roots))  # names the stream in messages
        self.format = format
        self.split = split
        self.seed = int(seed)
        self.shuffle = shuffle
        self.shuffle_buffer = max(1, int(shuffle_buffer))
        self.block_samples = block_samples
        self.epochs = epochs
        self.skip_broken = skip_broken
        self._rank, self._world_size = rank, world_size
        if (rank is None) != (world_size is None):
            raise StorageError("give both rank and world_size, or neither")
        if world_size is not None and not 0 <= rank < world_size:
            raise StorageError(f"rank {rank} not in 0..{world_size - 1}")
        if block_samples is not None and block_samples < 1:
            raise StorageError(f"block_samples must be positive, got {block_samples}")
        if epochs is not None and epochs < 1:
            raise StorageError(f"epochs must be positive or None, got {epochs}")
        manifests = load_all(self.roots)
        self.future_steps = int(future_steps)
        if self.future_steps:
            check_future_labels(self.roots, manifests, format)
        self._labels_are_moves: list[bool] = []  # of each shard's folder
        self.broken: list[tuple[str, str]] = []
        self.shards: list[dict] = []
        self._shard_roots: list[Path] = []  # the dataset folder of each shard
        # Only the checks that need no open here (storage.shards.check_readable): a zarr open
        # costs ~20 ms of CPU, and each consumer opens the shards it reads anyway.
        for root, manifest in zip(self.roots, manifests):
            for entry in manifest.shards_of(split):
                try:
                    check_readable(root, entry, format)
                except ShardError as error:
                    self._broken(entry["name"], error)
                    continue
                if entry["samples"]:
                    self.shards.append(entry)
                    self._shard_roots.append(root)
                    self._labels_are_moves.append(manifest.labels_are_moves)
        if not self.shards:
            raise StorageError(f"{self.name}: no readable samples in split {split!r} "
                               f"(format {format}, {len(self.broken)} broken shards)")
        self.num_samples = sum(entry["samples"] for entry in self.shards)
        self.rewind()
        self.tracked_by_loader = False

    def _broken(self, name: str, error: Exception) -> None:
        if not self.skip_broken:
            raise error
        self.broken.append((name, str(error)))
        warnings.warn(f"skipping broken shard ({len(self.broken)} so far): {error}",
                      stacklevel=3)

    # -- the plan ------------------------------------------------------------------------

    def world(self) -> tuple[int, int]:
        return (self._rank, self._world_size) if self._world_size is not None else _world()

    def pin_world(self) -> None:
        """Fixes rank and world size now (in the main process), for workers to inherit."""
        self._rank, self._world_size = self.world()

    def blocks(self, consumers: int) -> list[tuple[int, int, int]]:
        """All blocks (shard, s0, s1) of the split for this many consumers."""
        size = self.block_samples or min(DEFAULT_BLOCK_SAMPLES,
                                         max(1, self.num_samples // (4 * consumers)))
        return [(shard, s0, min(s0 + size, entry["samples"]))
                for shard, entry in enumerate(self.shards)
                for s0 in range(0, entry["samples"], size)]

    def consumer_plan(self, epoch: int, consumer: int, consumers: int) -> list[tuple[int, int, int]]:
        """The blocks (shard, s0, s1) that one consumer reads in one epoch, in order."""
        blocks = self.blocks(consumers)
        order = np.arange(len(blocks))
        if self.shuffle:
            order = np.random.default_rng([self.seed, epoch]).permutation(len(blocks))
        return [blocks[i] for i in order[consumer::consumers]]

    def _windows(self, plan: list[tuple[int, int, int]]) -> list[list[tuple[int, int, int]]]:
        windows, current, size = [], [], 0
        for block in plan:
            current.append(block)
            size += block[2] - block[1]
            if size >= self.shuffle_buffer or not self.shuffle:
                windows.append(current)
                current, size = [], 0
        if current:
            windows.append(current)
        return windows

    # -- iteration -----------------------------------------------------------------------

    def __iter__(self) -> Iterator[dict[str, Any]]:
        """This consumer's samples; its cursor (role, epoch, count) rides along with each."""
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
        worker = (worker + self._first_role) % workers  # the stream role this worker plays
        rank, world_size = self.world()
        if info is not None and not self.tracked_by_loader and info.id == 0:
            warnings.warn("ShardStream runs in DataLoader workers without StreamLoader: its "
                          "state_dict() will not follow the workers; use storage.StreamLoader",
                          stacklevel=2)
        self._check_layout(world_size, workers)
        consumer, consumers = rank * workers + worker, world_size * workers
        if self.epochs is None and len(self.blocks(consumers)) < consumers:
            raise StorageError(
                f"{self.name}: {len(self.blocks(consumers))} blocks for {consumers} consumers "
                "(ranks x workers): an endless stream would leave some with nothing to read; "
                "use a smaller block_samples or fewer workers")
        epoch, done = self._cursors.get(worker, (self._start_epoch, 0))
        plan = self.consumer_plan(epoch, consumer, consumers)
        if done >= sum(s1 - s0 for _, s0, s1 in plan):  # saved at the very end of an epoch
            epoch, done = epoch + 1, 0
            plan = self.consumer_plan(epoch, consumer, consumers)
        last_epoch = None if self.epochs is None else epoch + self.epochs
        readers: dict[int, Any] = {}
        while last_epoch is None or epoch < last_epoch:
            offset = 0  # planned samples of this epoch before the current window
            for index, window in enumerate(self._windows(plan)):
                size = sum(s1 - s0 for _, s0, s1 in window)
                if done >= offset + size:
                    offset += size
                    continue
                blocks = self._load(window, readers)
                # per window sample (in read order): its block and its rows there
                owner = np.repeat(np.arange(len(blocks)), [b.num_samples for b in blocks])
                starts = np.concatenate([[0]] + [b.sample_ptr[:-1] for b in blocks])[1:]
                ends = np.concatenate([[0]] + [b.sample_ptr[1:] for b in blocks])[1:]
                order = np.arange(len(owner))
                if self.shuffle:
                    order = np.random.default_rng(
                        [self.seed, epoch, consumer, index]).permutation(len(owner))
                owner, starts, ends = owner[order].tolist(), starts[order].tolist(), ends[order].tolist()
                for j in range(done - offset, len(owner)):
                    done = offset + j + 1
                    self._cursors[worker] = (epoch, done)
                    block, rows = blocks[owner[j]], slice(starts[j], ends[j])
                    sample = {"obs": block.obs[rows], "action": block.action[rows],
                              "adj": block.adj[rows], "cursor": (worker, epoch, done)}
                    if block.future is not None:
                        sample["future_action"] = block.future[rows]
                    yield sample
                offset += size  # a broken block's samples count as passed
                done = offset
            epoch, done = epoch + 1, 0
            self._cursors[worker] = (epoch, 0)
            plan = self.consumer_plan(epoch, consumer, consumers)

    def _load(self, window: list[tuple[int, int, int]], readers: dict) -> list[Block]:
        """One window's blocks; broken ones dropped (and reported) when skip_broken."""
        blocks = []
        for shard, s0, s1 in window:
            try:
                if shard not in readers:
                    readers[shard] = open_shard(self._shard_roots[shard], self.shards[shard], self.format)
                if self.future_steps:  # negative: the same labels, all unknown
                    future = self.future_steps if self._labels_are_moves[shard] else -self.future_steps
                    blocks.append(readers[shard].read(s0, s1, future))
                else:
                    blocks.append(readers[shard].read(s0, s1))
            except ShardError as error:
                self._broken(self.shards[shard]["name"], error)
        return blocks

    # -- position ------------------------------------------------------------------------

    def _check_layout(self, world_size: int, workers: int) -> None:
        if self._layout is not None and self._layout != (world_size, workers):
            raise StorageError(
                f"{self.name}: stream state was saved with world_size x workers = "
                f"{self._layout[0]} x {self._layout[1]}, now {world_size} x {workers}; resume "
                "with the same layout")
        self._layout = (world_size, workers)

    def advance(self, cursor: tuple[int, int, int], workers: int) -> None:
        """Records a batch handed out whose last sample had `cursor` (role, epoch, count).

        The DataLoader asks its workers in turn, so the next batch would have come from the
        next role: a resumed loader's worker 0 takes that role, keeping the interleaving.
        """
        role, epoch, done = (int(v) for v in cursor)
        self._cursors[role] = (epoch, done)
        self._first_role = (role + 1) % workers

    def rewind(self) -> None:
        """Back to the start of epoch 0, whatever was read or loaded (a new pass over the split)."""
        self._cursors: dict[int, tuple[int, int]] = {}  # worker -> (epoch, samples consumed)
        self._start_epoch = 0  # of a worker with no cursor yet (past 0 after a re-plan)
        self._layout: tuple[int, int] | None = None  # (world_size, num_workers) of the cursors
        self._first_role = 0  # role of DataLoader worker 0: the role the loader asks next

    def state_dict(self) -> dict:
        """Where this rank's stream stands: per worker, (epoch, samples consumed)."""
        return {"version": STATE_VERSION, "seed": self.seed, "split": self.split,
                "num_samples": self.num_samples, "layout": self._layout,
                "first_role": self._first_role, "start_epoch": self._start_epoch,
                "cursors": {str(w): list(c) for w, c in sorted(self._cursors.items())}}

    def load_state_dict(self, state: dict) -> None:
        """Resumes from a state_dict(), or from every rank's {"ranks": [...]}: this rank takes
        its own. Saved by another number of ranks (a one-rank state counts as one), the
        positions cannot be split among the ranks now: every rank re-plans from the first
        epoch that none had begun, so the data order changes (a warning says so)."""
        ranks = state["ranks"] if "ranks" in state else [state]
        for saved in ranks:
            self._check_state(saved)
        rank, world_size = self.world()
        if len(ranks) == world_size:
            own = ranks[rank]
            self._layout = tuple(own["layout"]) if own.get("layout") else None
            self._cursors = {int(w): (int(c[0]), int(c[1])) for w, c in own["cursors"].items()}
            self._first_role = int(own["first_role"])
            self._start_epoch = int(own.get("start_epoch", 0))
            return
        epoch = max(map(_first_unread_epoch, ranks))
        if rank == 0:  # one warning per run
            warnings.warn(f"{self.name}: stream state saved by {len(ranks)} rank(s), resumed by "
                          f"{world_size}: the data order changes, every rank starts epoch "
                          f"{epoch} afresh", stacklevel=2)
        self._layout, self._cursors, self._first_role, self._start_epoch = None, {}, 0, epoch

    def _check_state(self, state: dict) -> None:
        if state.get("version") != STATE_VERSION:
            raise StorageError(f"stream state version {state.get('version')!r} is not "
                               f"{STATE_VERSION}")
        mine = {"seed": self.seed, "split": self.split, "num_samples": self.num_samples}
        theirs = {key: state.get(key) for key in mine}
        if mine != theirs:
            raise StorageError(f"{self.name}: stream state is for {theirs}, this stream is {mine}")


def _first_unread_epoch(state: dict) -> int:
    """The first epoch of which no worker of this rank's state had read anything."""
    return max([int(state.get("start_epoch", 0))] +
               [int(epoch) + (int(done) > 0) for epoch, done in state["cursors"].values()])


class StreamLoader(DataLoader):
    """A DataLoader over a ShardStream whose state_dict() follows every worker exactly.

    Batches are collate()'s dicts. Lightning saves and restores the state of a loader that
    has state_dict()/load_state_dict(), so a checkpoint resumes the stream with it. Under
    torch.distributed, state_dict() holds every rank's position (see gather_ranks).
    """

    def __init__(self, stream: ShardStream, batch_size: int, num_workers: int = 0, **kwargs):
        if kwargs.get("persistent_workers"):
            raise StorageError("StreamLoader needs fresh workers on each iteration "
                               "(persistent_workers=False) to hand them the resume state")
        if "collate_fn" in kwargs:
            raise StorageError("StreamLoader always uses storage.collate")
        super().__init__(stream, batch_size=batch_size, num_workers=num_workers,
                         collate_fn=_pack_with_cursor, **kwargs)
        self.stream = stream

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        self.stream.tracked_by_loader = True
        self.stream.pin_world()
        self.stream._check_layout(self.stream.world()[1], max(1, self.num_workers))
        batches = super().__iter__()
        try:
            for packed, cursor in batches:
                self.stream.advance(cursor, max(1, self.num_workers))
                yield unpack_batch(*packed)
        finally:
            # However the iteration ends (a worker's error, or the trainer stopping early), the
            # workers are told to stop now: they ignore SIGTERM (training.data), so leaving them
            # to the interpreter's exit, which can only terminate them, would wait for ever.
            shutdown = getattr(batches, "_shutdown_workers", None)
            if shutdown is not None:
                shutdown()

    def rank_state_dict(self) -> dict:
        """This rank's position (what state_dict() gathers)."""
        return self.stream.state_dict()

    def state_dict(self) -> dict:
        return gather_ranks(self.rank_state_dict())

    def load_state_dict(self, state: dict) -> None:
        self.stream.load_state_dict(state)


def gather_ranks(state: dict) -> dict:
    """Every rank's stream state, {"ranks": [state of rank 0, ..., rank W-1]}, on every rank;
    `state` itself without torch.distributed or in a world of one. A collective: every rank
    must call it at the same point (Lightning saves checkpoints on every rank)."""
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return state
    states: list[dict | None] = [None] * dist.get_world_size()
    dist.all_gather_object(states, state)
    return {"ranks": states}


class MixedStream(IterableDataset):
    """Two endless ShardStreams in one: `extra` gives `share` of the samples of every run of
    consecutive samples a consumer yields (sample i is extra's when floor((i + 1) share) passes
    floor(i share)), `main` the rest, so every batch of B samples holds B x share of extra's,
    rounded down or up (exactly, when B x share is whole). DDG's batches: relabelled data at a
    set share beside the expert data.

    Its state is both streams' and each role's sample count, so a loader resumes it exactly as
    it resumes a ShardStream (the cursor of a sample carries all three)."""

    def __init__(self, main: ShardStream, extra: ShardStream, share: float):
        super().__init__()
        if not 0 < share < 1:
            raise StorageError(f"a mixed stream's share must be between 0 and 1, got {share}")
        if main.epochs is not None or extra.epochs is not None:
            raise StorageError("a mixed stream needs two endless streams (epochs=None)")
        self.main, self.extra, self.share = main, extra, float(share)
        self.name = f"{main.name} + {share:g} x {extra.name}"
        self.num_samples = main.num_samples + extra.num_samples
        self._counts: dict[int, int] = {}  # role -> samples yielded

    @property
    def tracked_by_loader(self) -> bool:
        return self.main.tracked_by_loader

    @tracked_by_loader.setter
    def tracked_by_loader(self, value: bool) -> None:
        self.main.tracked_by_loader = self.extra.tracked_by_loader = value

    def world(self) -> tuple[int, int]:
        return self.main.world()

    def pin_world(self) -> None:
        self.main.pin_world()
        self.extra.pin_world()

    def _check_layout(self, world_size: int, workers: int) -> None:
        self.main._check_layout(world_size, workers)
        self.extra._check_layout(world_size, workers)

    def _is_extra(self, i: int) -> bool:
        return int((i + 1) * self.share) > int(i * self.share)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
        role = (worker + self.main._first_role) % workers  # the role both streams give this worker
        count = self._counts.get(role, 0)
        streams = (iter(self.main), iter(self.extra))
        last: list[tuple | None] = [self.main._cursors.get(role), self.extra._cursors.get(role)]
        while True:
            which = int(self._is_extra(count))
            sample = next(streams[which])
            last[which] = tuple(sample["cursor"][1:])
            count += 1
            self._counts[role] = count
            yield {**sample, "cursor": (role, last[0], last[1], count)}

    def advance(self, cursor: tuple, workers: int) -> None:
        """Records a handed-out batch whose last sample had `cursor` (role, main's (epoch,
        count), extra's (epoch, count), samples yielded)."""
        role, main, extra, count = cursor
        for stream, position in ((self.main, main), (self.extra, extra)):
            if position is not None:
                stream.advance((role, *position), workers)
            else:  # nothing of it read yet by this role: the next role is still the same for both
                stream._first_role = (int(role) + 1) % workers
        self._counts[int(role)] = int(count)

    def rewind(self) -> None:
        self.main.rewind()
        self.extra.rewind()
        self._counts = {}

    def state_dict(self) -> dict:
        return {"mixed": {"share": self.share, "counts": {str(r): c for r, c in sorted(self._counts.items())}},
                "main": self.main.state_dict(), "extra": self.extra.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """From a state_dict(), or every rank's {"ranks": [...]}; saved by another number of
        ranks, both streams re-plan (see ShardStream.load_state_dict) and the counts restart."""
        ranks = state["ranks"] if "ranks" in state else [state]
        for saved in ranks:
            if "mixed" not in saved or float(saved["mixed"]["share"]) != self.share:
                raise StorageError(f"{self.name}: stream state is not of a mixed stream with share {self.share:g}")
        for part in ("main", "extra"):
            getattr(self, part).load_state_dict({"ranks": [saved[part] for saved in ranks]})
        rank, world_size = self.world()
        counts = ranks[rank]["mixed"]["counts"] if len(ranks) == world_size else {}
        self._counts = {int(r): int(c) for r, c in counts.items()}
