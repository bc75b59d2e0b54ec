"""`pipeline dagger`: the whole expert-relabelling loop (DAgger) as one resumable command.

    expert data (generate, or a dataset to reuse)
    -> round 0: fit on it -> pick the checkpoint on generated held-out maps
       (or: round 0 is a given policy, `init.checkpoint`, scored on the same maps)
    -> round k = 1..R: relabel the states round k-1's policy reaches with the expert
                       -> fit on the aggregate (or fine-tune on the newest `round.window`
                          relabelled datasets), starting from round k-1's pick
                       -> pick the checkpoint on held-out maps

Everything lives under one folder (`out`):

    OUT/dagger.json                 the config, every finished stage and each started stage's
                                    resolved config (written atomically)
    OUT/expert/                     the expert dataset (when generated here)
    OUT/round_K/relabel/            round K's relabelled dataset (K >= 1)
    OUT/round_K/fit/version_N/      round K's training run (TensorBoard + checkpoints)
    OUT/round_K/selection.json      held-out success of each candidate checkpoint
    OUT/tensorboard/                one point per round: held-out success, data, steps
    OUT/policy.ckpt, policy.json    at the end: the chosen checkpoint's weights alone and how
                                    they were made (copied to training/pretrained/, the policy
                                    the package ships)

Each stage is a resumable command of its own (generate, relabel, fit continue where they
stopped; selection keeps every finished score), so a kill anywhere loses at most the work in
flight: re-running the same command skips the finished stages and continues the one that was
interrupted. A folder that holds a loop of another config is refused. The held-out instances
come from the project's generators with seeds far from every training seed
(`evaluation.held_out`), never from the benchmark.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, TextIO

import mapf
from mapf.config import (ConfigError, Setting, Values, boolean, choice, config_file, integer, list_of, number,
                         resolve, text)
from mapf import faults
from mapf.io_util import atomic_write_text, output_folder_problem, package_commit, package_version

MODES = ("aggregate", "fine_tune")
STATE = "dagger.json"
POLICY = "policy.ckpt"
RECIPE = "policy.json"
# Where and how fast, and how far (no stage's result depends on how many rounds follow it): a
# re-run may change these; more rounds extend a finished loop.
RUN_SETTINGS = ("out", "workers", "threads", "rounds")
RELABEL_MODES = ("periodic", "ddg")
# Settings added after loops were run: left out of the identity at their defaults, so that those
# loops keep theirs and resume.
DDG_KEYS = ("mode", "window", "jump", "expert_steps", "fast_iterations", "share")  # RelabelSettings.create's
LATER_SETTINGS = ("relabel.mode", "relabel.window", "relabel.jump", "relabel.expert_steps",
                  "relabel.fast_iterations", "relabel.share")


def _overrides(value: Any) -> list[str]:
    """A list of `key=value` overrides (YAML list) for a nested config."""
    if not isinstance(value, list) or not all(isinstance(item, str) and "=" in item for item in value):
        raise ValueError(f"expected a list of KEY=VALUE strings, got {value!r}")
    return list(value)


def _map_types(value: Any) -> tuple[str, ...]:
    return list_of(choice(mapf.MAP_GENERATORS, what="map type"), unique=True)(value)


# The embedded defaults are the small version (minutes on 2 cores); configs/dagger/ has others.
SCHEMA: dict[str, Setting] = {
    "name": Setting("dagger", text()),
    "out": Setting("runs/dagger", text()),
    "seed": Setting(0, integer(minimum=0)),
    "workers": Setting(None, integer(minimum=1, optional=True)),  # Ray CPUs (generate, relabel, selection)
    "threads": Setting(None, integer(minimum=1, optional=True)),  # torch threads of every fit (None: train.set's)
    # The expert data: an existing dataset folder, or generated with a `pipeline generate` config.
    "expert.data": Setting(None, text(optional=True)),
    "expert.config": Setting(None, text(optional=True)),  # None: generate's embedded defaults
    "expert.set": Setting([], _overrides),
    # A policy to start from (a checkpoint path, or `pretrained`): it is round 0, scored on the
    # held-out maps, not trained; the expert data is then needed only by `round.mode: aggregate`.
    "init.checkpoint": Setting(None, text(optional=True)),
    # Every fit: a `training fit` config with overrides; run_dir, name, data, init_from and
    # max_steps are the loop's.
    "train.config": Setting("configs/train/quick.yaml", text()),
    "train.set": Setting(["validation.every_n_steps=0"], _overrides),
    "train.steps": Setting(600, integer(minimum=1)),  # optimizer steps of round 0
    "rounds": Setting(2, integer(minimum=0)),
    "round.mode": Setting("aggregate", choice(MODES, what="mode")),  # fit on all data so far, or round k's
    "round.steps": Setting(400, integer(minimum=1)),  # optimizer steps of each later round
    "round.window": Setting(1, integer(minimum=1)),  # fine_tune: the newest relabelled datasets fitted on
    "round.set": Setting(["optim.lr=1.0e-3", "optim.min_lr=1.0e-4", "optim.warmup_steps=20"], _overrides),
    # Relabelling (`pipeline relabel`): its instances come from a generate config too.
    "relabel.instances": Setting(200, integer(minimum=1)),
    "relabel.config": Setting(None, text(optional=True)),  # None: expert.config
    "relabel.set": Setting(["maps=random,mazes", "mix=0.5,0.5", "agents=16,24,32", "max_iterations=2000",
                            "max_wait_fraction=0.3", "shard_instances=20", "format=zarr"], _overrides),
    "relabel.every": Setting(4, integer(minimum=1)),
    "relabel.horizon": Setting(4, integer(minimum=1)),
    "relabel.stuck": Setting(0, integer(minimum=0, maximum=5)),
    "relabel.sample": Setting(True, boolean()),
    # `periodic` (every / horizon / stuck above) or `ddg`, the authors' DDG: the policy plays the
    # whole episode, the fast expert (fast_iterations) solves from every `window`-th step, and the
    # window of the largest makespan jump (if above `jump`) gets `expert_steps` expert steps.
    "relabel.mode": Setting("periodic", choice(RELABEL_MODES, what="relabel mode")),
    "relabel.window": Setting(16, integer(minimum=1)),
    "relabel.jump": Setting(3, integer(minimum=0)),
    "relabel.expert_steps": Setting(32, integer(minimum=1)),
    "relabel.fast_iterations": Setting(400, integer(minimum=1)),
    # The relabelled data's share of every batch of a fit that also reads expert data
    # (`round.mode: aggregate`; the authors' DDG: 0.25); None: one stream with the rest.
    "relabel.share": Setting(None, number(0.0, 1.0, low_open=True, high_open=True, optional=True)),
    # Checkpoint selection on generated held-out instances.
    "select.candidates": Setting(3, integer(minimum=1)),  # checkpoints per fit, evenly spaced
    "select.map_types": Setting(("random", "mazes"), _map_types),
    "select.agents": Setting(24, integer(minimum=1)),
    "select.instances": Setting(8, integer(minimum=1)),  # per map type
    "select.seed": Setting(11, integer(minimum=0)),
    "select.sample": Setting(True, boolean()),  # agents sample their actions (argmax repeats deadlocks)
    "select.max_episode_steps": Setting(128, integer(minimum=1)),
    "select.min_gain": Setting(0.0, number(0.0, 1.0)),  # keep the previous pick unless a round beats it by this
}


class DaggerError(RuntimeError):
    """A stage failed (its own message says how); the loop stops, finished stages stay."""


class Interrupted(Exception):
    """A stage was interrupted (Ctrl-C, SIGTERM): finished stages stay, re-run to continue."""


@dataclass(frozen=True)
class Plan:
    """A checked loop: its settings and the configs of every stage, resolved before any work."""

    values: Values
    out: Path
    expert: Any  # pipeline.config.GenerateConfig, or None when expert.data is reused or not needed
    relabel: Any  # pipeline.config.GenerateConfig of the relabel instances (out and seed set per round)
    train_config: Path

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    def round_dir(self, k: int) -> Path:
        return self.out / f"round_{k}"

    @property
    def expert_data(self) -> Path:
        return Path(self["expert.data"]) if self["expert.data"] else self.out / "expert"

    @property
    def needs_expert(self) -> bool:
        """Round 0 fits on the expert data, and so does every aggregate round."""
        return self["init.checkpoint"] is None or self["round.mode"] == "aggregate"

    def identity(self) -> str:
        """The hash of every setting that decides the loop's results (not where or how fast); the
        starting policy counts by its content, wherever it lies."""
        content = {k: list(v) if isinstance(v, tuple) else v for k, v in self.values.items() if k not in RUN_SETTINGS
                   and not (k in LATER_SETTINGS and v == SCHEMA[k].default)}
        if self["init.checkpoint"] is not None:
            content["init.checkpoint"] = _file_sha256(_init_checkpoint_path(self.values))
        return hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[:16]


def load_plan(path: str | None, overrides: list[str], flags: dict[str, Any]) -> Plan:
    """Every setting and every stage's config checked (one-line ConfigError), nothing done."""
    from pipeline.config import load_config as load_generate

    values = resolve(SCHEMA, path=path, kind="dagger", overrides=overrides,
                     flags={key: (f"--{key}", value) for key, value in flags.items()})
    out = Path(values["out"])
    problem = output_folder_problem(out, values.origin("out"), STATE)
    if problem:
        raise ConfigError(problem)
    if values["init.checkpoint"] is not None:
        _init_checkpoint_path(values)
    if values["relabel.share"] is not None and values["round.mode"] != "aggregate":
        raise values.error("relabel.share", "applies to round.mode aggregate (a share of batches beside the expert data)")
    if values["round.window"] > 1 and values["round.mode"] != "fine_tune":
        raise values.error("round.window", "applies to round.mode fine_tune (aggregate fits on every dataset)")
    expert = None
    if values["expert.data"]:
        _check_dataset(values, "expert.data")
    elif values["init.checkpoint"] is not None and values["round.mode"] != "aggregate":
        pass  # no expert data: round 0 is the given policy and every round fine-tunes
    else:
        expert, _ = _nested(values, "expert.set", lambda: load_generate(
            values["expert.config"], {"out": str(out / "expert"), "workers": values["workers"]},
            values["expert.set"]))
    relabel_config = values["relabel.config"] or values["expert.config"]
    relabel, _ = _nested(values, "relabel.set", lambda: load_generate(
        relabel_config, {"instances": values["relabel.instances"], "workers": values["workers"],
                         "out": str(out / "round_1" / "relabel")}, values["relabel.set"]))
    train_config = _train_config_path(values)
    plan = Plan(values, out, expert, relabel, train_config)
    for k in range(values["rounds"] + 1):  # every fit's config, with placeholder data
        _nested(values, "train.set", lambda: fit_config(plan, k, ["data/placeholder"], None))
    _check_state(plan)
    return plan


