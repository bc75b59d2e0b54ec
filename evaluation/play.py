"""Playing a plan into its output folder: only the episodes OUT does not hold yet, each row
appended as it finishes; then the summary, plots and SoC ratios of all of the plan's episodes.

An episode that raises does not stop the others (it is reported, and listed in
failures.jsonl); Ctrl-C or SIGTERM keeps every finished row and raises `mapf.interrupts.Interrupted`
saying what is kept (the command's `run_interruptible` prints it and exits 130).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from evaluation.jobs import Plan
from evaluation.outputs import (animation_path, EPISODES_FILE, FAILURES_FILE, open_out, write_animation,
                                write_failures, write_results)
from evaluation.runner import EpisodeRunner, Job
from evaluation.summary import episode_key, variant_label
from mapf import faults
from mapf.interrupts import Interrupted


@dataclass(frozen=True)
class Outcome:
    """What `evaluate` returns."""

    summary: list[dict[str, Any]]
    failures: list[dict[str, Any]]  # one record per failed episode: its row fields, error, traceback
    episodes: int  # of the plan
    written: list[Path]
    removed: list[Path]  # outputs of earlier runs that this one does not make


def evaluate(plan: Plan, *, progress: bool = True) -> Outcome:
    """Run every episode --out does not hold yet, appending each row to episodes.jsonl as it
    finishes (progress and each failure on stderr), then write the summary, plots and ratios of
    all of this plan's episodes."""
    finished = open_out(plan)
    keys = [episode_key(job.row_fields()) for job in plan.jobs]
    # The animated episode plays again when its GIF is missing (its trajectory is not stored).
    pending = [job for job, key in zip(plan.jobs, keys)
               if key not in finished or job.record and not animation_path(plan.out, job.instance).exists()]
    if len(pending) < len(keys):
        print(f"{plan.out}: {len(keys) - len(pending)} of {len(keys)} episodes already played, "
              f"{len(pending)} to go", file=sys.stderr)
    failures: list[dict[str, Any]] = []
    try:
        _play(plan, pending, finished, failures, progress=progress)
        played = [(job, finished[key]) for job, key in zip(plan.jobs, keys) if key in finished]
        ours = set(keys)
        others = [row for key, row in finished.items() if key not in ours]  # kept for a later run
        results = write_results(plan, played, others)  # each file whole or not at all: a re-run redoes it
    except KeyboardInterrupt:
        done = sum(key in finished for key in keys)
        raise Interrupted(f"{done} of {len(keys)} episodes are in {plan.out / EPISODES_FILE}") from None
    finally:
        write_failures(plan.out / FAILURES_FILE, failures)
    return Outcome(summary=results.summary, failures=failures, episodes=len(keys), written=results.written,
                   removed=results.removed)


def _play(plan: Plan, jobs: Sequence[Job], finished: dict[tuple, dict[str, Any]],
          failures: list[dict[str, Any]], *, progress: bool) -> None:
    """Play `jobs`: each finished row is appended to the episodes file at once (one whole
    line, flushed) and added to `finished`; each failure is reported and added to `failures`."""
    from tqdm import tqdm

    if not jobs:
        return  # nothing left: no Ray to start
    s, total = plan.settings, len(plan.jobs)
    on_gpu = any(v.device.startswith("cuda") for v in plan.variants)
    with EpisodeRunner(workers=s.workers, address=s.address, torch_threads=s.threads, gpu=on_gpu) as runner, \
            tqdm(total=total, initial=total - len(jobs), desc="episodes", unit="ep", disable=not progress,
                 file=sys.stderr) as bar, \
            open(plan.out / EPISODES_FILE, "a") as episodes:
        log = faults.writer("episodes", episodes)  # tests: a kill or a full disk mid-line
        for result in runner.run(jobs):
            job = plan.jobs[result.index]
            if result.row is None:
                fields = job.row_fields()
                failures.append({**fields, "error": result.error, "traceback": result.traceback})
                tqdm.write(f"episode {job.instance.suite}/{job.instance.scenario}/{job.instance.agents} "
                           f"{variant_label(fields)} failed: {result.error}", file=sys.stderr)
            else:
                log.write(json.dumps(result.row) + "\n")
                log.flush()
                faults.reached("episode")  # tests: a kill between two rows, the next ones in play
                finished[episode_key(result.row)] = result.row
                if result.trajectory is not None:
                    write_animation(plan.out, job.instance, result.trajectory)
            bar.update(1)
