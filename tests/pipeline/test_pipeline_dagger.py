"""`pipeline dagger`: bad settings refused before any work (a stage setting's by its own line);
the loop end to end, resumed after a SIGTERM and after a failed stage without redoing the
finished ones, and its exported policy; another config into the same folder refused; a loop
started before stage settings were mappings resumes."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
from pathlib import Path

import pytest

from mapf.config import ConfigError
from pipeline import dagger, dagger_report

from pipeline_helpers import COMMON, run_main

# The smallest loop that exercises every stage: a reused expert dataset, one round, tiny fits.
TINY = ["--workers", "1", "--threads", "1", "--set", "train.steps=4", "--set", "round.steps=2", "--set", "rounds=1",
        "--set", "relabel.instances=4", "--set", "relabel.settings={maps: random, agents: [4, 6], "
        "expert.max_iterations: 300, shard_instances: 4, format: zarr}", "--set", "select.instances=1",
        "--set", "select.agents=4", "--set", "select.map_types=random", "--set", "select.candidates=2",
        "--set", "select.max_episode_steps=32",
        "--set", "train.settings={validation.every_n_steps: 0, data.batch_size: 2}"]


@pytest.fixture(scope="module")
def expert_data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("expert") / "data"
    assert run_main(["generate", "--maps", "random", "--samples", "120", "--shard-size", "60", "--format", "zarr",
                     *COMMON, "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("flags, message", [
    (["--set", "rounds=-1"], "--set rounds: must be at least 0, got -1"),
    (["--set", "round.mode=mixed"], "--set round.mode: unknown mode 'mixed'"),
    (["--set", "select.map_types=forest"], "unknown map type 'forest'"),
    (["--set", "expert.data=/nonexistent"], "--set expert.data: not a dataset"),
    (["--set", "relabel.settings={agents: 0}"], "--set relabel.settings.agents: must be at least 1, got 0"),
    (["--set", "train.settings={optim: {lr: fast}}"], "--set train.settings.optim.lr: expected a number, got 'fast'"),
    (["--set", "train.settings=[optim.lr=1]"], "--set train.settings: expected a mapping of settings (key: value)"),
    (["--set", 'relabel.set=["agents=4"]'], "--set relabel.set=[\"agents=4\"]: 'relabel.set' is now 'relabel.settings'"),
    (["--set", "train.config=absent.yaml"], "--set train.config: absent.yaml: no such file, nor a packaged train config"),
    (["--set", "relabel.stuck=9"], "--set relabel.stuck: must be at most 5, got 9"),
    (["--set", "init.checkpoint=/nonexistent.ckpt"], "--set init.checkpoint: /nonexistent.ckpt: no such checkpoint"),
    (["--set", "round.window=2"], "--set round.window: applies to round.mode fine_tune"),
    # DDG relabelling's (test_pipeline_ddg.py)
    (["--set", "relabel.mode=dagger"], "--set relabel.mode: unknown relabel mode 'dagger'"),
    (["--set", "relabel.share=0.25", "--set", "round.mode=fine_tune"], "--set relabel.share: applies to round.mode aggregate"),
    (["--set", "relabel.share=1.5"], "--set relabel.share: must be in (0, 1), got 1.5"),
    (["--set", "relabel.window=0"], "--set relabel.window: must be at least 1, got 0"),
])
def test_bad_settings_are_refused_before_any_work(tmp_path, capsys, flags, message):
    out = tmp_path / "loop"
    assert run_main(["dagger", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_an_unsuitable_out_folder_is_refused_with_one_line(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for out, message in ((blocker, "--out " + str(blocker) + ": exists and is not a folder"),
                         (Path("/proc/lcmapf-dagger-test"), "cannot write in /proc")):
        assert run_main(["dagger", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and err.count("\n") == 0
    assert blocker.read_text() == "not a folder"


def test_a_stage_in_progress_resumes_with_the_config_it_started_with(tmp_path, monkeypatch):
    """As after an upgrade that changed a default: the stage keeps its recorded config, all but
    the run settings (here --workers), which come from the new run."""
    started = []

    def interrupted(config, relabel):
        started.append(config)
        raise dagger.Interrupted("stopped")

    monkeypatch.setattr(dagger, "_generate", interrupted)
    plan = dagger.load_plan(None, ["expert.settings={instances: 6, expert: {max_iterations: 300}}"],
                            {"out": str(tmp_path / "loop"), "workers": 2, "threads": None})
    with pytest.raises(dagger.Interrupted):
        dagger.Loop(plan).run()
    expert = plan.expert_config
    upgraded = dataclasses.replace(plan, expert_config=dataclasses.replace(
        expert, schema=1, expert=dataclasses.replace(expert.expert, max_iterations=9), workers=1))
    with pytest.raises(dagger.Interrupted):
        dagger.Loop(upgraded).run()
    first, resumed = started
    assert (first.schema, first.expert.max_iterations, first.workers) == (2, 300, 2)
    assert resumed == dataclasses.replace(first, workers=1)
    assert dagger.read_state(plan.out)["configs"]["expert"]["schema"] == 2


@pytest.mark.heavy
def test_the_loop_runs_resumes_after_a_failed_stage_and_refuses_another_config(tmp_path, capsys, monkeypatch,
                                                                                expert_data):
    out = tmp_path / "loop"
    argv = ["dagger", "--out", str(out), "--set", f"expert.data={expert_data}", *TINY]
    with monkeypatch.context() as patch:  # a SIGTERM while the first candidate plays
        patch.setattr(dagger_report, "held_out_success",
                      lambda select, workers, checkpoint: os.kill(os.getpid(), signal.SIGTERM))
        assert run_main(argv) == 130
    assert "round 0's selection was interrupted (0 of 2 candidates scored)" in capsys.readouterr().err
    assert sorted(json.loads((out / "dagger.json").read_text())["stages"]) == ["expert", "round_0/fit"]

    monkeypatch.setenv("LCMAPF_FAIL_SHARD", "random-00000:9")  # the relabel shard fails every retry
    assert run_main(argv) == 1
    state = json.loads((out / "dagger.json").read_text())
    assert sorted(state["stages"]) == ["expert", "round_0/fit", "round_0/select"]
    fitted = Path(state["stages"]["round_0/fit"]["version_dir"])
    assert sorted(p.name for p in (fitted / "checkpoints").glob("step-*.ckpt")) == [
        "step-00000002.ckpt", "step-00000004.ckpt"]
    capsys.readouterr()

    monkeypatch.delenv("LCMAPF_FAIL_SHARD")
    assert run_main(argv) == 0
    captured = capsys.readouterr()
    for stage in ("expert", "round_0/fit", "round_0/select"):
        assert f"[dagger] {stage}: done" in captured.err  # not redone
    assert "[dagger] round_1/select: step 2: " in captured.err  # each candidate's score as it is measured
    state = json.loads((out / "dagger.json").read_text())
    rounds = state["result"]["rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and rounds[1]["steps"] == 2
    assert rounds[1]["data"] == [str(expert_data), str(out / "round_1" / "relabel")]  # the aggregate
    assert rounds[1]["agent_rows"] > rounds[0]["agent_rows"]
    assert Path(state["result"]["chosen"]).is_file()
    assert not (out / "round_0" / "fit" / "fit" / "version_1").exists()  # round 0 was not trained again
    scores = json.loads((out / "round_1" / "selection.json").read_text())
    assert len(scores) == 2 and all(0.0 <= s["mean"] <= 1.0 for s in scores.values())
    assert "held-out success" in captured.out and "chosen checkpoint:" in captured.out
    assert all(stage["wall_s"] >= 0 for stage in state["stages"].values())
    _check_exported_policy(out, Path(state["result"]["chosen"]))

    assert run_main([*argv, "--threads", "2"]) == 0  # how fast is no part of the loop's identity
    assert "[dagger] round_1/select: done" in capsys.readouterr().err
    assert run_main(argv + ["--set", "relabel.every=2"]) == 2
    assert "holds a DAgger loop of another config" in capsys.readouterr().err
    assert run_main(argv + ["--set", "rounds=2"]) == 0  # one more round extends the finished loop
    err = capsys.readouterr().err
    assert "[dagger] round_1/select: done" in err and "[dagger] round_2/relabel ..." in err
    assert [r["round"] for r in json.loads((out / "dagger.json").read_text())["result"]["rounds"]] == [0, 1, 2]


@pytest.mark.heavy
def test_a_loop_from_a_given_policy_fine_tunes_on_the_newest_relabelled_data(tmp_path, capsys):
    """init.checkpoint is round 0 (scored, not trained, no expert data); round.window=2 fits
    each round on its own and the previous round's relabelled data."""
    out = tmp_path / "loop"
    argv = ["dagger", "--out", str(out), *TINY, "--set", "init.checkpoint=pretrained", "--set", "round.mode=fine_tune",
            "--set", "round.window=2", "--set", "rounds=2"]
    assert run_main(argv) == 0
    state = json.loads((out / "dagger.json").read_text())
    assert "expert" not in state["stages"] and "round_0/fit" not in state["stages"]
    assert not (out / "expert").exists() and not (out / "round_0" / "fit").exists()
    rounds = state["result"]["rounds"]
    assert rounds[0]["steps"] == 0 and rounds[0]["data"] == [] and rounds[0]["round_pick"].endswith("lcmapf-cpu.ckpt")
    relabelled = [str(out / f"round_{k}" / "relabel") for k in (1, 2)]
    assert rounds[1]["data"] == relabelled[:1] and rounds[2]["data"] == relabelled
    assert "[dagger] round_0/select: step 0: " in capsys.readouterr().err
    # the starting policy counts by its content: a copy elsewhere is the same loop
    copy = tmp_path / "start.ckpt"
    copy.write_bytes(Path(rounds[0]["round_pick"]).read_bytes())
    assert run_main([*argv, "--set", f"init.checkpoint={copy}"]) == 0
    assert "[dagger] round_2/select: done" in capsys.readouterr().err


