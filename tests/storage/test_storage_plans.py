"""Schema v2 (plans): the same expert plans read back as v1 tokens, stream, resume, verify."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

import expert
import mapf
import storage
import tokenizer
import storage.plans
from storage_testlib import (CONFIG, SHARD, batches_after_resume, edit_manifest, entry_of,
                             first_batches, instance_row, plant_zarr)

ATTRS = {"tokenizer_version": tokenizer.TOKENIZER_VERSION}


def _solved_plans(count: int, seed: int) -> list[dict]:
    """Expert plans on generated maps of each type; a third of the steps kept (tokenized step
    by step on read), or, for every fourth plan, all (tokenized as one trajectory)."""
    rng = np.random.default_rng(seed)
    plans = []
    while len(plans) < count:
        k = len(plans)
        grid = mapf.generate_map(("mazes", "random", "house")[k % 3], seed * 100 + k)
        agents = int(rng.integers(3, 12))
        starts, goals = mapf.sample_instance(grid, agents, seed * 100 + k)
        solution = expert.solve(grid, starts, goals, max_iterations=300, seed=k)
        if not solution.solved or len(solution.paths) < 3:
            continue
        paths = np.asarray(solution.paths)
        steps = len(paths) - 1
        keep = np.sort(rng.choice(steps, size=max(1, steps // 3), replace=False))
        if k % 4 == 3:
            keep = np.arange(steps)
        plans.append(dict(grid=grid, starts=starts, goals=goals, paths=paths, keep=keep,
                          moves=mapf.actions_from_paths(paths).astype(np.uint8), instance=instance_row(rng, agents)))
    return plans


@pytest.fixture(scope="module")
def plans():
    return _solved_plans(9, seed=1)


def _write(root, plans, version: int, per_shard: int = 3, formats=storage.FORMATS,
           labels=None, neighbours: str | None = None) -> storage.Manifest:
    """A dataset of these plans; `neighbours` recorded in its config and shard attrs as the
    pipeline records a rule (None: nothing recorded, as before the option)."""
    rule = {} if neighbours is None else {"neighbours": neighbours}
    manifest = storage.Manifest.create(root, {**CONFIG, **rule}, val_fraction=0.0, schema_version=version)
    for first in range(0, len(plans), per_shard):
        writer = storage.ShardWriter(root, f"shard-{first // per_shard:04d}", formats,
                                     {**ATTRS, "config_hash": manifest.config_hash, **rule},
                                     chunk_rows=40, schema_version=version)
        for k, p in enumerate(plans[first:first + per_shard], start=first):
            action = p["moves"] if labels is None else labels[k]
            writer.add_plan(p["grid"].obstacles, p["starts"], p["goals"], p["moves"], action,
                            p["keep"], p["instance"])
        manifest.add_shard(writer.close())
    return storage.Manifest.load(root)


def _write_tokens_v1(root, plans, neighbours: str = "path") -> None:
    """The reference: v1 rows straight from tokenize_trajectory, as the pipeline made them."""
    manifest = storage.Manifest.create(root, CONFIG, val_fraction=0.0)
    for first in range(0, len(plans), 3):
        writer = storage.ShardWriter(root, f"shard-{first // 3:04d}", storage.FORMATS,
                                     {**ATTRS, "config_hash": manifest.config_hash}, chunk_rows=40)
        for p in plans[first:first + 3]:
            context = tokenizer.Context(p["grid"], p["goals"], neighbours=neighbours)
            obs, adj, action = context.tokenize_trajectory(p["paths"])
            index = writer.add_instance(p["instance"])
            for t in p["keep"].tolist():
                writer.add_sample(obs[t], action[t], adj[t], index, t)
        manifest.add_shard(writer.close())


def _batches(root, fmt: str, **options) -> list[dict]:
    stream = storage.ShardStream(root, "train", fmt, shuffle_buffer=16, seed=5, block_samples=7,
                                 **options)
    return list(storage.StreamLoader(stream, batch_size=6))


def _same(a: list[dict], b: list[dict]) -> bool:
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k])
                                     for k in x) for x, y in zip(a, b))


@pytest.fixture(scope="module")
def v2_root(plans, tmp_path_factory):
    root = tmp_path_factory.mktemp("plans")
    _write(root, plans, 2)
    return root


def test_v2_plans_read_into_the_same_batches_as_v1_tokens(plans, v2_root, tmp_path):
    _write_tokens_v1(tmp_path / "reference", plans)
    _write(tmp_path / "v1", plans, 1)
    reference = _batches(tmp_path / "reference", "zarr")
    assert sum(len(b["action"]) for b in reference) == sum(
        len(p["keep"]) * len(p["starts"]) for p in plans)
    for root in (tmp_path / "reference", tmp_path / "v1", v2_root):
        for fmt in storage.FORMATS:
            assert _same(_batches(root, fmt), reference), (root, fmt)
    ds = storage.open_dataset(v2_root)
    first = plans[0]
    obs, adj, _ = tokenizer.Context(first["grid"], first["goals"]).tokenize_trajectory(first["paths"])
    t = int(first["keep"][0])
    assert np.array_equal(ds[0]["obs"], obs[t]) and np.array_equal(ds[0]["adj"], adj[t])
    assert ds[0]["t"] == t


def test_the_neighbour_rule_recorded_with_a_dataset_makes_its_tokens(plans, tmp_path):
    """A dataset and its shards record the rule; v1 tokenizes with it on write, v2 on read
    (both formats), old datasets and shards without it read as 'path'."""
    _write_tokens_v1(tmp_path / "reference", plans, neighbours="manhattan")
    reference = _batches(tmp_path / "reference", "zarr")
    path_rule = _batches(_write(tmp_path / "path", plans, 2).dir, "zarr")
    assert not _same(reference, path_rule)  # the maps' walls make the rules differ
    for version in (1, 2):
        manifest = _write(tmp_path / f"v{version}", plans, version, neighbours="manhattan")
        assert manifest.neighbours == "manhattan" and manifest.shards[0]["attrs"]["neighbours"] == "manhattan"
        for fmt in storage.FORMATS:
            assert _same(_batches(manifest.dir, fmt), reference), (version, fmt)
        assert storage.verify(manifest.dir).ok
    assert storage.Manifest.load(tmp_path / "path").neighbours == "path"  # recorded nowhere: the default
    assert storage.schema.DEFAULT_NEIGHBOURS == tokenizer.DEFAULT_NEIGHBOURS


def test_a_shard_of_another_rule_than_its_dataset_fails_verify(plans, tmp_path):
    _write(tmp_path, plans[:3], 2, formats=("zarr",), neighbours="manhattan")
    edit_manifest(tmp_path, lambda data: data["config"].update(neighbours="path"))
    assert any(f"shard '{SHARD}'" in e and "neighbours='manhattan', the dataset's rule is 'path'" in e
               for e in _errors(tmp_path))


@pytest.mark.parametrize("version", [1, 2])
def test_an_unknown_rule_in_shard_attrs_is_refused(tmp_path, version):
    with pytest.raises(storage.StorageError, match=r"attrs\['neighbours'\] is 'euclid', not a neighbour rule"):
        storage.ShardWriter(tmp_path, "s0", ("zarr",), {**ATTRS, "config_hash": "x", "neighbours": "euclid"},
                            schema_version=version)


def test_folders_of_both_schema_versions_read_as_one_stream(plans, tmp_path):
    """DAgger's aggregate: an expert dataset in v1 and relabel rounds in v2 (the default)."""
    _write(tmp_path / "expert", plans[:3], 1)
    _write(tmp_path / "round", plans[3:6], 2)
    _write(tmp_path / "round-v1", plans[3:6], 1)
    mixed = _batches([tmp_path / "expert", tmp_path / "round"], "zarr")
    assert mixed and _same(mixed, _batches([tmp_path / "expert", tmp_path / "round-v1"], "zarr"))


