"""`training fit` under faults: SIGKILL and a full disk while a checkpoint is written, and
checkpoints damaged on disk. Every checkpoint under its name stays whole, `--resume auto`
continues from the newest one that loads, and the weights at the end equal an uninterrupted
run's; an explicitly named damaged checkpoint is one line and exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch

from fault_run import assert_killed, run_with_fault
from test_training_fit import assert_same_training_state, write_config
from training.cli import main
from training.versions import read_checkpoint

STEPS, EVERY = 6, 2
# ModelCheckpoint writes step-N.ckpt, then last.ckpt, every EVERY steps: the checkpoint writes
# of step 4 are the 3rd and the 4th.
STEP_4_FILE, STEP_4_LAST = 3, 4
CUT = 20_000  # bytes of the checkpoint written when the fault strikes (a whole one is larger)


@pytest.fixture(scope="module")
def config(tmp_path_factory) -> Path:
    return write_config(tmp_path_factory.mktemp("fit-faults") / "tiny.yaml", trainer={
        "max_steps": STEPS, "accumulate_grad_batches": 1}, validation={"every_n_steps": 0},
        checkpoint={"every_n_steps": EVERY})


def fit_args(config: Path, dataset: Path, run_dir: Path, *extra: str) -> list[str]:
    return ["fit", "--config", str(config), "--data", str(dataset), "--run-dir", str(run_dir), *extra]


@pytest.fixture(scope="module")
def straight(config, dataset, tmp_path_factory) -> dict:
    """The final checkpoint of an uninterrupted run."""
    run_dir = tmp_path_factory.mktemp("straight")
    assert main(fit_args(config, dataset, run_dir)) == 0
    return torch.load(checkpoints(run_dir) / "last.ckpt", weights_only=True)


def checkpoints(run_dir: Path, version: int = 0) -> Path:
    return run_dir / "tiny" / f"version_{version}" / "checkpoints"


def resume_auto(config: Path, dataset: Path, run_dir: Path, capsys) -> str:
    """`--resume auto` in this process; the line naming what it resumed from."""
    assert main(fit_args(config, dataset, run_dir, "--resume", "auto")) == 0
    return capsys.readouterr().out.splitlines()[0]


def assert_whole(folder: Path) -> list[str]:
    """Every checkpoint under its name loads; their names."""
    names = sorted(path.name for path in folder.glob("*.ckpt"))
    for name in names:
        read_checkpoint(folder / name)
    return names


def test_a_kill_while_a_checkpoint_is_written_leaves_the_others_whole(config, dataset, straight, tmp_path, capsys):
    run_dir = tmp_path / "runs"
    result = run_with_fault("training.cli", fit_args(config, dataset, run_dir), f"checkpoint#{STEP_4_FILE}=kill@{CUT}")
    assert_killed(result)
    folder = checkpoints(run_dir)
    # It died mid-write: the partial file lies under a temporary name, step-4 is not there.
    assert [p.stat().st_size for p in folder.glob(".step-00000004.ckpt.tmp-*")] == [CUT]
    assert assert_whole(folder) == ["last.ckpt", "step-00000002.ckpt"]
    line = resume_auto(config, dataset, run_dir, capsys)
    assert f"resuming from {folder / 'last.ckpt'}" in line and "version_0" in line
    assert_same_training_state(torch.load(folder / "last.ckpt", weights_only=True), straight)
    assert not list(folder.glob(".*")), "the killed writer's temporary is removed when the file is written again"
    assert not checkpoints(run_dir, 1).exists()


def test_a_full_disk_while_last_ckpt_is_written_resumes_from_the_newer_step_file(config, dataset, straight,
                                                                                 tmp_path, capsys):
    run_dir = tmp_path / "runs"
    result = run_with_fault("training.cli", fit_args(config, dataset, run_dir),
                            f"checkpoint#{STEP_4_LAST}=enospc@{CUT}")
    assert result.returncode == 1, result.stderr[-3000:]
    error = result.stderr.strip().splitlines()[-1]
    assert error.startswith("error: [Errno 28] No space left on device") and "--resume auto" in error
    folder = checkpoints(run_dir)
    assert not list(folder.glob(".*")), "a failed write leaves no temporary behind"
    assert assert_whole(folder) == ["last.ckpt", "step-00000002.ckpt", "step-00000004.ckpt"]
    assert read_checkpoint(folder / "last.ckpt")["global_step"] == 2  # the write of step 4 failed
    line = resume_auto(config, dataset, run_dir, capsys)
    assert f"resuming from {folder / 'step-00000004.ckpt'}" in line
    assert "skipped last.ckpt: step 2, step-00000004.ckpt is newer" in line
    assert_same_training_state(torch.load(folder / "last.ckpt", weights_only=True), straight)


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def test_resume_auto_passes_over_damaged_newest_checkpoints(config, dataset, straight, tmp_path, capsys):
    """The issue's run: the newest checkpoints cut to half (copied, synced or stored by
    something that is not atomic); the newest whole one, step 4, is continued to the end."""
    run_dir = tmp_path / "runs"
    assert main(fit_args(config, dataset, run_dir)) == 0
    folder = checkpoints(run_dir)
    truncate(folder / "last.ckpt")
    truncate(folder / "step-00000006.ckpt")
    capsys.readouterr()
    line = resume_auto(config, dataset, run_dir, capsys)
    assert f"resuming from {folder / 'step-00000004.ckpt'}" in line
    assert "skipped last.ckpt: not a usable training checkpoint (a damaged or truncated PyTorch file)" in line
    assert "skipped step-00000006.ckpt: not a usable" in line
    assert_same_training_state(torch.load(folder / "last.ckpt", weights_only=True), straight)


def test_a_run_whose_every_checkpoint_is_damaged_is_passed_over(config, dataset, tmp_path, capsys):
    folder = checkpoints(tmp_path / "runs")
    folder.mkdir(parents=True)
    (folder / "last.ckpt").write_bytes(b"PK\x03\x04 cut")
    main(fit_args(config, dataset, tmp_path / "runs", "--resume", "auto", "--max-steps", "1"))
    line = capsys.readouterr().out.splitlines()[0]
    assert f"run folder: {checkpoints(tmp_path / 'runs', 1).parent} (new run; --resume auto: version_0 has no " \
           "checkpoint that loads (last.ckpt: not a usable training checkpoint" in line


def test_an_explicit_damaged_checkpoint_is_one_line_and_exit_2(config, dataset, straight, tmp_path, capsys):
    damaged = tmp_path / "damaged.ckpt"
    damaged.write_bytes(b"PK\x03\x04" + bytes(100))
    with pytest.raises(SystemExit) as exit_info:
        main(fit_args(config, dataset, tmp_path / "runs", "--resume", str(damaged)))
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip()
    assert error == f"error: {damaged}: not a usable training checkpoint (a damaged or truncated PyTorch file)"
    assert not (tmp_path / "runs").exists()
