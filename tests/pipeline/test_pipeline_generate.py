"""End to end: `pipeline generate / inspect / verify` on a local Ray (small datasets)."""

from __future__ import annotations

import io
import json
import shutil
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

import storage
from storage.manifest import MANIFEST_NAME
from storage.writer import TMP_MARK
from pipeline_helpers import COMMON, SMALL, run_main, shard_contents
from pipeline.faults import ENV_VAR as FAULT_ENV_VAR


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory, local_ray) -> Path:
    out = tmp_path_factory.mktemp("small") / "data"
    with redirect_stdout(io.StringIO()) as printed:
        assert run_main(["generate", *SMALL, "--out", str(out)]) == 0
    (out.parent / "generate.out").write_text(printed.getvalue())
    return out


def inspect_json(dataset: Path, capsys) -> dict:
    capsys.readouterr()
    assert run_main(["inspect", str(dataset), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_small_generation_verifies_and_follows_the_mix(small_dataset, capsys):
    assert run_main(["verify", str(small_dataset)]) == 0
    summary = inspect_json(small_dataset, capsys)
    assert summary["shards"] == summary["shards_planned"] == 5
    by_type = summary["by_map_type"]
    assert {name: s["instances"] for name, s in by_type.items()} == {"mazes": 6, "random": 2, "house": 2}
    assert summary["instances"] == 10
    assert summary["samples"] == sum(s["samples"] for s in by_type.values()) > 0
    assert summary["agent_rows"] == sum(s["agent_rows"] for s in by_type.values())
    for name, s in by_type.items():
        assert 4 <= s["mean_agents"] <= 8 and s["soc_over_lower_bound"] >= 1.0
    manifest = storage.Manifest.load(small_dataset)
    for entry in manifest.shards:  # the pipeline's counts agree with the writer's
        assert entry["stats"]["samples"] == entry["samples"] and entry["stats"]["kept"] == entry["instances"]
        assert set(entry["statistics"]) == {entry["map_type"]}
    assert list((small_dataset / "tensorboard").glob("events.out.tfevents.*"))


def test_text_outputs_show_the_summary_table_and_the_verification(small_dataset, capsys):
    samples = storage.Manifest.load(small_dataset).totals["samples"]
    printed = (small_dataset.parent / "generate.out").read_text().splitlines()
    assert printed[-2:-1] == [f"verified: 5 shards, {samples:,} samples, OK"] and printed[-1].startswith("done: 5 shards")
    capsys.readouterr()
    assert run_main(["inspect", str(small_dataset)]) == 0
    text = capsys.readouterr().out
    assert "5 shards, complete" in text and "SoC/LB" in text
    for name in ("mazes", "random", "house", "total"):
        assert name in text


def test_same_seed_gives_identical_shards_and_another_seed_does_not(small_dataset, tmp_path, local_ray):
    again = tmp_path / "again"
    assert run_main(["generate", *SMALL, "--out", str(again)]) == 0
    assert shard_contents(again) == shard_contents(small_dataset)
    other = tmp_path / "other"
    assert run_main(["generate", *SMALL, "--out", str(other), "--seed", "4"]) == 0
    assert shard_contents(other) != shard_contents(small_dataset)


def test_rerun_of_a_finished_dataset_does_no_work(small_dataset, capsys):
    before = (small_dataset / MANIFEST_NAME).read_bytes()
    capsys.readouterr()
    assert run_main(["generate", *SMALL, "--out", str(small_dataset)]) == 0
    assert "(0 to make)" in capsys.readouterr().err
    assert json.loads((small_dataset / MANIFEST_NAME).read_bytes())["shards"] == json.loads(before)["shards"]


@pytest.mark.parametrize("mode", ["raise", "crash"])
def test_a_shard_that_fails_once_is_retried_and_the_dataset_is_complete(small_dataset, tmp_path, local_ray,
                                                                        monkeypatch, mode):
    monkeypatch.setenv(FAULT_ENV_VAR, f"random-00000:1:{mode}")
    out = tmp_path / "retried"
    assert run_main(["generate", *SMALL, "--out", str(out)]) == 0
    assert shard_contents(out) == shard_contents(small_dataset)
    assert run_main(["verify", str(out)]) == 0
    assert not list(out.rglob(f"*{TMP_MARK}*"))  # the crashed attempt's files are gone


def test_a_shard_that_keeps_failing_is_reported_and_a_rerun_finishes(small_dataset, tmp_path, local_ray,
                                                                     monkeypatch, capsys):
    monkeypatch.setenv(FAULT_ENV_VAR, "house-00000:9")
    out = tmp_path / "failing"
    capsys.readouterr()
    assert run_main(["generate", *SMALL, "--out", str(out), "--retries", "1"]) == 1
    captured = capsys.readouterr()
    assert "shard house-00000 failed after 2 attempts (dataset seed 3, map type house, shard id 0" in captured.err
    assert "InjectedFault" in captured.err and "1 shard failed (listed above); re-run the same command" in captured.out
    assert sorted(shard_contents(out)) == sorted(set(shard_contents(small_dataset)) - {"house-00000"})
    assert run_main(["verify", str(out)]) == 3  # valid, but a planned shard is missing
    assert capsys.readouterr().out.startswith(f"{out}: INCOMPLETE (4 of 5 planned shards, ")
    assert run_main(["verify", str(out), "--allow-partial"]) == 0
    assert capsys.readouterr().out.startswith(f"{out}: OK, partial (4 of 5 planned shards, ")
    monkeypatch.delenv(FAULT_ENV_VAR)
    assert run_main(["generate", *SMALL, "--out", str(out), "--retries", "1"]) == 0
    assert shard_contents(out) == shard_contents(small_dataset)


def test_a_shard_that_cannot_finish_is_reported_without_retries(tmp_path, local_ray, capsys):
    out = tmp_path / "stalled"
    capsys.readouterr()  # every plan is longer than 1 step: each shard stops after 200 dropped draws
    assert run_main(["generate", "--maps", "random", "--instances", "1", *COMMON, "--max-episode-steps", "1",
                     "--out", str(out)]) == 1  # fmt: skip
    err = capsys.readouterr().err
    assert "shard random-00000 failed (not retried: its seeds fail the same way again) (dataset seed 3" in err
    assert "ShardStalled: shard random-00000 (dataset seed 3): 200 instances in a row were dropped (too long 200)" in err


def test_a_shard_task_stops_at_the_drivers_request_and_removes_its_files(tmp_path):
    """The stop file an interrupted driver leaves (no ray.cancel: see driver._Run._stop)."""
    from pipeline.cli import build_parser, config_from_args
    from pipeline.shard_task import ShardJob, ShardStopped, run_shard, stop_flag
    from pipeline.validate import prepare

    out = tmp_path / "data"
    config, _ = config_from_args(build_parser().parse_args(["generate", *SMALL, "--out", str(out)]))
    prepared = prepare(config)
    spec = prepared.shards[0]
    attrs = {"config_hash": "0" * 64, "tokenizer_version": prepared.content["tokenizer_version"],
             "map_type": spec.map_type, "shard_id": spec.shard_id}
    job = ShardJob(spec, config, str(out), attrs)
    out.mkdir()
    stop_flag(out).touch()
    with pytest.raises(ShardStopped):
        run_shard(job, prepared.benchmark_hashes)
    assert sorted(p.name for p in out.rglob("*")) == [stop_flag(out).name, "wds", "zarr"]  # empty folders
    stop_flag(out).unlink()
    assert run_shard(job, prepared.benchmark_hashes)["name"] == spec.name


def test_samples_target_is_met_exactly_with_the_wait_cap(tmp_path, local_ray, capsys):
    out = tmp_path / "samples"
    args = ["--maps", "random,mazes", "--mix", "0.5,0.5", "--samples", "90", "--shard-size", "30",
            "--max-wait-fraction", "0.3", *COMMON, "--out", str(out)]  # fmt: skip
    assert run_main(["generate", *args]) == 0
    summary = inspect_json(out, capsys)
    assert summary["samples"] == 90
    assert {name: s["samples"] for name, s in summary["by_map_type"].items()} == {"random": 45, "mazes": 45}
    for s in summary["by_map_type"].values():
        assert s["wait_fraction"] <= 0.3
    assert run_main(["verify", str(out)]) == 0


def damaged_copy(dataset: Path, folder: Path) -> tuple[Path, str]:
    """A copy of the dataset with one byte of one shard's tar flipped; (copy, that shard)."""
    copy = folder / "copy"
    shutil.copytree(dataset, copy)
    tar = sorted((copy / "wds").glob("*.tar"))[1]
    data = bytearray(tar.read_bytes())
    data[len(data) // 2] ^= 0xFF
    tar.write_bytes(bytes(data))
    return copy, tar.name.removesuffix(".tar")


def test_verify_reports_a_damaged_shard(small_dataset, tmp_path, capsys):
    copy, shard = damaged_copy(small_dataset, tmp_path)
    capsys.readouterr()
    assert run_main(["verify", str(copy)]) == 1
    out = capsys.readouterr()
    assert out.out.startswith(f"{copy}: ") and out.out.count("\n") == 1  # the verdict
    assert shard in out.err and out.err.startswith("error: ")  # what is wrong, where errors go


def test_a_rerun_makes_a_damaged_finished_shard_again(small_dataset, tmp_path, local_ray, capsys):
    copy, shard = damaged_copy(small_dataset, tmp_path)
    capsys.readouterr()
    assert run_main(["generate", *SMALL, "--out", str(copy)]) == 0
    err = capsys.readouterr().err
    assert f"finished shard {shard} fails its checks (shard '{shard}' (webdataset): tar file SHA-256" in err and "(1 to make)" in err
    assert shard_contents(copy) == shard_contents(small_dataset)
    assert run_main(["verify", str(copy)]) == 0


def _samples(dataset: Path, fmt: str) -> list[bytes]:
    """Every sample's rows (tokens, local adjacency, labels), sorted: shards finish, and so
    enter the manifest, in any order."""
    samples = []
    for batch in storage.StreamLoader(storage.ShardStream(dataset, "all", fmt, seed=1), batch_size=8):
        ptr = batch["sample_ptr"].tolist()
        obs, adj, action = (batch[k].numpy() for k in ("obs", "adj", "action"))
        samples += [obs[a:b].tobytes() + (adj[a:b] - a * (adj[a:b] >= 0)).tobytes() + action[a:b].tobytes()
                    for a, b in zip(ptr, ptr[1:])]
    return sorted(samples)


def _generate_both_schemas(tmp_path, args: list[str]) -> dict[int, Path]:
    """The same command with --schema 1 and --schema 2 into tmp_path/v1 and v2, each verified."""
    outs = {}
    for schema in (1, 2):
        outs[schema] = tmp_path / f"v{schema}"
        with redirect_stdout(io.StringIO()):
            assert run_main(["generate", *args, "--schema", str(schema), "--out", str(outs[schema])]) == 0
            assert run_main(["verify", str(outs[schema])]) == 0
    return outs


def test_schema_2_generates_verifies_and_reads_as_schema_1(tmp_path, local_ray):
    """The same command with --schema 1 and --schema 2: plans stored, the same samples read."""
    args = ["--maps", "mazes,random", "--mix", "0.5,0.5", "--instances", "4", "--shard-instances", "2",
            "--max-wait-fraction", "0.2", *COMMON]
    samples = {}
    for schema, out in _generate_both_schemas(tmp_path, args).items():
        manifest = storage.Manifest.load(out)
        assert manifest.schema_version == manifest.config["schema_version"] == schema
        assert {entry["schema_version"] for entry in manifest.shards} == {schema}
        for fmt in storage.FORMATS:
            samples[schema, fmt] = _samples(out, fmt)
    assert samples[1, "zarr"] and all(s == samples[1, "zarr"] for s in samples.values())
    sizes = {s: storage.Manifest.load(tmp_path / f"v{s}").totals["bytes"]["zarr"] for s in (1, 2)}
    assert sizes[2] < sizes[1]


def test_the_authors_neighbour_rule_is_recorded_and_makes_the_tokens(tmp_path, local_ray):
    """`neighbours: manhattan` reaches the manifest and every shard; schema 1 tokenizes with it,
    schema 2 regenerates with it, and the tokens are the tokenizer's under that rule."""
    import tokenizer
    from storage.shards import ZarrShard

    args = ["--maps", "mazes", "--instances", "2", "--shard-instances", "2", *COMMON, "--set", "neighbours=manhattan"]
    samples = {}
    for schema, out in _generate_both_schemas(tmp_path, args).items():
        manifest = storage.Manifest.load(out)
        assert manifest.neighbours == manifest.config["neighbours"] == "manhattan"
        assert {entry["attrs"]["neighbours"] for entry in manifest.shards} == {"manhattan"}
        samples[schema] = _samples(out, "zarr")
    assert samples[1] == samples[2]
    shard = ZarrShard(tmp_path / "v2", storage.Manifest.load(tmp_path / "v2").shards[0])
    block = shard.read(0, shard.num_samples)
    for rule, same in (("manhattan", True), ("path", False)):  # mazes: the rules differ behind walls
        expected = []
        for i, t in zip(shard.sample_instance.tolist(), shard.sample_t.tolist()):
            plan = shard.plans.plan(i)
            context = tokenizer.Context(plan.obstacles, plan.goals, neighbours=rule)
            expected.append(context.tokenize_steps(plan.positions(), [t])[:2])
        obs, adj = (np.concatenate([e[k][0] for e in expected]) for k in (0, 1))
        assert (np.array_equal(block.obs, obs) and np.array_equal(block.adj, adj)) == same, rule
