"""Running many episodes: job descriptions, a worker that plays them, Ray for parallelism.

A job carries its whole episode (the instance: a small grid and two coordinate arrays) and a
small picklable `PolicySpec`; a worker builds each policy once and keeps it, so a Ray actor
loads a checkpoint once however many episodes it plays. An exception in an episode (or in
building its policy) is caught in the worker and returned as that job's result, so one bad
episode does not stop the others.
"""

from __future__ import annotations

import traceback
import zlib
from dataclasses import dataclass
from typing import Any, Iterable, Iterator

import numpy as np

import mapf
from evaluation import cluster
from evaluation.episode import run_episode
from evaluation.variants import build_policy, PolicySpec

@dataclass(frozen=True, eq=False)
class Job:
    index: int  # position in the run: results are put back in this order
    policy: PolicySpec
    instance: mapf.Instance
    seed: int
    record: bool = False  # return the positions of every step (for an animation)

    def row_fields(self) -> dict[str, Any]:
        """The fields of its results row that name the episode (summary.EPISODE_FIELDS, + map)."""
        instance = self.instance
        return {"suite": instance.suite, "map": instance.map_name, "scenario": instance.scenario,
                "agents": instance.agents, **self.policy.row_fields(), "seed": self.seed}


@dataclass
class JobResult:
    index: int  # of the job
    row: dict[str, Any] | None  # None when the episode failed
    trajectory: np.ndarray | None = None  # when the job records one
    error: str | None = None  # "ExceptionType: message" when it failed
    traceback: str | None = None


def episode_seed(base_seed: int, suite: str, scenario: str, agents: int) -> int:
    """A seed per instance, the same for every policy variant (ablations share random streams)."""
    words = [base_seed, zlib.crc32(suite.encode()), zlib.crc32(scenario.encode()), agents]
    return int(np.random.SeedSequence(words).generate_state(1)[0])


class EpisodeWorker:
    """Plays jobs; keeps the policies it has built (one worker per process or Ray actor)."""

    def __init__(self, torch_threads: int | None = None) -> None:
        self._policies: dict[PolicySpec, Any] = {}
        if torch_threads is not None:
            import torch

            torch.set_num_threads(torch_threads)

    def run(self, job: Job) -> JobResult:
        try:
            return self._play(job)
        except Exception as exc:  # whatever the policy or the episode raised: report it, go on
            return JobResult(job.index, None, error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())

    def _play(self, job: Job) -> JobResult:
        if job.policy not in self._policies:
            self._policies[job.policy] = build_policy(job.policy)
        episode = run_episode(self._policies[job.policy], job.instance, job.seed, record=job.record,
                              history=job.policy.history)
        row = job.row_fields()
        row.update({k: v.item() if isinstance(v, np.generic) else v for k, v in episode.metrics.items()})
        row["runtime"] = episode.runtime
        row["decision_time"] = episode.decision_time
        row.update(episode.info)
        return JobResult(job.index, row, episode.trajectory)


class EpisodeRunner:
    """Plays jobs in this process (one worker, no cluster address) or on `workers` Ray actors
    (a local Ray of this run's own, or the cluster at `address`). Use it as a context manager:
    entering joins Ray, so an unreachable cluster fails before any output is written.

    Each worker runs torch on `torch_threads` threads (None: torch's default): a step's batch is
    small, and parallel episodes use the cores better than threads inside one. With `gpu`, each
    actor asks Ray for an equal share of the cluster's GPUs (Ray hides GPUs from actors that
    request none)."""

    def __init__(self, *, workers: int = 1, address: str | None = None, torch_threads: int | None = 1,
                 gpu: bool = False) -> None:
        self.workers, self.address, self.torch_threads, self.gpu = workers, address, torch_threads, gpu
        self.in_process = workers == 1 and address is None
        self._started_ray = False
        self._gpu_share = 0.0

    def __enter__(self) -> "EpisodeRunner":
        if self.in_process:
            return self
        self._started_ray = cluster.connect(self.address, self.workers)
        if self.gpu:
            import ray

            gpus = float(ray.cluster_resources().get("GPU", 0))
            if gpus == 0:
                self.__exit__(None, None, None)
                raise cluster.ClusterError("--device cuda: the Ray cluster has no GPU")
            self._gpu_share = min(1.0, gpus / self.workers)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._started_ray:
            import ray

            ray.shutdown()
            self._started_ray = False

    def run(self, jobs: Iterable[Job]) -> Iterator[JobResult]:
        """Each job's result (a failed episode's too), in completion order."""
        jobs = list(jobs)
        if self.in_process:
            yield from map(EpisodeWorker(self.torch_threads).run, jobs)
            return
        import ray
        from ray.util import ActorPool

        actor = ray.remote(num_cpus=1, num_gpus=self._gpu_share)(EpisodeWorker)
        pool = ActorPool([actor.remote(self.torch_threads) for _ in range(self.workers)])
        yield from pool.map_unordered(lambda a, job: a.run.remote(job), jobs)

