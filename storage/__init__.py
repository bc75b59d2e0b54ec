"""Shard schema, zarr and webdataset writers and readers, manifest, verification.

Knows nothing of training: it stores agent rows (tokens, action, adjacency) grouped into
samples, with provenance, and streams them back. Schema v2 stores the plans the tokens come
from instead; only storage.plans (imported on first use) knows MAPF and the tokenizer.
"""

from storage.manifest import LockError, Manifest, ManifestError
from storage.reader import Dataset, MixedStream, ShardStream, StreamLoader, collate, open_dataset
from storage.schema import SCHEMA_VERSION, SchemaVersionError, StorageError
from storage.shards import ShardError
from storage.verify import VerifyReport, verify
from storage.writer import FORMATS, ShardWriter

__all__ = [
    "FORMATS", "SCHEMA_VERSION", "Dataset", "LockError", "Manifest", "ManifestError", "MixedStream",
    "SchemaVersionError", "ShardError", "ShardStream", "ShardWriter", "StorageError",
    "StreamLoader", "VerifyReport", "collate", "open_dataset", "verify",
]