def _check_exported_policy(out: Path, chosen: Path) -> None:
    """OUT/policy.ckpt holds the chosen checkpoint's weights alone; policy.json says how they
    were made, with no path of this machine in it."""
    import torch

    from training.policy import Policy

    exported, picked = Policy.load(out / "policy.ckpt").model.state_dict(), Policy.load(chosen).model.state_dict()
    assert exported.keys() == picked.keys() and all(torch.equal(exported[k], picked[k]) for k in picked)
    assert (out / "policy.ckpt").stat().st_size < chosen.stat().st_size / 2  # no optimizer state
    text = (out / "policy.json").read_text()
    recipe = json.loads(text)
    assert str(out) not in text and recipe["result"]["chosen"].startswith("round_")
    assert recipe["commit"] and recipe["identity"] and recipe["settings"]["rounds"] == 1


def test_a_stage_settings_error_names_the_items_own_file_and_line(tmp_path, capsys):
    config = tmp_path / "loop.yaml"
    config.write_text("rounds: 1\nrelabel:\n  settings:\n    maps: [random]\n    agents: [4, 0]\n"
                      "train:\n  settings:\n    optim:\n      lrr: 1.0\n")
    for text, message in (
            (None, "loop.yaml:5: relabel.settings.agents: must be at least 1, got 0"),
            ("relabel:\n  settings: {maps: [random], max_iterations: 9}\n",
             "loop.yaml:2: relabel.settings.max_iterations: 'max_iterations' is now 'expert.max_iterations'"),
            ("train:\n  settings:\n    optim:\n      lrr: 1.0\n",
             "loop.yaml:4: train.settings.optim.lrr: unknown setting 'optim.lrr' (did you mean 'optim.lr'?)"),
            ("expert:\n  set: [seed=1]\n", "loop.yaml:2: 'expert.set' is now 'expert.settings'")):
        if text is not None:
            config.write_text(text)
        assert run_main(["dagger", "--config", str(config), "--out", str(tmp_path / "loop")]) == 2
        err = capsys.readouterr().err.strip()
        assert err == f"error: {config.parent}/{message}", err


