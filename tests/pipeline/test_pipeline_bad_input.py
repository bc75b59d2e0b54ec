"""Every bad input of `pipeline generate`: one clear line, exit code 2, no Ray, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline_helpers import COMMON, run_main


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    """Fail the test if a run gets as far as starting work (the driver, hence Ray)."""
    import pipeline.driver

    def started(*args, **kwargs):
        raise AssertionError("generation started despite bad input")

    monkeypatch.setattr(pipeline.driver, "generate", started)


def assert_refused(args: list[str], capsys, message: str, out: Path) -> None:
    capsys.readouterr()
    assert run_main(["generate", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    assert message in err, err
    assert not out.is_dir() or not any(out.iterdir())  # nothing written


@pytest.mark.parametrize(
    "args, message",
    [
        (["--mix", "0.5,0.3,0.3"], "must sum to 1"),
        (["--maps", "mazes,random", "--mix", "0.6,0.2,0.2"], "3 weights for 2 map types"),
        (["--maps", "mazes,random"], "pass --mix with one weight per map type"),
        (["--samples", "10", "--instances", "10"], "not allowed with argument"),
        (["--time-limit", "1", "--max-iterations", "10"], "not allowed with argument"),
        (["--expert", "astar"], "unknown expert 'astar'"),
        (["--format", "hdf5"], "unknown format 'hdf5'"),
        (["--agents", "0"], "--agents: must be at least 1, got 0"),
        (["--schema", "3"], "--schema: unknown storage schema '3' (choose from 1, 2)"),
        (["--schema", "two"], "--schema: unknown storage schema 'two'"),
        (["--config", "/nonexistent/gen.yaml"], "/nonexistent/gen.yaml: cannot read config"),
    ],
)
def test_bad_settings_are_refused(tmp_path, capsys, args, message):
    if "not allowed" in message:  # argparse's own mutual-exclusion error: usage line + message, exit 2
        assert run_main(["generate", *args, "--out", str(tmp_path / "d")]) == 2
        assert message in capsys.readouterr().err and not (tmp_path / "d").exists()
        return
    assert_refused(args, capsys, message, tmp_path / "d")


def test_bad_config_files_name_file_and_line(tmp_path, capsys):
    config = tmp_path / "gen.yaml"
    config.write_text("maps: [mazes]\nmix: [1.0]\nsampels: 10\n")
    assert_refused(["--config", str(config)], capsys, f"{config}:3: unknown setting 'sampels'", tmp_path / "d")
    config.write_text("maps: [mazes\n")
    assert_refused(["--config", str(config)], capsys, "invalid YAML", tmp_path / "d")
    config.write_text("mix: [0.3, 0.3, 0.3]\n")
    assert_refused(["--config", str(config)], capsys, f"{config}:1: mix: weights must sum to 1", tmp_path / "d")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--maps", "mazes,forest", "--mix", "0.5,0.5"], "unknown map type 'forest'"),
        (["--maps", "nonsense,random,house"], "--maps: unknown map type 'nonsense'"),  # before the mix
        (["--agents", "16,5000"], "--agents 5000 does not fit 'mazes' maps"),
        (["--benchmark", "/nonexistent/bench"], "--benchmark /nonexistent/bench: not a folder"),
    ],
)
def test_bad_world_settings_are_refused(tmp_path, capsys, args, message):
    assert_refused(args, capsys, message, tmp_path / "d")


def test_unwritable_or_unsuitable_folders_are_refused(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    assert_refused(COMMON, capsys, "is not a folder", blocker / "data")
    assert_refused(COMMON, capsys, "exists and is not a folder", blocker)
    assert blocker.read_text() == "not a folder"
    assert_refused(COMMON, capsys, "cannot write in /proc", Path("/proc/lcmapf-pipeline-test"))
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert run_main(["generate", *COMMON, "--out", str(busy)]) == 2
    assert "not empty and holds no manifest.json of an earlier run" in capsys.readouterr().err
    assert sorted(p.name for p in busy.iterdir()) == ["notes.txt"]


def test_a_different_config_into_an_existing_dataset_is_refused(tmp_path, capsys):
    import storage
    from pipeline.cli import build_parser, config_from_args
    from pipeline.validate import prepare

    out = tmp_path / "d"
    config, _ = config_from_args(build_parser().parse_args(["generate", *COMMON, "--out", str(out)]))
    content = prepare(config).content
    storage.Manifest.create(out, config={**content, "seed": 99})
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    assert run_main(["generate", *COMMON, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "different config" in err and "choose a new --out folder" in err and "seed: 99 -> 3" in err
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_malformed_fault_variable_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LCMAPF_FAIL_SHARD", "mazes-00000")
    assert_refused(COMMON, capsys, "LCMAPF_FAIL_SHARD: bad entry", tmp_path / "d")

