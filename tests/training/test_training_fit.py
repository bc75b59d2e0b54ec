"""`training fit` end to end on a tiny dataset written with ShardWriter: logs, checkpoints,
resuming (also after SIGTERM) exactly where a run stopped, refused checkpoints, bad input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import storage
from training.cli import main
from training.data import dataset_identity
from training.policy import Policy
from training.versions import CHECKPOINT_KEY, IncompatibleCheckpoint
from training_synthetic import labelled_sample, tiny_model_config, write_dataset

REPO = Path(__file__).resolve().parents[2]


def write_config(path: Path, **sections) -> Path:
    config = {
        "name": "tiny",
        "model": tiny_model_config().to_dict(),
        # An explicit decay length: by default it is max_steps, which --max-steps changes.
        "optim": {"lr": 1e-3, "min_lr": 1e-4, "warmup_steps": 2, "decay_steps": 20},
        "data": {"batch_size": 2, "num_workers": 0, "shuffle_buffer": 8},
        "trainer": {"max_steps": 6, "accumulate_grad_batches": 2, "precision": "32-true", "accelerator": "cpu",
                    "log_every_n_steps": 1, "threads": 1},
        "validation": {"every_n_steps": 3, "batches": 2},
        "checkpoint": {"every_n_steps": 2},
    }
    for section, values in sections.items():
        config[section] = {**config.get(section, {}), **values} if isinstance(values, dict) else values
    path.write_text(yaml.safe_dump(config))
    return path


def fit(config: Path, dataset: Path | str, run_dir: Path, *extra: str) -> int:
    return main(["fit", "--config", str(config), "--data", str(dataset), "--run-dir", str(run_dir), *extra])


def scalar_tags(version_dir: Path) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(version_dir))
    events.Reload()
    return set(events.Tags()["scalars"])


@pytest.fixture(scope="module")
def finished_run(dataset, tmp_path_factory) -> tuple[Path, Path]:
    """(config, run folder) of a finished 6-step bf16-mixed run, shared by several tests."""
    root = tmp_path_factory.mktemp("finished")
    config = write_config(root / "tiny.yaml", trainer={"precision": "bf16-mixed"})
    assert fit(config, dataset, root / "runs") == 0
    return config, root / "runs"


def test_a_run_keeps_one_last_checkpoint(dataset, tmp_path):
    # Lightning's ModelCheckpoint (after validation) and the trainer's own LastCheckpoint (at the
    # end) both write last.ckpt: the second overwrites it rather than adding last-v1.ckpt.
    config = write_config(tmp_path / "tiny.yaml", trainer={"max_steps": 5}, checkpoint={"every_n_steps": 100},
                          validation={"every_n_steps": 2, "batches": 1})
    assert fit(config, dataset, tmp_path / "runs") == 0
    assert sorted(p.name for p in (tmp_path / "runs" / "tiny" / "version_0" / "checkpoints").iterdir()) == [
        "last.ckpt"]


def test_fit_logs_to_tensorboard_and_writes_versioned_checkpoints(finished_run, dataset):
    config, runs = finished_run
    version = runs / "tiny" / "version_0"
    names = sorted(p.name for p in (version / "checkpoints").iterdir())
    assert names == ["last.ckpt", "step-00000002.ckpt", "step-00000004.ckpt", "step-00000006.ckpt"]
    tags = scalar_tags(version)
    expected = {"train/loss", "train/accuracy", "train/accuracy_wait", "train/accuracy_right", "train/lr",
                "train/grad_norm", "perf/agent_rows_per_s", "perf/samples_per_s", "perf/step_time_s",
                "val/loss", "val/accuracy", "val/accuracy_up"}
    assert expected <= tags, expected - tags

    checkpoint = torch.load(version / "checkpoints" / "last.ckpt", weights_only=True)
    assert checkpoint["global_step"] == 6  # optimizer steps, not micro-batches
    meta = checkpoint[CHECKPOINT_KEY]
    assert meta["tokenizer_version"] == 1 and meta["schema_version"] == 1
    assert meta["dataset_manifest_id"] and meta["package_version"]
    assert meta["config"]["trainer"]["precision"] == "bf16-mixed"

    # The policy API reads the same checkpoint.
    policy = Policy.load(version / "checkpoints" / "last.ckpt")
    obs, adj, _ = labelled_sample(np.random.default_rng(0), 4)
    probabilities = policy.probabilities(obs, adj)
    assert probabilities.shape == (4, 5) and np.allclose(probabilities.sum(axis=1), 1.0)


def test_a_new_fit_of_the_same_name_starts_a_new_version(finished_run, dataset, tmp_path):
    config, runs = finished_run
    assert fit(config, dataset, runs, "--max-steps", "1") == 0
    assert (runs / "tiny" / "version_1" / "checkpoints" / "last.ckpt").is_file()


def final_state(run_dir: Path, version: int = 0) -> dict:
    checkpoint = torch.load(run_dir / "tiny" / f"version_{version}" / "checkpoints" / "last.ckpt", weights_only=True)
    return checkpoint


def assert_same_training_state(resumed: dict, straight: dict) -> None:
    assert resumed["global_step"] == straight["global_step"]
    for key, value in straight["state_dict"].items():
        torch.testing.assert_close(resumed["state_dict"][key], value, rtol=1e-5, atol=1e-6, msg=key)
    for (_, a), (_, b) in zip(sorted(resumed["optimizer_states"][0]["state"].items()),
                              sorted(straight["optimizer_states"][0]["state"].items())):
        torch.testing.assert_close(a["exp_avg_sq"], b["exp_avg_sq"], rtol=1e-5, atol=1e-9)
    assert resumed["lr_schedulers"][0]["last_epoch"] == straight["lr_schedulers"][0]["last_epoch"]


@pytest.mark.heavy
def test_resuming_continues_exactly_where_the_run_stopped(dataset, tmp_path):
    """N steps, stop, resume to 2N == 2N straight (weights, optimizer, schedule, data order);
    with a DataLoader worker, and the 48-sample train split wrapping around into epoch 2."""
    config = write_config(tmp_path / "tiny.yaml", data={"num_workers": 1, "batch_size": 4},
                          trainer={"max_steps": 8})
    assert fit(config, dataset, tmp_path / "straight") == 0
    assert fit(config, dataset, tmp_path / "stopped", "--max-steps", "4") == 0
    assert final_state(tmp_path / "stopped")["global_step"] == 4
    # A finished run is extended only by naming its checkpoint (--resume auto would start afresh).
    last = tmp_path / "stopped" / "tiny" / "version_0" / "checkpoints" / "last.ckpt"
    assert fit(config, dataset, tmp_path / "stopped", "--resume", str(last)) == 0
    assert not (tmp_path / "stopped" / "tiny" / "version_1").exists()  # continued version_0
    assert_same_training_state(final_state(tmp_path / "stopped"), final_state(tmp_path / "straight"))


def fit_until(config: Path, dataset: Path, run_dir: Path, checkpoint: str, signum: int) -> subprocess.Popen:
    """`training fit` in a subprocess, sent `signum` once `checkpoint` (a file name of
    version_0's checkpoints) exists; returns the finished process with its output read."""
    command = [sys.executable, "-m", "training.cli", "fit", "--config", str(config), "--data", str(dataset),
               "--run-dir", str(run_dir)]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1"})
    awaited = run_dir / "tiny" / "version_0" / "checkpoints" / checkpoint
    deadline = time.monotonic() + 120
    while not awaited.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    process.send_signal(signum)
    process.output, _ = process.communicate(timeout=120)
    return process


def assert_resumes_exactly(config: Path, dataset: Path, tmp_path: Path, stopped_at: int) -> None:
    """`--resume auto` continues the stopped run (version_0) to 3 steps past `stopped_at`, as a
    run straight to there would."""
    target = str(stopped_at + 3)
    assert fit(config, dataset, tmp_path / "killed", "--resume", "auto", "--max-steps", target) == 0
    assert not (tmp_path / "killed" / "tiny" / "version_1").exists()
    assert fit(config, dataset, tmp_path / "straight", "--max-steps", target) == 0
    assert_same_training_state(final_state(tmp_path / "killed"), final_state(tmp_path / "straight"))


@pytest.mark.heavy
def test_sigterm_saves_on_a_step_boundary_and_the_run_resumes_exactly(dataset, tmp_path):
    config = write_config(tmp_path / "tiny.yaml", trainer={"max_steps": 1000}, checkpoint={"every_n_steps": 1})
    process = fit_until(config, dataset, tmp_path / "killed", "step-00000001.ckpt", signal.SIGTERM)
    assert process.returncode == 0, process.output
    assert "SIGTERM received" in process.output
    stopped_at = final_state(tmp_path / "killed")["global_step"]
    assert 1 <= stopped_at < 1000
    assert_resumes_exactly(config, dataset, tmp_path, stopped_at)


@pytest.mark.heavy
def test_a_kill_9_between_kept_checkpoints_resumes_from_the_last_one(dataset, tmp_path):
    """No kept checkpoint before the kill: last.ckpt, written every 2 steps, is what resumes."""
    config = write_config(tmp_path / "tiny.yaml", trainer={"max_steps": 1000},
                          checkpoint={"every_n_steps": 0, "last_every_n_steps": 2})
    process = fit_until(config, dataset, tmp_path / "killed", "last.ckpt", signal.SIGKILL)
    assert process.returncode == -signal.SIGKILL, process.output
    assert not list((tmp_path / "killed" / "tiny" / "version_0" / "checkpoints").glob("step-*.ckpt"))
    stopped_at = final_state(tmp_path / "killed")["global_step"]
    assert stopped_at >= 2 and stopped_at % 2 == 0 and stopped_at < 1000
    assert_resumes_exactly(config, dataset, tmp_path, stopped_at)


def test_a_checkpoint_of_another_tokenizer_version_is_refused(finished_run, dataset, tmp_path, capsys):
    config, runs = finished_run
    checkpoint = final_state(runs)
    checkpoint[CHECKPOINT_KEY]["tokenizer_version"] = 999
    foreign = tmp_path / "foreign.ckpt"
    torch.save(checkpoint, foreign)
    with pytest.raises(SystemExit) as exit_info:
        fit(config, dataset, tmp_path / "runs", "--resume", str(foreign))
    assert exit_info.value.code == 2
    assert "tokenizer_version 999 vs 1" in capsys.readouterr().err
    with pytest.raises(IncompatibleCheckpoint, match="tokenizer_version 999 vs 1"):
        Policy.load(foreign)


def test_resuming_with_another_model_names_the_difference(finished_run, dataset, capsys):
    config, runs = finished_run
    last = runs / "tiny" / "version_0" / "checkpoints" / "last.ckpt"
    with pytest.raises(SystemExit):
        fit(config, dataset, runs, "--resume", str(last), "--set", "model.width=48")
    assert "config.model.width 32 vs 48" in capsys.readouterr().err


def test_init_from_starts_a_new_run_from_the_checkpoints_weights(finished_run, dataset, tmp_path):
    config, runs = finished_run
    source = runs / "tiny" / "version_0" / "checkpoints" / "last.ckpt"
    # One step at a negligible learning rate: the weights stay the source's, not a fresh init's.
    assert fit(config, dataset, tmp_path / "tuned", "--init-from", str(source), "--max-steps", "1",
               "--set", "optim.lr=1e-12", "--set", "optim.min_lr=1e-12") == 0
    assert fit(config, dataset, tmp_path / "fresh", "--max-steps", "1",
               "--set", "optim.lr=1e-12", "--set", "optim.min_lr=1e-12") == 0
    original = torch.load(source, weights_only=True)["state_dict"]
    tuned, fresh = final_state(tmp_path / "tuned"), final_state(tmp_path / "fresh")
    assert tuned["global_step"] == 1  # a new run: its own step count, optimizer and schedule
    assert tuned[CHECKPOINT_KEY]["config"]["init_from"] == str(source)
    assert tuned[CHECKPOINT_KEY]["schema_version"] == storage.Manifest.load(dataset).schema_version == 1
    for name, weights in original.items():
        assert torch.allclose(tuned["state_dict"][name], weights, atol=1e-6), name
    assert any(not torch.allclose(fresh["state_dict"][n], w, atol=1e-3) for n, w in original.items())


def test_several_dataset_folders_train_as_one_stream(dataset, tmp_path):
    other = tmp_path / "other"
    write_dataset(other, seed=1)
    config = write_config(tmp_path / "tiny.yaml")
    assert fit(config, f"{dataset},{other}", tmp_path / "runs", "--max-steps", "2") == 0
    saved = final_state(tmp_path / "runs")[CHECKPOINT_KEY]
    assert saved["config"]["data"]["path"] == [str(dataset), str(other)]
    assert saved["dataset_manifest_id"] == "+".join(storage.Manifest.load(d).config_hash for d in (dataset, other))


def test_init_from_another_model_is_refused_before_any_work(finished_run, dataset, tmp_path, capsys):
    config, runs = finished_run
    source = runs / "tiny" / "version_0" / "checkpoints" / "last.ckpt"
    with pytest.raises(SystemExit) as exit_info:
        fit(config, dataset, tmp_path / "runs", "--init-from", str(source), "--set", "model.width=48")
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert "init_from" in error and "config.model.width 32 vs 48" in error
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("arguments, message", [
    (["--set", "model.nope=1"], "unknown setting 'model.nope'"),
    (["--set", "trainer.max_steps=0"], "--set trainer.max_steps: must be at least 1, got 0"),
    (["--resume", "missing.ckpt"], "missing.ckpt does not exist"),
    (["--init-from", "missing.ckpt"], "missing.ckpt does not exist"),
    (["--set", "optim.lr=fast"], "--set optim.lr: expected a number, got 'fast'"),
    (["--data", "no/such/folder"], "no/such/folder"),
])
def test_bad_input_exits_2_with_one_line_before_any_work(dataset, tmp_path, capsys, arguments, message):
    config = write_config(tmp_path / "tiny.yaml")
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", "--config", str(config), "--data", str(dataset), "--run-dir", str(tmp_path / "runs"),
              *arguments])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip()
    assert message in error and len(error.splitlines()) == 1
    assert not (tmp_path / "runs").exists()


