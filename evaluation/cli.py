"""`training evaluate`: closed-loop rollouts of a policy on the POGEMA benchmark.

    training evaluate --checkpoint runs/quick/version_0/checkpoints/last.ckpt \
        --suite random,mazes --agents 8,16,32 --max-instances 32 --workers 2 --out outputs/eval

Appends each episode's row to `OUT/episodes.jsonl` as it finishes (a re-run of the same
command skips the episodes already there: a crash or Ctrl-C loses nothing finished; an episode
that raises is reported, listed in `OUT/failures.jsonl`, and the others go on), then writes
`OUT/summary.json` (per suite, agents and policy variant: means with 95% intervals),
`OUT/plots/*.png` and, with `--animate`, one episode's GIF; prints the summary table. Every
input is checked before any episode runs; bad input (also an --out holding episodes of other
settings, `OUT/run.json`) is one line on stderr and exit code 2. List flags (`--comm-rounds
1,2,4`) sweep: every combination is one policy variant, evaluated on the same instances with
the same seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import itertools
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence


import mapf
from expert.solver import MODES as EXPERT_MODES
from evaluation.baselines import load_published, PublishedResults, REFERENCE_ALGORITHM, soc_ratio
from evaluation.cluster import ClusterError, check_address
from evaluation.episode import HISTORIES
from evaluation.runner import EpisodeRunner, episode_seed, Job
from evaluation.shield import SHIELDS
from evaluation.suites import BenchmarkError, default_benchmark_dir, load_suite, Suite, SUITE_NAMES
from evaluation.summary import episode_key, format_table, summarize, variant_label
from evaluation.variants import compile_setting, ModelSupport, POLICY_KINDS, PolicySpec, SHIELDED_KINDS, should_compile
from mapf import config, faults
from mapf.cli_util import fail
from mapf.io_util import atomic_write_text, output_folder_problem, package_version
from tokenizer.vocab import NEIGHBOUR_RULES, NUM_SLOTS  # slots: the largest useful neighbour limit



class EvaluationInputError(ValueError):
    """A flag, config value, file or folder that makes the evaluation impossible."""


def _count_or_all(minimum: int, maximum: int | None = None) -> config.Check:
    """An integer, or None for "the checkpoint's own" (written none, all or default)."""
    count = config.integer(minimum, maximum)

    def check(value: Any) -> int | None:
        if value is None or isinstance(value, str) and value.lower() in ("none", "all", "default"):
            return None
        return count(value)
    return check


# Every setting with its default and check (mapf.config): defaults <- --config <- --set <- flags.
SCHEMA: dict[str, config.Setting] = {
    "policy": config.Setting(None, config.list_of(config.choice(POLICY_KINDS, what="policy"), unique=True,
                                                                  optional=True)),
    "checkpoint": config.Setting(None, config.text(optional=True)),
    "benchmark": config.Setting(None, config.text(optional=True)),  # None: the packaged benchmark
    "suite": config.Setting(SUITE_NAMES, config.list_of(config.text(), unique=True)),
    "agents": config.Setting(None, config.list_of(config.integer(minimum=1), optional=True)),  # None: each suite's
    "max_instances": config.Setting(None, config.integer(minimum=1, optional=True)),
    "comm_rounds": config.Setting((None,), config.list_of(_count_or_all(1))),  # decoder passes, the paper's R
    "message_failure": config.Setting((0.0,), config.list_of(config.number(0.0, 1.0))),
    "neighbor_limit": config.Setting((None,), config.list_of(_count_or_all(1, NUM_SLOTS))),
    "shield": config.Setting(None, config.choice(SHIELDS, what="shield", optional=True)),
    "sample": config.Setting(False, config.boolean()),
    "temperature": config.Setting((1.0,), config.list_of(config.number(0.0, low_open=True))),
    "compile": config.Setting("auto", compile_setting),
    # The observation: the tokenizer's neighbour rule ("checkpoint": the one it was trained on)
    # and what the move history holds ("executed" moves, or the "intended" actions).
    "neighbours": config.Setting("checkpoint", config.choice(("checkpoint", *NEIGHBOUR_RULES), what="neighbour rule")),
    "history": config.Setting("executed", config.choice(HISTORIES, what="history")),
    "seed": config.Setting(0, config.integer(minimum=0)),
    "workers": config.Setting(1, config.integer(minimum=1)),
    "threads": config.Setting(1, config.integer(minimum=1)),
    "address": config.Setting(None, config.text(optional=True)),
    "device": config.Setting("cpu", config.text()),
    "out": config.Setting("outputs/eval", config.text()),
    "expert_time_limit": config.Setting(1.0, config.number(0.0, low_open=True)),
    "expert_mode": config.Setting("lacam*", config.choice(EXPERT_MODES, what="expert mode")),
    "expert_iterations": config.Setting(None, config.integer(minimum=1, optional=True)),
    "reference": config.Setting("expert", config.choice(("expert", "none"), what="reference")),
    "animate": config.Setting(None, config.text(optional=True)),
    "plots": config.Setting(True, config.boolean()),
}
MODEL_ONLY = ("checkpoint", "comm_rounds", "message_failure", "neighbor_limit", "sample", "temperature", "compile",
              "neighbours", "history")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `evaluate` flags (the `training` CLI calls this for its subcommand). Every flag is
    a raw string checked by SCHEMA, so a bad value gets the same one line as in a file."""
    what = parser.add_argument_group("what to evaluate")
    what.add_argument("--checkpoint", help="a training checkpoint (.ckpt), or `pretrained` (the policy the package "
                                           "ships); implies --policy model")
    what.add_argument("--policy", help="comma list of model (needs --checkpoint), expert, greedy, random (default model)")
    what.add_argument("--config", help="YAML file with any of these settings (flags override it); see configs/eval/")
    what.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="override one setting, e.g. --set expert_time_limit=0.5 (repeatable)")
    where = parser.add_argument_group("where")
    where.add_argument("--benchmark", help="a pogema-benchmark checkout (one folder per set) or a folder of packed "
                       "suites (default $LCMAPF_POGEMA_BENCHMARK, else the packaged POGEMA benchmark)")
    where.add_argument("--suite", help=f"comma list of {','.join(SUITE_NAMES)} (default all)")
    where.add_argument("--agents", help="comma list of agent counts (default: each suite's own)")
    where.add_argument("--max-instances", help="first K scenarios of each suite (default all)")
    model = parser.add_argument_group("model policy (each list flag sweeps its values)")
    model.add_argument("--comm-rounds", help="communication rounds R (default: the checkpoint's)")
    model.add_argument("--message-failure", help="probability a message is replaced by noise (default 0)")
    model.add_argument("--neighbor-limit", help="hear only the first k of 13 slots (default all)")
    model.add_argument("--shield", help="cs-pibt: resolve the choices of the model (and of greedy) with CS-PIBT; "
                                        "centralised")
    sampling = model.add_mutually_exclusive_group()
    sampling.add_argument("--sample", dest="sample", action="store_const", const=True, help="sample actions")
    sampling.add_argument("--argmax", dest="sample", action="store_const", const=False, help="most likely action (default)")
    model.add_argument("--temperature", help="with --sample: draw from the probabilities to the power 1/T, "
                                             "renormalised (T < 1 sharpens towards argmax; default 1)")
    model.add_argument("--neighbours", help="the tokenizer's neighbour rule: checkpoint (default: the one it was "
                                            "trained on), path (MAPF-GPT's) or manhattan (the LC-MAPF authors')")
    model.add_argument("--history", help="what each agent's last five moves hold: executed (default: the moves "
                                         "made, the paper's text) or intended (the actions chosen, the authors' wrapper)")
    model.add_argument("--device", help="torch device for the model (default cpu)")
    model.add_argument("--compile", help="true, false or auto (default): torch.compile the network; auto when each "
                                         "worker plays at least 16 model episodes (a warm-up of seconds, then ~1.6x "
                                         "faster steps on CPU)")
    run = parser.add_argument_group("running")
    run.add_argument("--seed", help="base seed of every episode (default 0)")
    run.add_argument("--workers", help="parallel Ray workers (default 1: in this process)")
    run.add_argument("--address", help="Ray cluster address (default: a local Ray when --workers > 1)")
    run.add_argument("--threads", help="torch threads per worker (default 1; parallelise with --workers)")
    run.add_argument("--expert-time-limit", help="seconds per instance for the expert (default 1)")
    run.add_argument("--expert-mode", help=f"expert search mode: {', '.join(EXPERT_MODES)} (default lacam*)")
    run.add_argument("--expert-iterations",
                     help="a deterministic expert budget instead of the clock (same plans on any machine)")
    run.add_argument("--reference", help="expert (default): also run our expert on every instance for the SoC "
                                         "ratio; none: do not")
    out = parser.add_argument_group("output")
    out.add_argument("--out", help="output folder (default outputs/eval)")
    out.add_argument("--animate", nargs="?", const="first", metavar="SUITE/SCENARIO/AGENTS",
                     help="write one episode's animation (default: the first episode)")
    out.add_argument("--no-plots", dest="plots", action="store_const", const=False, help="skip the PNG plots")


