"""ShardStream: exactly-once epochs across workers and ranks, shuffling, exact resume."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest
import torch

import storage
from storage_testlib import batches_after_resume, first_batches, make_dataset


def _fingerprint(obs: np.ndarray) -> bytes:
    """Rows identify a sample: random tokens never repeat in these small datasets."""
    return np.ascontiguousarray(obs).tobytes()


def _all_samples(root) -> list[bytes]:
    ds = storage.open_dataset(root)
    return [_fingerprint(ds[i]["obs"]) for i in range(len(ds))]


def _batch_samples(batch) -> list[bytes]:
    ptr = batch["sample_ptr"].tolist()
    return [_fingerprint(batch["obs"][a:b].numpy()) for a, b in zip(ptr, ptr[1:])]


@pytest.fixture(scope="module")
def many_shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("stream")
    make_dataset(root, shards=6, seed=11, val_fraction=0.0, instances=4, chunk_rows=50)
    return root


@pytest.mark.parametrize("fmt", storage.FORMATS)
def test_two_workers_times_two_ranks_yield_each_sample_once_per_epoch(many_shards, fmt):
    expected = sorted(_all_samples(many_shards))
    for epoch_seed in (0, 1):
        seen = []
        for rank in range(2):
            stream = storage.ShardStream(many_shards, "train", fmt, shuffle_buffer=8,
                                         seed=epoch_seed, block_samples=3, rank=rank, world_size=2)
            loader = storage.StreamLoader(stream, batch_size=4, num_workers=2)
            per_rank = [s for batch in loader for s in _batch_samples(batch)]
            assert per_rank, "every rank gets samples"
            seen += per_rank
        assert sorted(seen) == expected


def test_epochs_reshuffle_and_seeds_reproduce(many_shards):
    def order(seed, epochs=2):
        stream = storage.ShardStream(many_shards, "train", shuffle_buffer=10, seed=seed,
                                     epochs=epochs, block_samples=4)
        return [_fingerprint(s["obs"]) for s in stream]
    first = order(3)
    half = len(first) // 2
    assert sorted(first[:half]) == sorted(first[half:]) == sorted(_all_samples(many_shards))
    assert first[:half] != first[half:], "a new epoch is a new order"
    assert order(3) == first, "same seed, same order"
    assert order(4) != first
    sequential = storage.ShardStream(many_shards, "train", shuffle=False, block_samples=4)
    assert [_fingerprint(s["obs"]) for s in sequential] == _all_samples(many_shards)


@pytest.mark.parametrize("num_workers", [0, 2])
def test_resume_from_state_dict_continues_the_same_sequence(many_shards, num_workers):
    def loader():
        stream = storage.ShardStream(many_shards, "train", shuffle_buffer=10, seed=9,
                                     epochs=None, block_samples=4)
        return storage.StreamLoader(stream, batch_size=5, num_workers=num_workers)

    full = first_batches(loader(), 40, _batch_samples)  # runs into a second epoch
    for stop in (0, 7, 23):
        assert batches_after_resume(loader, stop, 40 - stop, _batch_samples) == full[stop:]


def test_stream_tracks_itself_in_a_plain_loader_without_workers(many_shards):
    def stream():
        return storage.ShardStream(many_shards, "train", shuffle_buffer=6, seed=2, block_samples=3)
    whole = [_fingerprint(s["obs"]) for s in stream()]
    first = stream()
    loader = torch.utils.data.DataLoader(first, batch_size=4, collate_fn=storage.collate)
    iterator = iter(loader)
    consumed = [s for _ in range(5) for s in _batch_samples(next(iterator))]
    second = stream()
    second.load_state_dict(first.state_dict())
    assert consumed + [_fingerprint(s["obs"]) for s in second] == whole


def test_rewind_starts_the_split_again(many_shards):
    stream = storage.ShardStream(many_shards, "train", shuffle_buffer=6, seed=2, block_samples=3)
    first = [_fingerprint(s["obs"]) for s in stream]
    assert [_fingerprint(s["obs"]) for s in stream] != first  # a stream goes on with its next epoch
    stream.rewind()
    assert [_fingerprint(s["obs"]) for s in stream] == first


def test_resume_with_another_worker_layout_is_refused(many_shards):
    stream = storage.ShardStream(many_shards, "train", block_samples=3)
    loader = storage.StreamLoader(stream, batch_size=4, num_workers=2)
    next(iter(loader))
    state = loader.state_dict()
    other = storage.StreamLoader(storage.ShardStream(many_shards, "train", block_samples=3),
                                 batch_size=4, num_workers=1)
    other.load_state_dict(state)
    with pytest.raises(storage.StorageError, match="workers = 1 x 2"):
        next(iter(other))
    with pytest.raises(storage.StorageError, match="this stream is"):
        storage.ShardStream(many_shards, "train", seed=99).load_state_dict(state)


def test_train_and_val_splits_are_disjoint_and_stable(tmp_path):
    make_dataset(tmp_path, shards=12, val_fraction=0.4)
    manifest = storage.Manifest.load(tmp_path)
    train = storage.ShardStream(tmp_path, "train")
    val = storage.ShardStream(tmp_path, "val")
    names = {e["name"]: e["split"] for e in manifest.shards}
    assert {e["name"] for e in train.shards} == {n for n, s in names.items() if s == "train"}
    assert {e["name"] for e in val.shards} == {n for n, s in names.items() if s == "val"}
    assert train.num_samples + val.num_samples == manifest.totals["samples"]
    assert 0 < len(val.shards) < 12
    again = storage.Manifest.create(tmp_path / "other", {"x": 1}, val_fraction=0.4)
    for name, split in names.items():  # the rule depends on the name alone
        assert storage.manifest.shard_split(name, again.val_fraction) == split


def test_skip_broken_shards_warns_and_counts(tmp_path):
    make_dataset(tmp_path, shards=4, val_fraction=0.0)
    manifest = storage.Manifest.load(tmp_path)
    victim = manifest.shards[1]
    shutil.rmtree(tmp_path / victim["files"]["zarr"]["path"])
    with open(tmp_path / manifest.shards[2]["files"]["webdataset"]["path"], "r+b") as f:
        f.truncate(1024)
    with pytest.raises(storage.ShardError, match=victim["name"]):
        storage.ShardStream(tmp_path, "train")
    with pytest.warns(UserWarning, match="skipping broken shard"):
        stream = storage.ShardStream(tmp_path, "train", skip_broken=True)
    assert [name for name, _ in stream.broken] == [victim["name"]]
    assert stream.num_samples == manifest.totals["samples"] - victim["samples"]
    assert len(list(stream)) == stream.num_samples
    with pytest.warns(UserWarning, match="truncated"):
        wds = storage.ShardStream(tmp_path, "train", "webdataset", skip_broken=True)
    assert [name for name, _ in wds.broken] == [manifest.shards[2]["name"]]


def test_corrupt_chunk_is_reported_naming_the_shard_or_skipped(tmp_path):
    make_dataset(tmp_path, shards=2, val_fraction=0.0, chunk_rows=16)
    manifest = storage.Manifest.load(tmp_path)
    victim = manifest.shards[0]
    chunk = tmp_path / victim["files"]["zarr"]["path"] / "obs" / "c" / "0" / "0"
    chunk.write_bytes(b"\x00" * chunk.stat().st_size)  # same size: only decoding notices
    with pytest.raises(storage.ShardError, match=f"{victim['name']}.*cannot decode"):
        list(storage.ShardStream(tmp_path, "train", shuffle=False))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stream = storage.ShardStream(tmp_path, "train", shuffle=False, skip_broken=True,
                                     block_samples=1000)
        samples = list(stream)
    assert len(samples) == manifest.shards[1]["samples"]
    assert any(victim["name"] in str(w.message) for w in caught)


def test_an_endless_stream_with_more_consumers_than_blocks_is_refused(tmp_path):
    make_dataset(tmp_path, shards=1, val_fraction=0.0, instances=1)
    stream = storage.ShardStream(tmp_path, "train", epochs=None, rank=0, world_size=4,
                                 block_samples=1000)
    with pytest.raises(storage.StorageError, match="1 blocks for 4 consumers"):
        next(iter(stream))
    small_blocks = storage.ShardStream(tmp_path, "train", epochs=None, rank=3, world_size=4)
    assert next(iter(small_blocks))["obs"].shape[1] == 256  # the default adapts to small data


def test_several_folders_read_as_one_stream_each_sample_once_per_epoch(many_shards, tmp_path):
    other = tmp_path / "other"
    make_dataset(other, shards=3, seed=12, val_fraction=0.0, instances=2)  # the same shard names
    expected = sorted(_all_samples(many_shards) + _all_samples(other))
    seen = []
    for rank in range(2):
        stream = storage.ShardStream([many_shards, other], "train", shuffle_buffer=8, seed=0,
                                     block_samples=3, rank=rank, world_size=2)
        seen += [s for batch in storage.StreamLoader(stream, batch_size=4, num_workers=2)
                 for s in _batch_samples(batch)]
    assert sorted(seen) == expected
    stream = storage.ShardStream([many_shards, other], "train", shuffle_buffer=8, seed=0)
    assert stream.num_samples == len(expected)
    resumed = batches_after_resume(
        lambda: storage.StreamLoader(storage.ShardStream([many_shards, other], "train", shuffle_buffer=8,
                                                         seed=0, epochs=None), batch_size=4), 3, 4, _batch_samples)
    straight = first_batches(storage.StreamLoader(storage.ShardStream(
        [many_shards, other], "train", shuffle_buffer=8, seed=0, epochs=None), batch_size=4), 7, _batch_samples)
    assert resumed == straight[3:]


def _rank_loaders(root, world_size: int) -> list[storage.StreamLoader]:
    """One endless loader (one worker) per rank; with these blocks the ranks' first epochs are
    46 and 50 samples, so they cross their epoch boundaries at different batches."""
    return [storage.StreamLoader(storage.ShardStream(root, "train", shuffle_buffer=6, seed=5, epochs=None,
                                                     block_samples=5, rank=rank, world_size=world_size),
                                 batch_size=4, num_workers=1)
            for rank in range(world_size)]


def test_every_rank_resumes_its_own_position_from_the_state_of_all_ranks(many_shards):
    straight = [first_batches(loader, 25, _batch_samples) for loader in _rank_loaders(many_shards, 2)]
    stopped = _rank_loaders(many_shards, 2)
    for loader in stopped:
        first_batches(loader, 15, _batch_samples)  # 60 samples: past both epoch boundaries
    state = {"ranks": [loader.state_dict() for loader in stopped]}  # what gather_ranks makes
    assert state["ranks"][0]["cursors"] != state["ranks"][1]["cursors"]
    resumed = _rank_loaders(many_shards, 2)
    for loader in resumed:
        loader.load_state_dict(state)
    assert [first_batches(loader, 10, _batch_samples) for loader in resumed] == [s[15:] for s in straight]


def test_another_number_of_ranks_starts_the_first_epoch_nobody_began(many_shards):
    stopped = _rank_loaders(many_shards, 2)
    for loader in stopped:
        first_batches(loader, 15, _batch_samples)  # both ranks are in epoch 1
    state = {"ranks": [loader.state_dict() for loader in stopped]}
    alone = _rank_loaders(many_shards, 1)[0]
    with pytest.warns(UserWarning, match="saved by 2 rank.*resumed by 1: the data order changes, "
                                         "every rank starts epoch 2 afresh"):
        alone.load_state_dict(state)
    epochs = storage.ShardStream(many_shards, "train", shuffle_buffer=6, seed=5, epochs=3, block_samples=5)
    third_epoch = [_fingerprint(s["obs"]) for s in epochs][2 * epochs.num_samples:]
    assert sum(first_batches(alone, 24, _batch_samples), []) == third_epoch  # 96 samples
    # Back to two ranks: again a fresh epoch, each sample of it once across the ranks.
    again = _rank_loaders(many_shards, 2)
    with pytest.warns(UserWarning, match="saved by 1 rank.*every rank starts epoch 3 afresh"):
        for loader in again:
            loader.load_state_dict(alone.state_dict())
    seen = []
    for rank, loader in enumerate(again):
        length = sum(s1 - s0 for _, s0, s1 in loader.stream.consumer_plan(3, rank, 2))
        seen += sum(first_batches(loader, -(-length // 4), _batch_samples), [])[:length]
    assert sorted(seen) == sorted(_all_samples(many_shards))