def test_unreadable_config_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", "--config", str(tmp_path / "absent.yaml")])
    assert exit_info.value.code == 2 and "cannot read config" in capsys.readouterr().err


def test_a_run_over_folders_of_both_schema_versions_records_each(tmp_path):
    storage.Manifest.create(tmp_path / "expert", {"expert": True})
    storage.Manifest.create(tmp_path / "round", {"round": 1}, schema_version=2)
    assert dataset_identity([str(tmp_path / "expert"), str(tmp_path / "round")])[1] == [1, 2]
    assert dataset_identity(str(tmp_path / "round"))[1] == 2


def test_a_run_dir_that_is_a_file_is_refused_before_any_work(dataset, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(SystemExit) as stop:
        fit(write_config(tmp_path / "c.yaml"), dataset, blocker)
    assert stop.value.code == 2
    out = capsys.readouterr()
    assert "run_dir " + str(blocker) + ": exists and is not a folder" in out.err and "run folder" not in out.out
    assert blocker.read_text() == "not a folder"


def test_a_stopped_run_names_how_to_continue_it(tmp_path):
    from types import SimpleNamespace

    from training.callbacks import ConsoleProgress

    stopped = SimpleNamespace(global_step=3, max_steps=10, callback_metrics={})
    plain = ConsoleProgress(tmp_path / "last.ckpt", 0).summary(stopped)
    assert "continue: the same command with --resume auto" in plain
    loop = ConsoleProgress(tmp_path / "last.ckpt", 0, "the same pipeline dagger command").summary(stopped)
    assert loop.endswith("continue: the same pipeline dagger command")
    assert "continue" not in ConsoleProgress(tmp_path / "last.ckpt", 0).summary(
        SimpleNamespace(global_step=10, max_steps=10, callback_metrics={}))


def test_the_fit_function_returns_its_run_and_raises_typed_errors(dataset, tmp_path):
    """`training.fit` (what a loop calls): a FitResult; on request a finished run is the result
    instead of a new one; bad input raises instead of exiting; checkpoints and the logged
    hyperparameters store the settings' plain dict form."""
    from training.config import ConfigError, load_settings
    from training.fitting import FitError, FitResult
    from training.fitting import fit as fit_function  # `training.fit` (test_the_public_api_is_lazy)

    config = write_config(tmp_path / "tiny.yaml", trainer={"max_steps": 2}, validation={"every_n_steps": 0})
    runs = tmp_path / "runs"
    result = fit_function(config, data=dataset, run_dir=runs)
    version = runs / "tiny" / "version_0"
    assert result == FitResult(version / "checkpoints" / "last.ckpt", version, 2, True)
    settings = load_settings(config, flags={"data": str(dataset), "run_dir": str(runs)})
    checkpoint = torch.load(result.checkpoint, weights_only=True)
    assert checkpoint[CHECKPOINT_KEY]["config"] == checkpoint["hyper_parameters"]["config"] == settings.to_dict()
    assert fit_function(settings, resume="auto", reuse_finished=True) == result
    assert not (runs / "tiny" / "version_1").exists()
    with pytest.raises(ConfigError, match="--max-steps: must be at least 1, got 0"):
        fit_function(settings, max_steps=0)
    with pytest.raises(FitError, match="no/such/folder"):
        fit_function(settings, data="no/such/folder")


def test_the_public_api_is_lazy():
    """`import training` (and its commands' arguments) loads no torch; its names are the modules' own."""
    code = ("import sys, training, training.cli, training.large_scale; "
            "assert 'torch' not in sys.modules, 'torch imported'; "
            "import training.fitting, training.policy, training.config; "
            "assert training.fit is training.fitting.fit and training.Policy is training.policy.Policy; "
            "assert training.FitConfig is training.config.FitConfig; "
            "assert all(getattr(training, name) for name in training.__all__)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_an_interrupt_that_lightning_sees_is_one_line_and_exit_130(dataset, tmp_path, capsys, monkeypatch):
    """A Ctrl-C inside the trainer before the run's own handler takes over (or a second one)
    ends in Lightning's sys.exit(1): fit() raises Interrupted instead, and the command prints
    one line naming the run and how to continue it, and exits 130."""
    import lightning as L

    import training.fitting
    from mapf.interrupts import EXIT_INTERRUPTED, Interrupted

    class CtrlC(L.Callback):
        def on_train_batch_start(self, *args) -> None:
            raise KeyboardInterrupt

    build_trainer = training.fitting.build_trainer

    def interrupted_trainer(plan):
        trainer = build_trainer(plan)
        trainer.callbacks.append(CtrlC())
        return trainer

    monkeypatch.setattr(training.fitting, "build_trainer", interrupted_trainer)
    config = write_config(tmp_path / "tiny.yaml")
    with pytest.raises(Interrupted, match="training fit of .*version_0 before its next checkpoint"):
        training.fitting.fit(config, data=dataset, run_dir=tmp_path / "library")
    capsys.readouterr()
    assert fit(config, dataset, tmp_path / "runs") == EXIT_INTERRUPTED
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line == (f"interrupted: training fit of {tmp_path / 'runs' / 'tiny' / 'version_0'} before its next "
                    "checkpoint (continue: the same command with --resume auto (it picks this unfinished run)); "
                    "re-run the same command to continue")
