"""`pipeline generate` under faults: the driver SIGKILLed while it saves the manifest, and a
full disk mid-shard. The run keeps every shard it finished, and a re-run without the fault
ends with the undisturbed run's dataset (the same checksums). A worker killed mid-shard is
`tests/pipeline/test_pipeline_generate.py` (retried, same dataset)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import storage
from mapf.faults import ENV_VAR
from mapf.io_util import TMP_MARK
from pipeline.faults import ENV_VAR as SHARD_FAULT_ENV_VAR
from pipeline_helpers import SMALL, kill_session, run_main, shard_contents, start_cli
from storage.manifest import MANIFEST_NAME

SHARDS = 5  # of SMALL


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory, local_ray) -> Path:
    out = tmp_path_factory.mktemp("undisturbed") / "data"
    assert run_main(["generate", *SMALL, "--out", str(out)]) == 0
    return out


def listed(dataset: Path) -> list[str]:
    return [entry["name"] for entry in json.loads((dataset / MANIFEST_NAME).read_text())["shards"]]


@pytest.mark.heavy
def test_the_driver_killed_while_it_saves_the_manifest(undisturbed, tmp_path, local_ray):
    out = tmp_path / "data"
    args = ["generate", *SMALL, "--out", str(out)]
    # The 3rd save of manifest.json: the dataset's creation, then one save per finished shard.
    process = start_cli(args, tmp_path / "killed.log", env={ENV_VAR: f"replace:{MANIFEST_NAME}#3=kill"})
    try:
        assert process.wait(timeout=300) < 0, (tmp_path / "killed.log").read_text()[-3000:]
    finally:
        kill_session(process.pid)  # the Ray it started, should any of it outlive the driver
    [stale] = out.glob(f".{MANIFEST_NAME}{TMP_MARK}*")  # it died with the new manifest written, not renamed
    kept = listed(out)
    assert 1 <= len(kept) < SHARDS
    report = storage.verify(out)
    assert report.ok, report.errors  # the old manifest, whole, and its shards
    before = {e["name"]: (out / e["files"]["zarr"]["path"]).stat().st_mtime_ns for e in storage.Manifest.load(out).shards}

    assert run_main(args) == 0
    assert shard_contents(out) == shard_contents(undisturbed)
    after = storage.Manifest.load(out).shards
    assert all((out / e["files"]["zarr"]["path"]).stat().st_mtime_ns == before[e["name"]] for e in after
               if e["name"] in before), "a shard the manifest listed was made again"
    report = storage.verify(out)
    assert report.ok and not report.warnings, report
    # What is left of the killed save: its hidden temporary, which no reader opens.
    assert [p.name for p in out.rglob(f"*{TMP_MARK}*")] == [stale.name]


def test_a_full_disk_mid_shard_keeps_the_finished_shards(undisturbed, tmp_path, local_ray, monkeypatch, capsys):
    out = tmp_path / "data"
    args = ["generate", *SMALL, "--out", str(out), "--retries", "1"]
    monkeypatch.setenv(SHARD_FAULT_ENV_VAR, "house-00000:9:enospc")  # every attempt, after its first instance
    capsys.readouterr()
    assert run_main(args) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert sorted(listed(out)) == sorted(set(shard_contents(undisturbed)) - {"house-00000"})
    assert storage.verify(out).ok
    assert not list(out.rglob(f"*{TMP_MARK}*")), "the failed attempts' partial files are removed"

    monkeypatch.delenv(SHARD_FAULT_ENV_VAR)  # the disk has room again
    assert run_main(args) == 0
    assert shard_contents(out) == shard_contents(undisturbed)


@pytest.mark.heavy
def test_ctrl_c_after_the_last_shard_before_the_summary_exits_130_with_its_line(tmp_path):
    """Every shard made and checked, the summary not yet printed (it was exit 1 with no message)."""
    out = tmp_path / "data"
    args = ["generate", "--maps", "random", "--instances", "1", "--agents", "4", "--max-iterations", "300",
            "--workers", "1", "--out", str(out)]
    log = tmp_path / "interrupted.log"
    process = start_cli(args, log, env={ENV_VAR: "generate:summary=interrupt"})
    try:
        assert process.wait(timeout=300) == 130, log.read_text()[-3000:]
    finally:
        kill_session(process.pid)
    lines = log.read_text().splitlines()
    assert lines[-1] == "interrupted: pipeline generate; re-run the same command to continue", lines[-5:]
    assert not any("Traceback" in line for line in lines)
    assert run_main(args) == 0 and storage.verify(out).ok  # the dataset was whole: the re-run only reports it
