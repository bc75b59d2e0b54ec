"""Benchmark suites and published results, read from the packaged POGEMA benchmark."""

from __future__ import annotations

from pathlib import Path

import pytest

from evaluation.baselines import load_published, REFERENCE_ALGORITHM, soc_ratio
from evaluation.suites import BenchmarkError, load_suite

# The README's table: agents, episode steps, scenarios, fields naming an instance in results.
EXPECTED = {
    "random": ((8, 16, 24, 32, 48, 64), 128, 128, ("map_name",)),
    "mazes": ((8, 16, 24, 32, 48, 64), 128, 128, ("map_name",)),
    "warehouse": ((32, 64, 96, 128, 160, 192), 128, 128, ("seed",)),
    "movingai": ((64, 128, 192, 256), 256, 128, ("map_name",)),
    "puzzles": ((2, 3, 4), 128, 160, ("map_name", "seed")),
}


@pytest.fixture(scope="module")
def suites(benchmark_dir: Path) -> dict:
    return {name: load_suite(benchmark_dir, name) for name in EXPECTED}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_suite_settings_match_the_readme(suites: dict, name: str) -> None:
    suite = suites[name]
    agents, steps, scenarios, _ = EXPECTED[name]
    assert suite.agents == agents
    assert suite.max_episode_steps == steps
    assert len(suite.scenarios) == scenarios
    assert suite.max_agents == max(agents)
    instance = suite.instance(suite.scenarios[0], agents[0])
    assert instance.starts.shape == instance.goals.shape == (agents[0], 2)
    assert instance.max_episode_steps == steps and instance.grid is suite.maps[instance.map_name]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_published_row_is_one_instance_of_the_suite(suites: dict, name: str) -> None:
    suite = suites[name]
    published = load_published(suite)
    assert REFERENCE_ALGORITHM in published.algorithms and "SCRIMP" in published.algorithms
    for algorithm in published.algorithms:
        results = published.by_algorithm[algorithm]
        assert results.fields == tuple(sorted(EXPECTED[name][3]))
        found = [published.metrics(algorithm, suite.instance(s, agents)) for s in suite.scenarios for agents in suite.agents]
        assert all(m is not None for m in found)  # every instance has its row ...
        assert len({id(m) for m in found}) == len(results.rows)  # ... and every row one instance


def test_published_ep_length_is_shifted_to_pogema_1_4_0(suites: dict) -> None:
    # In 1.4.0 a solved episode runs exactly `makespan` steps; the files report one less.
    lacam = load_published(suites["random"]).by_algorithm[REFERENCE_ALGORITHM]
    solved = [m for m in lacam.rows.values() if m["CSR"] == 1]
    assert solved and all(m["ep_length"] == m["makespan"] for m in solved)


def test_published_means_per_agents(suites: dict) -> None:
    published = load_published(suites["random"])
    assert published.mean_by_agents(REFERENCE_ALGORITHM, "CSR") == {a: 1.0 for a in (8, 16, 24, 32, 48, 64)}
    scrimp = published.mean_by_agents("SCRIMP", "CSR")
    assert scrimp[8] == 1.0 and 0.6 < scrimp[64] < 0.8  # SCRIMP degrades with density


def test_scenarios_are_in_benchmark_order(suites: dict) -> None:
    puzzles = suites["puzzles"].select(3)
    assert [(s.seed, s.map_name) for s in puzzles] == [(0, "puzzle-00"), (0, "puzzle-01"), (0, "puzzle-02")]
    random = suites["random"].select(2)
    assert [s.map_name for s in random] == ["validation-random-seed-000", "validation-random-seed-001"]


def test_a_pogema_benchmark_folder_reads_as_the_packaged_one(suites: dict, pogema_layout_benchmark: Path) -> None:
    for name in ("warehouse", "puzzles"):  # (labelled map, seed keys; map and seed keys)
        folder_suite, ours = load_suite(pogema_layout_benchmark, name), suites[name]
        assert folder_suite.config_path.name == f"{folder_suite.config_path.parent.name}-mapf.yaml"
        assert (folder_suite.agents, folder_suite.max_episode_steps, folder_suite.maps, folder_suite.scenarios) == (
            ours.agents, ours.max_episode_steps, ours.maps, ours.scenarios)
        assert load_published(folder_suite) == load_published(ours)


def test_missing_suite_and_folder_are_named(benchmark_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(BenchmarkError, match="no suite .forest.*suites here: random, mazes"):
        load_suite(benchmark_dir, "forest")
    with pytest.raises(BenchmarkError, match="benchmark folder not found"):
        load_suite(tmp_path / "nowhere", "random")
    (tmp_path / "01-random").mkdir()
    (tmp_path / "01-random" / "01-random-mapf.yaml").write_text("environment: [\n")
    (tmp_path / "01-random" / "maps.yaml").write_text("{}\n")
    with pytest.raises(BenchmarkError, match="01-random"):
        load_suite(tmp_path, "random")


def test_soc_ratio_needs_both_solved() -> None:
    assert soc_ratio({"CSR": 1, "SoC": 120}, {"CSR": 1, "SoC": 100}) == pytest.approx(1.2)
    assert soc_ratio({"CSR": 0, "SoC": 120}, {"CSR": 1, "SoC": 100}) is None
    assert soc_ratio({"CSR": 1, "SoC": 120}, {"CSR": 0, "SoC": 100}) is None
    assert soc_ratio({"CSR": 1, "SoC": 120}, None) is None
