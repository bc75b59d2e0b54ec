"""`training fit` under 2-process DDP on the CPU: rank 0, the one that writes checkpoints,
SIGKILLed while it writes one. The checkpoints before it stay whole and `--resume auto`
reaches the uninterrupted run's weights and optimizer moments bit for bit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from mapf.faults import ENV_VAR
from pipeline_helpers import kill_session
from test_fit_faults import CUT, EVERY, STEP_4_FILE, STEPS, assert_whole, checkpoints
from test_training_ddp import assert_identical, environment, fit_command
from test_training_fit import write_config

pytestmark = pytest.mark.heavy

REPO = Path(__file__).resolve().parents[2]


def ddp_fit(config: Path, dataset: Path, run_dir: Path, *extra: str, fault: str | None = None) -> tuple[int, str]:
    """A 2-rank fit in a session of its own; (rank 0's exit code, its output). The whole session
    is killed afterwards: a rank whose peer died waits for it at the next collective."""
    env = environment() | ({ENV_VAR: fault} if fault else {})
    process = subprocess.Popen([sys.executable, "-m", "training.cli", *fit_command(config, dataset, run_dir, *extra)],
                               cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    try:
        output, _ = process.communicate(timeout=300)
    finally:
        kill_session(process.pid)
    return process.returncode, output


def test_rank_0_killed_while_it_writes_a_checkpoint(dataset, tmp_path):
    config = write_config(tmp_path / "tiny.yaml", trainer={"max_steps": STEPS, "accumulate_grad_batches": 1},
                          validation={"every_n_steps": 0}, checkpoint={"every_n_steps": EVERY})
    code, output = ddp_fit(config, dataset, tmp_path / "straight")
    assert code == 0, output[-3000:]

    run_dir = tmp_path / "killed"
    code, output = ddp_fit(config, dataset, run_dir, fault=f"checkpoint#{STEP_4_FILE}=kill@{CUT}")
    assert code < 0, output[-3000:]
    folder = checkpoints(run_dir)
    assert [p.stat().st_size for p in folder.glob(".step-00000004.ckpt.tmp-*")] == [CUT]
    assert assert_whole(folder) == ["last.ckpt", "step-00000002.ckpt"]

    code, output = ddp_fit(config, dataset, run_dir, "--resume", "auto")
    assert code == 0, output[-3000:]
    assert f"resuming from {folder / 'last.ckpt'}" in output
    assert_identical(torch.load(folder / "last.ckpt", weights_only=True),
                     torch.load(checkpoints(tmp_path / "straight") / "last.ckpt", weights_only=True))
