"""The output folder of `training evaluate`: its episodes log, the settings they were played
with (run.json), the failures, the summary and plots; nothing else is written into OUT.

`episodes.jsonl` grows one whole, flushed line per finished episode, so a crash tears at most
the last line (cut off on resume). `run.json` holds the settings a row depends on that its key
(`summary.episode_key`) does not name: a later run into the same folder must match them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence, TYPE_CHECKING

import mapf
from evaluation.baselines import PublishedResults, REFERENCE_ALGORITHM, soc_ratio
from evaluation.runner import Job
from evaluation.settings import EvaluationInputError
from evaluation.summary import episode_key, summarize
from mapf.io_util import atomic_write_text, output_folder_problem, package_version

if TYPE_CHECKING:  # jobs.py checks the folder with this module: no import back at run time
    from evaluation.jobs import Plan

EPISODES_FILE = "episodes.jsonl"
RUN_FILE = "run.json"
FAILURES_FILE = "failures.jsonl"
SUMMARY_FILE = "summary.json"
PLOTS_FOLDER = "plots"
# The expert's keys in a run.json written before the `expert:` section (2026-12-25).
_EXPERT_KEYS_BEFORE = {"iterations": "max_iterations"}


def check_out_folder(out: Path) -> None:
    """Refuse an --out that is a file, cannot be written, or is a non-empty folder holding no
    evaluation (never write into an unrelated folder)."""
    problem = output_folder_problem(out, "--out", (RUN_FILE, EPISODES_FILE))
    if problem:
        raise EvaluationInputError(problem)


def run_identity(plan: Plan) -> dict[str, Any]:
    """The settings that change an episode's row but not its key, each None where no episode of
    this run depends on it (no expert, no model plays). The rest of the settings is in the key
    (suite, scenario, agents, variant, seed), only selects episodes (--max-instances, --suite,
    --policy, ...) or only says how they run (--workers, --device)."""
    expert = next((p for p in plan.policies if p.kind == "expert"), None)
    model = next((p for p in plan.policies if p.kind == "model"), None)
    return {
        "benchmark": str(plan.benchmark.resolve()),
        "checkpoint_sha256": _sha256(Path(model.checkpoint)) if model else None,
        "observation": {"neighbours": model.neighbours or "checkpoint", "history": model.history} if model else None,
        "expert": asdict(expert.expert) if expert else None,
    }


def _recorded_identity(run_path: Path, episodes_path: Path) -> dict[str, Any]:
    """The identity in run.json, in today's keys."""
    try:
        identity = dict(json.loads(run_path.read_text())["identity"])
    except (OSError, ValueError, KeyError, TypeError):
        raise EvaluationInputError(f"{episodes_path}: episodes without a readable {RUN_FILE} beside them "
                                   "(an older or foreign run); give another --out or remove them") from None
    if isinstance(identity.get("expert"), dict):
        identity["expert"] = {_EXPERT_KEYS_BEFORE.get(k, k): v for k, v in identity["expert"].items()}
    return identity


def _sha256(path: Path) -> str:
    with open(path, "rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()


def read_episodes(path: Path) -> tuple[list[dict[str, Any]], int]:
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


def open_out(plan: Plan) -> dict[tuple, dict[str, Any]]:
    """The episodes --out already holds, by key, after checking that they were played with
    this run's settings (else EvaluationInputError, before anything is written); then cuts a
    torn last line off the episodes file and records in run.json the settings its episodes
    depend on (this run's, and those of earlier runs that this one does not set)."""
    out = plan.out
    identity = run_identity(plan)
    episodes_path, run_path = out / EPISODES_FILE, out / RUN_FILE
    rows, whole = read_episodes(episodes_path)
    if rows:
        theirs = _recorded_identity(run_path, episodes_path)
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


def write_failures(path: Path, failures: Sequence[dict[str, Any]]) -> None:
    """This run's failures, one JSON line each; no file when none failed (an earlier run's
    failures were retried by this one)."""
    if failures:
        atomic_write_text(path, "".join(json.dumps(f) + "\n" for f in failures))
    else:
        path.unlink(missing_ok=True)


def attach_references(played: Sequence[tuple[Job, dict[str, Any]]], published: Mapping[str, PublishedResults]) -> None:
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


@dataclass(frozen=True)
class Results:
    """What `write_results` wrote and removed."""

    summary: list[dict[str, Any]]
    written: list[Path]  # sorted
    removed: list[Path]  # plots and animations of earlier runs that this one did not make


def write_results(plan: Plan, played: Sequence[tuple[Job, dict[str, Any]]],
                  others: Sequence[dict[str, Any]]) -> Results:
    """The episodes file in benchmark order (this run's rows with their SoC ratios, then the
    rows of other episodes played into --out before), the summary, the plots; removes the
    plots and animations this run did not make."""
    out = plan.out
    attach_references(played, plan.published)
    rows = [row for _, row in played]
    atomic_write_text(out / EPISODES_FILE, "".join(json.dumps(r) + "\n" for r in [*rows, *others]))
    summary = summarize(rows)
    atomic_write_text(out / SUMMARY_FILE, json.dumps(summary, indent=1) + "\n")
    written = [out / EPISODES_FILE, out / RUN_FILE, out / SUMMARY_FILE]
    if plan.settings.plots:
        from evaluation.plots import soc_ratio_plot, success_rate_plot  # matplotlib: not for --help

        plots = out / PLOTS_FOLDER
        for suite in plan.suites:
            written.append(success_rate_plot(summary, plan.published[suite.name], suite.name,
                                             plots / f"success_rate_{suite.name}.png"))
            written.append(soc_ratio_plot(rows, suite.name, plots / f"soc_ratio_{suite.name}.png"))
    written += [animation_path(out, job.instance) for job in plan.jobs if job.record]
    owned = {path for path in written if path is not None and path.exists()}
    removed = []
    for path in [*(out / PLOTS_FOLDER).glob("*"), *out.glob("episode_*.gif")]:
        if path.is_file() and path not in owned:  # e.g. the plot of a suite this run does not evaluate
            path.unlink()
            removed.append(path)
    return Results(summary=summary, written=sorted(owned), removed=removed)


def animation_path(out: Path, instance: mapf.Instance) -> Path:
    return out / f"episode_{instance.suite}_{instance.scenario}_{instance.agents}.gif"


def write_animation(out: Path, instance: mapf.Instance, trajectory: Any) -> None:
    from mapf import render

    render.animate(instance.grid, trajectory, instance.goals, animation_path(out, instance))  # written atomically
