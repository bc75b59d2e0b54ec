"""Progress output (terminal bar and plain lines), the TensorBoard log, inspect/verify on bad paths."""

from __future__ import annotations

import io

import pytest

from pipeline.progress import Progress
from pipeline.stats import ShardStats
from pipeline_helpers import run_main


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_progress_prints_one_line_per_shard_with_rate_eta_and_failures():
    stream = io.StringIO()
    progress = Progress(shards=4, target=100, unit="samples", done_shards=1, done=25, stream=stream)
    progress.shard_done("mazes-00001", 25, rows=800)
    progress.shard_failed("shard house-00000 failed after 4 attempts (...)")
    progress.close()
    lines = stream.getvalue().splitlines()
    assert lines[0] == "1/4 shards, 25/100 samples already done"
    assert lines[1].startswith("[2/4] mazes-00001: 25 samples | 50/100 samples, ")
    assert "agent rows/s, ETA 0:00:" in lines[1] and lines[1].endswith("failures 0")
    assert lines[2] == "FAILED shard house-00000 failed after 4 attempts (...)"


def test_counts_of_one_are_singular():
    stream = io.StringIO()
    progress = Progress(shards=1, target=1, unit="instances", stream=stream)
    progress.shard_done("house-00000", 1, rows=8)
    lines = stream.getvalue().splitlines()
    assert lines[0] == "0/1 shard, 0/1 instance already done"
    assert lines[1].startswith("[1/1] house-00000: 1 instance | 1/1 instance, ")


def test_terminal_progress_is_a_bar_with_shards_rate_and_failures():
    stream = Terminal()
    progress = Progress(shards=2, target=10, unit="instances", stream=stream)
    progress.shard_done("random-00000", 5, rows=120)
    progress.shard_failed("shard random-00001 failed")
    progress.close()
    text = stream.getvalue()
    assert "5/10" in text and "shards 1/2" in text and "failures 1" in text and "FAILED shard random-00001" in text


def test_stats_log_writes_scalars_and_the_summary(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from pipeline.stats_log import LOG_FOLDER, StatsLog

    log = StatsLog(tmp_path)
    by_type = {"mazes": ShardStats(tried=4, solved=3, kept=3, samples=30, agent_rows=480, agents=48, soc=130,
                                   lower_bound=100, expert_seconds=2.0, task_seconds=4.0)}  # fmt: skip
    log.shard(1, by_type, rows_per_second=120.0, failures=0)
    log.summary("the table", 1)
    log.close()
    events = EventAccumulator(str(tmp_path / LOG_FOLDER))
    events.Reload()
    assert events.Scalars("progress/samples")[-1].value == 30
    assert events.Scalars("mazes/soc_over_lower_bound")[-1].value == pytest.approx(1.3)
    assert events.Scalars("time_share/expert")[-1].value == pytest.approx(0.5)
    assert "summary/text_summary" in events.Tags()["tensors"]


@pytest.mark.parametrize("command", ["inspect", "verify"])
def test_inspect_and_verify_refuse_a_folder_without_a_dataset(tmp_path, capsys, command):
    assert run_main([command, str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {tmp_path}: no manifest.json, not a dataset folder"
    assert run_main([command, str(tmp_path / "absent")]) == 2
    assert capsys.readouterr().err.strip() == f"error: {tmp_path / 'absent'}: does not exist"


def test_verify_calls_an_unreadable_manifest_damaged(tmp_path, capsys):
    (tmp_path / "manifest.json").write_text("{")
    assert run_main(["verify", str(tmp_path)]) == 1
    out = capsys.readouterr()
    assert out.out == f"{tmp_path}: 1 error (0 shards, 0 samples)\n" and out.err.startswith("error: ")
