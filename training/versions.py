"""What a checkpoint records about the software that made it, and the compatibility check."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import torch

from mapf.io_util import package_version
from storage.schema import DEFAULT_NEIGHBOURS, StorageError

CHECKPOINT_KEY = "lcmapf"  # the checkpoint entry that holds `run_metadata(...)`
# How a checkpoint's `config.model` reads. 1 (before 2026-12-24): `rounds` counted message
# exchanges, rounds + 1 decoder passes. 2: `rounds` is the paper's R, decoder passes, and the
# authors' options (head_norm, empty_slot, init, future_heads) exist.
MODEL_VERSION = 2
# What a version-1 network computed, in version 2's terms (beside rounds + 1).
VERSION_1_OPTIONS = {"head_norm": "token", "empty_slot": "masked", "init": "fan_in", "future_heads": 0}


class IncompatibleCheckpoint(ValueError):
    """A checkpoint made with other formats or another model; the message says what differs."""


def tokenizer_version() -> int:
    """The observation format version of the installed tokenizer."""
    from tokenizer.vocab import TOKENIZER_VERSION

    return int(TOKENIZER_VERSION)


def dataset_neighbours(manifests: list[Any]) -> str:
    """The tokenizer's neighbour rule of the datasets a run trains on (storage.Manifest each);
    folders of different rules are refused (StorageError): one network learns one observation."""
    rules = {manifest.neighbours for manifest in manifests}
    if len(rules) > 1:
        found = ", ".join(f"{manifest.dir} {manifest.neighbours!r}" for manifest in manifests)
        raise StorageError(f"the data folders were tokenized with different neighbour rules ({found}); "
                           "train on folders of one rule")
    return rules.pop() if rules else DEFAULT_NEIGHBOURS


def neighbours_of(saved: dict[str, Any] | None) -> str:
    """The neighbour rule a checkpoint's metadata records; a checkpoint made before the option
    was trained on 'path' tokens (the only rule then)."""
    return (saved or {}).get("neighbours") or DEFAULT_NEIGHBOURS


def run_metadata(config: dict[str, Any], dataset_id: str | None,
                 schema_version: int | list[int] | None = None, neighbours: str = DEFAULT_NEIGHBOURS) -> dict[str, Any]:
    """What a checkpoint records of its run: versions, the dataset (its manifest id and shard
    schema version, a list when its folders differ; None for weights saved without a dataset),
    the tokenizer's neighbour rule the network was trained on (so it plays on that observation)
    and the full config."""
    return {
        "package_version": package_version(),
        "tokenizer_version": tokenizer_version(),
        "neighbours": neighbours,
        "model_version": MODEL_VERSION,
        "schema_version": schema_version,
        "dataset_manifest_id": dataset_id,
        "config": config,
    }


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A checkpoint file's contents (tensors on the CPU); one short line for a missing, foreign
    or damaged file (torch's own messages run to hundreds of characters)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    damaged = IncompatibleCheckpoint(f"{path}: not a usable training checkpoint (a damaged or truncated PyTorch file)")
    if not zipfile.is_zipfile(path):  # every torch.save since 1.6 is a zip archive
        with open(path, "rb") as file:
            if file.read(4) == b"PK\x03\x04":  # a zip that lost its end: truncated
                raise damaged
        raise IncompatibleCheckpoint(f"{path}: not a usable training checkpoint (not a PyTorch file)")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # torch raises many types for a damaged archive
        raise damaged from None
    if not isinstance(checkpoint, dict):
        raise IncompatibleCheckpoint(f"{path}: not a usable training checkpoint (a PyTorch file of another kind)")
    if isinstance(checkpoint.get(CHECKPOINT_KEY), dict):
        upgrade_metadata(checkpoint[CHECKPOINT_KEY])
    return checkpoint


def upgrade_metadata(saved: dict[str, Any]) -> None:
    """A checkpoint's metadata in this MODEL_VERSION's terms, in place: a version-1 model config
    gets rounds + 1 (the same decoder passes) and VERSION_1_OPTIONS, so it builds and plays the
    network it was trained as."""
    model = saved.get("config", {}).get("model")
    if saved.get("model_version", 1) == 1 and isinstance(model, dict):
        model["rounds"] = model.get("rounds", 4) + 1
        for key, value in VERSION_1_OPTIONS.items():
            model.setdefault(key, value)
    saved["model_version"] = MODEL_VERSION


def _lookup(meta: dict[str, Any], dotted: str) -> Any:
    value: Any = meta
    for key in dotted.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    return value


def check_compatible(saved: dict[str, Any] | None, current: dict[str, Any], source: str,
                     keys: tuple[str, ...]) -> None:
    """Raise IncompatibleCheckpoint naming every item (a dotted path into the metadata, e.g.
    "tokenizer_version" or "config.model") where `saved` and `current` differ."""
    if saved is None:
        raise IncompatibleCheckpoint(f"{source} has no '{CHECKPOINT_KEY}' metadata: not a checkpoint of `training fit`")
    differences = []
    for key in keys:
        then, now = _lookup(saved, key), _lookup(current, key)
        if then == now:
            continue
        if isinstance(then, dict) and isinstance(now, dict):
            fields = sorted(k for k in set(then) | set(now) if then.get(k) != now.get(k))
            differences.append(", ".join(f"{key}.{k} {then.get(k)!r} vs {now.get(k)!r}" for k in fields))
        else:
            differences.append(f"{key} {then!r} vs {now!r}")
    if differences:
        raise IncompatibleCheckpoint(f"{source} is incompatible (checkpoint vs now): " + "; ".join(differences))
