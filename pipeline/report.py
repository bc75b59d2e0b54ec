"""`pipeline inspect` and `pipeline verify`: a dataset's statistics, its integrity and whether
it holds every shard its config plans."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import storage
from pipeline.config import STORED_DEFAULTS, GenerateConfig
from pipeline.shard_plan import plan_shards
from pipeline.stats import ShardStats, stats_by_map_type, summary_table
from storage.manifest import MANIFEST_NAME
from storage.verification import plural


def _check_is_dataset(dataset: str | Path) -> None:
    if not Path(dataset).exists():
        raise ValueError(f"{dataset}: does not exist")
    if not (Path(dataset) / MANIFEST_NAME).is_file():
        raise ValueError(f"{dataset}: no {MANIFEST_NAME}, not a dataset folder")


def _load_manifest(dataset: str | Path) -> storage.Manifest:
    _check_is_dataset(dataset)
    return storage.Manifest.load(dataset)  # its errors are ValueErrors naming the file


def planned_shards(content: dict[str, Any]) -> list[str] | None:
    """The names of the shards the dataset's config plans (None if it is not a pipeline config)."""
    try:
        config = GenerateConfig.from_dict({k: v for k, v in content.items() if k in STORED_DEFAULTS and k != "benchmark"})
        return [spec.name for spec in plan_shards(config)]
    except (TypeError, ValueError, KeyError):
        return None


def missing_shards(names: list[str], planned: list[str] | None) -> set[str]:
    """The planned shards not among `names` (none when the config plans none)."""
    return set() if planned is None else set(planned) - set(names)


def shard_count(names: list[str], planned: list[str] | None) -> str:
    """How many shards a dataset holds against its plan: "9 shards, complete", "2 of 9 planned
    shards", or "2 shards" when its config plans none."""
    if planned is None:
        return plural(len(names), "shard")
    missing = missing_shards(names, planned)
    if not missing:
        return f"{plural(len(names), 'shard')}, complete"
    return f"{len(planned) - len(missing):,} of {plural(len(planned), 'planned shard')}"


def _number(value: float) -> float | None:
    return None if math.isnan(value) else round(value, 4)


def _type_summary(s: ShardStats) -> dict[str, Any]:
    return {
        "instances": s.kept,
        "samples": s.samples,
        "agent_rows": s.agent_rows,
        "solves": s.tried,
        "solved": s.solved,
        "dropped": {"unsolved": s.tried - s.solved, "too_long": s.too_long, "all_waits": s.all_waits,
                    "map_too_small": s.too_small, "benchmark_map": s.benchmark_maps},
        "optimal": s.optimal,
        "samples_dropped_by_wait_cap": s.capped_samples,
        "mean_agents": _number(s.mean_agents),
        "wait_fraction": _number(s.wait_fraction),
        "soc_over_lower_bound": _number(s.soc_over_lower_bound),
        "expert_ms_per_instance": _number(s.expert_ms_per_instance),
    }  # fmt: skip


def inspect_dataset(dataset: str | Path) -> tuple[dict[str, Any], str]:
    """The statistics `pipeline inspect --json` prints, and the same as text with the per-type table."""
    manifest = _load_manifest(dataset)
    entries = list(manifest.shards)
    by_type = stats_by_map_type(entries)
    planned = planned_shards(manifest.config)
    summary = {
        "dataset": str(dataset),
        "config_hash": manifest.config_hash,
        "shards": len(entries),
        "shards_planned": None if planned is None else len(planned),
        "samples": manifest.totals["samples"],
        "agent_rows": manifest.totals["agent_rows"],
        "instances": manifest.totals["instances"],
        "bytes": manifest.totals["bytes"],
        "by_map_type": {name: _type_summary(s) for name, s in by_type.items()},
        "config": manifest.config,
    }
    size = ", ".join(f"{fmt} {n / 2**20:,.1f} MiB" for fmt, n in summary["bytes"].items())
    head = (
        f"{dataset}: {shard_count([e['name'] for e in entries], planned)}, {plural(summary['samples'], 'sample')}, "
        f"{plural(summary['agent_rows'], 'agent row')}, {plural(summary['instances'], 'instance')} ({size}), "
        f"config {manifest.config_hash[:12]}"
    )
    return summary, head + "\n\n" + summary_table(by_type)


@dataclass(frozen=True)
class Verification:
    """`storage.verify`'s report on a dataset, and the shards its config plans."""

    report: storage.VerifyReport
    shards: list[str]  # the manifest's
    planned: list[str] | None  # None: not a pipeline config (or an unreadable manifest)

    @property
    def complete(self) -> bool:
        return not missing_shards(self.shards, self.planned)

    def lines(self, allow_partial: bool) -> list[str]:
        """The verdict (with the shards against the plan and the samples), then each finding."""
        where = self.report.path
        counts = f"{shard_count(self.shards, self.planned)}, {plural(self.report.samples_checked, 'sample')}"
        if not self.report.ok or self.complete:
            head = f"{where}: {self.report.verdict} ({counts})"
        elif allow_partial:
            head = f"{where}: OK, partial ({counts})"
        else:
            head = (f"{where}: INCOMPLETE ({counts}; no errors): re-run the command that made it to finish it, "
                    "or accept it with --allow-partial")
        return [head, *self.report.findings()]


def verify_dataset(dataset: str | Path) -> Verification:
    """Run `storage.verify` and compare the manifest's shards with its config's plan; a folder
    without a manifest is a ValueError (a damaged manifest is a finding of the report)."""
    _check_is_dataset(dataset)
    report = storage.verify(dataset)
    try:
        manifest = storage.Manifest.load(dataset)
    except storage.StorageError:  # the report names it
        return Verification(report, [], None)
    return Verification(report, [e["name"] for e in manifest.shards], planned_shards(manifest.config))
