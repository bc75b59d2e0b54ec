"""The checks a run makes before Ray starts and before anything is written.

Each failure raises `ConfigError` with one line saying what is wrong and how to proceed; the
CLI turns it into exit code 2. `prepare` runs them all and returns what the driver needs.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import mapf
import storage
import tokenizer.vocab
from evaluation import cluster
from evaluation.suites import benchmark_map_hashes, default_benchmark_dir
from pipeline.config import ConfigError, GenerateConfig
from pipeline.faults import ENV_VAR as FAULT_ENV_VAR
from pipeline.faults import Fault, parse_faults
from pipeline.shard_plan import ShardSpec, plan_shards
from pipeline.seeds import InstanceSeeds, instance_seed
from mapf.io_util import output_folder_problem
from storage.manifest import MANIFEST_NAME

PROBE_MAPS = 32  # maps per type generated up front to check that the agent counts fit


@dataclass(frozen=True)
class Prepared:
    """A checked run: its config and plan."""

    config: GenerateConfig
    content: dict[str, Any]  # the resolved content config the manifest stores
    shards: list[ShardSpec]
    benchmark_hashes: frozenset[str]
    benchmark_source: str  # where the benchmark maps came from, for the log
    faults: dict[str, Fault]
    relabel: Any = None  # pipeline.relabel.RelabelSettings of a `pipeline relabel` run


def prepare(config: GenerateConfig, relabel: Any = None) -> Prepared:
    """Every check, in order; the content config gains what else decides the shards: the digest
    of the benchmark maps excluded, the tokenizer and schema versions, and for `pipeline
    relabel` its settings (`relabel`, already checked)."""
    check_map_types(config)
    hashes, source = benchmark_hashes(config.benchmark)
    check_agents_fit(config)
    content = config.content()
    content["benchmark"] = {"maps": len(hashes), "digest": _digest(sorted(hashes))}
    content["tokenizer_version"] = tokenizer.vocab.TOKENIZER_VERSION
    if relabel is not None:
        content["relabel"] = relabel.content()
    check_output_folder(config.out)
    check_existing_dataset(config.out, content)
    if config.address:
        try:
            cluster.check_address(config.address)
        except cluster.ClusterError as error:
            raise ConfigError(str(error)) from None
    try:
        faults = parse_faults(os.environ.get(FAULT_ENV_VAR), config.out)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return Prepared(config, content, plan_shards(config), hashes, source, faults, relabel)


def _digest(items: list[str]) -> str:
    return hashlib.sha256("\n".join(items).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------------------------


def check_map_types(config: GenerateConfig) -> None:
    known = sorted(mapf.MAP_GENERATORS)
    for name in [*config.maps, *config.map_params]:
        if name not in mapf.MAP_GENERATORS:
            raise ConfigError(f"unknown map type {name!r} (known: {', '.join(known)})")


def check_agents_fit(config: GenerateConfig) -> None:
    """The largest agent count must fit the smallest of the first maps each type generates.

    A map holds at most `agent_capacity` agents. Maps drawn later that are smaller still are
    skipped at run time and counted as `too_small`.
    """
    most = max(config.agents)
    for map_type in config.maps:
        params = config.map_params.get(map_type, {})
        smallest: tuple[int, int] | None = None
        for attempt in range(PROBE_MAPS):
            seeds = InstanceSeeds.from_seed(instance_seed(config.seed, map_type, 0, attempt))
            try:
                grid = mapf.generate_map(map_type, seeds.map_seed, **params)
            except (TypeError, ValueError) as e:
                raise ConfigError(f"map_params for {map_type!r}: {e}") from None
            room = agent_capacity(grid)
            if smallest is None or room < smallest[0]:
                smallest = (room, seeds.map_seed)
        assert smallest is not None
        if most > smallest[0]:
            raise ConfigError(
                f"--agents {most} does not fit {map_type!r} maps: the one of map seed {smallest[1]} has room for "
                f"{smallest[0]} agents; lower the agent counts or enlarge the maps (map_params)"
            )


def agent_capacity(grid: mapf.Grid) -> int:
    """Most agents an instance on this map can have: the free cells of its components of two
    or more cells (an agent's start and goal are distinct cells of one component)."""
    labels = grid.components()
    sizes = np.bincount(labels[labels >= 0])
    return int(sizes[sizes >= 2].sum())


def benchmark_hashes(setting: str) -> tuple[frozenset[str], str]:
    """The hashes of the maps a generated map must never equal, and where they came from:
    `default` is the benchmark evaluation reads (the packaged one unless overridden)."""
    if setting == "none":
        return frozenset(), "none (no leakage check)"
    folder = default_benchmark_dir() if setting == "default" else Path(setting)
    if not folder.is_dir():
        named = f"default ({folder})" if setting == "default" else setting
        raise ConfigError(f"--benchmark {named}: not a folder")
    try:
        hashes = benchmark_map_hashes(folder)
    except (OSError, ValueError) as e:
        raise ConfigError(f"--benchmark {folder}: {e}") from None
    return hashes, f"{len(hashes)} maps from {folder}"


def check_output_folder(out: str) -> None:
    """`out` must be a writable folder (or creatable), empty or holding a dataset."""
    problem = output_folder_problem(out, "--out", MANIFEST_NAME)
    if problem:
        raise ConfigError(problem)


def check_existing_dataset(out: str, content: dict[str, Any]) -> None:
    """A dataset already in `out` must have been made with the same content config."""
    if not (Path(out) / MANIFEST_NAME).exists():
        return
    try:
        manifest = storage.Manifest.load(out)
    except ValueError as e:  # storage errors are ValueErrors naming the file
        raise ConfigError(str(e)) from None
    if manifest.config != content:
        raise ConfigError(
            f"--out {out} holds a dataset made with a different config ({describe_difference(manifest.config, content)}); "
            f"re-run with that config to continue it, or choose a new --out folder (or delete {out} to start over)"
        )


def describe_difference(old: dict[str, Any], new: dict[str, Any]) -> str:
    changed = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    shown = [f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in changed[:3]]
    more = f", and {len(changed) - 3} more" if len(changed) > 3 else ""
    return "; ".join(shown) + more
