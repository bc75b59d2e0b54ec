"""Future action labels (the authors' multi-action loss): a_{t+1..t+K} from the stored plans."""

from __future__ import annotations

import numpy as np
import pytest

import storage
from storage_testlib import CONFIG
from test_storage_plans import _solved_plans, _write

STEPS = 3


@pytest.fixture(scope="module")
def plans():
    return _solved_plans(6, seed=4)


def slow_future(plan: dict, t: int, steps: int) -> np.ndarray:
    """Agent a's labels at t + 1..t + steps: its plan's moves there, -1 past the plan's end."""
    moves = plan["moves"]
    return np.array([[moves[t + k, a] if t + k < len(moves) else -1 for k in range(1, steps + 1)]
                     for a in range(moves.shape[1])])


def test_stream_labels_every_row_with_the_plans_next_moves(plans, tmp_path):
    _write(tmp_path, plans, 2, formats=("zarr",))
    stream = storage.ShardStream(tmp_path, "all", shuffle=False, future_steps=STEPS)
    dataset = storage.open_dataset(tmp_path)
    seen = 0
    for index, sample in enumerate(stream):
        provenance = dataset[index]
        plan = plans[provenance["instance_index"] + 3 * int(provenance["shard"][-1])]
        assert np.array_equal(sample["obs"], provenance["obs"])
        expected = slow_future(plan, provenance["t"], STEPS)
        np.testing.assert_array_equal(sample["future_action"], expected)
        seen += 1
    assert seen == len(dataset)
    assert any((s["future_action"] == -1).any() for s in stream)  # some rows reach a plan's end
    batch = storage.collate(list(storage.ShardStream(tmp_path, "all", shuffle=False, future_steps=STEPS))[:4])
    assert batch["future_action"].shape == (batch["obs"].shape[0], STEPS)


def test_a_relabelled_dataset_says_its_labels_are_not_its_moves(tmp_path):
    assert storage.Manifest.create(tmp_path / "expert", CONFIG, val_fraction=0.0).labels_are_moves
    relabelled = storage.Manifest.create(tmp_path / "relabel", {**CONFIG, "relabel": {"every": 4}}, val_fraction=0.0)
    assert not relabelled.labels_are_moves


def test_relabelled_rows_carry_unknown_labels(plans, tmp_path, monkeypatch):
    _write(tmp_path, plans[:3], 2, formats=("zarr",))
    monkeypatch.setattr(storage.Manifest, "labels_are_moves", property(lambda self: False))
    for sample in storage.ShardStream(tmp_path, "all", shuffle=False, future_steps=STEPS):
        assert sample["future_action"].shape == (len(sample["action"]), STEPS)
        assert (sample["future_action"] == -1).all()


def test_v1_data_has_no_plans_to_label_from(plans, tmp_path):
    _write(tmp_path, plans[:3], 1, formats=("zarr",))
    with pytest.raises(storage.StorageError, match="future action labels come from the stored plans.*this is v1"):
        storage.ShardStream(tmp_path, "all", future_steps=STEPS)
    assert "future_action" not in next(iter(storage.ShardStream(tmp_path, "all")))
