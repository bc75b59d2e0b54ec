"""Benchmark suites: the packaged POGEMA benchmark, or a folder laid out like pogema-benchmark,
read into episode instances.

A benchmark folder holds one entry per suite: a packed file `NN-<name>.npz` (`evaluation.packed`;
the package ships the five POGEMA sets as such in `evaluation/benchmark/`, made by
`evaluation.pack_benchmark`), or a folder `NN-<name>/` with `maps.yaml`, `NN-<name>-mapf.yaml`
(the pogema-toolbox evaluation config: episode length, agent counts, scenarios) and one
`<Algorithm>.json` per published baseline. `mapf.load_pogema_suite` reads and checks such a
folder; this module finds suites, orders their scenarios and cuts instances.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mapf
from evaluation import packed

SUITE_NAMES = ("random", "mazes", "warehouse", "movingai", "puzzles")
BENCHMARK_ENV = "LCMAPF_POGEMA_BENCHMARK"
PACKED_BENCHMARK = Path(__file__).resolve().parent / "benchmark"


class BenchmarkError(ValueError):
    """A benchmark folder or a request against it is unusable (message names the file)."""


def default_benchmark_dir() -> Path:
    """The benchmark every command reads unless given one: `$LCMAPF_POGEMA_BENCHMARK`, else the
    packed POGEMA benchmark inside this package."""
    configured = os.environ.get(BENCHMARK_ENV)
    return Path(configured) if configured else PACKED_BENCHMARK


@dataclass
class Suite:
    """A benchmark suite: settings, maps and scenarios (in benchmark order)."""

    name: str
    config_path: Path  # its packed file, or its `*-mapf.yaml`
    agents: tuple[int, ...]  # the suite's own agent counts
    max_episode_steps: int
    maps: dict[str, Any]  # map name -> mapf.Grid
    scenarios: list[Any]  # mapf.Scenario, ordered by (seed, map name, scenario name)

    @property
    def max_agents(self) -> int:
        """Agents every scenario of the suite provides."""
        return min(s.max_agents for s in self.scenarios)

    def select(self, max_instances: int | None = None) -> list[Any]:
        """The first `max_instances` scenarios (all when None)."""
        return self.scenarios if max_instances is None else self.scenarios[:max_instances]

    def scenario(self, name: str) -> Any:
        for scenario in self.scenarios:
            if scenario.name == name:
                return scenario
        raise BenchmarkError(f"{self.config_path}: no scenario {name!r}")

    def instance(self, scenario: Any, agents: int) -> mapf.Instance:
        if agents > scenario.max_agents:
            raise BenchmarkError(
                f"{self.config_path}: {scenario.name} has {scenario.max_agents} agents, {agents} requested"
            )
        starts, goals = scenario.instance(agents)
        return mapf.Instance(grid=self.maps[scenario.map_name], starts=starts, goals=goals,
                             max_episode_steps=self.max_episode_steps, suite=self.name, scenario=scenario.name,
                             map_name=scenario.map_name, seed=scenario.seed)


def find_suite(benchmark_dir: Path | str, name: str) -> Path:
    """The packed file or folder of suite `name` in a benchmark folder (`NN-<name>` or `<name>`)."""
    root = Path(benchmark_dir)
    if not root.is_dir():
        raise BenchmarkError(f"{root}: benchmark folder not found")
    entries = {p.name.removesuffix(packed.SUFFIX): p for p in sorted(root.iterdir())
               if packed.is_packed(p) or (p.is_dir() and any(p.glob("*-mapf.yaml")))}
    found = [p for stem, p in entries.items() if stem == name or stem.endswith(f"-{name}")]
    if not found:
        names = [stem.split("-", 1)[1] if stem.split("-", 1)[0].isdigit() else stem for stem in entries]
        raise BenchmarkError(f"{root}: no suite {name!r} (suites here: {', '.join(names) or 'none'})")
    if len(found) > 1:
        raise BenchmarkError(f"{root}: suite {name!r} is ambiguous ({', '.join(p.name for p in found)})")
    return found[0]


def load_suite(benchmark_dir: Path | str, name: str) -> Suite:
    """The suite `name` of a benchmark folder (see `find_suite`)."""
    path = find_suite(benchmark_dir, name)
    try:
        if packed.is_packed(path):
            loaded, config_path = packed.read_suite(path), path
        else:
            loaded, config_path = mapf.load_pogema_suite(path), next(path.glob("*-mapf.yaml"))
    except (OSError, ValueError) as exc:  # the messages of mapf and packed name file and line
        raise BenchmarkError(str(exc) if str(path) in str(exc) else f"{path}: {exc}") from None
    scenarios = sorted(loaded.scenarios.values(), key=lambda s: (s.seed, s.map_name, s.name))
    if not scenarios:
        raise BenchmarkError(f"{config_path}: no scenarios")
    return Suite(name=name, config_path=config_path, agents=tuple(loaded.agent_counts),
                 max_episode_steps=loaded.max_episode_steps, maps=loaded.maps, scenarios=scenarios)


def benchmark_map_hashes(benchmark_dir: Path | str) -> frozenset[str]:
    """`mapf.map_hash` of every map of a benchmark folder (the maps training must never use):
    its packed suites', else every `maps.yaml`'s below it (`mapf.benchmark_map_hashes`)."""
    root = Path(benchmark_dir)
    files = sorted(p for p in root.glob(f"*{packed.SUFFIX}") if packed.is_packed(p))
    if not files:
        return frozenset(mapf.benchmark_map_hashes(root))
    return frozenset(mapf.map_hash(grid) for path in files for grid in packed.read_suite(path).maps.values())
