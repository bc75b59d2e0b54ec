"""Bad input to `training evaluate`: one clear line on stderr, exit code 2, nothing written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from evaluation_helpers import evaluate_main as main

REPO = Path(__file__).resolve().parents[2]


def _fails(capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: "), err
    assert message in err, err


def test_missing_suite(capsys, benchmark_dir: Path, tmp_path: Path) -> None:
    _fails(capsys, ["--policy", "greedy", "--benchmark", str(benchmark_dir), "--suite", "random,forest",
                    "--out", str(tmp_path / "out")], "no suite 'forest'")
    assert not (tmp_path / "out").exists()


def test_missing_benchmark_folder(capsys, tmp_path: Path) -> None:
    _fails(capsys, ["--policy", "greedy", "--benchmark", str(tmp_path / "none"), "--suite", "random"],
           "benchmark folder not found")


def test_agents_beyond_a_suite(capsys, benchmark_dir: Path) -> None:
    _fails(capsys, ["--policy", "greedy", "--benchmark", str(benchmark_dir), "--suite", "random,puzzles",
                    "--agents", "4,8"], "8 agents requested, its scenarios have 4")


def test_checkpoint_that_is_not_one(capsys, benchmark_dir: Path, tmp_path: Path) -> None:
    fake = tmp_path / "model.ckpt"
    fake.write_text("not a checkpoint\n")
    _fails(capsys, ["--checkpoint", str(fake), "--benchmark", str(benchmark_dir), "--suite", "puzzles"],
           f"{fake}: not a usable training checkpoint (not a PyTorch file)")
    _fails(capsys, ["--checkpoint", str(tmp_path / "absent.ckpt"), "--benchmark", str(benchmark_dir)],
           "absent.ckpt: checkpoint not found")


@pytest.mark.parametrize(
    "flags,message",
    [
        (["--policy", "greedy", "--comm-rounds", "2"], "--comm-rounds: applies to the model policy only"),
        (["--policy", "expert", "--shield", "cs-pibt"], "--shield: applies to the model and greedy policies only"),
        (["--policy", "model"], "--policy model needs --checkpoint"),
        ([], "nothing to evaluate"),
        (["--policy", "random", "--max-instances", "0"], "--max-instances: must be at least 1, got 0"),
        (["--policy", "random", "--workers", "0"], "--workers: must be at least 1, got 0"),
        (["--policy", "random", "--threads", "0"], "--threads: must be at least 1, got 0"),
        (["--policy", "expert", "--expert-iterations", "0"], "--expert-iterations: must be at least 1, got 0"),
        (["--policy", "expert", "--set", "expert.time_limit=null"], "--set expert.time_limit: the expert needs a budget"),
        (["--policy", "random", "--animate", "puzzles/x"], "--animate: expected SUITE/SCENARIO/AGENTS"),
    ],
)
def test_bad_flags(capsys, benchmark_dir: Path, flags: list[str], message: str) -> None:
    _fails(capsys, ["--benchmark", str(benchmark_dir), "--suite", "puzzles", *flags], message)


def test_an_unreachable_cluster_is_refused_at_once(capsys, benchmark_dir: Path, tmp_path: Path) -> None:
    _fails(capsys, ["--policy", "greedy", "--benchmark", str(benchmark_dir), "--suite", "puzzles", "--workers", "2",
                    "--address", "127.0.0.1:1", "--out", str(tmp_path / "out")],
           "--address 127.0.0.1:1: no Ray head node answers there")
    assert not (tmp_path / "out").exists()


def test_an_unrelated_out_folder_is_refused(capsys, benchmark_dir: Path, tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text("my own numbers")
    _fails(capsys, ["--policy", "greedy", "--benchmark", str(benchmark_dir), "--suite", "puzzles", "--out", str(mine)],
           "folder is not empty and holds no run.json or episodes.jsonl of an earlier run")
    assert (mine / "summary.json").read_text() == "my own numbers"
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    _fails(capsys, ["--policy", "greedy", "--benchmark", str(benchmark_dir), "--suite", "puzzles",
                    "--out", str(blocker)], "exists and is not a folder")


def test_bad_model_values(capsys, benchmark_dir: Path, tmp_path: Path) -> None:
    ckpt = tmp_path / "m.ckpt"
    ckpt.write_text("x")
    base = ["--checkpoint", str(ckpt), "--benchmark", str(benchmark_dir), "--suite", "puzzles"]
    _fails(capsys, base + ["--message-failure", "0,1.5"], "--message-failure: must be in [0, 1], got 1.5")
    _fails(capsys, base + ["--neighbor-limit", "14"], "--neighbor-limit: must be at most 13, got 14")
    _fails(capsys, base + ["--comm-rounds", "0"], "--comm-rounds: must be at least 1, got 0")
    _fails(capsys, base + ["--compile", "sometimes"], "--compile: expected true, false or auto, got 'sometimes'")
    _fails(capsys, base + ["--sample", "--temperature", "0.5,0"], "--temperature: must be")
    _fails(capsys, base + ["--temperature", "0.5"], "--temperature: applies to sampled actions only (add --sample)")
    _fails(capsys, ["--policy", "greedy", "--benchmark", str(benchmark_dir), "--compile", "true"],
           "--compile: applies to the model policy only")


def test_bad_config_file(capsys, benchmark_dir: Path, tmp_path: Path) -> None:
    config = tmp_path / "eval.yaml"
    config.write_text("suite: [puzzles]\ncomm_round: 3\n")
    _fails(capsys, ["--policy", "greedy", "--config", str(config)], "eval.yaml:2: unknown setting 'comm_round' (did you mean 'comm_rounds'?)")
    config.write_text("plots: maybe\n")
    _fails(capsys, ["--policy", "greedy", "--config", str(config)], "eval.yaml:1: plots: expected true or false")
    config.write_text("agents: [two]\n")
    _fails(capsys, ["--policy", "greedy", "--config", str(config)], "agents:")
    _fails(capsys, ["--policy", "greedy", "--config", str(tmp_path / "none.yaml")], "cannot read config")


def test_the_module_exits_2_with_one_line(tmp_path: Path) -> None:
    env = {**os.environ, "LCMAPF_POGEMA_BENCHMARK": str(tmp_path / "none")}
    done = subprocess.run([sys.executable, "-m", "training.cli", "evaluate", "--policy", "greedy"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stdout == "" and done.stderr.strip().count("\n") == 0
    assert "benchmark folder not found" in done.stderr


def test_every_shipped_config_is_valid() -> None:
    from evaluation.settings import load_settings

    configs = sorted((REPO / "configs" / "eval").glob("*.yaml"))
    assert len(configs) >= 5
    sweeps = {path.stem: load_settings(path=path, overrides=["checkpoint=any.ckpt"]) for path in configs}
    assert sweeps["ablation-rounds"].comm_rounds == (1, 2, 3, 4, 5, 6, 7, 8)
    assert sweeps["ablation-rounds"].suite == ("warehouse",)
    assert sweeps["ablation-message-failure"].message_failure == (0.0, 0.2, 0.5)
    assert sweeps["ablation-neighbors"].neighbor_limit == (1, 2, 4, 8, 13)
    assert sweeps["pogema"].expert.time_limit == 1.0


def test_the_expert_section_and_its_old_keys(capsys, tmp_path: Path) -> None:
    from evaluation.settings import load_settings

    config = tmp_path / "eval.yaml"
    config.write_text("policy: [expert]\nexpert:\n  mode: lacam\n  max_iterations: 20\n")
    settings = load_settings(path=config, overrides=["expert.time_limit=0.5"])
    assert (settings.expert.mode, settings.expert.max_iterations, settings.expert.time_limit) == ("lacam", 20, 0.5)
    # The flags keep their names, mapped onto the section's keys.
    flagged = load_settings(path=config, flags={"expert.max_iterations": ("--expert-iterations", "30")})
    assert flagged.expert.max_iterations == 30
    # A key from before the section: one line naming its new key.
    config.write_text("policy: [expert]\nexpert_iterations: 20\n")
    _fails(capsys, ["--config", str(config)], "eval.yaml:2: 'expert_iterations' is now 'expert.max_iterations'")
    _fails(capsys, ["--policy", "expert", "--set", "expert_mode=lacam"], "'expert_mode' is now 'expert.mode'")
    _fails(capsys, ["--policy", "expert", "--set", "expert_time_limit=2"], "'expert_time_limit' is now 'expert.time_limit'")


def test_unknown_policy_and_checkpoint_without_model(capsys, benchmark_dir: Path, tmp_path: Path) -> None:
    base = ["--benchmark", str(benchmark_dir), "--suite", "puzzles"]
    _fails(capsys, base + ["--policy", "greedy,oracle"], "unknown policy 'oracle'")
    _fails(capsys, base + ["--policy", "greedy", "--checkpoint", str(tmp_path / "x.ckpt")],
           "--checkpoint: applies to the model policy only (--policy is greedy)")
