"""Small schema-valid shards made on the fly."""

from __future__ import annotations

import json

import numpy as np
import zarr

from storage import Manifest, ShardWriter, schema
from storage.writer import path_bytes

TOKENIZER_VERSION = 1
SHARD = "shard-0000"  # the first shard of make_dataset
CONFIG = {"maps": ["random"], "seed": 7}


def random_trajectory(rng: np.random.Generator, steps: int, agents: int):
    """obs [T,N,256], action [T,N], adj [T,N,13] obeying every schema v1 invariant."""
    obs = rng.integers(0, 67, size=(steps, agents, 256), dtype=np.uint8)
    action = rng.integers(0, 5, size=(steps, agents), dtype=np.uint8)
    adj = np.full((steps, agents, 13), -1, dtype=np.int16)
    for t in range(steps):
        for u in range(agents):
            others = rng.permutation(np.delete(np.arange(agents), u))[:rng.integers(0, 13)]
            adj[t, u, :1 + len(others)] = np.concatenate([[u], others])
    return obs, action, adj


def instance_row(rng: np.random.Generator, agents: int, map_type: str = "random") -> dict:
    lower = int(rng.integers(10, 100))
    return dict(map_type=map_type, map_hash=f"{rng.integers(2**60):x}", seed=int(rng.integers(1000)),
                agents=agents, cost=lower + int(rng.integers(0, 20)), lower_bound=lower,
                makespan=int(rng.integers(5, 30)), solve_ms=float(rng.random() * 100),
                optimal=bool(rng.random() < 0.5))


def write_shard(root, manifest: Manifest, name: str, rng: np.random.Generator,
                instances: int = 3, formats=("zarr", "webdataset"), **writer_options) -> dict:
    """One shard of `instances` random trajectories, added to the manifest; returns its entry."""
    writer = ShardWriter(root, name, formats, {"tokenizer_version": TOKENIZER_VERSION,
                                               "config_hash": manifest.config_hash},
                         **writer_options)
    for _ in range(instances):
        agents, steps = int(rng.integers(1, 20)), int(rng.integers(1, 9))
        writer.add_trajectory(*random_trajectory(rng, steps, agents),
                              instance_row(rng, agents, ["random", "mazes", "house"][steps % 3]))
    entry = writer.close()
    manifest.add_shard(entry)
    return entry


def make_dataset(root, shards: int = 4, seed: int = 0, val_fraction: float = 0.3, **options):
    rng = np.random.default_rng(seed)
    manifest = Manifest.create(root, CONFIG, val_fraction=val_fraction)
    for k in range(shards):
        write_shard(root, manifest, f"shard-{k:04d}", rng, **options)
    return Manifest.load(root)


def edit_manifest(root, change) -> None:
    """Changes the manifest's JSON; totals are recomputed so only the change is wrong."""
    manifest = Manifest.load(root)
    change(manifest.data)
    manifest._recompute()
    (root / "manifest.json").write_text(json.dumps(manifest.data))


def entry_of(data: dict, shard: str = SHARD) -> dict:
    return next(e for e in data["shards"] if e["name"] == shard)


def plant_zarr(root, name: str, change, keep_checksums: bool = True, shard: str = SHARD) -> None:
    """Changes array `name` of a zarr shard in place; with keep_checksums the attributes
    and manifest are updated to match, so only the invariant checks can notice."""
    group = zarr.open_group(root / "zarr" / f"{shard}.zarr", mode="r+")
    array = group[name][:]
    change(array)
    group[name][:] = array
    sha = dict(group.attrs["sha256"])
    if keep_checksums:
        sha[name] = schema.array_sha256(array)
        group.attrs["sha256"] = sha
    size = path_bytes(root / "zarr" / f"{shard}.zarr")

    def update(data):
        entry = entry_of(data, shard)
        entry["sha256"] = sha
        entry["files"]["zarr"]["bytes"] = size
    edit_manifest(root, update)


def first_batches(loader, count: int, fingerprint) -> list:
    """fingerprint() of the first `count` batches of a loader."""
    iterator = iter(loader)
    batches = [fingerprint(next(iterator)) for _ in range(count)]
    del iterator  # stops its workers
    return batches


def batches_after_resume(make_loader, stop: int, count: int, fingerprint) -> list:
    """`count` batches of a loader resumed from the state of one that handed out `stop`."""
    first = make_loader()
    first_batches(first, stop, fingerprint)
    resumed = make_loader()
    resumed.load_state_dict(first.state_dict())
    return first_batches(resumed, count, fingerprint)
