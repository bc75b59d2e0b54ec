"""What a wheel needs beyond the code: configs/ travels inside it (mapf/configs/) and `--config`
finds a packaged config by name or by its repository path from any folder; an unknown name is one
line with the known ones; no bench script shadows a package; a wheel records no commit, not even
one of a checkout it is installed in. (.ci/wheel_check builds the wheel, installs it elsewhere and
runs the commands.)"""

from __future__ import annotations

import importlib
import subprocess
import tomllib
from pathlib import Path

import pytest

from mapf import io_util
from mapf.config import ConfigError, config_file, packaged_names

REPO = Path(__file__).resolve().parents[1]
CONFIGS = sorted((REPO / "configs").glob("*/*.yaml"))
WHEEL_PACKAGES = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["scikit-build"]["wheel"]["packages"]


@pytest.fixture
def elsewhere(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)  # no configs/ here: only the packaged ones can answer
    return tmp_path


@pytest.mark.parametrize("config", CONFIGS, ids=lambda path: f"{path.parent.name}/{path.stem}")
def test_every_config_is_found_by_name_and_by_repository_path(config, elsewhere):
    kind = config.parent.name
    assert config.stem in packaged_names(kind)
    for given in (config.stem, f"configs/{kind}/{config.name}"):
        assert config_file(given, kind).read_bytes() == config.read_bytes()


def test_an_existing_file_wins_over_a_packaged_name(elsewhere):
    (elsewhere / "quick").write_text("name: mine\n")
    assert config_file("quick", "train") == Path("quick")
    assert config_file(REPO / "configs/train/quick.yaml", "train") == REPO / "configs/train/quick.yaml"


def test_an_unknown_name_is_one_line_with_the_known_ones(elsewhere):
    with pytest.raises(ConfigError) as refused:
        config_file("quik", "train")
    assert str(refused.value) == "quik: no such file, nor a packaged train config (known: lcmapf-3m, quick)"
    missing = "/nonexistent/train.yaml"  # any other path is the file's own error (read_file)
    assert config_file(missing, "train") == Path(missing)


def run(command: str, args: list[str]) -> int:
    main = {"pipeline": "pipeline.cli", "training": "training.cli"}[command]
    try:
        return importlib.import_module(main).main(args)
    except SystemExit as exit:
        return int(exit.code or 0)


@pytest.mark.parametrize("command, args, known", [  # OUT: the command's output folder
    ("pipeline", ["generate", "--out", "OUT"], "generate config (known: default, lcmapf)"),
    ("pipeline", ["relabel", "--checkpoint", "pretrained", "--out", "OUT"], "generate config (known: default, lcmapf)"),
    ("pipeline", ["dagger", "--out", "OUT"], "dagger config (known: cpu-recipe, cpu-recipe-ddg, cpu-recipe-dense)"),
    ("training", ["fit", "--run-dir", "OUT"], "train config (known: lcmapf-3m, quick)"),
    ("training", ["evaluate", "--policy", "greedy", "--out", "OUT"], "eval config (known: ablation-message-failure,"),
    ("training", ["scale", "--out", "OUT"], "scale config (known: default, paper)"),
])
def test_every_command_looks_names_up_among_its_own_kind(command, args, known, elsewhere, capsys):
    args = [str(elsewhere / "out") if arg == "OUT" else arg for arg in args]
    assert run(command, [*args, "--config", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: nope: no such file, nor a packaged ") and known in err
    assert not (elsewhere / "out").exists()


def test_the_wheel_carries_configs_inside_mapf_and_every_package():
    packages = {path.parent.name for path in REPO.glob("*/__init__.py")}
    assert WHEEL_PACKAGES == {**{name: name for name in packages}, "mapf/configs": "configs"}


def test_no_bench_script_shadows_a_package():
    # `python bench/X.py` puts bench/ first on sys.path, also for Ray's workers: a bench/pipeline.py
    # is `pipeline` there, as soon as the package is not an editable install's.
    packages = {name for name in WHEEL_PACKAGES if "/" not in name}
    assert not packages & {path.stem for path in (REPO / "bench").glob("*.py")}


def test_the_commit_is_recorded_only_from_a_checkout_of_the_packages(tmp_path, monkeypatch):
    assert (io_util.package_commit() or "unknown") == io_util.source_commit(REPO)  # this (editable) checkout
    other = tmp_path / "project"  # a wheel in a virtualenv inside some other checkout: not its commit
    site = other / ".venv" / "lib" / "site-packages"
    (site / "mapf").mkdir(parents=True)
    git = ["git", "-C", str(other), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "commit", "-q", "--allow-empty", "-m", "other"], check=True)
    monkeypatch.setattr(io_util, "__file__", str(site / "mapf" / "io_util.py"))
    assert io_util.package_commit() is None
