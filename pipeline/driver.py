"""The Ray driver of `pipeline generate`: runs the pending shard tasks and keeps the manifest.

Local Ray with `--workers` CPUs by default, or an existing cluster with `--address` (the
dataset folder must then be on a file system every node sees). At most one task per CPU is in
flight, so `--workers` also caps what the run takes from a shared cluster, and Ctrl-C has little
to stop. Ray retries a failed task up to `--retries` times when the failure may pass (a
crashed or OOM-killed worker, TRANSIENT_ERRORS); a shard that still fails, or fails in a way its
seeds would repeat, is reported with its seeds and the run goes on.
Each finished shard is added to the manifest at once (an atomic save), so an interrupted run
loses at most the shards in flight (a clean interrupt removes their unfinished files), and
re-running the same command continues it. A run that is not interrupted ends by checking the
shards it made, so that every shard has been checked by the run that reports the dataset done.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

import ray
import ray.exceptions

import storage
from evaluation import cluster
from evaluation.variants import should_compile
from mapf import faults
from mapf.interrupts import EXIT_INTERRUPTED, sigterm_as_keyboard_interrupt
from pipeline.config import ConfigError
from pipeline.faults import counter_folder
from pipeline.shard_plan import ShardSpec
from pipeline.progress import Progress, _duration
from pipeline.seeds import instance_seed
from pipeline.shard_task import TRANSIENT_ERRORS, ShardJob, damaged_shards, discard_leftovers, run_shard, stop_flag
from pipeline.stats import ShardStats, stats_by_map_type, summary_table, total
from pipeline.stats_log import StatsLog
from pipeline.validate import Prepared
from storage.verification import plural

EXIT_OK, EXIT_FAILED = 0, 1  # failed: shards failed or fail their checks
CHECK_BATCH = 16  # at most this many shards checked per Ray task
STOP_WAIT_S = 10.0  # how long an interrupt waits for the running shard tasks to stop
RELABEL_SAMPLES_PER_EPISODE = 11  # what a relabelled episode writes (the CPU recipe's rounds: 8,536 samples / 800)


@dataclass
class RunReport:
    exit_code: int
    finished: list[str] = field(default_factory=list)  # shards finished by this run
    failed: dict[str, str] = field(default_factory=dict)  # shard -> one-line reason
    interrupted: bool = False
    verified: storage.VerifyReport | None = None  # the check at the end of a run that was not interrupted
    ray_overhead_seconds: float = 0.0
    wall_seconds: float = 0.0


def generate(prepared: Prepared, log: TextIO | None = None, out: TextIO | None = None) -> RunReport:
    """Run the pending shards of a checked run: progress and failures to `log` (stderr), the
    summary table and time split to `out` (stdout)."""
    log, out = log or sys.stderr, out or sys.stdout
    config = prepared.config
    started = time.monotonic()
    started_ray = _connect_ray(config.address, config.workers, log)  # before anything is written
    run = _Run(prepared, storage.Manifest.create(config.out, config=prepared.content,
                                                  schema_version=config.schema), log)  # loads it to resume
    try:
        with sigterm_as_keyboard_interrupt():
            run.execute()
            run.verify()
    except KeyboardInterrupt:
        run.report.interrupted = True
    finally:
        run.progress.close()
        if started_ray:
            ray.shutdown()
        shutil.rmtree(counter_folder(config.out), ignore_errors=True)
    run.report.wall_seconds = time.monotonic() - started
    faults.reached("generate:summary")  # tests: an interrupt after the last shard, before the summary
    run.finish(out)
    return run.report


def _connect_ray(address: str | None, workers: int | None, log: TextIO) -> bool:
    """Join the given cluster, reuse an initialised Ray, or start a local one; a bad address is a
    ConfigError (bad input: the CLI's exit 2)."""
    try:
        started = cluster.connect(address, workers)
    except cluster.ClusterError as error:
        raise ConfigError(str(error)) from None
    if started:
        print(f"Ray: {cluster.describe(address or os.environ.get('RAY_ADDRESS'))}", file=log)
    return started


def _amount(entry: dict[str, Any], unit: str) -> int:
    stats = ShardStats.from_dict(entry.get("stats", {}))
    return stats.samples if unit == "samples" else stats.kept


class _Run:
    """One run of the driver loop: the manifest's entries, progress, TensorBoard log, report."""

    def __init__(self, prepared: Prepared, manifest: storage.Manifest, log: TextIO) -> None:
        config = prepared.config
        self.prepared, self.config, self.manifest = prepared, config, manifest
        self.dataset_dir = os.path.abspath(config.out)  # workers (on other nodes too) have another cwd
        self.capacity = config.workers or max(int(ray.cluster_resources().get("CPU", 1)), 1)
        self.entries = {e["name"]: e for e in manifest.shards}  # finished shards, checked below
        self._drop_damaged(log)
        self.pending = [spec for spec in prepared.shards if spec.name not in self.entries]
        print(
            f"dataset {config.out}: {plural(len(prepared.shards), 'shard')} ({len(self.pending)} to make), config "
            f"{manifest.config_hash[:12]}, benchmark maps: {prepared.benchmark_source}",
            file=log,
        )
        done = sum(_amount(e, config.unit) for e in self.entries.values())
        self.progress = Progress(len(prepared.shards), config.target, config.unit, len(self.entries), done, log)
        self.stats_log = StatsLog(config.out)
        self.report = RunReport(EXIT_OK)

    def _damaged(self, names: list[str]) -> dict[str, str]:
        """Name -> first problem of each of these shards that fails its checks, checked in
        parallel: batches of at most CHECK_BATCH, at least one per CPU."""
        if not names:
            return {}
        check = ray.remote(damaged_shards).options(num_cpus=1)
        size = min(CHECK_BATCH, math.ceil(len(names) / self.capacity))
        batches = [names[i : i + size] for i in range(0, len(names), size)]
        return {name: problem for damaged in ray.get([check.remote(self.dataset_dir, batch) for batch in batches])
                for name, problem in damaged.items()}  # fmt: skip

    def _drop_damaged(self, log: TextIO) -> None:
        """Re-check the finished shards of an earlier run; damaged ones are made again."""
        for name, problem in self._damaged(list(self.entries)).items():
            print(f"finished shard {name} fails its checks ({problem}); making it again", file=log)
            del self.entries[name]

    def verify(self) -> None:
        """Check the shards this run made and the manifest, so that every shard of the dataset
        has been checked by this run (an earlier run's when it started)."""
        verified = storage.verify(self.dataset_dir, shards=[])  # the manifest and leftover files only
        verified.errors += self._damaged(self.report.finished).values()
        verified.shards_checked = len(self.entries)
        verified.samples_checked = sum(e["samples"] for e in self.entries.values())
        self.report.verified = verified

    def _episodes_left(self) -> int:
        """About how many episodes a relabelling run still plays: its instances (or, sized in
        samples, RELABEL_SAMPLES_PER_EPISODE samples each) times the share of shards to make."""
        config = self.config
        episodes = config.instances if config.instances is not None else config.samples // RELABEL_SAMPLES_PER_EPISODE
        return episodes * len(self.pending) // max(len(self.prepared.shards), 1)

    def execute(self) -> None:
        """Keep up to `capacity` shard tasks in flight until all are done or failed."""
        config = self.config
        remote = ray.remote(run_shard).options(num_cpus=1, max_retries=config.retries,
                                               retry_exceptions=list(TRANSIENT_ERRORS))  # fmt: skip
        attrs = {"config_hash": self.manifest.config_hash, "tokenizer_version": self.prepared.content["tokenizer_version"],
                 "neighbours": config.neighbours}  # the rule the shard's tokens are (or are regenerated) with
        hashes = ray.put(self.prepared.benchmark_hashes)
        relabel = self.prepared.relabel
        if relabel is not None:  # compile the policy where each worker plays enough episodes
            relabel = dataclasses.replace(relabel, compile=should_compile("auto", self._episodes_left(), self.capacity))
        stop_flag(self.dataset_dir).unlink(missing_ok=True)  # an interrupted run's request
        queue = list(reversed(self.pending))
        in_flight: dict[ray.ObjectRef, tuple[ShardSpec, float]] = {}
        try:
            while queue or in_flight:
                while queue and len(in_flight) < self.capacity:
                    spec = queue.pop()
                    shard_attrs = {**attrs, "map_type": spec.map_type, "shard_id": spec.shard_id}
                    job = ShardJob(spec, config, self.dataset_dir, shard_attrs, fault=self.prepared.faults.get(spec.name),
                                   relabel=relabel)
                    in_flight[remote.remote(job, hashes)] = (spec, time.monotonic())
                ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=1.0)
                for ref in ready:
                    self._collect(ref, *in_flight[ref])
                    del in_flight[ref]  # only now: an interrupt inside _collect leaves the shard to _stop
        finally:
            self._stop(in_flight)
        self.report.exit_code = EXIT_FAILED if self.report.failed else EXIT_OK

    def _stop(self, in_flight: dict[ray.ObjectRef, tuple[ShardSpec, float]]) -> None:
        """Stop the tasks still running (an interrupt) so that the run leaves only finished shards,
        all in the manifest: a task that finished before it saw the request is kept; one that
        stopped has removed its temporary files. The request is STOP_FLAG in the dataset folder,
        seen by every node, not ray.cancel: in Ray 2.61 a cancel that crosses the task's start
        aborts the driver ("Tried to complete task that was not pending"). A task that outlives
        STOP_WAIT_S (one long instance) keeps its files, as a killed run would; the flag stays
        until the next run starts, so that such a task still stops."""
        if not in_flight:
            return
        stop_flag(self.dataset_dir).touch()
        ended, _ = ray.wait(list(in_flight), num_returns=len(in_flight), timeout=STOP_WAIT_S)
        for ref in ended:
            spec, submitted = in_flight[ref]
            if spec.name in self.report.finished:  # interrupted after its manifest entry was saved
                continue
            try:
                entry = ray.get(ref)
            except ray.exceptions.RayError:  # stopped (or failed on the way): not kept
                discard_leftovers(self.dataset_dir, spec.name)
            else:
                self._add(entry, spec, submitted)

    def _collect(self, ref: ray.ObjectRef, spec: ShardSpec, submitted: float) -> None:
        try:
            entry = ray.get(ref)
        except ray.exceptions.RayError as e:
            reason = _failure_line(spec, self.config.seed, self.config.retries, e)
            self.report.failed[spec.name] = reason
            self.progress.shard_failed(reason)
            return
        self._add(entry, spec, submitted)

    def _add(self, entry: dict[str, Any], spec: ShardSpec, submitted: float) -> None:
        """A finished shard into the manifest, the report, the progress and the TensorBoard log."""
        self.manifest.add_shard(entry)  # replaces a damaged entry of the same name
        self.entries[entry["name"]] = entry
        self.report.finished.append(entry["name"])
        stats = ShardStats.from_dict(entry["stats"])
        self.report.ray_overhead_seconds += max(time.monotonic() - submitted - stats.task_seconds, 0.0)
        self.progress.shard_done(spec.name, _amount(entry, self.config.unit), stats.agent_rows)
        self.stats_log.shard(len(self.entries), stats_by_map_type(list(self.entries.values())), self.progress.rows_per_second,
                             self.progress.failures)  # fmt: skip

    def finish(self, out: TextIO) -> None:
        """The summary table, the time split of this run and what to do next."""
        report, shards = self.report, len(self.prepared.shards)
        entries = list(self.entries.values())
        table = summary_table(stats_by_map_type(entries))
        print(table, file=out)
        self.stats_log.summary(table, len(self.entries))
        self.stats_log.close()
        finished = set(report.finished)
        if finished:
            print(time_split(stats_by_map_type([e for e in entries if e["name"] in finished]), report), file=out)
        if report.interrupted or report.verified is None:
            print(f"interrupted: {len(self.entries)} of {plural(shards, 'shard')} kept (not verified); re-run the "
                  "same command to continue", file=out)  # fmt: skip
            report.exit_code = EXIT_INTERRUPTED
            return
        verified = report.verified
        print("\n".join([f"verified: {verified.checked}, {verified.verdict}", *verified.findings()]), file=out)
        if report.failed:
            print(f"{plural(len(report.failed), 'shard')} failed (listed above); re-run the same command to retry",
                  file=out)  # fmt: skip
        elif not verified.ok:
            print("the dataset fails its checks (listed above); re-run the same command to make the damaged "
                  "shards again", file=out)  # fmt: skip
            report.exit_code = EXIT_FAILED
        else:
            print(f"done: {plural(len(self.entries), 'shard')} in {self.config.out} "
                  f"({_duration(report.wall_seconds)})", file=out)  # fmt: skip


