"""`training evaluate` streams its episodes, resumes into the same --out, survives failing
episodes and Ctrl-C, and leaves only its own outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from evaluation.baseline_policies import GreedyPolicy
from evaluation.runner import EpisodeWorker
from evaluation_helpers import evaluate_main as main

PUZZLES = ("--suite", "puzzles", "--agents", "2", "--expert-iterations", "20", "--no-plots")


def _args(benchmark_dir: Path, out: Path, *flags: str) -> list[str]:
    return ["--benchmark", str(benchmark_dir), "--out", str(out), *PUZZLES, *flags]


def _rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]


@pytest.fixture
def played(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, str]]:
    """The (policy, scenario) of every episode played in this process, in order."""
    calls: list[tuple[str, str]] = []
    play = EpisodeWorker._play

    def counting(self: EpisodeWorker, job):
        calls.append((job.policy.kind, job.instance.scenario))
        return play(self, job)

    monkeypatch.setattr(EpisodeWorker, "_play", counting)
    return calls


def test_a_rerun_plays_only_the_episodes_not_yet_in_out(benchmark_dir: Path, tmp_path: Path, played, capsys) -> None:
    out = tmp_path / "out"
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "2")) == 0
    assert len(played) == 4 and len(_rows(out)) == 4  # greedy and the expert reference on 2 scenarios
    played.clear()
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "4")) == 0
    assert len(played) == 4 and {scenario for _, scenario in played} == {"Scenario-034", "Scenario-035"}
    rows = _rows(out)
    assert [(r["policy"], r["scenario"]) for r in rows] == [  # benchmark order, old and new rows alike
        (policy, f"Scenario-0{n}") for policy in ("greedy", "expert") for n in range(32, 36)]
    expert_soc = {r["scenario"]: r["SoC"] for r in rows if r["policy"] == "expert"}
    for row in rows:  # the ratios join old and new rows
        assert row["soc_ratio_expert"] == (row["SoC"] / expert_soc[row["scenario"]] if row["CSR"] else None)
    summary = json.loads((out / "summary.json").read_text())
    assert [entry["episodes"] for entry in summary] == [4, 4]
    assert "4 of 8 episodes already played, 4 to go" in capsys.readouterr().err

    # A crash during an append leaves a torn last line: it is cut off and that episode replayed.
    episodes = out / "episodes.jsonl"
    lines = episodes.read_text().splitlines(keepends=True)
    episodes.write_text("".join(lines[:-1]) + lines[-1][:25])
    played.clear()
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "4")) == 0
    assert played == [("expert", "Scenario-035")]
    assert len(_rows(out)) == 8 and episodes.read_text().endswith("}\n")


def test_an_out_of_other_settings_is_refused(benchmark_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "1")) == 0
    before = (out / "episodes.jsonl").read_bytes()
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "1", "--expert-iterations", "30"))
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and err.count("\n") == 0
    assert "holds episodes of another evaluation (expert {'mode': 'lacam*', 'max_iterations': 20, 'time_limit': 1.0} " \
           "there, {'mode': 'lacam*', 'max_iterations': 30, 'time_limit': 1.0} here)" in err
    assert (out / "episodes.jsonl").read_bytes() == before
    # Without the expert (--reference none) the expert's settings do not matter, and stay recorded.
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "1", "--reference", "none",
                      "--expert-iterations", "30")) == 0
    assert json.loads((out / "run.json").read_text())["identity"]["expert"]["max_iterations"] == 20
    (out / "run.json").unlink()  # episodes whose settings are unknown
    with pytest.raises(SystemExit) as stop:
        main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "1"))
    assert stop.value.code == 2 and "without a readable run.json" in capsys.readouterr().err


def test_an_out_written_before_the_expert_section_still_resumes(benchmark_dir: Path, tmp_path: Path, played,
                                                                capsys) -> None:
    out = tmp_path / "out"
    args = _args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "1")
    assert main(args) == 0
    # run.json as evaluate wrote it before the `expert:` section (2026-12-24): the expert's
    # budget under `iterations`.
    (out / "run.json").write_text(json.dumps({"identity": {
        "benchmark": str(benchmark_dir.resolve()), "checkpoint_sha256": None, "observation": None,
        "expert": {"time_limit": 1.0, "mode": "lacam*", "iterations": 20}}, "version": "0.1.0"}, indent=1) + "\n")
    played.clear()
    capsys.readouterr()
    assert main(args) == 0 and played == []
    assert "2 of 2 episodes already played, 0 to go" in capsys.readouterr().err
    assert json.loads((out / "run.json").read_text())["identity"]["expert"] == {
        "mode": "lacam*", "max_iterations": 20, "time_limit": 1.0}
    # Another budget than the one recorded the old way is still another evaluation.
    (out / "run.json").write_text(json.dumps({"identity": {
        "benchmark": str(benchmark_dir.resolve()), "expert": {"time_limit": 1.0, "mode": "lacam*", "iterations": 30}}}))
    with pytest.raises(SystemExit) as stop:
        main(args)
    assert stop.value.code == 2 and "holds episodes of another evaluation" in capsys.readouterr().err


def test_a_failing_episode_does_not_stop_the_others(benchmark_dir: Path, tmp_path: Path, monkeypatch, played,
                                                    capsys) -> None:
    reset = GreedyPolicy.reset

    def failing(self: GreedyPolicy, instance, seed: int) -> None:
        if instance.scenario == "Scenario-033":
            raise RuntimeError("injected failure")
        reset(self, instance, seed)

    monkeypatch.setattr(GreedyPolicy, "reset", failing)
    out = tmp_path / "out"
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "3")) == 1
    err = capsys.readouterr().err
    assert "episode puzzles/Scenario-033/2 greedy failed: RuntimeError: injected failure" in err
    assert "1 of 6 episodes failed" in err
    assert len(played) == 6 and len(_rows(out)) == 5
    failures = [json.loads(line) for line in (out / "failures.jsonl").read_text().splitlines()]
    assert [(f["policy"], f["scenario"], f["error"]) for f in failures] == [
        ("greedy", "Scenario-033", "RuntimeError: injected failure")]
    assert "injected failure" in failures[0]["traceback"]
    assert json.loads((out / "summary.json").read_text())[0]["episodes"] == 2

    monkeypatch.setattr(GreedyPolicy, "reset", reset)  # fixed: a re-run retries only that episode
    played.clear()
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "3")) == 0
    assert played == [("greedy", "Scenario-033")]
    assert len(_rows(out)) == 6 and not (out / "failures.jsonl").exists()


def test_ctrl_c_keeps_the_finished_episodes(benchmark_dir: Path, tmp_path: Path, monkeypatch, played,
                                            capsys) -> None:
    play = EpisodeWorker._play  # the counting one

    def interrupted(self: EpisodeWorker, job):
        if len(played) == 2:
            raise KeyboardInterrupt
        return play(self, job)

    monkeypatch.setattr(EpisodeWorker, "_play", interrupted)
    out = tmp_path / "out"
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "3")) == 130
    assert "interrupted: 2 of 6 episodes are in" in capsys.readouterr().err
    assert len(_rows(out)) == 2 and not (out / "summary.json").exists()
    monkeypatch.setattr(EpisodeWorker, "_play", play)
    played.clear()
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "3")) == 0
    assert len(played) == 4 and len(_rows(out)) == 6


def test_ctrl_c_after_the_last_episode_says_so(benchmark_dir: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    import evaluation.play

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluation.play, "write_results", interrupted)  # during the summary and plots
    out = tmp_path / "out"
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "1")) == 130
    assert "interrupted: 2 of 2 episodes are in" in capsys.readouterr().err
    monkeypatch.undo()
    assert main(_args(benchmark_dir, out, "--policy", "greedy", "--max-instances", "1")) == 0
    assert (out / "summary.json").exists()


def test_outputs_of_earlier_runs_that_this_run_does_not_make_are_removed(benchmark_dir: Path,
                                                                         tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    stale = [out / "plots" / "success_rate_mazes.png", out / "episode_mazes_x_8.gif"]  # an earlier --suite mazes
    for path in stale:
        path.write_bytes(b"old")
    (out / "run.json").write_text("{}")  # what that earlier evaluation left beside them
    flags = ("--policy", "random", "--reference", "none", "--max-instances", "2")
    assert main(["--benchmark", str(benchmark_dir), "--out", str(out), "--suite", "puzzles", "--agents", "2",
                 *flags]) == 0
    assert sorted(p.name for p in (out / "plots").iterdir()) == ["success_rate_puzzles.png"]  # no ratio: no box plot
    assert not any(path.exists() for path in stale)
    assert main(_args(benchmark_dir, out, *flags)) == 0  # --no-plots: the run makes none
    assert not list((out / "plots").iterdir())