def load_settings(args: argparse.Namespace) -> config.Values:
    """Every setting, checked: SCHEMA's defaults <- --config <- --set <- flags."""
    flags = {key: (f"--{'no-plots' if key == 'plots' else key.replace('_', '-')}", getattr(args, key, None))
             for key in SCHEMA}
    return config.resolve(SCHEMA, path=getattr(args, "config", None), overrides=getattr(args, "overrides", []),
                          flags=flags)


@dataclass
class Settings:
    """Validated settings of one evaluation."""

    benchmark: Path
    suites: list[Suite]
    agents: dict[str, list[int]]  # per suite
    max_instances: int | None
    variants: list[PolicySpec]
    reference: PolicySpec | None  # our expert on the same instances, for the SoC ratio
    seed: int
    workers: int
    threads: int  # torch threads per worker
    address: str | None
    out: Path
    animate: str | None
    plots: bool
    published: dict[str, PublishedResults] = field(default_factory=dict)
    jobs: list[Job] = field(default_factory=list)


def _model_variants(s: config.Values, expert: dict[str, Any], model: ModelSupport | None) -> list[PolicySpec]:
    if not s["checkpoint"]:
        raise EvaluationInputError("--policy model needs --checkpoint")
    if model is None:
        raise EvaluationInputError("--policy model needs the trainer: run `training evaluate`")
    if not s["sample"] and any(t != 1.0 for t in s["temperature"]):
        raise s.error("temperature", "applies to sampled actions only (add --sample)")
    checkpoint = model.checkpoint_file(s["checkpoint"]).resolve()
    variants = [
        PolicySpec(kind="model", checkpoint=str(checkpoint), device=s["device"],
                   comm_rounds=r, message_failure=p, neighbor_limit=k, shield=s["shield"],
                   sample=bool(s["sample"]), temperature=t, model_builder=model.build,
                   neighbours=None if s["neighbours"] == "checkpoint" else s["neighbours"], history=s["history"],
                   **expert)
        for r, p, k, t in itertools.product(s["comm_rounds"], s["message_failure"], s["neighbor_limit"],
                                            s["temperature"])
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


def checkpoint_problem(path: str, error: Exception) -> str:
    """One line for a checkpoint that cannot be loaded: the loader's message when it names the
    file, else the file and the error."""
    message = " ".join(str(error).split())
    return message if path in message else f"{path}: not a usable checkpoint ({type(error).__name__}: {message})"


def _policy_variants(s: config.Values, model: ModelSupport | None) -> list[PolicySpec]:
    """Every policy variant to play: the model's sweep, then the other policies asked for."""
    kinds = list(s["policy"] or (["model"] if s["checkpoint"] else []))
    if not kinds:
        raise EvaluationInputError("nothing to evaluate: give --checkpoint or --policy expert|greedy|random")
    expert = dict(expert_time_limit=s["expert_time_limit"], expert_mode=s["expert_mode"],
                  expert_iterations=s["expert_iterations"])
    if s["shield"] is not None and not set(kinds) & set(SHIELDED_KINDS):
        raise s.error("shield", f"applies to the {' and '.join(SHIELDED_KINDS)} policies only "
                                f"(--policy is {','.join(kinds)})")
    if "model" not in kinds:
        given = [key for key in MODEL_ONLY if s[key] != SCHEMA[key].default]
        if given:
            raise s.error(given[0], f"applies to the model policy only (--policy is {','.join(kinds)})")
    variants: list[PolicySpec] = []
    for kind in kinds:
        if kind == "model":
            variants += _model_variants(s, expert, model)
        else:
            variants.append(PolicySpec(kind=kind, shield=s["shield"] if kind in SHIELDED_KINDS else None, **expert))
    return variants


def resolve_settings(args: argparse.Namespace, model: ModelSupport | None = None) -> Settings:
    """Every check that can fail, before any episode runs; `model` lets checkpoints play (the
    trainer's `training.support.MODEL_SUPPORT`: evaluation itself never imports the trainer)."""
    s = load_settings(args)
    benchmark = Path(s["benchmark"]) if s["benchmark"] else default_benchmark_dir()
    suites = [load_suite(benchmark, name) for name in s["suite"]]
    agents: dict[str, list[int]] = {}
    for suite in suites:
        wanted = sorted(set(s["agents"])) if s["agents"] else list(suite.agents)
        if max(wanted) > suite.max_agents:
            raise EvaluationInputError(
                f"{suite.config_path}: {max(wanted)} agents requested, its scenarios have {suite.max_agents}"
            )
        agents[suite.name] = wanted
    _animation_target(s["animate"])
    variants = _policy_variants(s, model)
    model_episodes = sum(v.kind == "model" for v in variants) * sum(
        len(agents[suite.name]) * len(suite.select(s["max_instances"])) for suite in suites)
    compiled = should_compile(s["compile"], model_episodes, s["workers"])
    variants = [dataclasses.replace(v, compile=compiled) if v.kind == "model" else v for v in variants]
    reference = None
    if s["reference"] == "expert" and all(v.kind != "expert" for v in variants):
        reference = PolicySpec(kind="expert", expert_time_limit=s["expert_time_limit"], expert_mode=s["expert_mode"],
                               expert_iterations=s["expert_iterations"])
    if s["address"]:
        check_address(s["address"])  # before any episode: ray.init would retry for minutes
    out = Path(s["out"])
    problem = output_folder_problem(out, "--out", (RUN_FILE, EPISODES_FILE))  # never into an unrelated folder
    if problem:
        raise EvaluationInputError(problem)
    settings = Settings(
        benchmark=benchmark, suites=suites, agents=agents, max_instances=s["max_instances"],
        variants=variants, reference=reference, seed=s["seed"], workers=s["workers"], threads=s["threads"],
        address=s["address"], out=out, animate=s["animate"], plots=bool(s["plots"]),
        published={suite.name: load_published(suite) for suite in suites},
    )
    settings.jobs = build_jobs(settings)  # loads every instance: bad files fail here
    return settings


def build_jobs(settings: Settings) -> list[Job]:
    """Every episode: each variant (then the reference) on every instance, in benchmark order;
    the episode named by --animate records its trajectory."""
    jobs: list[Job] = []
    policies = settings.variants + ([settings.reference] if settings.reference else [])
    for suite in settings.suites:
        for policy in policies:
            for agents in settings.agents[suite.name]:
                for scenario in suite.select(settings.max_instances):
                    instance = suite.instance(scenario, agents)
                    seed = episode_seed(settings.seed, suite.name, scenario.name, agents)
                    jobs.append(Job(index=len(jobs), policy=policy, instance=instance, seed=seed))
    animated = _animation_index(settings.animate, jobs)
    if animated is not None:
        jobs[animated] = dataclasses.replace(jobs[animated], record=True)
    return jobs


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


def attach_references(played: Sequence[tuple[Job, dict[str, Any]]], published: dict[str, PublishedResults]) -> None:
    """Add to each played job's row its SoC ratio to our expert on the same instance (the
    reference policy's row) and to the published LaCAM."""
    rows = [row for _, row in played]
    expert_rows = {(r["suite"], r["scenario"], r["agents"]): r for r in rows if r["policy"] == "expert"}
    for job, row in played:
        expert_row = expert_rows.get((row["suite"], row["scenario"], row["agents"]))
        row["soc_expert"] = expert_row["SoC"] if expert_row and expert_row["CSR"] else None
        row["soc_ratio_expert"] = soc_ratio(row, expert_row)
        lacam = published[row["suite"]].metrics(REFERENCE_ALGORITHM, job.instance)
        row["soc_lacam"] = lacam["SoC"] if lacam and lacam.get("CSR") else None
        row["soc_ratio_lacam"] = soc_ratio(row, lacam)


EPISODES_FILE = "episodes.jsonl"
RUN_FILE = "run.json"
FAILURES_FILE = "failures.jsonl"
PLOTS_FOLDER = "plots"
EXIT_FAILED_EPISODES = 1
EXIT_INTERRUPTED = 130  # the shell's code for Ctrl-C


@dataclass
class Outcome:
    """What `evaluate` returns."""

    summary: list[dict[str, Any]]
    failures: list[dict[str, Any]]  # one record per failed episode: its row fields, error, traceback


def run_identity(settings: Settings) -> dict[str, Any]:
    """The settings that change an episode's row but not its key (summary.episode_key), each
    None where no episode of this run depends on it (no expert, no model plays). The rest of
    the settings is in the key (suite, scenario, agents, variant, seed), only selects episodes
    (--max-instances, --suite, --policy, ...) or only says how they run (--workers, --device)."""
    policies = settings.variants + ([settings.reference] if settings.reference else [])
    expert = next((p for p in policies if p.kind == "expert"), None)
    model = next((p for p in policies if p.kind == "model"), None)
    return {
        "benchmark": str(settings.benchmark.resolve()),
        "checkpoint_sha256": _sha256(Path(model.checkpoint)) if model else None,
        "observation": {"neighbours": model.neighbours or "checkpoint", "history": model.history} if model else None,
        "expert": None if expert is None else {"time_limit": expert.expert_time_limit, "mode": expert.expert_mode,
                                               "iterations": expert.expert_iterations},
    }


def _sha256(path: Path) -> str:
    with open(path, "rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()


def _read_episodes(path: Path) -> tuple[list[dict[str, Any]], int]:
    """The rows of an episodes file and the length in bytes of its whole lines. Rows are
    appended one whole line at a time, so only the last line can be torn (by a crash during
    its write); it does not end with a newline and is not a row."""
    data = path.read_bytes() if path.exists() else b""
    whole = data.rfind(b"\n") + 1
    rows = []
    for number, line in enumerate(data[:whole].splitlines(), 1):
        try:
            row = json.loads(line)
        except ValueError:
            row = None
        if not isinstance(row, dict):
            raise EvaluationInputError(f"{path}:{number}: not an episode row; fix or remove the file")
        rows.append(row)
    return rows, whole


def _open_out(settings: Settings) -> dict[tuple, dict[str, Any]]:
    """The episodes --out already holds, by key, after checking that they were played with
    this run's settings (else EvaluationInputError, before anything is written); then cuts a
    torn last line off the episodes file and records in run.json the settings its episodes
    depend on (this run's, and those of earlier runs that this one does not set)."""
    out = settings.out
    identity = run_identity(settings)
    episodes_path, run_path = out / EPISODES_FILE, out / RUN_FILE
    rows, whole = _read_episodes(episodes_path)
    if rows:
        try:
            theirs = json.loads(run_path.read_text())["identity"]
        except (OSError, ValueError, KeyError, TypeError):
            raise EvaluationInputError(f"{episodes_path}: episodes without a readable {RUN_FILE} beside them "
                                       "(an older or foreign run); give another --out or remove them") from None
        for key, ours in identity.items():
            if ours is not None and theirs.get(key) not in (None, ours):
                raise EvaluationInputError(
                    f"{out}: holds episodes of another evaluation ({key} {theirs[key]!r} there, {ours!r} here); "
                    f"give another --out or remove {episodes_path}")
            if ours is None:  # this run does not depend on it: the episodes there may
                identity[key] = theirs.get(key)
    out.mkdir(parents=True, exist_ok=True)
    if episodes_path.exists() and episodes_path.stat().st_size > whole:
        with open(episodes_path, "r+b") as file:
            file.truncate(whole)
    atomic_write_text(run_path, json.dumps({"identity": identity, "version": package_version()}, indent=1) + "\n")
    return {episode_key(row): row for row in rows}  # a key played twice: the later row


def evaluate(settings: Settings, *, progress: bool = True) -> Outcome:
    """Run every episode --out does not hold yet, appending each row to episodes.jsonl as it
    finishes, then write the summary, plots and ratios of all of this run's episodes."""
    finished = _open_out(settings)
    keys = [episode_key(job.row_fields()) for job in settings.jobs]
    # The animated episode plays again when its GIF is missing (its trajectory is not stored).
    pending = [job for job, key in zip(settings.jobs, keys)
               if key not in finished or job.record and not _animation_path(settings.out, job.instance).exists()]
    if len(pending) < len(keys):
        print(f"{settings.out}: {len(keys) - len(pending)} of {len(keys)} episodes already played, "
              f"{len(pending)} to go", file=sys.stderr)
    failures: list[dict[str, Any]] = []
    try:
        _play(settings, pending, finished, failures, progress=progress)
    except KeyboardInterrupt:
        done = sum(key in finished for key in keys)
        print(f"interrupted: {done} of {len(keys)} episodes are in {settings.out / EPISODES_FILE}; "
              "run the same command again to resume", file=sys.stderr)
        raise
    finally:
        _write_failures(settings.out / FAILURES_FILE, failures)
    played = [(job, finished[key]) for job, key in zip(settings.jobs, keys) if key in finished]
    ours = set(keys)
    others = [row for key, row in finished.items() if key not in ours]  # kept for a later run
    summary = _write_outputs(settings, played, others)
    if failures:
        print(f"{len(failures)} of {len(keys)} episodes failed (listed in {settings.out / FAILURES_FILE}) and are "
              "left out of the summary; run the same command again to retry them", file=sys.stderr)
    return Outcome(summary, failures)


def _play(settings: Settings, jobs: Sequence[Job], finished: dict[tuple, dict[str, Any]],
          failures: list[dict[str, Any]], *, progress: bool) -> None:
    """Play `jobs`: each finished row is appended to the episodes file at once (one whole
    line, flushed) and added to `finished`; each failure is reported and added to `failures`."""
    from tqdm import tqdm

    if not jobs:
        return  # nothing left: no Ray to start

    total = len(settings.jobs)
    on_gpu = any(v.device.startswith("cuda") for v in settings.variants)
    with EpisodeRunner(workers=settings.workers, address=settings.address, torch_threads=settings.threads,
                       gpu=on_gpu) as runner, \
            tqdm(total=total, initial=total - len(jobs), desc="episodes", unit="ep", disable=not progress,
                 file=sys.stderr) as bar, \
            open(settings.out / EPISODES_FILE, "a") as episodes:
        log = faults.writer("episodes", episodes)  # tests: a kill or a full disk mid-line
        for result in runner.run(jobs):
            job = settings.jobs[result.index]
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
                    _write_animation(settings.out, job.instance, result.trajectory)
            bar.update(1)


def _write_failures(path: Path, failures: Sequence[dict[str, Any]]) -> None:
    """This run's failures, one JSON line each; no file when none failed (an earlier run's
    failures were retried by this one)."""
    if failures:
        atomic_write_text(path, "".join(json.dumps(f) + "\n" for f in failures))
    else:
        path.unlink(missing_ok=True)


def _write_outputs(settings: Settings, played: Sequence[tuple[Job, dict[str, Any]]],
                   others: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The episodes file in benchmark order (this run's rows with their SoC ratios, then the
    rows of other episodes played into --out before), the summary, the plots; removes the
    plots and animations this run did not make. Returns the summary rows."""
    out = settings.out
    attach_references(played, settings.published)
    rows = [row for _, row in played]
    atomic_write_text(out / EPISODES_FILE, "".join(json.dumps(r) + "\n" for r in [*rows, *others]))
    summary = summarize(rows)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    written = [out / EPISODES_FILE, out / RUN_FILE, out / "summary.json"]
    if settings.plots:
        from evaluation.plots import soc_ratio_plot, success_rate_plot  # matplotlib: not for --help

        plots = out / PLOTS_FOLDER
        for suite in settings.suites:
            written.append(success_rate_plot(summary, settings.published[suite.name], suite.name,
                                             plots / f"success_rate_{suite.name}.png"))
            written.append(soc_ratio_plot(rows, suite.name, plots / f"soc_ratio_{suite.name}.png"))
    written += [_animation_path(out, job.instance) for job in settings.jobs if job.record]
    owned = {path for path in written if path is not None and path.exists()}
    for path in [*(out / PLOTS_FOLDER).glob("*"), *out.glob("episode_*.gif")]:
        if path.is_file() and path not in owned:  # e.g. the plot of a suite this run does not evaluate
            path.unlink()
            print(f"removed {path} (not an output of this run)", file=sys.stderr)
    print(format_table(summary))
    for path in sorted(owned):
        print(f"wrote {path}", file=sys.stderr)
    return summary


def _animation_path(out: Path, instance: mapf.Instance) -> Path:
    return out / f"episode_{instance.suite}_{instance.scenario}_{instance.agents}.gif"


def _write_animation(out: Path, instance: mapf.Instance, trajectory: Any) -> None:
    from mapf import render

    render.animate(instance.grid, trajectory, instance.goals, _animation_path(out, instance))  # written atomically


def run(args: argparse.Namespace, model: ModelSupport | None = None) -> int:
    """Entry point of `training evaluate` (after `add_arguments`): 0, 1 when an episode failed,
    2 for bad input (nothing run), 130 on Ctrl-C (the finished episodes kept)."""
    try:
        settings = resolve_settings(args, model)
        outcome = evaluate(settings)
    except (EvaluationInputError, config.ConfigError, BenchmarkError, ClusterError) as exc:
        fail("; ".join(line.strip() for line in str(exc).splitlines() if line.strip()))  # one line
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    return EXIT_FAILED_EPISODES if outcome.failures else 0
