"""The dataset manifest: `manifest.json` beside `zarr/` and `wds/`.

It holds the schema version (one per dataset: every shard has it), the full generation config and its hash, the train/val split
rule, one entry per finished shard (formats, counts, bytes, checksums, statistics) and the
totals. Every change is a read-modify-write under `manifest.lock` (an OS file lock, released
when its process ends however it ends), saved to a temporary file and renamed over the old one,
so two writers never lose each other's shards and a crash leaves either the old or the new
manifest.
"""

from __future__ import annotations

import hashlib
import json
import os
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import filelock

from mapf.io_util import atomic_path, package_version
from storage import schema
from storage.schema import StorageError

MANIFEST_NAME = "manifest.json"
LOCK_NAME = "manifest.lock"
DEFAULT_VAL_FRACTION = 0.05
SPLITS = ("train", "val")


class ManifestError(StorageError):
    """The manifest is missing, unreadable, or disagrees with the dataset or the caller."""


class LockError(ManifestError):
    """Another writer held the manifest lock for longer than the wait."""


def config_hash(config: dict) -> str:
    return hashlib.sha256(schema.canonical_json(config)).hexdigest()


def shard_split(name: str, val_fraction: float) -> str:
    """Stable split of a shard by its name alone: adding shards never moves another one."""
    position = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big") / 2 ** 64
    return "val" if position < val_fraction else "train"


def load_all(dataset_dirs: list[str | os.PathLike]) -> list["Manifest"]:
    """The manifests of several dataset folders read as one. Their schema versions may differ
    (a v1 expert dataset and v2 relabel rounds): every version gives the same samples."""
    return [Manifest.load(d) for d in dataset_dirs]


@contextmanager
def manifest_lock(dataset_dir: Path, timeout_s: float = 30.0) -> Iterator[None]:
    """Holds `manifest.lock` while the manifest is changed (an OS file lock, `filelock`): other
    writers wait up to timeout_s; the lock dies with its process, so a killed writer leaves
    none behind (the empty lock file stays and is reused)."""
    lock = dataset_dir / LOCK_NAME
    try:
        with filelock.FileLock(lock, timeout=timeout_s):
            yield
    except filelock.Timeout:
        raise LockError(f"{lock}: the dataset is locked by another writer (waited {timeout_s:g} s)") from None


def write_json_atomic(path: Path, value: dict) -> None:
    with atomic_path(path) as temporary:
        temporary.write_text(json.dumps(value, indent=1, sort_keys=True))


