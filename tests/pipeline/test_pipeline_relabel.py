"""`pipeline relabel`: the samples are the expert's moves from the states the policy reached, with
the policy's own history in the tokens; the run is a resumable, verifiable, reproducible dataset."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import expert
import mapf
import storage
import tokenizer
from pipeline import relabel
from pipeline.config import ExpertSettings, GenerateConfig
from pipeline.relabel import Relabelling, load_relabel, relabel_instance
from pipeline.relabel_settings import RelabelSettings
from pipeline.seeds import InstanceSeeds, instance_seed
from pipeline.shard_task import draw_instance
from pipeline.stats import ShardStats
from storage.writer import file_sha256
from pipeline_helpers import COMMON, run_main
from tokenizer.vocab import TOKENIZER_VERSION
from tokenizer.history import empty_history, push_history


class WaitingPolicy:
    """Never moves: the states it reaches are known without a model."""

    def reset(self, instance, seed) -> None:
        self.agents = instance.agents

    def act(self, positions, history) -> np.ndarray:
        return np.zeros(self.agents, dtype=np.int64)


class RecordingWriter:
    """Keeps what relabel_instance hands to ShardWriter.add_plan."""

    def add_plan(self, obstacles, starts, goals, moves, action, keep, instance) -> int:
        self.moves, self.action, self.keep, self.instance = moves, action, list(keep), instance
        return 0


def relabelled(root: Path, schema_version: int, settings: Relabelling, config: GenerateConfig,
               seeds: InstanceSeeds) -> list[dict]:
    """The samples of one relabelled episode, written to a one-shard dataset and read back."""
    manifest = storage.Manifest.create(root, {"test": "relabel"}, val_fraction=0.0, schema_version=schema_version)
    writer = storage.ShardWriter(root, "episode", formats=("zarr",), schema_version=schema_version,
                                 attrs={"tokenizer_version": TOKENIZER_VERSION, "config_hash": manifest.config_hash})
    written = relabel_instance(writer, "random", seeds, config, frozenset(), None, ShardStats(), relabelling=settings)
    manifest.add_shard(writer.close())
    dataset = storage.open_dataset(root)
    assert written == len(dataset)
    return [dataset[i] for i in range(len(dataset))]


def test_samples_are_the_experts_moves_from_the_states_the_policy_reached(monkeypatch, tmp_path):
    monkeypatch.setattr(relabel, "_policy", lambda checkpoint, sample, compile: WaitingPolicy())
    config = GenerateConfig(maps=("random",), mix=(1.0,), agents=(8,), expert=ExpertSettings(max_iterations=300), max_episode_steps=40)
    settings = Relabelling("unused.ckpt", "0" * 64, RelabelSettings(every=3, horizon=2))
    seeds = InstanceSeeds.from_seed(instance_seed(3, "random", 0, 0))
    samples = relabelled(tmp_path / "v1", 1, settings, config, seeds)
    assert len(samples) > 4 and all(s["instance"]["seed"] == seeds.seed for s in samples)

    # The reference: wait 3 steps, take the expert's first 2 steps from there, and again.
    drawn = draw_instance("random", seeds, config, frozenset(), ShardStats())
    context = tokenizer.Context(drawn.instance.grid, drawn.instance.goals)
    positions, history, t = drawn.instance.starts, empty_history(drawn.agents), 0
    for point in range(2):
        for _ in range(3):  # the policy's turn: it waits
            history, t = push_history(history, np.zeros(drawn.agents, dtype=np.int8)), t + 1
        plan = expert.solve(drawn.instance.grid, positions, drawn.instance.goals, seed=seeds.expert_seed + 1 + point,
                            max_iterations=300)
        for j in range(2):
            sample = samples[2 * point + j]
            tokens, adjacency = context.tokenize(plan.paths[j], history)
            moves = mapf.moves_between(plan.paths[j], plan.paths[j + 1])
            assert sample["t"] == t
            np.testing.assert_array_equal(sample["obs"], tokens)
            np.testing.assert_array_equal(sample["adj"], adjacency)
            np.testing.assert_array_equal(sample["action"], moves)
            history, t = push_history(history, moves), t + 1
        positions = plan.paths[2]

    # Schema 2 stores the episode's plan instead of its tokens: the same samples come back.
    for v1, v2 in zip(samples, relabelled(tmp_path / "v2", 2, settings, config, seeds), strict=True):
        for key in ("obs", "action", "adj", "t"):
            np.testing.assert_array_equal(v1[key], v2[key])


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """An untrained small LC-MAPF: relabelling needs a policy, not a good one."""
    import torch

    from training import Policy
    from training.config import ModelConfig
    from training.model import LCMAPF

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("relabel") / "policy.ckpt"
    Policy(LCMAPF(ModelConfig(width=16, heads=1, head_dim=16, encoder_layers=1, latent_tokens=2,
                              latent_width=16, decoder_layers=1, rounds=1, mlp_ratio=1))).save(path)
    return path


RUN = ["--maps", "random", "--instances", "2", "--shard-instances", "1", "--format", "zarr", *COMMON]


@pytest.mark.heavy
def test_a_relabel_run_is_a_dataset_that_resumes_verifies_and_repeats(local_ray, checkpoint, tmp_path, capsys):
    out = tmp_path / "relabelled"
    assert run_main(["relabel", "--checkpoint", str(checkpoint), "--out", str(out), *RUN]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["relabel"]["checkpoint_sha256"] == file_sha256(checkpoint)
    assert manifest["totals"]["samples"] > 0 and storage.verify(out).ok
    assert f"verified: 2 shards, {manifest['totals']['samples']:,} samples, OK" in capsys.readouterr().out
    assert run_main(["relabel", "--checkpoint", str(checkpoint), "--out", str(out), *RUN]) == 0
    assert "(0 to make)" in capsys.readouterr().err
    assert run_main(["relabel", "--checkpoint", str(checkpoint), "--out", str(out), "--every", "5", *RUN]) == 2

    again = tmp_path / "again"  # the same run again, stored as plans: the same samples
    assert run_main(["relabel", "--checkpoint", str(checkpoint), "--out", str(again), "--schema", "2", *RUN]) == 0
    first, second = by_shard(out), by_shard(again)
    assert first.keys() == second.keys()
    for name, samples in first.items():
        assert len(samples) == len(second[name])
        for a, b in zip(samples, second[name]):
            for key in ("obs", "action", "adj"):
                np.testing.assert_array_equal(a[key], b[key])


def by_shard(path: Path) -> dict[str, list[dict]]:
    """The samples of each shard, in order (the manifest lists shards as they finished)."""
    dataset, shards = storage.open_dataset(path), {}
    for index in range(len(dataset)):
        sample = dataset[index]
        shards.setdefault(sample["shard"], []).append(sample)
    return shards


@pytest.mark.parametrize("arguments, message", [
    (["--checkpoint", "absent.ckpt", "--out", "OUT"], "--checkpoint absent.ckpt: no such file"),
    (["--checkpoint", "NOT_A_CHECKPOINT", "--out", "OUT"], "not a usable training checkpoint"),
    (["--checkpoint", "CKPT", "--out", "OUT", "--every", "0"], "--every: must be at least 1, got 0"),
    (["--checkpoint", "CKPT", "--out", "OUT", "--set", "relabel.every=0"], "--set relabel.every: must be at least 1"),
    (["--checkpoint", "CKPT", "--out", "OUT", "--stuck", "6"], "--stuck: must be at most 5, got 6"),
    (["--checkpoint", "CKPT", "--out", "OUT", "--config", "YAML"], "relabel.yaml:2: relabel.horizon: must be at least 1"),
    (["--checkpoint", "CKPT", "--out", "OUT", "--set", "relabel.evry=2"], "unknown setting 'relabel.evry' (did you "
                                                                         "mean 'relabel.every'?)"),
    (["--checkpoint", "CKPT"], "needs --out DIR"),
    (["--out", "OUT"], "needs --checkpoint CKPT"),
])
def test_bad_input_exits_2_with_one_line(checkpoint, tmp_path, capsys, arguments, message):
    not_a_checkpoint = tmp_path / "text.ckpt"
    not_a_checkpoint.write_text("hello")
    (tmp_path / "relabel.yaml").write_text("relabel:\n  horizon: 0\n")
    names = {"OUT": str(tmp_path / "out"), "CKPT": str(checkpoint), "NOT_A_CHECKPOINT": str(not_a_checkpoint),
             "YAML": str(tmp_path / "relabel.yaml")}
    assert run_main(["relabel", *[names.get(a, a) for a in arguments]]) == 2
    error = capsys.readouterr().err.strip()
    assert message in error and len(error.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_relabels_settings_come_from_the_config_file_set_and_flags_each_overriding_the_last(checkpoint, tmp_path):
    path = tmp_path / "relabel.yaml"
    path.write_text(f"out: {tmp_path / 'out'}\nrelabel:\n  checkpoint: {checkpoint}\n  every: 6\n  horizon: 3\n"
                    "  mode: ddg\n")
    config, relabelling = load_relabel(str(path), {"relabel.horizon": "5"}, ["relabel.every=8", "relabel.window=4"])
    assert relabelling.settings == RelabelSettings(every=8, horizon=5, mode="ddg", window=4)
    assert relabelling.checkpoint == str(checkpoint) and relabelling.checkpoint_sha256 == file_sha256(checkpoint)
    assert config.out == str(tmp_path / "out") and config.neighbours == "path"  # the policy's rule
    _, sampled = load_relabel(str(path), {"relabel.sample": False}, [])
    assert sampled.settings.sample is False and sampled.settings.every == 6


class BlockedPolicy(WaitingPolicy):
    """Agent 0 waits; every other agent moves back and forth (up, then down, as the map allows)."""

    def act(self, positions, history) -> np.ndarray:
        actions = np.where(history[:, -1] == 1, 2, 1).astype(np.int64)
        actions[0] = 0
        return actions


def test_stuck_ends_the_policys_turn_when_an_agent_off_its_goal_has_not_moved(monkeypatch):
    monkeypatch.setattr(relabel, "_policy", lambda checkpoint, sample, compile: BlockedPolicy())
    config = GenerateConfig(maps=("random",), mix=(1.0,), agents=(8,), expert=ExpertSettings(max_iterations=300), max_episode_steps=30)
    seeds = InstanceSeeds.from_seed(instance_seed(3, "random", 0, 0))
    steps = {}
    for stuck in (0, 2):
        writer = RecordingWriter()
        settings = Relabelling("unused.ckpt", "0" * 64, RelabelSettings(every=10, horizon=1, stuck=stuck))
        relabel_instance(writer, "random", seeds, config, frozenset(), None, ShardStats(), relabelling=settings)
        steps[stuck] = writer.keep
    # Agent 0 starts off its goal and waits: without `stuck` the expert comes every 10 policy
    # steps; with stuck=2 after 2 (when the expert has just moved agent 0, after 2 more).
    assert steps[0][:2] == [10, 21]
    assert steps[2][:2] == [2, 5]
    assert Relabelling("x", "0", RelabelSettings(stuck=2)).content()["stuck"] == 2
    assert "stuck" not in Relabelling("x", "0").content()  # configs made before the option stay valid


def test_relabel_workers_compile_the_policy_from_enough_episodes_each():
    from types import SimpleNamespace

    from evaluation.variants import COMPILE_FROM_EPISODES, should_compile
    from pipeline.driver import RELABEL_SAMPLES_PER_EPISODE, _Run

    def left(instances, samples, pending, shards):
        run = SimpleNamespace(config=SimpleNamespace(instances=instances, samples=samples),
                              pending=[None] * pending, prepared=SimpleNamespace(shards=[None] * shards))
        return _Run._episodes_left(run)

    assert left(800, None, pending=40, shards=40) == 800
    assert left(800, None, pending=10, shards=40) == 200  # a resumed run plays what is left
    assert left(None, 4096, pending=8, shards=8) == 4096 // RELABEL_SAMPLES_PER_EPISODE
    assert should_compile("auto", left(800, None, 40, 40), workers=2)  # the CPU recipe's rounds
    assert not should_compile("auto", left(2 * COMPILE_FROM_EPISODES - 1, None, 4, 4), workers=2)


def test_relabelled_data_is_tokenized_with_the_policys_neighbour_rule(local_ray, tmp_path, capsys):
    """Unless told otherwise (`--set neighbours=...`), a relabel run records and tokenizes with
    the rule the policy was trained on, so its data joins the policy's own."""
    import torch

    from training import Policy
    from training.config import ModelConfig
    from training.model import LCMAPF

    torch.manual_seed(0)
    path = tmp_path / "manhattan.ckpt"
    Policy(LCMAPF(ModelConfig(width=16, heads=1, head_dim=16, encoder_layers=1, latent_tokens=2, latent_width=16,
                              decoder_layers=1, rounds=1, mlp_ratio=1)), neighbours="manhattan").save(path)
    run = ["--maps", "random", "--instances", "1", "--shard-instances", "1", "--format", "zarr", *COMMON]
    for flags, rule in (([], "manhattan"), (["--set", "neighbours=path"], "path")):
        out = tmp_path / rule
        assert run_main(["relabel", "--checkpoint", str(path), "--out", str(out), *run, *flags]) == 0
        manifest = storage.Manifest.load(out)
        assert manifest.neighbours == rule and {e["attrs"]["neighbours"] for e in manifest.shards} == {rule}


def test_the_policy_clock_charges_its_block_less_the_experts_solving_even_when_it_raises(monkeypatch):
    clock = iter([10.0, 13.5, 20.0, 21.0])  # perf_counter at each block's start and end
    monkeypatch.setattr(relabel.time, "perf_counter", lambda: next(clock))
    stats = ShardStats(expert_seconds=1.0)
    with relabel.policy_clock(stats):
        stats.expert_seconds += 2.0  # what solve() inside adds
    assert stats.policy_seconds == pytest.approx(1.5)
    with pytest.raises(RuntimeError), relabel.policy_clock(stats):
        raise RuntimeError("the simulator changed a collision-free expert step")
    assert stats.policy_seconds == pytest.approx(2.5)
