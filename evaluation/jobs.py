"""What one evaluation plays: its suites, policy variants and episodes, every input checked.

`plan_evaluation(settings, model)` does every check that can fail (suites and agent counts,
the checkpoint loaded once, the cluster's address, the output folder) before any episode runs,
and returns the frozen `Plan` that `evaluation.play` runs.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from evaluation.baselines import load_published, PublishedResults
from evaluation.cluster import check_address
from evaluation.outputs import check_out_folder
from evaluation.runner import episode_seed, Job
from evaluation.settings import EvaluateSettings, EvaluationInputError
from evaluation.suites import default_benchmark_dir, load_suite, Suite
from evaluation.variants import checkpoint_problem, ModelSupport, PolicySpec, SHIELDED_KINDS, should_compile


@dataclass(frozen=True)
class Plan:
    """Validated settings of one evaluation and the episodes they make."""

    settings: EvaluateSettings
    benchmark: Path
    suites: tuple[Suite, ...]
    variants: tuple[PolicySpec, ...]
    reference: PolicySpec | None  # our expert on the same instances, for the SoC ratio
    published: Mapping[str, PublishedResults]  # by suite
    jobs: tuple[Job, ...]  # each variant (then the reference) on every instance, in benchmark order

    @property
    def out(self) -> Path:
        return self.settings.out_dir

    @property
    def policies(self) -> tuple[PolicySpec, ...]:
        return self.variants + ((self.reference,) if self.reference else ())


def plan_evaluation(settings: EvaluateSettings, model: ModelSupport | None = None) -> Plan:
    """Every check that can fail, before any episode runs; `model` lets checkpoints play (the
    trainer's `training.support.MODEL_SUPPORT`: evaluation itself never imports the trainer).
    Raises EvaluationInputError, BenchmarkError or ClusterError."""
    s = settings
    benchmark = Path(s.benchmark) if s.benchmark else default_benchmark_dir()
    suites = tuple(load_suite(benchmark, name) for name in s.suite)
    agents = {suite.name: _agent_counts(suite, s.agents) for suite in suites}
    _animation_target(s.animate)
    variants = _policy_variants(s, model)
    model_episodes = sum(v.kind == "model" for v in variants) * sum(
        len(agents[suite.name]) * len(suite.select(s.max_instances)) for suite in suites)
    compiled = should_compile(s.compile, model_episodes, s.workers)
    variants = [dataclasses.replace(v, compile=compiled) if v.kind == "model" else v for v in variants]
    reference = None
    if s.reference == "expert" and all(v.kind != "expert" for v in variants):
        reference = PolicySpec(kind="expert", expert=s.expert)
    if s.address:
        check_address(s.address)  # before any episode: ray.init would retry for minutes
    check_out_folder(s.out_dir)
    policies = [*variants, *([reference] if reference else [])]
    return Plan(settings=s, benchmark=benchmark, suites=suites, variants=tuple(variants), reference=reference,
                published={suite.name: load_published(suite) for suite in suites},
                jobs=_jobs(s, suites, agents, policies))  # loads every instance: bad files fail here


def _agent_counts(suite: Suite, wanted: Sequence[int] | None) -> list[int]:
    counts = sorted(set(wanted)) if wanted else list(suite.agents)
    if max(counts) > suite.max_agents:
        raise EvaluationInputError(f"{suite.config_path}: {max(counts)} agents requested, "
                                   f"its scenarios have {suite.max_agents}")
    return counts


def _policy_variants(s: EvaluateSettings, model: ModelSupport | None) -> list[PolicySpec]:
    """Every policy variant to play: the model's sweep, then the other policies asked for."""
    variants: list[PolicySpec] = []
    for kind in s.policies:
        if kind == "model":
            variants += _model_variants(s, model)
        else:
            variants.append(PolicySpec(kind=kind, shield=s.shield if kind in SHIELDED_KINDS else None,
                                       expert=s.expert))
    return variants


def _model_variants(s: EvaluateSettings, model: ModelSupport | None) -> list[PolicySpec]:
    if model is None:
        raise EvaluationInputError("--policy model needs the trainer: run `training evaluate`")
    checkpoint = model.checkpoint_file(s.checkpoint).resolve()
    variants = [
        PolicySpec(kind="model", checkpoint=str(checkpoint), device=s.device,
                   comm_rounds=r, message_failure=p, neighbor_limit=k, shield=s.shield,
                   sample=s.sample, temperature=t, model_builder=model.build,
                   neighbours=None if s.neighbours == "checkpoint" else s.neighbours, history=s.history)
        for r, p, k, t in itertools.product(s.comm_rounds, s.message_failure, s.neighbor_limit, s.temperature)
    ]
    _check_checkpoint(variants[0])
    return variants


def _check_checkpoint(spec: PolicySpec) -> None:
    """Build the model policy once here, so a bad checkpoint fails before any episode runs
    (the builder keeps the loaded checkpoint: the workers of this process reuse it)."""
    if not Path(spec.checkpoint).is_file():
        raise EvaluationInputError(f"{spec.checkpoint}: checkpoint not found")
    try:
        spec.model_builder(spec)
    except Exception as exc:  # any failure to load means: not a usable checkpoint
        raise EvaluationInputError(checkpoint_problem(spec.checkpoint, exc)) from None


def _jobs(s: EvaluateSettings, suites: Sequence[Suite], agents: Mapping[str, list[int]],
          policies: Sequence[PolicySpec]) -> tuple[Job, ...]:
    """Every episode in benchmark order; the episode named by --animate records its trajectory."""
    jobs: list[Job] = []
    for suite in suites:
        for policy in policies:
            for count in agents[suite.name]:
                for scenario in suite.select(s.max_instances):
                    seed = episode_seed(s.seed, suite.name, scenario.name, count)
                    jobs.append(Job(index=len(jobs), policy=policy, instance=suite.instance(scenario, count),
                                    seed=seed))
    animated = _animation_index(s.animate, jobs)
    if animated is not None:
        jobs[animated] = dataclasses.replace(jobs[animated], record=True)
    return tuple(jobs)


def _animation_target(animate: str | None) -> tuple[str, str, int] | str | None:
    """None, "first", or the (suite, scenario, agents) that --animate names."""
    if animate in (None, "first"):
        return animate
    parts = animate.split("/")
    if len(parts) != 3 or not parts[2].isdigit():
        raise EvaluationInputError(f"--animate: expected SUITE/SCENARIO/AGENTS, got {animate!r}")
    return parts[0], parts[1], int(parts[2])


def _animation_index(animate: str | None, jobs: Sequence[Job]) -> int | None:
    target = _animation_target(animate)
    if target is None or target == "first":
        return None if target is None else 0
    for job in jobs:
        if (job.instance.suite, job.instance.scenario, job.instance.agents) == target:
            return job.index
    raise EvaluationInputError(f"--animate: {animate} is not one of this run's episodes")
