"""`training scale`: the large-scale experiment's command on small maps (the paper's sizes run
unchanged with configs/scale/paper.yaml on a GPU)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

import training.large_scale as large_scale
import training.large_scale_play as large_scale_play
from mapf import config
from mapf.interrupts import EXIT_INTERRUPTED
from training.cli import main

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--size", "32", "--densities", "0,0.3", "--agents", "6,12", "--max-steps", "6", "--argmax",
         "--progress-every", "2"]


def scale(out: Path, *flags: str) -> int:
    return main(["scale", *SMALL, "--out", str(out), *flags])


def rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / large_scale.EPISODES_FILE).read_text().splitlines()]


def test_small_run_writes_the_table_in_the_papers_shape(tmp_path, capsys):
    assert scale(tmp_path / "a") == 0
    captured = capsys.readouterr()
    played = rows(tmp_path / "a")
    assert [(r["density"], r["agents"]) for r in played] == [(0.0, 6), (0.0, 12), (0.3, 6), (0.3, 12)]
    for row in played:
        assert row["steps"] == row["ep_length"] <= 6
        # the paper's makespan: the step cap stands for an unsolved episode
        assert row["makespan"] == (row["ep_length"] if row["CSR"] else 6)
        assert row["model_s_per_step"] > 0 and row["rest_s_per_step"] > 0
        assert row["model_s_per_step"] + row["rest_s_per_step"] == pytest.approx(row["step_s"])
        assert row["peak_rss_mib"] > 0 and row["peak_cuda_mib"] is None
        assert (row["neighbours"], row["history"]) == ("checkpoint", "executed")
    assert "density 30% agents 12 map 0: step 4/6" in captured.err  # the step-level progress line
    table = (tmp_path / "a" / "table.md").read_text()
    assert table in captured.out
    makespan = table.split("Makespan (6 = unsolved)")[1].split("Agents on")[0]
    assert "| obstacles | 6 | 12 |" in makespan
    by = {(r["density"], r["agents"]): r for r in played}
    assert f"| 30% | {by[0.3, 6]['makespan']:g} | {by[0.3, 12]['makespan']:g} |" in makespan
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert [t["steps"] for t in summary["timing"]] == [by[0.0, n]["steps"] + by[0.3, n]["steps"] for n in (6, 12)]
    # seeded: another folder plays the same episodes
    assert scale(tmp_path / "b") == 0
    for first, second in zip(played, rows(tmp_path / "b")):
        assert {k: first[k] for k in ("seed", "SoC", "ISR", "makespan")} == \
               {k: second[k] for k in ("seed", "SoC", "ISR", "makespan")}


def test_a_solvable_episode_ends_with_its_makespan(tmp_path):
    assert main(["scale", "--size", "8", "--densities", "0", "--agents", "2", "--max-steps", "64", "--argmax",
                 "--out", str(tmp_path)]) == 0
    (row,) = rows(tmp_path)
    assert row["CSR"] == 1.0 and row["makespan"] == row["ep_length"] < 64


def test_an_interrupted_run_resumes_per_episode(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    assert scale(out) == 0
    complete = rows(out)
    # a crash while the third row was written: two whole lines and a torn one
    lines = (out / large_scale.EPISODES_FILE).read_text().splitlines(keepends=True)
    (out / large_scale.EPISODES_FILE).write_text("".join(lines[:2]) + lines[2][:25])
    capsys.readouterr()
    assert scale(out) == 0
    assert "2 of 4 episodes already played, 2 to go" in capsys.readouterr().err
    resumed = rows(out)
    assert resumed[:2] == complete[:2]  # kept as written
    assert [r["SoC"] for r in resumed] == [r["SoC"] for r in complete]  # the rest played again, the same

    # Ctrl-C during the second episode: the first is kept, the exit code is 130
    played = []

    def interrupted(settings, cell):
        if played:
            raise KeyboardInterrupt
        played.append(cell)
        return real(settings, cell)

    real = large_scale_play.play_cell
    monkeypatch.setattr(large_scale_play, "play_cell", interrupted)
    fresh = tmp_path / "fresh"
    assert scale(fresh) == EXIT_INTERRUPTED
    assert "interrupted: 1 of 4 episodes are in" in capsys.readouterr().err
    assert len(rows(fresh)) == 1
    monkeypatch.setattr(large_scale_play, "play_cell", real)
    assert scale(fresh) == 0
    assert [r["SoC"] for r in rows(fresh)] == [r["SoC"] for r in complete]


@pytest.mark.parametrize("flags, message", [
    (["--agents", "800"], "800 agents do not fit on a 32x32 map with 30% obstacles"),
    (["--densities", "0.95"], "--densities: must be in [0, 0.9]"),
    (["--max-steps", "0"], "--max-steps: must be at least 1"),
    (["--checkpoint", "missing.ckpt"], "missing.ckpt: checkpoint not found"),
    (["--device", "gpu0"], "--device"),
    (["--neighbours", "euclid"], "--neighbours: unknown neighbour rule 'euclid'"),
    (["--set", "max_step=4"], "unknown setting 'max_step' (did you mean 'max_steps'?)"),
])
def test_bad_input_is_one_line_and_exit_2_before_any_work(tmp_path, capsys, flags, message):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        scale(out, *flags)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is there")
def test_cuda_without_a_device_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        scale(tmp_path / "out", "--device", "cuda")
    assert exit_info.value.code == 2 and "torch sees no CUDA device" in capsys.readouterr().err


def test_a_damaged_episodes_file_or_a_file_as_out_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / large_scale.EPISODES_FILE).write_text("not json\n")
    with pytest.raises(SystemExit) as exit_info:
        scale(out)
    assert exit_info.value.code == 2 and "episodes.jsonl:1: not an episode row" in capsys.readouterr().err
    assert (out / large_scale.EPISODES_FILE).read_text() == "not json\n"
    afile = tmp_path / "file"
    afile.write_text("")
    with pytest.raises(SystemExit):
        scale(afile)
    assert "exists and is not a folder" in capsys.readouterr().err


def test_the_configs_resolve_and_the_cpu_one_is_the_embedded_default():
    default = config.resolve(large_scale.SCHEMA)
    cpu = config.resolve(large_scale.SCHEMA, path=ROOT / "configs/scale/default.yaml")
    assert dict(cpu) == dict(default)
    paper = config.resolve(large_scale.SCHEMA, path=ROOT / "configs/scale/paper.yaml")
    assert (paper["size"], paper["densities"], paper["agents"], paper["max_steps"], paper["device"]) == \
           (256, (0.0, 0.1, 0.2, 0.3), (1000, 2000, 3000, 4000, 5000), 2048, "cuda")
