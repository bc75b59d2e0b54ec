"""`training fit --resume auto`: it continues the newest interrupted run of the same config,
and never a finished run or one of another config; it says which run it chose and why."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch
import yaml

from training.cli import main
from training.config import load_settings
from training.fitting import plan_fit
from training.versions import CHECKPOINT_KEY
from training_synthetic import tiny_model_config, write_dataset


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path, Path]:
    """(config, dataset, run folder) holding one finished 2-step run (version_0)."""
    root = tmp_path_factory.mktemp("auto")
    write_dataset(root / "data")
    config = root / "tiny.yaml"
    config.write_text(yaml.safe_dump({
        "name": "tiny", "model": tiny_model_config().to_dict(),
        "optim": {"lr": 1e-3, "min_lr": 1e-4, "warmup_steps": 1},
        "data": {"batch_size": 2, "num_workers": 0, "shuffle_buffer": 8},
        "trainer": {"max_steps": 2, "accumulate_grad_batches": 1, "precision": "32-true", "accelerator": "cpu",
                    "threads": 1},
        "validation": {"every_n_steps": 0}, "checkpoint": {"every_n_steps": 1},
    }))
    assert main(["fit", "--config", str(config), "--data", str(root / "data"), "--run-dir", str(root / "runs")]) == 0
    return config, root / "data", root / "runs"


def auto_target(config: Path, data: Path, run_dir: Path, *overrides: str):
    settings = load_settings(config, list(overrides), {"data": str(data), "run_dir": str(run_dir)})
    return plan_fit(settings, "auto").target


def copy_run(run_dir: Path, version: int, edit=None) -> Path:
    """version_0 copied as version_<version>, its last.ckpt changed by `edit(checkpoint)`."""
    folder = run_dir / "tiny" / f"version_{version}"
    shutil.copytree(run_dir / "tiny" / "version_0", folder)
    last = folder / "checkpoints" / "last.ckpt"
    if edit is not None:
        checkpoint = torch.load(last, weights_only=True)
        edit(checkpoint)
        torch.save(checkpoint, last)
    return last


def test_a_finished_run_is_never_continued(runs, tmp_path):
    config, data, run_dir = runs
    target = auto_target(config, data, run_dir)
    assert target.resume_from is None and target.version == 1
    assert target.reason == "version_0 finished (step 2 of 2)"


def test_the_newest_interrupted_run_of_this_config_is_continued(runs, tmp_path):
    config, data, _ = runs
    run_dir = tmp_path / "runs"
    shutil.copytree(runs[2], run_dir)

    def unfinished(checkpoint):  # as if it had been stopped at step 2 of 10
        checkpoint[CHECKPOINT_KEY]["config"]["trainer"]["max_steps"] = 10

    interrupted = copy_run(run_dir, 1, unfinished)
    (run_dir / "tiny" / "version_2").mkdir()  # killed before its first checkpoint
    target = auto_target(config, data, run_dir)
    assert target.resume_from == interrupted and target.version == 1
    assert "newest unfinished run of 'tiny'" in target.reason

    def other_seed(checkpoint):
        unfinished(checkpoint)
        checkpoint[CHECKPOINT_KEY]["config"]["seed"] = 7

    copy_run(run_dir, 3, other_seed)  # newer, unfinished, but another config: passed over
    target = auto_target(config, data, run_dir)
    assert target.resume_from == interrupted
    target = auto_target(config, data, run_dir, "seed=7")
    assert target.resume_from == run_dir / "tiny" / "version_3" / "checkpoints" / "last.ckpt"


def test_the_choice_is_printed(runs, capsys):
    config, data, run_dir = runs
    argv = ["fit", "--config", str(config), "--data", str(data), "--run-dir", str(run_dir), "--resume", "auto",
            "--max-steps", "1"]
    assert main(argv) == 0
    first_line = capsys.readouterr().out.splitlines()[0]
    assert first_line.startswith(f"run folder: {run_dir / 'tiny' / 'version_1'} (new run; --resume auto: ")
    assert "version_0 finished (step 2 of 2)" in first_line


def test_a_resume_that_changes_the_schedule_says_so(runs, capsys):
    config, data, run_dir = runs
    last = run_dir / "tiny" / "version_0" / "checkpoints" / "last.ckpt"
    settings = load_settings(config, [], {"data": str(data), "run_dir": str(run_dir), "max_steps": 4})
    capsys.readouterr()
    plan_fit(settings, str(last))  # decay_steps follows max_steps: 2 -> 4
    assert "warning: resuming with another learning-rate schedule (optim.decay_steps 2 -> 4)" in capsys.readouterr().err
    plan_fit(load_settings(config, [], {"data": str(data), "run_dir": str(run_dir)}), str(last))
    assert "warning" not in capsys.readouterr().err