def test_v2_arrays_are_a_small_fraction_of_v1_on_disk(plans, v2_root, tmp_path):
    _write(tmp_path / "v1", plans, 1, formats=("zarr",))

    def array_bytes(root) -> int:  # metadata (zarr.json) left out: it dominates tiny shards
        return sum(f.stat().st_size for f in (root / "zarr").rglob("*")
                   if f.is_file() and f.name != "zarr.json")
    assert array_bytes(v2_root) * 5 < array_bytes(tmp_path / "v1")  # ~8x at this tiny size


def test_labels_are_stored_apart_from_the_executed_moves(plans, tmp_path):
    """Relabelled data: the label of a row is not the move its agent made."""
    labels = [(p["moves"] + 1) % 5 for p in plans]
    _write(tmp_path, plans, 2, labels=labels)
    expected = np.concatenate([labels[k][p["keep"]].reshape(-1) for k, p in enumerate(plans)])
    stream = storage.ShardStream(tmp_path, "train", shuffle=False)
    assert np.array_equal(np.concatenate([s["action"] for s in stream]), expected)
    assert storage.verify(tmp_path).ok


def test_two_workers_times_two_ranks_see_every_v2_sample_once(v2_root):
    everything = storage.collate(list(storage.ShardStream(v2_root, "train", shuffle=False)))
    expected = sorted(_rows_of(everything))
    seen = []
    for rank in range(2):
        stream = storage.ShardStream(v2_root, "train", shuffle_buffer=4, seed=3, block_samples=2,
                                     rank=rank, world_size=2)
        for batch in storage.StreamLoader(stream, batch_size=3, num_workers=2):
            seen += _rows_of(batch)
    assert sorted(seen) == expected and len(set(expected)) == len(expected)


