"""`training fit` settings: every bad value is one line on stderr and exit 2, before any run
folder is created; the message names the flag, `--set`, or the file and line."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from training.cli import main
from training.config import ConfigError, FitConfig, ModelConfig, build_config, load_settings
from training_synthetic import tiny_model_config

REPO = Path(__file__).resolve().parents[2]


def fails(capsys, tmp_path: Path, dataset: Path, *arguments: str, config: Path | None = None) -> str:
    """The one error line of a `training fit` that must stop before doing anything."""
    if config is None:
        config = tmp_path / "tiny.yaml"
        config.write_text(yaml.safe_dump({"name": "tiny", "model": tiny_model_config().to_dict(),
                                          "trainer": {"max_steps": 2, "accelerator": "cpu"}}))
    with pytest.raises(SystemExit) as stop:
        main(["fit", "--config", str(config), "--data", str(dataset), "--run-dir", str(tmp_path / "runs"), *arguments])
    assert stop.value.code == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and error.startswith("error: "), error
    assert not (tmp_path / "runs").exists()
    return error


@pytest.mark.parametrize("assignment, message", [
    ("optim.warmup_steps=abc", "--set optim.warmup_steps: expected an integer, got 'abc'"),
    ("validation.every_n_steps=x", "--set validation.every_n_steps: expected an integer, got 'x'"),
    ("optim.betas=5", "--set optim.betas: must be in [0, 1), got 5"),
    ("optim.betas=[0.9]", "--set optim.betas: expected two numbers in [0, 1), got [0.9]"),
    ("optim.betas=[0.9,1.5]", "--set optim.betas: must be in [0, 1), got 1.5"),
    ("data.batch_size=true", "--set data.batch_size: expected an integer, got True"),
    ("closed_loop.map_type=forest", "--set closed_loop.map_type: unknown map type 'forest'"),
    ("closed_loop.map_type=mazez", "(did you mean 'mazes'?)"),
    ("closed_loop.agents=0", "--set closed_loop.agents: must be at least 1, got 0"),
    ("trainer.devices=0", "--set trainer.devices: must be at least 1, got 0"),
    ("trainer.strategy=dpp", "--set trainer.strategy: unknown strategy 'dpp' (did you mean 'ddp'?)"),
    ("data.shuffle_buffer=-1", "--set data.shuffle_buffer: must be at least 1, got -1"),
    ("data.format=parquet", "--set data.format: unknown format 'parquet'"),
    ("trainer.precision=fp8", "--set trainer.precision: unknown precision 'fp8'"),
    ("model.widht=8", "unknown setting 'model.widht' (did you mean 'model.width'?)"),
    ("optim.min_lr=1", "--set optim.min_lr: must not exceed optim.lr"),
    ("model.pad_token=99", "model.pad_token 99 is outside the vocabulary"),
    ("name=a/b", "--set name: a run name cannot contain '/'"),
    ("seed", "--set seed: expected KEY=VALUE"),
])
def test_a_bad_override_names_it(capsys, tmp_path, dataset, assignment, message):
    assert message in fails(capsys, tmp_path, dataset, "--set", assignment)


def test_a_bad_flag_names_the_flag(capsys, tmp_path, dataset):
    assert "error: --max-steps: must be at least 1, got 0" in fails(capsys, tmp_path, dataset, "--max-steps", "0")
    assert "--max-steps: expected an integer, got 'ten'" in fails(capsys, tmp_path, dataset, "--max-steps", "ten")


def test_file_problems_name_the_file_and_line(capsys, tmp_path, dataset):
    config = tmp_path / "bad.yaml"
    config.write_text("name: tiny\noptim:\n  lr: [1\n")
    assert f"{config}:4: invalid YAML" in fails(capsys, tmp_path, dataset, config=config)
    config.write_text("name: tiny\noptim:\n  warmup_step: 3\n")
    assert (f"{config}:3: unknown setting 'optim.warmup_step' (did you mean 'optim.warmup_steps'?)"
            in fails(capsys, tmp_path, dataset, config=config))
    config.write_text("name: tiny\ntrainer:\n  max_steps: -3\n")
    assert f"{config}:3: trainer.max_steps: must be at least 1, got -3" in fails(capsys, tmp_path, dataset,
                                                                                config=config)
    config.write_text("name: tiny\ntrainer: 3\n")
    assert f"{config}:2: trainer: expected a mapping of settings" in fails(capsys, tmp_path, dataset, config=config)
    config.write_text("- 1\n")
    assert "a config must be a YAML mapping" in fails(capsys, tmp_path, dataset, config=config)


def test_data_problems_are_found_before_training(capsys, tmp_path, dataset):
    assert "not written in format 'webdataset'" in fails(capsys, tmp_path, dataset, "--set", "data.format=webdataset")
    damaged = tmp_path / "damaged"
    shutil.copytree(dataset, damaged)
    shard = next((damaged / "zarr").iterdir())
    next(p for p in shard.rglob("*") if p.is_file() and p.name != "zarr.json").write_bytes(b"x")
    assert "(truncated or replaced)" in fails(capsys, tmp_path, damaged)


def test_every_shipped_training_config_loads():
    configs = sorted((REPO / "configs" / "train").glob("*.yaml"))
    assert len(configs) >= 2
    for path in configs:
        config = load_settings(path)
        assert FitConfig.from_dict(config.to_dict()) == config  # the stored form reads back
    assert load_settings(REPO / "configs" / "train" / "lcmapf-3m.yaml").model == ModelConfig()


def test_defaults_and_derived_values():
    config = build_config({"trainer": {"max_steps": 70}}, ["optim.lr=1e-4", "optim.min_lr=1e-5"])
    assert config.optim.decay_steps == 70  # None follows max_steps
    assert config.optim.lr == 1e-4  # YAML 1.1 reads 1e-4 as a string: still a number
    assert config.data.path == "data/default"
    assert build_config(overrides=["data.path=a,b"]).data.path == ["a", "b"]
    with pytest.raises(ConfigError, match="settings:2: unknown setting 'optim.warmup' "):
        build_config({"optim": {"warmup": 3}})
    with pytest.raises(ConfigError, match="model.heads: must be at least 1, got 0"):
        ModelConfig(heads=0)