class Manifest:
    """The manifest of one dataset folder (see module docstring)."""

    def __init__(self, dataset_dir: Path, data: dict):
        self.dir = Path(dataset_dir)
        self.data = data

    @property
    def path(self) -> Path:
        return self.dir / MANIFEST_NAME

    @property
    def schema_version(self) -> int:
        return self.data["schema_version"]

    @property
    def config(self) -> dict:
        return self.data["config"]

    @property
    def config_hash(self) -> str:
        return self.data["config_hash"]

    @property
    def neighbours(self) -> str:
        """The tokenizer's neighbour rule of the dataset's tokens ('path' or 'manhattan'); a
        config without one was made before the option, with 'path'."""
        return self.config.get(schema.NEIGHBOURS_KEY, schema.DEFAULT_NEIGHBOURS)

    @property
    def val_fraction(self) -> float:
        return self.data["val_fraction"]

    @property
    def labels_are_moves(self) -> bool:
        """Whether every label is the executed move of its plan (expert data), so that a plan's
        later moves are the expert's next actions; not in a relabelled dataset (its config has a
        `relabel` section), whose labels are the expert's actions at states a policy played."""
        return "relabel" not in self.config

    @property
    def shards(self) -> list[dict]:
        return self.data["shards"]

    @property
    def totals(self) -> dict:
        return self.data["totals"]

    @property
    def statistics(self) -> dict:
        return self.data["statistics"]

    def shard(self, name: str) -> dict:
        for entry in self.shards:
            if entry["name"] == name:
                return entry
        raise ManifestError(f"{self.path}: no shard named {name!r}")

    def shards_of(self, split: str) -> list[dict]:
        """The shards of split 'train', 'val' or 'all', in manifest order."""
        if split == "all":
            return list(self.shards)
        if split not in SPLITS:
            raise ManifestError(f"split must be one of {SPLITS + ('all',)}, got {split!r}")
        return [entry for entry in self.shards if entry["split"] == split]

    # -- creating and loading ------------------------------------------------------------

    @classmethod
    def create(cls, dataset_dir: str | os.PathLike, config: dict, *,
               val_fraction: float = DEFAULT_VAL_FRACTION, exist_ok: bool = True,
               schema_version: int = schema.SCHEMA_VERSION) -> "Manifest":
        """A new manifest for `config` and shards of `schema_version`; an existing one with
        the same config is loaded (resume), one with a different config is refused."""
        root = Path(dataset_dir)
        schema.check_schema_version(schema_version, str(root))
        if not isinstance(config, dict):
            raise ManifestError(f"{root}: config must be a dict, got {type(config).__name__}")
        if not 0.0 <= val_fraction < 1.0:
            raise ManifestError(f"{root}: val_fraction must be in [0, 1), got {val_fraction}")
        wanted = config_hash(config)
        root.mkdir(parents=True, exist_ok=True)
        with manifest_lock(root):
            if (root / MANIFEST_NAME).exists():
                existing = cls.load(root)
                if not exist_ok:
                    raise ManifestError(f"{existing.path}: a dataset already exists here")
                if existing.config_hash != wanted:
                    raise ManifestError(
                        f"{existing.path}: holds a dataset made with a different config "
                        f"(hash {existing.config_hash[:12]}, asked {wanted[:12]}); use another "
                        "folder")
                if existing.schema_version != schema_version:
                    raise ManifestError(f"{existing.path}: holds schema v{existing.schema_version} "
                                        f"shards, asked v{schema_version}; a dataset mixes no "
                                        "versions: use another folder")
                if existing.val_fraction != val_fraction:
                    raise ManifestError(f"{existing.path}: val_fraction is "
                                        f"{existing.val_fraction}, asked {val_fraction}")
                return existing
            manifest = cls(root, {
                "schema_version": schema_version,
                "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "package_version": package_version(),
                "config": config, "config_hash": wanted, "val_fraction": val_fraction,
                "split_rule": "val iff the first 8 bytes of sha256(shard name) / 2**64 "
                              "< val_fraction",
                "shards": [], "totals": {}, "statistics": {}})
            manifest._recompute()
            write_json_atomic(manifest.path, manifest.data)
        return manifest

    @classmethod
    def load(cls, dataset_dir: str | os.PathLike) -> "Manifest":
        path = Path(dataset_dir) / MANIFEST_NAME
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ManifestError(f"{path}: no manifest (not a dataset folder?)") from None
        except (OSError, json.JSONDecodeError) as error:
            raise ManifestError(f"{path}: unreadable manifest ({error})") from None
        if not isinstance(data, dict):
            raise ManifestError(f"{path}: manifest is not a JSON object")
        schema.check_schema_version(data.get("schema_version"), str(path))
        missing = [key for key in ("config", "config_hash", "val_fraction", "shards", "totals")
                   if key not in data]
        if missing:
            raise ManifestError(f"{path}: manifest lacks {missing}")
        return cls(Path(dataset_dir), data)

    # -- changing ------------------------------------------------------------------------

    def add_shard(self, entry: dict) -> None:
        """Records a finished shard (ShardWriter.close()'s entry) and saves atomically.

        Re-reads the manifest under the lock first, so shards added meanwhile by another
        writer are kept; an entry of the same name replaces the old one.
        """
        name = entry.get("name") if isinstance(entry, dict) else None
        where = f"{self.path}: shard {name!r}"
        if not isinstance(name, str):
            raise ManifestError(f"{self.path}: shard entry has no name")
        if entry.get("attrs", {}).get("config_hash") != self.config_hash:
            raise ManifestError(f"{where} was written for config hash "
                                f"{str(entry.get('attrs', {}).get('config_hash'))[:12]}, the "
                                f"dataset's is {self.config_hash[:12]}")
        schema.check_schema_version(entry.get("schema_version"), where)
        with manifest_lock(self.dir):
            self.data = Manifest.load(self.dir).data
            if entry["schema_version"] != self.schema_version:
                raise ManifestError(f"{where} has schema v{entry['schema_version']}, the "
                                    f"dataset v{self.schema_version}: a dataset mixes no versions")
            entry = dict(entry, split=shard_split(name, self.val_fraction))
            self.data["shards"] = [e for e in self.shards if e["name"] != name] + [entry]
            self._recompute()
            write_json_atomic(self.path, self.data)

    def _recompute(self) -> None:
        totals = {"shards": len(self.shards), "samples": 0, "agent_rows": 0, "instances": 0,
                  "bytes": {}, "splits": {split: {"shards": 0, "samples": 0, "agent_rows": 0}
                                          for split in SPLITS}}
        merged: dict[str, dict] = {}
        for entry in self.shards:
            for key in ("samples", "agent_rows", "instances"):
                totals[key] += entry[key]
            split = totals["splits"][entry["split"]]
            split["shards"] += 1
            split["samples"] += entry["samples"]
            split["agent_rows"] += entry["agent_rows"]
            for fmt, info in entry["files"].items():
                totals["bytes"][fmt] = totals["bytes"].get(fmt, 0) + info["bytes"]
            for map_type, stats in entry["statistics"].items():
                into = merged.setdefault(map_type, dict.fromkeys(stats, 0))
                for key, value in stats.items():
                    into[key] += value
        for stats in merged.values():
            stats["cost_over_lower_bound"] = (stats["cost"] / stats["lower_bound"]
                                              if stats["lower_bound"] else None)
            stats["mean_agents"] = stats["agents"] / stats["instances"]
            stats["mean_solve_ms"] = stats["solve_ms"] / stats["instances"]
        self.data["totals"] = totals
        self.data["statistics"] = merged