def _rows_of(batch) -> list[bytes]:
    """One fingerprint per sample: its rows' tokens, adjacency (local again) and labels."""
    ptr = batch["sample_ptr"].tolist()
    obs, adj, action = (batch[k].numpy() for k in ("obs", "adj", "action"))
    return [obs[a:b].tobytes() + np.where(adj[a:b] >= 0, adj[a:b] - a, -1).tobytes()
            + action[a:b].tobytes() for a, b in zip(ptr, ptr[1:])]


def test_resume_continues_the_same_v2_sequence(v2_root):
    def loader():
        stream = storage.ShardStream(v2_root, "train", shuffle_buffer=5, seed=2, epochs=None,
                                     block_samples=3)
        return storage.StreamLoader(stream, batch_size=4, num_workers=2)

    full = first_batches(loader(), 12, _rows_of)
    assert batches_after_resume(loader, 5, 7, _rows_of) == full[5:]


@pytest.fixture
def v2_zarr(plans, tmp_path):
    _write(tmp_path, plans[:3], 2, formats=("zarr",))
    assert storage.verify(tmp_path).ok
    return tmp_path


def _first_obstacle_move(plan: dict) -> tuple[int, int, int]:
    """(t, agent, move) sending an agent into an obstacle or off the map at step t."""
    obstacles = plan["grid"].obstacles
    for t, positions in enumerate(plan["paths"][:-1]):
        for agent, (row, col) in enumerate(positions.tolist()):
            for move, (dr, dc) in enumerate(mapf.ACTION_DELTAS.tolist()):
                r, c = row + dr, col + dc
                if not (0 <= r < obstacles.shape[0] and 0 <= c < obstacles.shape[1]) \
                        or obstacles[r, c]:
                    return t, agent, move
    raise AssertionError("no agent ever stands next to an obstacle")


def _errors(root) -> list[str]:
    report = storage.verify(root)
    assert not report.ok
    return report.errors


def test_verify_catches_a_move_into_an_obstacle(plans, v2_zarr):
    t, agent, move = _first_obstacle_move(plans[0])
    agents = len(plans[0]["starts"])

    def change(moves):
        moves[t * agents + agent] = move
    plant_zarr(v2_zarr, "moves", change)
    errors = _errors(v2_zarr)
    assert any(f"shard '{SHARD}'" in e and "instance 0: agent" in e and "obstacle" in e
               for e in errors), errors
    assert not any("SHA-256" in e for e in errors), errors


