"""A shard damaged after `pipeline verify` passed stops training instead of feeding it: a v2
shard's arrays are checked against the manifest's checksums as the stream first reads them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zarr

import storage
from pipeline_helpers import COMMON, run_main
from test_training_fit import write_config


@pytest.fixture(scope="module")
def plans_dataset(tmp_path_factory, local_ray):
    out = tmp_path_factory.mktemp("plans") / "data"
    assert run_main(["generate", "--maps", "random", "--instances", "6", "--shard-instances", "2", "--format", "zarr",
                     *COMMON, "--out", str(out)]) == 0
    assert storage.Manifest.load(out).schema_version == 2 and storage.verify(out).ok
    return out


def damage(dataset, tmp_path) -> tuple[Path, list[str]]:
    """A copy of the dataset whose training shards each have two agents' goals swapped: every
    value stays valid and decodes, only the bytes differ from what the manifest recorded."""
    import shutil

    copy = tmp_path / "damaged"
    shutil.copytree(dataset, copy)
    shards = [entry["name"] for entry in storage.Manifest.load(copy).shards_of("train")]
    for shard in shards:
        goals = zarr.open_array(copy / "zarr" / f"{shard}.zarr" / "goals", mode="r+")
        values = goals[:]
        values[[0, 1]] = values[[1, 0]]
        assert not np.array_equal(values, goals[:])
        goals[:] = values
    return copy, shards


@pytest.mark.parametrize("workers", [0, 2])
def test_fit_stops_with_one_line_naming_the_damaged_shard(plans_dataset, tmp_path, workers):
    """In its own process: with loader workers the error comes from one of them, and the run
    must also end (the other workers ignore SIGTERM: left to the interpreter's exit, they hung
    it for ever)."""
    copy, shards = damage(plans_dataset, tmp_path)
    config = write_config(tmp_path / "c.yaml", data={"batch_size": 2, "num_workers": workers, "shuffle_buffer": 8},
                          validation={"every_n_steps": 0})
    done = subprocess.run([sys.executable, "-m", "training.cli", "fit", "--config", str(config), "--data", str(copy),
                           "--run-dir", str(tmp_path / "runs")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr[-2000:]
    err = [line for line in done.stderr.splitlines() if line.startswith("error: ")]
    assert len(err) == 1 and "goals: SHA-256 differs from the manifest's" in err[0]
    assert any(f"shard '{shard}'" in err[0] for shard in shards) and "Traceback" not in done.stderr


def test_the_stream_refuses_the_damaged_shard_and_reads_the_whole_one(plans_dataset, tmp_path):
    copy, shards = damage(plans_dataset, tmp_path)
    with pytest.raises(storage.ShardError, match="goals: SHA-256 differs"):
        list(storage.ShardStream(copy, "train"))
    assert sum(len(s["action"]) for s in storage.ShardStream(plans_dataset, "train")) > 0
    skipping = storage.ShardStream(copy, "train", skip_broken=True)
    with pytest.warns(UserWarning, match="skipping broken shard"):
        list(skipping)
    assert {name for name, _ in skipping.broken} == set(shards)  # every block of each named
