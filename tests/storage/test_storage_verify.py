"""verify(): every planted checksum or invariant violation is found and names its shard."""

from __future__ import annotations

import io
import json
import tarfile

import numpy as np
import pytest
import zarr

import storage
from storage.writer import file_sha256
from storage_testlib import SHARD, edit_manifest, entry_of, make_dataset, plant_zarr



def _dataset(root, fmt: str):
    """A dataset in one format, so a planted change shows up once."""
    make_dataset(root, shards=2, val_fraction=0.0, chunk_rows=32, formats=(fmt,))
    assert storage.verify(root).ok
    return root


@pytest.fixture
def zarr_root(tmp_path):
    return _dataset(tmp_path, "zarr")


@pytest.fixture
def wds_root(tmp_path):
    return _dataset(tmp_path, "webdataset")


def _errors(root) -> list[str]:
    report = storage.verify(root)
    assert not report.ok and all(isinstance(e, str) for e in report.errors)
    return report.errors


def _assert_found(root, message: str, fmt: str = "zarr") -> None:
    errors = _errors(root)
    suffix = {"zarr": ".zarr", "webdataset": ".tar"}[fmt]
    assert any(f"shard '{SHARD}' ({fmt})" in e or f"{SHARD}{suffix}" in e
               for e in errors if message in e), errors
    if "SHA-256" not in message:  # the checksums were kept right: only the check can see it
        assert not any("SHA-256" in e for e in errors), errors


def _set(index, value):
    def change(array):
        array[index] = value
    return change


@pytest.mark.parametrize("name, change, message", [
    ("obs", _set((0, 5), 67), "token id 67 >= 67"),
    ("action", _set(3, 5), "action 5 not in 0..4"),
    ("adj", _set((1, 0), 0), "first adjacency slot is not the row itself"),
    ("adj", _set((0, 1), 999), "neighbour outside its sample"),
    ("adj", _set((0, slice(1, 3)), [-1, 0]), "-1 before a neighbour"),
    ("adj", _set((0, slice(1, 3)), [0, 0]), "neighbour listed twice"),
    ("sample_ptr", _set(1, 0), "not strictly rising"),
    ("sample_ptr", _set(-1, 1), "sample_ptr does not cover"),
    ("sample_instance", _set(0, 50), "instance 50 not in the table"),
    ("sample_t", _set(0, -3), "step t=-3 is negative"),
])
def test_each_planted_invariant_violation_is_caught(zarr_root, name, change, message):
    plant_zarr(zarr_root, name, change)
    _assert_found(zarr_root, message)


def test_rows_not_matching_the_instance_agents_are_caught(zarr_root):
    group = zarr.open_group(zarr_root / "zarr" / f"{SHARD}.zarr", mode="r")
    index = group["sample_instance"][:]
    first_other = int(np.flatnonzero(index != index[0])[0])
    plant_zarr(zarr_root, "sample_instance", _set(0, int(index[first_other])))
    _assert_found(zarr_root, "rows but instance")


def test_a_changed_byte_breaks_the_checksum(zarr_root):
    plant_zarr(zarr_root, "obs", _set((2, 2), 1), keep_checksums=False)
    _assert_found(zarr_root, "obs: SHA-256 differs")


def test_counts_disagreeing_with_the_manifest_are_caught(zarr_root):
    edit_manifest(zarr_root, lambda data: entry_of(data).update(samples=entry_of(data)["samples"] + 1))
    _assert_found(zarr_root, "the manifest says")


def test_unknown_shard_schema_version_and_foreign_config_are_named(zarr_root):
    group = zarr.open_group(zarr_root / "zarr" / f"{SHARD}.zarr", mode="r+")
    group.attrs["config_hash"] = "0" * 64
    plant_zarr(zarr_root, "obs", lambda a: None)
    _assert_found(zarr_root, "attribute config_hash")
    group.attrs["schema_version"] = 9
    plant_zarr(zarr_root, "obs", lambda a: None)
    _assert_found(zarr_root, "schema version 9 is not known")
    stream = storage.ShardStream(zarr_root, "train")  # opens no shard: the manifest is intact
    with pytest.raises(storage.SchemaVersionError, match=f"{SHARD}.*schema version 9"):
        list(stream)


