"""What a DAgger loop measures and shows: each checkpoint's held-out success, TensorBoard's
points, and the table `pipeline dagger` prints at the end."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mapf
from pipeline.dagger_settings import SelectStage
from pipeline.dagger_state import DaggerError


def held_out_instances(select: SelectStage) -> list[mapf.Instance]:
    from evaluation.held_out import held_out_instances as generated

    return [instance for map_type in select.map_types
            for instance in generated(map_type, count=select.instances, agents=select.agents,
                                      seed=select.seed, max_episode_steps=select.max_episode_steps)]


def held_out_success(select: SelectStage, workers: int | None, checkpoint: Path) -> dict[str, Any]:
    """The success rate of a checkpoint on the loop's held-out instances, overall and per map
    type (decentralised, no shield), played on the loop's Ray workers."""
    from evaluation.runner import EpisodeRunner, Job
    from evaluation.variants import PolicySpec, should_compile
    from training import build_model_policy

    instances = held_out_instances(select)
    workers = workers or os.cpu_count() or 1
    spec = PolicySpec(kind="model", checkpoint=str(checkpoint), sample=select.sample,
                      compile=should_compile("auto", len(instances), workers), model_builder=build_model_policy)
    jobs = [Job(index=i, policy=spec, instance=instance, seed=select.seed + i) for i, instance in enumerate(instances)]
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


def log_candidate(version_dir: str, step: int, score: dict[str, Any]) -> None:
    """A candidate's held-out success beside its fit's own losses."""
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(version_dir) as writer:
        for map_type, rate in score["by_map_type"].items():
            writer.add_scalar(f"closed_loop/held_out_{map_type}", rate, step)
        writer.add_scalar("closed_loop/held_out_success", score["mean"], step)


def log_round(out: Path, k: int, row: dict[str, Any], picked: dict[str, Any]) -> None:
    """Round k's point in OUT/tensorboard: held-out success (overall and per map type), data."""
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(out / "tensorboard")) as writer:
        writer.add_scalar("dagger/held_out_success", row["held_out_success"], k)
        writer.add_scalar("dagger/agent_rows", row["agent_rows"], k)
        for map_type, rate in picked["scores"][picked["checkpoint"]]["by_map_type"].items():
            writer.add_scalar(f"dagger/held_out_{map_type}", rate, k)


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
