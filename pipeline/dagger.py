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

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, TextIO

from mapf import faults
from mapf.interrupts import sigterm_as_keyboard_interrupt
from mapf.io_util import atomic_write_text, package_commit, package_version
from pipeline import dagger_report
from pipeline.dagger_plan import Plan, fit_config, load_plan
from pipeline.dagger_report import format_rounds
from pipeline.dagger_settings import SCHEMA
from pipeline.dagger_state import STATE, DaggerError, Interrupted, State, read_state

__all__ = ["DaggerError", "Interrupted", "Loop", "Plan", "POLICY", "RECIPE", "SCHEMA", "STATE", "format_rounds",
           "load_plan", "read_state"]

POLICY = "policy.ckpt"
RECIPE = "policy.json"


class Loop:
    """Runs the stages in order, each once: finished ones are read back from dagger.json."""

    def __init__(self, plan: Plan, log: TextIO | None = None) -> None:
        self.plan, self.log = plan, log or sys.stderr
        self.state = State(plan.out, plan.identity, plan.recorded_settings())

    def stage(self, name: str, run: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """The result of stage `name`: recorded, or run now and recorded."""
        done = self.state.stages.get(name)
        if done is not None:
            print(f"[dagger] {name}: done", file=self.log)
            return done
        print(f"[dagger] {name} ...", file=self.log, flush=True)
        started = time.monotonic()
        result = {**run(), "wall_s": round(time.monotonic() - started, 1)}  # of the run that finished it
        faults.reached(f"dagger:{name}")  # tests: a kill with the stage's work done, not yet recorded
        self.state.finish(name, result)
        return result

    def _generate_config(self, name: str, resolved: Any) -> Any:
        """A generate stage's pinned config with this run's run settings (workers, out, ...)."""
        from pipeline.config import RUN_FIELDS, GenerateConfig

        pinned = GenerateConfig.from_dict(self.state.pinned(name, resolved.to_dict()))
        return dataclasses.replace(pinned, **{field: getattr(resolved, field) for field in RUN_FIELDS})

    def run(self) -> list[dict[str, Any]]:
        """Every round's row (data, steps, held-out success, chosen checkpoint); an interrupted
        stage raises Interrupted saying where the finished ones are."""
        try:
            return self._rounds()
        except Interrupted as error:
            raise Interrupted(f"{error}; finished stages are kept in {self.plan.out}") from None

    def _rounds(self) -> list[dict[str, Any]]:
        plan, settings = self.plan, self.plan.settings
        plan.out.mkdir(parents=True, exist_ok=True)
        data = [self.stage("expert", self._expert_data)["path"]] if settings.needs_expert else []
        relabelled: list[str] = []
        rows, best = [], None
        for k in range(settings.rounds + 1):
            if k > 0:
                relabelled.append(self.stage(f"round_{k}/relabel", lambda: self._relabel(k, best["checkpoint"]))["path"])
                data = [*data, relabelled[-1]] if settings.round.mode == "aggregate" else relabelled[-settings.round.window:]
            if k == 0 and plan.init_checkpoint is not None:
                fitted = {"steps": 0, "data": []}
                picked = self.stage("round_0/select", lambda: self._select(
                    k, [(plan.init_checkpoint, 0)], "the given policy"))
            else:
                fitted = self.stage(f"round_{k}/fit", lambda: self._fit(k, data, best and best["checkpoint"]))
                picked = self.stage(f"round_{k}/select", lambda: self._select(
                    k, _candidates(Path(fitted["version_dir"], "checkpoints"), fitted["steps"]),
                    fitted["version_dir"]))
            if best is None or picked["success"] >= best["success"] + settings.select.min_gain:
                best = {"checkpoint": picked["checkpoint"], "success": picked["success"], "round": k}
            rows.append({"round": k, "data": list(fitted["data"]), "agent_rows": _agent_rows(fitted["data"]),
                         "steps": fitted["steps"],
                         "held_out_success": picked["success"], "round_pick": picked["checkpoint"],
                         "chosen": best["checkpoint"], "chosen_round": best["round"]})
            dagger_report.log_round(plan.out, k, rows[-1], picked)
        self.state.data["result"] = {"chosen": best["checkpoint"], "held_out_success": best["success"], "rounds": rows}
        self.state.save()
        self._export(self.state.data["result"])
        return rows

    def _export(self, result: dict[str, Any]) -> None:
        """OUT/policy.ckpt: the chosen checkpoint's weights alone (what `Policy.load`, `training
        evaluate --checkpoint` and `fit --init-from` read, without the optimizer state), and
        OUT/policy.json: how it was made, with paths relative to OUT."""
        from training import Policy

        out, select = self.plan.out, self.plan.settings.select
        Policy.load(result["chosen"]).save(out / POLICY)  # an atomic write
        recipe = {"commit": package_commit(), "package_version": package_version(),
                  "identity": self.state.data["identity"], "settings": self.state.data["settings"],
                  "held_out": {key: getattr(select, key) for key in
                               ("map_types", "agents", "instances", "seed", "sample", "max_episode_steps")},
                  "result": result, "stages": self.state.stages}
        text = json.dumps(recipe, indent=1, default=list) + "\n"
        atomic_write_text(out / RECIPE, text.replace(f'"{out}/', '"').replace(f'"{out}"', '"."'))

    # --- the stages ---------------------------------------------------------------------------

    def _expert_data(self) -> dict[str, Any]:
        if self.plan.expert_config is None:
            return {"path": str(self.plan.expert_data), "generated": False}
        _generate(self._generate_config("expert", self.plan.expert_config), None)
        return {"path": str(self.plan.expert_data), "generated": True}

    def _relabel(self, k: int, checkpoint: str) -> dict[str, Any]:
        from pipeline.relabel import Relabelling

        plan = self.plan
        out = plan.round_dir(k) / "relabel"
        config = self._generate_config(f"round_{k}/relabel", dataclasses.replace(
            plan.relabel_config, out=str(out), seed=plan.relabel_config.seed + 1000 * k))
        _generate(config, Relabelling.create(checkpoint, plan.relabel))
        return {"path": str(out), "checkpoint": checkpoint}

    def _fit(self, k: int, data: list[str], init_from: str | None) -> dict[str, Any]:
        import training

        resolved = fit_config(self.plan, k, data, init_from)
        pinned = training.FitConfig.from_dict(self.state.pinned(f"round_{k}/fit", resolved.to_dict()))
        settings = dataclasses.replace(  # as it began, with this run's threads
            pinned, trainer=dataclasses.replace(pinned.trainer, threads=resolved.trainer.threads))
        try:
            result = training.fit(settings, resume="auto", reuse_finished=True,
                                  continue_hint="the same pipeline dagger command (the loop resumes this fit)")
        except training.FitStopped as error:
            raise DaggerError(f"round {k}'s fit: {error}") from None
        if not result.finished:
            raise Interrupted(f"round {k}'s fit stopped at step {result.steps}")
        return {"version_dir": str(result.version_dir), "steps": settings.trainer.max_steps, "data": data}

    def _select(self, k: int, candidates: list[tuple[Path, int]], source: str) -> dict[str, Any]:
        """Each candidate checkpoint's held-out success (kept as it is measured), the best one;
        TensorBoard gets each score in `source` when it is a fit's version folder."""
        plan = self.plan
        scores_path = plan.round_dir(k) / "selection.json"
        scores = json.loads(scores_path.read_text()) if scores_path.is_file() else {}
        scores_path.parent.mkdir(parents=True, exist_ok=True)
        try:
            with sigterm_as_keyboard_interrupt():
                for checkpoint, step in candidates:
                    if str(checkpoint) not in scores:
                        score = dagger_report.held_out_success(plan.settings.select, plan.settings.workers, checkpoint)
                        scores[str(checkpoint)] = score
                        atomic_write_text(scores_path, json.dumps(scores, indent=1) + "\n")
                        rates = ", ".join(f"{m} {r:.2f}" for m, r in score["by_map_type"].items())
                        print(f"[dagger] round_{k}/select: step {step:,}: {score['mean']:.3f} ({rates})",
                              file=self.log, flush=True)
                        if Path(source).is_dir():
                            dagger_report.log_candidate(source, step, score)
        except KeyboardInterrupt:
            raise Interrupted(f"round {k}'s selection was interrupted ({len(scores)} of {len(candidates)} "
                              "candidates scored)") from None
        if not scores:
            raise DaggerError(f"round {k}: no checkpoint to choose from in {source}")
        best = max(scores, key=lambda c: (scores[c]["mean"], c))  # ties: the later step
        return {"checkpoint": best, "success": scores[best]["mean"], "scores": scores}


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