def test_missing_and_truncated_shards_are_named(tmp_path):
    root = tmp_path
    make_dataset(root, shards=2, val_fraction=0.0, chunk_rows=32)
    tar = root / "wds" / f"{SHARD}.tar"
    tar.write_bytes(tar.read_bytes()[:-700])
    _assert_found(root, "truncated", fmt="webdataset")
    with pytest.raises(storage.ShardError, match=f"{SHARD}.*truncated"):
        storage.ShardStream(root, "train", "webdataset")
    chunks = sorted((root / "zarr" / f"{SHARD}.zarr" / "obs").rglob("0"))
    chunks[-1].unlink()
    _assert_found(root, "truncated")


def _rewrite_tar(root, change) -> None:
    path = root / "wds" / f"{SHARD}.tar"
    members = []
    with tarfile.open(path) as tar:
        for member in tar:
            members.append((member, tar.extractfile(member).read()))
    members = change(members)
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        for member, data in members:
            member.size = len(data)
            tar.addfile(member, io.BytesIO(data))
    path.write_bytes(buffer.getvalue())

    def update(data):
        entry_of(data)["files"]["webdataset"].update(bytes=path.stat().st_size,
                                                   sha256=file_sha256(path))
    edit_manifest(root, update)


def test_a_flipped_tar_byte_breaks_the_tar_checksum(wds_root):
    path = wds_root / "wds" / f"{SHARD}.tar"
    data = bytearray(path.read_bytes())
    data[1000] ^= 1
    path.write_bytes(bytes(data))
    _assert_found(wds_root, "tar file SHA-256 differs", fmt="webdataset")


def test_webdataset_records_are_checked_like_zarr(wds_root):
    def bad_meta(members):
        out = []
        for member, data in members:
            if member.name == "000000001.meta.json":
                meta = json.loads(data)
                meta["shard"] = "elsewhere"
                data = json.dumps(meta).encode()
            out.append((member, data))
        return out
    _rewrite_tar(wds_root, bad_meta)
    _assert_found(wds_root, "meta.json says", fmt="webdataset")


def test_webdataset_content_checksums_catch_swapped_records(wds_root):
    def swap_first_two_obs(members):
        first = [i for i, (m, _) in enumerate(members) if m.name.endswith("obs.npy")][:2]
        data = [d for _, d in members]
        data[first[0]], data[first[1]] = data[first[1]], data[first[0]]
        return [(m, d) for (m, _), d in zip(members, data)]
    _rewrite_tar(wds_root, swap_first_two_obs)
    errors = _errors(wds_root)
    assert any(f"shard '{SHARD}' (webdataset)" in e and "obs: SHA-256" in e for e in errors), errors


def test_a_missing_record_member_is_named(wds_root):
    _rewrite_tar(wds_root, lambda members: [(m, d) for m, d in members
                                        if m.name != "000000002.adj.npy"])
    _assert_found(wds_root, "record 000000002 has members", fmt="webdataset")


def test_verify_reports_a_broken_manifest_without_raising(tmp_path):
    report = storage.verify(tmp_path)
    assert not report.ok and "no manifest" in report.errors[0]
    assert str(report).startswith(f"{tmp_path}: 1 error (0 shards, 0 samples)\nerror: ")


def test_verify_can_check_named_shards_only(zarr_root):
    plant_zarr(zarr_root, "action", _set(0, 7))
    assert storage.verify(zarr_root, shards=["shard-0001"]).ok
    assert not storage.verify(zarr_root, shards=[SHARD]).ok
    report = storage.verify(zarr_root, shards=["nope"])
    assert report.errors == ["shard 'nope': not in the manifest"]
