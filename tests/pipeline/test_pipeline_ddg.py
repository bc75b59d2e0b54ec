"""`relabel.mode: ddg` (the authors' DDG): the window of the largest makespan jump is found and
relabelled with the expert's steps from its start, repeats dropped; its settings; and the
share of every batch the relabelled data then takes (storage.MixedStream), resumed exactly."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import expert
import mapf
import storage
from pipeline import relabel
from pipeline.config import ExpertSettings, GenerateConfig
from pipeline.filters import distinct_samples
from pipeline.relabel import Relabelling, ddg_episode, worst_window
from pipeline.relabel_settings import RelabelSettings
from pipeline.seeds import InstanceSeeds, instance_seed
from pipeline.shard_task import draw_instance
from pipeline.stats import ShardStats
from storage.plans import Plan, tokenize
from tokenizer.vocab import TOKENIZER_VERSION

from pipeline_helpers import run_main


def test_the_worst_window_is_the_first_of_the_largest_jumps_above_the_threshold():
    assert worst_window([20, 21, 30, 31, 40], window=16, jump=3) == 16  # jumps 1, 9, 1, 9
    assert worst_window([20, 22, 25, 27], window=16, jump=3) is None  # jumps 2, 3, 2: none above 3
    assert worst_window([20, 24], window=8, jump=3) == 0
    assert worst_window([20], window=16, jump=3) is None  # one window start, no jump


class StallingExpert:
    """Follows an expert plan but waits during steps [stall, stall + length)."""

    def __init__(self, paths: np.ndarray, stall: int, length: int) -> None:
        self.paths, self.stall, self.length, self.t = paths, stall, length, 0

    def reset(self, instance, seed) -> None:
        self.t = 0

    def act(self, positions, history) -> np.ndarray:
        t, self.t = self.t, self.t + 1
        if self.stall <= t < self.stall + self.length:
            return np.zeros(len(positions), dtype=np.int64)
        j = t if t < self.stall else t - self.length  # the plan's step
        return mapf.moves_between(self.paths[j], self.paths[j + 1]).astype(np.int64)


def test_ddg_relabels_the_window_where_the_policy_stalls_with_the_experts_steps(monkeypatch):
    # Two agents: every plan the expert finds has the shortest makespan, so the jumps are exact.
    config = GenerateConfig(maps=("random",), mix=(1.0,), agents=(2,), expert=ExpertSettings(max_iterations=300), max_episode_steps=60)
    seeds = InstanceSeeds.from_seed(instance_seed(3, "random", 0, 0))
    drawn = draw_instance("random", seeds, config, frozenset(), ShardStats())
    first = expert.solve(drawn.instance.grid, drawn.instance.starts, drawn.instance.goals, seed=0, max_iterations=300)
    assert first.makespan >= 10
    policy = StallingExpert(np.asarray(first.paths), stall=4, length=4)
    monkeypatch.setattr(relabel, "_policy", lambda checkpoint, sample, compile: policy)
    settings = Relabelling("unused.ckpt", "0" * 64, RelabelSettings(mode="ddg", window=4, jump=3, expert_steps=5,
                                                                    fast_iterations=300))
    stats = ShardStats()
    episode = ddg_episode("random", seeds, config, frozenset(), stats, relabelling=settings)

    # The makespan from step 8 is 4 steps later than from step 4: window [4, 8) is relabelled.
    start = 4
    assert episode.steps.tolist() == list(range(start, start + 5)) and stats.no_jump == 0
    np.testing.assert_array_equal(episode.moves[:start], mapf.actions_from_paths(first.paths)[:start])
    plan = expert.solve(drawn.instance.grid, np.asarray(first.paths)[start], drawn.instance.goals,
                        seed=seeds.expert_seed, max_iterations=300)
    np.testing.assert_array_equal(episode.moves[start:], mapf.actions_from_paths(plan.paths)[:5])
    assert episode.rows[0]["cost"] == plan.soc and episode.rows[0]["lower_bound"] == plan.lower_bound
    # a fast solve from every window start of the policy's episode, and the relabel point's
    assert stats.tried == len(range(0, first.makespan + 4, 4)) + 1

    calm = ShardStats()  # a threshold the jump does not pass: nothing is relabelled, and that is counted
    high = Relabelling("unused.ckpt", "0" * 64, RelabelSettings(mode="ddg", window=4, jump=4, fast_iterations=300))
    assert ddg_episode("random", seeds, config, frozenset(), calm, relabelling=high) is None and calm.no_jump == 1


def test_repeated_samples_are_dropped_by_their_hash():
    grid = np.zeros((3, 5), dtype=bool)
    # Agent 0 walks right and back twice, then waits; agent 1 stays on its goal. Steps 0, 2, 4
    # and 5.. stand in the same place with other move histories: distinct, until the history is
    # five waits from step 9 on, so step 10 repeats step 9.
    moves = np.array([[4, 0], [3, 0], [4, 0], [3, 0], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0],
                      [0, 0]], dtype=np.uint8)
    plan = Plan(grid, np.array([[0, 0], [2, 4]]), np.array([[0, 4], [2, 4]]), moves)
    steps = np.arange(len(moves))
    obs, adj = tokenize(plan, steps)
    distinct = distinct_samples(obs, adj)
    assert distinct.tolist() == list(range(10))
    assert distinct_samples(obs[[0, 0, 1]], adj[[0, 0, 1]]).tolist() == [0, 2]


def test_ddg_settings_are_stored_and_periodic_ones_stay_as_they_were():
    periodic = Relabelling("x", "0")
    assert periodic.content() == {"checkpoint_sha256": "0", "every": 4, "horizon": 4, "sample": True}
    ddg = Relabelling("x", "0", RelabelSettings(mode="ddg", share=0.25)).content()
    assert ddg == {"checkpoint_sha256": "0", "sample": True, "mode": "ddg", "window": 16, "jump": 3,
                   "expert_steps": 32, "fast_iterations": 400, "share": 0.25}


# --- the share of every batch ------------------------------------------------------------------

def _dataset(root: Path, agents: int, samples: int, share: float | None) -> Path:
    """A dataset of `samples` one-step samples of `agents` agents each (the agent count tells
    the datasets apart in a batch), declaring `share` as pipeline relabel does."""
    config = {"test": agents} if share is None else {"relabel": {"share": share}}
    manifest = storage.Manifest.create(root, config, val_fraction=0.0, schema_version=2)
    writer = storage.ShardWriter(root, "s0", formats=("zarr",), schema_version=2,
                                 attrs={"tokenizer_version": TOKENIZER_VERSION, "config_hash": manifest.config_hash})
    grid = np.zeros((agents, 4), dtype=bool)
    starts = np.array([[a, 0] for a in range(agents)])
    goals = np.array([[a, 3] for a in range(agents)])
    for i in range(samples // 3):
        moves = np.full((3, agents), 4, dtype=np.uint8)
        writer.add_plan(grid, starts, goals, moves, moves, np.arange(3),
                        {"map_type": "random", "map_hash": str(i), "seed": i, "agents": agents, "cost": 3 * agents,
                         "lower_bound": 3 * agents, "makespan": 3, "solve_ms": 0.0, "optimal": True})
    manifest.add_shard(writer.close())
    return root


def _agents_per_sample(batch: dict) -> list[int]:
    return np.diff(batch["sample_ptr"].numpy()).tolist()


@pytest.mark.parametrize("workers", [0, 2])
def test_the_relabelled_data_takes_its_share_of_every_batch_and_resumes_exactly(tmp_path, workers):
    from training.config import DataConfig
    from training.data import ShardDataModule

    expert_data = _dataset(tmp_path / "expert", agents=3, samples=300, share=None)
    relabelled = _dataset(tmp_path / "ddg", agents=5, samples=60, share=0.25)
    data = DataConfig(path=[str(expert_data), str(relabelled)], format="zarr", shuffle_buffer=64, batch_size=8,
                      num_workers=workers)

    def loader() -> storage.StreamLoader:
        module = ShardDataModule(data, seed=1)
        module.setup("fit")
        assert isinstance(module.train_stream, storage.MixedStream)
        return module.train_dataloader()

    first = loader()
    batches, state = [], None
    for i, batch in zip(range(12), first):
        assert sorted(_agents_per_sample(batch)) == [3] * 6 + [5] * 2  # 25 % of every batch
        batches.append(batch["obs"].clone())
        if i == 6:
            state = first.state_dict()  # taken after batch 6 is handed out
    resumed = loader()
    resumed.load_state_dict(state)
    for expected, batch in zip(batches[7:], resumed):
        assert torch_equal(expected, batch["obs"])

    alone = ShardDataModule(dataclasses.replace(data, path=[str(relabelled)]), seed=1)  # nothing to take a share of
    alone.setup("fit")
    assert isinstance(alone.train_stream, storage.ShardStream)


def torch_equal(a, b) -> bool:
    return a.shape == b.shape and bool((a == b).all())


# --- the loop ------------------------------------------------------------------------------------

@pytest.mark.heavy
def test_a_ddg_loop_runs_from_the_embedded_defaults_and_resumes_after_a_kill(tmp_path, capsys):
    """`pipeline dagger` with relabel.mode ddg and the authors' share, everything else embedded
    but the sizes: killed (SIGKILL, with its Ray) once the relabelling has started, the same
    command finishes the loop, the round fitting on the expert data with the relabelled data
    at 25 % of every batch."""
    import json
    import time

    from test_pipeline_dagger import TINY
    from pipeline_helpers import kill_session, start_cli

    out = tmp_path / "loop"
    argv = ["dagger", "--out", str(out), *TINY, "--set", "relabel.mode=ddg", "--set", "relabel.share=0.25",
            "--set", "relabel.fast_iterations=100", "--set", "expert.settings={maps: random, samples: 120, "
            "shard_size: 60, agents: [4, 8], expert.max_iterations: 300, format: zarr}"]
    log = tmp_path / "first.log"
    process = start_cli(argv, log)
    deadline = time.monotonic() + 900
    while "round_1/relabel" not in json.loads((out / "dagger.json").read_text() if (out / "dagger.json").is_file()
                                              else "{}").get("configs", {}):
        if process.poll() is not None or time.monotonic() > deadline:
            kill_session(process.pid)
            pytest.fail(f"the loop ended or stalled before relabelling:\n{log.read_text()[-3000:]}")
        time.sleep(0.1)
    kill_session(process.pid)
    process.wait()
    state = json.loads((out / "dagger.json").read_text())
    assert sorted(state["stages"]) == ["expert", "round_0/fit", "round_0/select"], log.read_text()[-3000:]

    assert run_main(argv) == 0
    err = capsys.readouterr().err
    for stage in ("expert", "round_0/fit", "round_0/select"):
        assert f"[dagger] {stage}: done" in err
    relabelled = out / "round_1" / "relabel"
    assert f"training data: {relabelled} at 25% of every batch, {out / 'expert'} the rest" in err
    state = json.loads((out / "dagger.json").read_text())
    assert state["result"]["rounds"][1]["data"] == [str(out / "expert"), str(relabelled)]
    relabel = storage.Manifest.load(relabelled).config["relabel"]
    assert (relabel["mode"], relabel["share"], relabel["window"], relabel["expert_steps"]) == ("ddg", 0.25, 16, 32)
    assert run_main(["verify", str(relabelled)]) == 0


def test_the_ddg_settings_at_their_defaults_are_no_part_of_a_loops_identity(tmp_path):
    """So that loops run before them keep their identity."""
    from mapf.config import flatten
    from pipeline import dagger, dagger_settings

    plan = dagger.load_plan(None, [], {"out": str(tmp_path / "a"), "workers": 1, "threads": None})
    ddg = dagger.load_plan(None, ["relabel.mode=ddg"], {"out": str(tmp_path / "b"), "workers": 1, "threads": None})
    without = {k: v for k, v in flatten(plan.settings).items() if k not in dagger_settings.LATER_SETTINGS}
    assert plan.identity == dagger_settings.identity(without, None) != ddg.identity


@pytest.mark.parametrize("flags, message", [
    (["--mode", "dagger"], "--mode: unknown relabel mode 'dagger' (choose from periodic, ddg)"),
    (["--mode", "ddg", "--expert-steps", "0"], "--expert-steps: must be at least 1, got 0"),
    (["--share", "0"], "--share: must be in (0, 1), got 0"),
    (["--set", "relabel.jump=-1"], "--set relabel.jump: must be at least 0, got -1"),
])
def test_bad_ddg_flags_of_pipeline_relabel_exit_2_with_one_line(tmp_path, capsys, flags, message):
    out = tmp_path / "relabelled"
    assert run_main(["relabel", "--checkpoint", str(tmp_path / "absent.ckpt"), "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()
