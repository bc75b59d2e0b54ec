"""Shard schema, zarr and webdataset writers and readers, manifest, verification.

Knows nothing of training: it stores agent rows (tokens, action, adjacency) grouped into
samples, with provenance, and streams them back. Schema v2 stores the plans the tokens come
from instead; only storage.plans (imported on first use) knows MAPF and the tokenizer (the
schema takes the format's sizes from them).

The names below are imported on first use (PEP 562): the readers import torch, the writers
zarr and webdataset, which a command's `--help` or a usage error should not wait for.
"""

from __future__ import annotations

import importlib
from typing import Any

# Every public name and the module that defines it.
_HOMES = {
    "LockError": "manifest", "Manifest": "manifest", "ManifestError": "manifest",
    "Dataset": "reader", "MixedStream": "reader", "ShardStream": "reader", "StreamLoader": "reader",
    "collate": "reader", "open_dataset": "reader",
    "FORMATS": "schema", "SCHEMA_VERSION": "schema", "SchemaVersionError": "schema", "StorageError": "schema",
    "ShardError": "shards",
    "VerifyReport": "verification", "verify": "verification",
    "ShardWriter": "writer",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'storage' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"storage.{_HOMES[name]}"), name)
    globals()[name] = value  # later lookups skip this function
    return value