@pytest.mark.parametrize("name, config", [("embedded", None), ("cpu-recipe", "configs/dagger/cpu-recipe.yaml")])
def test_a_loop_started_when_stage_settings_were_lists_resumes(tmp_path, monkeypatch, name, config):
    """dagger.json as the code before the mappings wrote it (its settings' KEY=VALUE lists and
    their identity): the same loop, now written as mappings, resumes its finished stages; a
    changed setting is still another loop."""
    out = tmp_path / "loop"
    out.mkdir()
    fixture = Path(__file__).parent / "fixtures" / f"dagger-state-before-mappings-{name}.json"
    (out / "dagger.json").write_text(fixture.read_text())
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    flags = {"out": str(out), "workers": 1, "threads": None}
    plan = dagger.load_plan(config, [], flags)
    loop = dagger.Loop(plan)
    assert loop.stage("expert", lambda: pytest.fail("a finished stage ran again"))["wall_s"] == 12.5
    loop.stage("round_0/fit", lambda: {"steps": 0})  # the next stage's record
    state = dagger.read_state(out)
    assert state["identity"] == plan.identity != json.loads(fixture.read_text())["identity"]  # today's from now on
    assert dagger.load_plan(config, [], flags).identity == plan.identity
    with pytest.raises(ConfigError, match="holds a DAgger loop of another config"):
        dagger.load_plan(config, ["relabel.every=2"], flags)


def test_set_changes_one_item_of_a_stage_s_settings(tmp_path: Path) -> None:
    flags = {"out": str(tmp_path / "loop")}
    recipe = dagger.load_plan("cpu-recipe", [], flags)
    plan = dagger.load_plan("cpu-recipe", ["expert.settings.seed=8", "train.settings.optim.lr=2.0e-3"], flags)
    assert (recipe.expert_config.seed, plan.expert_config.seed) == (7, 8)
    assert plan.expert_config.instances == recipe.expert_config.instances == 3000  # the other items kept
    assert plan.settings.train.settings == {**recipe.settings.train.settings, "optim.lr": 2.0e-3}
    assert plan.identity != recipe.identity
    with pytest.raises(ConfigError, match=r"--set expert.settings.agents: must be at least 1, got 0"):
        dagger.load_plan("cpu-recipe", ["expert.settings.agents=0"], flags)