@pytest.mark.parametrize("name, index, value, message", [
    ("moves", 0, 7, "instance 0: move 0: action 7 not in 0..4"),
    ("moves_ptr", 1, 5, "moves_ptr"),
    ("agent_ptr", 1, 0, "agent_ptr disagrees with the instance's agents"),
    ("map_ptr", -1, 3, "map_ptr must run from 0"),
    ("sample_t", 0, 999, "step t=999 but instance 0 has"),
    ("starts", (0, 0), -1, "instance 0: agent 0 at step 0 stands on (-1,"),
])
def test_verify_catches_each_planted_plan_violation(v2_zarr, name, index, value, message):
    def change(array):
        array[index] = value
    plant_zarr(v2_zarr, name, change)
    errors = _errors(v2_zarr)
    assert any(f"shard '{SHARD}'" in e and message in e for e in errors), errors
    assert not any("SHA-256" in e for e in errors), errors


def test_verify_catches_a_corrupted_plan_array(v2_zarr):
    def change(goals):
        goals[0] = goals[1]
    plant_zarr(v2_zarr, "goals", change, keep_checksums=False)
    assert any(f"shard '{SHARD}'" in e and "goals: SHA-256 differs" in e
               for e in _errors(v2_zarr))


def test_a_v2_shard_of_another_tokenizer_version_is_refused(v2_zarr):
    group = zarr.open_group(v2_zarr / "zarr" / f"{SHARD}.zarr", mode="r+")
    group.attrs["tokenizer_version"] = 99
    edit_manifest(v2_zarr, lambda data: entry_of(data)["attrs"].update(tokenizer_version=99))
    plant_zarr(v2_zarr, "moves", lambda moves: None)  # the attributes changed size
    with pytest.raises(storage.ShardError, match=f"{SHARD}.*tokenizer version 99.*installed"):
        storage.ShardStream(v2_zarr, "train")
    with pytest.raises(storage.ShardError, match="tokenizer version 99"):
        storage.open_dataset(v2_zarr)[0]
    assert any("tokenizer version 99" in e for e in _errors(v2_zarr))


def test_bad_plans_are_refused_naming_the_shard(plans, tmp_path):
    writer = storage.ShardWriter(tmp_path, "bad", ("zarr",), {**ATTRS, "config_hash": "c"},
                                 schema_version=2)
    p = plans[0]
    args = dict(grid_obstacles=p["grid"].obstacles, starts=p["starts"], goals=p["goals"],
                moves=p["moves"], action=p["moves"], keep=p["keep"], instance=p["instance"])
    t, agent, move = _first_obstacle_move(p)
    into_wall = p["moves"].copy()
    into_wall[t, agent] = move
    for change, message in [
        (dict(moves=np.full_like(p["moves"], 5)), "moves must be action ids 0..4"),
        (dict(moves=into_wall), f"agent {agent} at step {t + 1} stands on"),
        (dict(action=p["moves"][:-1]), "action has shape"),
        (dict(starts=p["starts"][:-1]), "starts must be integers"),
        (dict(keep=p["keep"][::-1] if len(p["keep"]) > 1 else [99]), "keep must be rising"),
        (dict(grid_obstacles=p["grid"].obstacles.astype(int)), "grid must be a bool array"),
    ]:
        with pytest.raises(storage.StorageError, match=f"shard 'bad'.*{message}"):
            writer.add_plan(**{**args, **change})
    with pytest.raises(storage.StorageError, match="stores plans.*use add_plan"):
        writer.add_instance(p["instance"])
    writer.add_plan(**args)  # still usable
    assert writer.close()["samples"] == len(p["keep"])
    with pytest.raises(storage.StorageError, match="tokenizer version 99"):
        storage.ShardWriter(tmp_path, "old", attrs={"tokenizer_version": 99, "config_hash": "c"},
                            schema_version=2)
    with pytest.raises(storage.StorageError, match="schema_version must be one of"):
        storage.ShardWriter(tmp_path, "new", attrs={**ATTRS, "config_hash": "c"},
                            schema_version=3)