def _nested(values: Values, key: str, load: Callable[[], Any]) -> Any:
    """A stage's config, its errors named after the loop's setting that feeds it."""
    try:
        return load()
    except ConfigError as error:
        raise ConfigError(f"{values.origin(key)}: {error}") from None


def _check_dataset(values: Values, key: str) -> None:
    from storage import Manifest, ManifestError

    try:
        Manifest.load(values[key])
    except (ManifestError, OSError) as error:
        raise values.error(key, f"not a dataset ({error})") from None


def _init_checkpoint_path(values: Values) -> Path:
    from training.support import checkpoint_file

    path = checkpoint_file(values["init.checkpoint"])
    if not path.is_file():
        raise values.error("init.checkpoint", f"{path}: no such checkpoint")
    return path


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _train_config_path(values: Values) -> Path:
    """`train.config`: a file, or a packaged training config (`quick`, `configs/train/quick.yaml`)."""
    try:
        return config_file(values["train.config"], "train")
    except ConfigError as error:
        raise values.error("train.config", str(error)) from None


def fit_config(plan: Plan, k: int, data: list[str], init_from: str | None) -> dict[str, Any]:
    """The `training fit` config of round k."""
    from training.config import load_config

    steps = plan["train.steps"] if k == 0 else plan["round.steps"]
    every = max(1, steps // plan["select.candidates"])
    overrides = [*plan["train.set"], *(plan["round.set"] if k > 0 else []), f"checkpoint.every_n_steps={every}",
                 f"seed={plan['seed'] + k}", "name=fit"]
    if plan["threads"]:
        overrides.append(f"trainer.threads={plan['threads']}")
    flags = {"data": ",".join(data), "run_dir": str(plan.round_dir(k)), "max_steps": steps, "init_from": init_from}
    return load_config(plan.train_config, overrides, flags)


def _check_state(plan: Plan) -> None:
    state = read_state(plan.out)
    if state is not None and state.get("identity") != plan.identity():
        raise ConfigError(f"{plan.out} holds a DAgger loop of another config ({state.get('identity')}); choose a "
                          "new --out, or re-run with the settings it was started with")
    if state is None and plan.out.exists() and any(plan.out.iterdir()):
        raise ConfigError(f"{plan.out} is not empty and holds no DAgger loop; choose a new --out")


def read_state(out: Path) -> dict[str, Any] | None:
    try:
        return json.loads((out / STATE).read_text())
    except FileNotFoundError:
        return None


class Loop:
    """Runs the stages in order, each once: finished ones are read back from dagger.json."""

    def __init__(self, plan: Plan, log: TextIO | None = None) -> None:
        self.plan, self.log = plan, log or sys.stderr
        self.state = read_state(plan.out) or {"identity": plan.identity(), "stages": {}}
        self.state["settings"] = plan.values.nested()  # this run's (RUN_SETTINGS may differ)

    def stage(self, name: str, run: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """The result of stage `name`: recorded, or run now and recorded."""
        done = self.state["stages"].get(name)
        if done is not None:
            print(f"[dagger] {name}: done", file=self.log)
            return done
        print(f"[dagger] {name} ...", file=self.log, flush=True)
        started = time.monotonic()
        result = {**run(), "wall_s": round(time.monotonic() - started, 1)}  # of the run that finished it
        faults.reached(f"dagger:{name}")  # tests: a kill with the stage's work done, not yet recorded
        self.state["stages"][name] = result
        self._save()
        return result

    def _save(self) -> None:
        self.plan.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.plan.out / STATE, json.dumps(self.state, indent=1) + "\n")

    def _pinned(self, name: str, resolved: dict[str, Any]) -> dict[str, Any]:
        """The config stage `name` runs with: the one recorded when it first started, else
        `resolved`, recorded now. A stage in progress thus resumes as it began even when the
        installed code resolves other defaults since (an upgrade between two sessions)."""
        configs = self.state.setdefault("configs", {})
        if name not in configs:
            configs[name] = resolved
            self._save()
        return configs[name]

    def _generate_config(self, name: str, resolved: Any) -> Any:
        """A generate stage's pinned config with this run's run settings (workers, out, ...)."""
        from pipeline.config import RUN_FIELDS, GenerateConfig

        pinned = GenerateConfig.from_dict(self._pinned(name, resolved.to_dict()))
        return dataclasses.replace(pinned, **{field: getattr(resolved, field) for field in RUN_FIELDS})

    def run(self) -> list[dict[str, Any]]:
        """Every round's row (data, steps, held-out success, chosen checkpoint)."""
        plan = self.plan
        self.plan.out.mkdir(parents=True, exist_ok=True)
        data = [self.stage("expert", self._expert_data)["path"]] if plan.needs_expert else []
        relabelled: list[str] = []
        rows, best = [], None
        for k in range(plan["rounds"] + 1):
            if k > 0:
                relabelled.append(self.stage(f"round_{k}/relabel", lambda: self._relabel(k, best["checkpoint"]))["path"])
                data = [*data, relabelled[-1]] if plan["round.mode"] == "aggregate" else relabelled[-plan["round.window"]:]
            if k == 0 and plan["init.checkpoint"] is not None:
                start = str(_init_checkpoint_path(plan.values))
                fitted = {"steps": 0, "data": []}
                picked = self.stage("round_0/select", lambda: self._select(k, [(Path(start), 0)], "the given policy"))
            else:
                fitted = self.stage(f"round_{k}/fit", lambda: self._fit(k, data, best and best["checkpoint"]))
                picked = self.stage(f"round_{k}/select", lambda: self._select(
                    k, _candidates(Path(fitted["version_dir"], "checkpoints"), fitted["steps"]),
                    fitted["version_dir"]))
            if best is None or picked["success"] >= best["success"] + plan["select.min_gain"]:
                best = {"checkpoint": picked["checkpoint"], "success": picked["success"], "round": k}
            rows.append({"round": k, "data": list(fitted["data"]), "agent_rows": _agent_rows(fitted["data"]),
                         "steps": fitted["steps"],
                         "held_out_success": picked["success"], "round_pick": picked["checkpoint"],
                         "chosen": best["checkpoint"], "chosen_round": best["round"]})
            self._log_round(k, rows[-1], picked)
        self.state["result"] = {"chosen": best["checkpoint"], "held_out_success": best["success"], "rounds": rows}
        self._save()
        self._export(self.state["result"])
        return rows

    def _export(self, result: dict[str, Any]) -> None:
        """OUT/policy.ckpt: the chosen checkpoint's weights alone (what `Policy.load`, `training
        evaluate --checkpoint` and `fit --init-from` read, without the optimizer state), and
        OUT/policy.json: how it was made, with paths relative to OUT."""
        from training.policy import Policy

        out = self.plan.out
        Policy.load(result["chosen"]).save(out / POLICY)  # an atomic write
        recipe = {"commit": package_commit(), "package_version": package_version(),
                  "identity": self.state["identity"], "settings": self.state["settings"],
                  "held_out": {key: self.plan[f"select.{key}"] for key in
                               ("map_types", "agents", "instances", "seed", "sample", "max_episode_steps")},
                  "result": result, "stages": self.state["stages"]}
        text = json.dumps(recipe, indent=1, default=list) + "\n"
        atomic_write_text(out / RECIPE, text.replace(f'"{out}/', '"').replace(f'"{out}"', '"."'))

    # --- the stages ---------------------------------------------------------------------------

    def _expert_data(self) -> dict[str, Any]:
        if self.plan.expert is None:
            return {"path": str(self.plan.expert_data), "generated": False}
        _generate(self._generate_config("expert", self.plan.expert), None)
        return {"path": str(self.plan.expert_data), "generated": True}

    def _relabel(self, k: int, checkpoint: str) -> dict[str, Any]:
        from pipeline.relabel import RelabelSettings

        plan = self.plan
        out = plan.round_dir(k) / "relabel"
        config = self._generate_config(f"round_{k}/relabel", dataclasses.replace(
            plan.relabel, out=str(out), seed=plan.relabel.seed + 1000 * k))
        settings = RelabelSettings.create(checkpoint, plan["relabel.every"], plan["relabel.horizon"],
                                          plan["relabel.sample"], plan["relabel.stuck"],
                                          **{key: plan[f"relabel.{key}"] for key in DDG_KEYS})
        _generate(config, settings)
        return {"path": str(out), "checkpoint": checkpoint}

    def _fit(self, k: int, data: list[str], init_from: str | None) -> dict[str, Any]:
        from training.config import load_config
        from training.fit import finished_run, plan_fit, run_fit

        resolved = fit_config(self.plan, k, data, init_from)
        pinned = self._pinned(f"round_{k}/fit", resolved)  # with this run's threads
        config = load_config(None, mapping={**pinned, "trainer": {**pinned["trainer"], "threads": resolved["trainer"]["threads"]}})
        fit = dataclasses.replace(plan_fit(config, "auto"),
                                  continue_hint="the same pipeline dagger command (the loop resumes this fit)")
        done = finished_run(fit) if fit.target.resume_from is None else None
        if done is None:
            print(f"[dagger] training {fit.target.version_dir}" +
                  (f" (resuming {fit.target.resume_from})" if fit.target.resume_from else ""), file=self.log)
            trainer = run_fit(fit)
            if trainer.global_step < config["trainer"]["max_steps"]:
                raise Interrupted(f"round {k}'s fit stopped at step {trainer.global_step}")
            done = fit.target.last_checkpoint
        return {"version_dir": str(done.parent.parent), "steps": config["trainer"]["max_steps"], "data": data}

    def _select(self, k: int, candidates: list[tuple[Path, int]], source: str) -> dict[str, Any]:
        """Each candidate checkpoint's held-out success (kept as it is measured), the best one;
        TensorBoard gets each score in `source` when it is a fit's version folder."""
        plan = self.plan
        scores_path = plan.round_dir(k) / "selection.json"
        scores = json.loads(scores_path.read_text()) if scores_path.is_file() else {}
        scores_path.parent.mkdir(parents=True, exist_ok=True)
        try:
            with _sigterm_interrupts():
                for checkpoint, step in candidates:
                    if str(checkpoint) not in scores:
                        scores[str(checkpoint)] = score = held_out_success(plan, checkpoint)
                        atomic_write_text(scores_path, json.dumps(scores, indent=1) + "\n")
                        rates = ", ".join(f"{m} {r:.2f}" for m, r in score["by_map_type"].items())
                        print(f"[dagger] round_{k}/select: step {step:,}: {score['mean']:.3f} ({rates})",
                              file=self.log, flush=True)
                        if Path(source).is_dir():
                            self._log_candidate(source, step, score)
        except KeyboardInterrupt:
            raise Interrupted(f"round {k}'s selection was interrupted ({len(scores)} of {len(candidates)} "
                              "candidates scored)") from None
        if not scores:
            raise DaggerError(f"round {k}: no checkpoint to choose from in {source}")
        best = max(scores, key=lambda c: (scores[c]["mean"], c))  # ties: the later step
        return {"checkpoint": best, "success": scores[best]["mean"], "scores": scores}

    # --- TensorBoard and the table -----------------------------------------------------------

    def _log_candidate(self, version_dir: str, step: int, score: dict[str, Any]) -> None:
        """The candidate's held-out success beside the fit's own losses."""
        from torch.utils.tensorboard import SummaryWriter

        with SummaryWriter(version_dir) as writer:
            for map_type, rate in score["by_map_type"].items():
                writer.add_scalar(f"closed_loop/held_out_{map_type}", rate, step)
            writer.add_scalar("closed_loop/held_out_success", score["mean"], step)

    def _log_round(self, k: int, row: dict[str, Any], picked: dict[str, Any]) -> None:
        from torch.utils.tensorboard import SummaryWriter

        with SummaryWriter(str(self.plan.out / "tensorboard")) as writer:
            writer.add_scalar("dagger/held_out_success", row["held_out_success"], k)
            writer.add_scalar("dagger/agent_rows", row["agent_rows"], k)
            for map_type, rate in picked["scores"][picked["checkpoint"]]["by_map_type"].items():
                writer.add_scalar(f"dagger/held_out_{map_type}", rate, k)


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """SIGTERM stops the block as Ctrl-C does (generation and fits handle it themselves)."""
    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _candidates(checkpoints: Path, steps: int) -> list[tuple[Path, int]]:
    """A finished fit's periodic checkpoints with their steps, and its last one when the period
    does not end on the final step."""
    periodic = [(path, int(path.stem.split("-")[1])) for path in sorted(checkpoints.glob("step-*.ckpt"))]
    if not periodic or periodic[-1][1] < steps:
        periodic.append((checkpoints / "last.ckpt", steps))
    return periodic


def _generate(config: Any, relabel: Any) -> None:
    """`pipeline generate` (or relabel) of a checked config; raises unless every shard is done."""
    from pipeline.driver import EXIT_INTERRUPTED, EXIT_OK, generate
    from pipeline.validate import prepare

    report = generate(prepare(config, relabel))
    if report.exit_code == EXIT_INTERRUPTED:
        raise Interrupted(f"{config.out} was interrupted")
    if report.exit_code != EXIT_OK:
        problem = f"{len(report.failed)} shard(s) failed" if report.failed else "the end-of-run check found errors"
        raise DaggerError(f"{config.out}: {problem} (see above); re-run the same command to retry")


def _agent_rows(data: list[str]) -> int:
    from storage import Manifest

    return sum(int(Manifest.load(path).totals["agent_rows"]) for path in data)


def held_out_instances(plan: Plan) -> list[mapf.Instance]:
    from evaluation.held_out import held_out_instances as generated

    return [instance for map_type in plan["select.map_types"]
            for instance in generated(map_type, count=plan["select.instances"], agents=plan["select.agents"],
                                      seed=plan["select.seed"], max_episode_steps=plan["select.max_episode_steps"])]


def held_out_success(plan: Plan, checkpoint: Path) -> dict[str, Any]:
    """The success rate of a checkpoint on the loop's held-out instances, overall and per map
    type (decentralised, no shield), played on the loop's Ray workers."""
    from evaluation.runner import EpisodeRunner, Job
    from evaluation.variants import PolicySpec, should_compile
    from training.policy import build_model_policy

    instances = held_out_instances(plan)
    workers = plan["workers"] or os.cpu_count() or 1
    spec = PolicySpec(kind="model", checkpoint=str(checkpoint), sample=plan["select.sample"],
                      compile=should_compile("auto", len(instances), workers), model_builder=build_model_policy)
    jobs = [Job(index=i, policy=spec, instance=instance, seed=plan["select.seed"] + i)
            for i, instance in enumerate(instances)]
    solved: dict[str, list[float]] = {}
    with EpisodeRunner(workers=workers) as runner:
        for result in runner.run(jobs):
            if result.row is None:
                raise DaggerError(f"{checkpoint}: a held-out episode failed ({result.error})")
            solved.setdefault(instances[result.index].suite.removeprefix("held-out-"), []).append(
                float(result.row["CSR"]))
    by_map_type = {m: sum(v) / len(v) for m, v in sorted(solved.items())}
    return {"mean": sum(by_map_type.values()) / len(by_map_type), "by_map_type": by_map_type,
            "instances": len(instances)}


def format_rounds(rows: list[dict[str, Any]], out: Path) -> str:
    """The table `pipeline dagger` prints at the end."""
    header = ["round", "data (agent rows)", "steps", "held-out success", "round's pick", "chosen"]
    lines = [header] + [[str(r["round"]), f"{r['agent_rows']:,}", f"{r['steps']:,}", f"{r['held_out_success']:.3f}",
                         _short(r["round_pick"], out), f"round {r['chosen_round']}"] for r in rows]
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in lines)


def _short(path: str, out: Path) -> str:
    try:
        return str(Path(path).relative_to(out))
    except ValueError:
        return path