def _failure_line(spec: ShardSpec, dataset_seed: int, retries: int, error: ray.exceptions.RayError) -> str:
    cause = getattr(error, "cause", None)
    tries = f"after {plural(retries + 1, 'attempt')}"
    if isinstance(error, ray.exceptions.RayTaskError) and cause is not None:
        what = f"{type(cause).__name__}: {cause}"
        if not isinstance(cause, TRANSIENT_ERRORS):
            tries = "(not retried: its seeds fail the same way again)"
    else:  # a crashed or killed worker, a lost node
        what = "its worker died (a crash or an out-of-memory kill)" if isinstance(
            error, ray.exceptions.WorkerCrashedError) else f"{type(error).__name__}: {error}"  # fmt: skip
    first_seed = instance_seed(dataset_seed, spec.map_type, spec.shard_id, 0)
    return (
        f"shard {spec.name} failed {tries} (dataset seed {dataset_seed}, map type {spec.map_type}, "
        f"shard id {spec.shard_id}, first instance seed {first_seed}): {what.strip().splitlines()[0]}"
    )


def time_split(by_type: dict[str, ShardStats], report: RunReport) -> str:
    """Where this run's worker time went, as shares of the task time plus Ray's overhead."""
    s = total(by_type)
    parts = {
        "maps+instances": s.map_seconds + s.instance_seconds,
        "expert": s.expert_seconds,
        "tokenizer": s.tokenizer_seconds,
        "policy": s.policy_seconds,
        "writing": s.write_seconds,
        "other": max(s.task_seconds - s.map_seconds - s.instance_seconds - s.expert_seconds
                     - s.tokenizer_seconds - s.policy_seconds - s.write_seconds, 0.0),
        "ray overhead": report.ray_overhead_seconds,
    }  # fmt: skip
    if not parts["policy"]:
        del parts["policy"]  # only `pipeline relabel` has a policy
    whole = sum(parts.values()) or 1.0
    shares = ", ".join(f"{k} {100 * v / whole:.1f}%" for k, v in parts.items())
    rate = s.agent_rows / whole
    return f"time split (this run, {whole:.1f} worker-s, {rate:,.0f} agent rows per worker-s): {shares}"