def test_a_dataset_mixes_no_schema_versions(plans, tmp_path):
    manifest = _write(tmp_path, plans[:2], 1, formats=("zarr",))
    writer = storage.ShardWriter(tmp_path, "other", ("zarr",),
                                 {**ATTRS, "config_hash": manifest.config_hash}, schema_version=2)
    p = plans[2]
    writer.add_plan(p["grid"].obstacles, p["starts"], p["goals"], p["moves"], p["moves"],
                    p["keep"], p["instance"])
    with pytest.raises(storage.ManifestError, match="schema v2, the dataset v1.*mixes no versions"):
        manifest.add_shard(writer.close())
    with pytest.raises(storage.ManifestError, match="holds schema v1 shards, asked v2"):
        storage.Manifest.create(tmp_path, CONFIG, val_fraction=0.0, schema_version=2)


def test_stored_moves_replay_into_the_paths_and_jumps_are_refused(plans):
    p = plans[0]
    plan = storage.plans.Plan(p["grid"].obstacles, p["starts"], p["goals"], p["moves"])
    assert np.array_equal(plan.positions(), p["paths"])
    jumped = p["paths"].copy()
    jumped[2, 1] += 2
    with pytest.raises(ValueError, match="agent 1 jumps from .* at step 1 to .* at step 2"):
        mapf.actions_from_paths(jumped)


@pytest.mark.parametrize("rule", tokenizer.NEIGHBOUR_RULES)
def test_one_native_call_tokenizes_a_shards_samples_as_each_instance_alone(plans, rule):
    arrays = storage.plans.plan_arrays([storage.plans.Plan(p["grid"].obstacles, p["starts"], p["goals"], p["moves"])
                                        for p in plans[:4]])
    rng = np.random.default_rng(3)
    # runs of one instance in any order, one instance twice apart, repeated steps
    sample_instance = np.array([2, 2, 0, 3, 3, 3, 0, 1, 2])
    sample_t = np.array([int(rng.integers(len(plans[i]["moves"]))) for i in sample_instance])
    sample_t[1] = sample_t[0]
    obs, adj = tokenizer.tokenize_samples(arrays, sample_instance, sample_t, neighbours=rule)
    expected_obs, expected_adj = [], []
    for i, t in zip(sample_instance, sample_t):
        p = plans[i]
        o, a, _ = tokenizer.Context(p["grid"], p["goals"], neighbours=rule).tokenize_steps(p["paths"], [t])
        expected_obs.append(o[0])
        expected_adj.append(a[0])
    assert np.array_equal(obs, np.concatenate(expected_obs)) and np.array_equal(adj, np.concatenate(expected_adj))
    empty_obs, empty_adj = tokenizer.tokenize_samples(arrays, np.zeros(0, int), np.zeros(0, int))
    assert empty_obs.shape == (0, tokenizer.NUM_TOKENS) and empty_adj.shape == (0, tokenizer.NUM_SLOTS)


@pytest.mark.parametrize("name, index, value, message", [
    ("moves", -1, 7, "instance 3: agent .*'s move at step .* is 7, not an action id 0..4"),
    ("map_ptr", 2, 0, "instance 1: its map's bits disagree with its shape"),
    ("moves_ptr", 4, 10**9, "instance 3: its agents and moves disagree"),
    ("goals", (-1, 0), -5, "instance 3: agent .*'s goal is not a free cell"),
    ("starts", (-1, 0), -5, "instance 3: .*off the grid"),
])
def test_a_damaged_plan_array_raises_naming_the_instance(plans, name, index, value, message):
    arrays = storage.plans.plan_arrays([storage.plans.Plan(p["grid"].obstacles, p["starts"], p["goals"], p["moves"])
                                        for p in plans[:4]])
    arrays[name][index] = value
    with pytest.raises(ValueError, match=message):
        tokenizer.tokenize_samples(arrays, [0, 1, 2, 3], [0, 0, 0, 0])


def test_a_sample_outside_the_shard_raises():
    arrays = storage.plans.plan_arrays([])
    with pytest.raises(ValueError, match="asks for instance 0; the shard has 0"):
        tokenizer.tokenize_samples(arrays, [0], [0])
