"""Storage benchmark: bytes per agent row, write rate, read rate into collated batches.

    python bench/storage_bench.py [--instances 400] [--shards 4] [--epochs 4] [--seed 0]
                            [--datasets DIR,DIR,...]

Rows come from bench/storage_rows.py: the real tokenizer on generated maps and instances,
with conflict-free random shortest-path motion (see its docstring); schema v1 stores their
tokens, schema v2 the plans they come from (regenerated into the same tokens on read).
Rates are per CPU-second of this process and its DataLoader workers, since the machine is
shared. `--datasets`: also size and read (one epoch, no workers) these generated datasets,
e.g. the same `pipeline generate` run with --schema 1 and --schema 2.
Prints its tables and writes bench/results/storage.json (machine, date, commit).
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zarr
from zarr.codecs import BloscCodec, ZstdCodec

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402
import storage  # noqa: E402
import storage_rows  # noqa: E402
from storage.schema import array_sha256  # noqa: E402
from storage.shards import ZarrShard  # noqa: E402

AGENTS = (16, 32, 48, 64)
CODECS = {
    "zstd-3": lambda: ZstdCodec(level=3),
    "zstd-9": lambda: ZstdCodec(level=9),
    "zstd-16": lambda: ZstdCodec(level=16),
    "blosc-zstd-5": lambda: BloscCodec(cname="zstd", clevel=5, shuffle="shuffle"),
    "blosc-lz4-5": lambda: BloscCodec(cname="lz4", clevel=5, shuffle="noshuffle"),
}
CHUNK_ROWS = (4096, 16384, 65536)
# Issue 16's targets: the paper's 750 M agent rows in <= 18 GB, and one core feeding a GPU
MAX_BYTES_PER_ROW = 24
MIN_READ_ROWS_PER_CPU_S = 1_000_000


def cpu_seconds() -> float:
    """CPU time of this process (all threads) and its finished children (DataLoader workers):
    the machine is shared, so rates per CPU-second are the fair "per core" numbers."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


class Timer:
    def __enter__(self):
        self.wall, self.cpu, self.main = time.perf_counter(), cpu_seconds(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, cpu_seconds() - self.cpu
        self.main = time.process_time() - self.main  # the training process's own share


def make_rows(instances: int, seed: int):
    rng = np.random.default_rng(seed)
    return [storage_rows.trajectory(rng, AGENTS[i % len(AGENTS)]) for i in range(instances)]


def codec_table(trajectories) -> list[dict]:
    """Each codec and chunk size on the row arrays, as zarr arrays on disk."""
    rows = {name: np.concatenate([t.rows[i].reshape(-1, *t.rows[i].shape[2:]) for t in trajectories])
            for i, name in enumerate(("obs", "action", "adj"))}
    count = len(rows["action"])
    results = []
    for codec_name, codec in CODECS.items():
        for chunk_rows in CHUNK_ROWS:
            with tempfile.TemporaryDirectory() as tmp:
                group = zarr.open_group(Path(tmp) / "g.zarr", mode="w", zarr_format=3)
                sizes, encode_s, decode_s = {}, 0.0, 0.0
                for name, values in rows.items():
                    with Timer() as encode:
                        array = group.create_array(name, shape=values.shape, dtype=values.dtype,
                                                   chunks=(chunk_rows,) + values.shape[1:],
                                                   compressors=[codec()])
                        array[:] = values
                    with Timer() as decode:
                        back = array[:]
                    encode_s += encode.cpu
                    decode_s += decode.cpu
                    assert np.array_equal(back, values)
                    sizes[name] = storage.writer.path_bytes(Path(tmp) / "g.zarr" / name)
            results.append({"codec": codec_name, "chunk_rows": chunk_rows,
                            **{f"{k}_bytes_per_row": v / count for k, v in sizes.items()},
                            "bytes_per_row": sum(sizes.values()) / count,
                            "encode_rows_per_cpu_s": count / encode_s,
                            "decode_rows_per_cpu_s": count / decode_s})
    return results


# (label, format, schema version) of each layout measured
LAYOUTS = (("zarr", "zarr", 1), ("webdataset", "webdataset", 1), ("zarr v2", "zarr", 2))


def _write_shard(root: Path, name: str, formats, trajectories, config_hash: str,
                 version: int) -> dict:
    writer = storage.ShardWriter(root, name, formats, {"tokenizer_version": 1,
                                                       "config_hash": config_hash},
                                 schema_version=version)
    for trajectory in trajectories:
        if version == 1:
            writer.add_trajectory(*trajectory.rows)
        else:
            writer.add_plan(*trajectory.plan)
    return writer.close()


def _manifest(root: Path, version: int) -> storage.Manifest:
    return storage.Manifest.create(root, {"bench": "storage"}, val_fraction=0.0,
                                   schema_version=version)


def write_table(root: Path, trajectories) -> list[dict]:
    """One shard per layout with ShardWriter's defaults: size on disk and write rate."""
    results = []
    for label, fmt, version in LAYOUTS:
        folder = root / label.replace(" ", "-")
        manifest = _manifest(folder, version)
        with Timer() as timer:
            entry = _write_shard(folder, "s0", (fmt,), trajectories, manifest.config_hash, version)
        results.append({"format": label,
                        "bytes_per_row": entry["files"][fmt]["bytes"] / entry["agent_rows"],
                        "write_rows_per_cpu_s": entry["agent_rows"] / timer.cpu})
    return results


def _read(root: Path, fmt: str, workers: int, epochs: int, batch_size: int) -> dict:
    """Agent rows/s from ShardStream through StreamLoader into collated batches."""
    stream = storage.ShardStream(root, "train", fmt, shuffle_buffer=4096, seed=0, epochs=epochs)
    loader = storage.StreamLoader(stream, batch_size=batch_size, num_workers=workers)
    with Timer() as timer:
        rows = sum(len(batch["action"]) for batch in loader)
    return {"workers": workers, "rows": rows, "rows_per_wall_s": rows / timer.wall,
            "rows_per_cpu_s": rows / timer.cpu, "rows_per_main_cpu_s": rows / timer.main}


def read_table(root: Path, trajectories, shards: int, epochs: int, batch_size: int) -> list[dict]:
    """Every layout, with 0 and 2 DataLoader workers."""
    for version in (1, 2):
        folder = root / f"v{version}"
        manifest = _manifest(folder, version)
        formats = storage.FORMATS if version == 1 else ("zarr",)
        for shard in range(shards):
            manifest.add_shard(_write_shard(folder, f"s{shard}", formats, trajectories,
                                            manifest.config_hash, version))
    return [{"format": label, **_read(root / f"v{version}", fmt, workers, epochs, batch_size)}
            for label, fmt, version in LAYOUTS for workers in (0, 2)]


def dataset_table(folders: list[Path], batch_size: int) -> list[dict]:
    """Generated datasets: zarr bytes per agent row, one epoch read without workers, and for
    schema v2 where a row's CPU time goes."""
    results = []
    for folder in folders:
        manifest = storage.Manifest.load(folder)
        totals = manifest.totals
        read = _read(folder, "zarr", 0, 1, batch_size)
        split = v2_cost_split(manifest, read["rows_per_cpu_s"]) if manifest.schema_version == 2 else {}
        results.append({"dataset": str(folder), "schema": manifest.schema_version,
                        "agent_rows": totals["agent_rows"],
                        "bytes_per_row": totals["bytes"]["zarr"] / totals["agent_rows"], **read, **split})
    return results


def v2_cost_split(manifest: storage.Manifest, rows_per_cpu_s: float) -> dict:
    """CPU microseconds per agent row of a v2 epoch, in parts timed alone over every shard:
    opening the shard and decoding its arrays (zarr), regenerating the tokens of all its
    samples (a fresh tokenizer context per instance, as a read makes them), and the rest of
    the read (the stream's windows and shuffling, collation) as what is left of the whole. Of
    zarr's part, the checksums a read checks (every stored array against the manifest) are timed
    again on their own."""
    zarr_s = tokens_s = checksum_s = 0.0
    rows = 0
    for entry in manifest.shards:
        start = time.process_time()
        shard = ZarrShard(manifest.dir, entry)
        table = shard.plans
        opened = time.process_time()
        table.tokens(shard.sample_instance, shard.sample_t)
        tokenized = time.process_time()
        for array in (shard.action, shard.sample_ptr, shard.sample_instance, shard.sample_t, *table.arrays.values()):
            array_sha256(array)
        zarr_s, tokens_s = zarr_s + opened - start, tokens_s + tokenized - opened
        checksum_s += time.process_time() - tokenized
        rows += shard.num_agent_rows
    total_us = 1e6 / rows_per_cpu_s
    return {"zarr_us_per_row": 1e6 * zarr_s / rows, "checksum_us_per_row": 1e6 * checksum_s / rows,
            "tokens_us_per_row": 1e6 * tokens_s / rows,
            "rest_us_per_row": total_us - 1e6 * (zarr_s + tokens_s) / rows,
            "samples_per_instance": sum(e["samples"] for e in manifest.shards)
            / sum(e["instances"] for e in manifest.shards)}


def print_table(title: str, rows: list[dict], columns: list[str]) -> None:
    print(f"\n{title}")
    print(" | ".join(columns))
    print(" | ".join("---" for _ in columns))
    for row in rows:
        print(" | ".join(f"{row[c]:,.1f}" if isinstance(row[c], float) else str(row[c])
                         for c in columns))


def targets(writes: list[dict], reads: list[dict], datasets: list[dict]) -> list[dict]:
    """Every measured layout and dataset against issue 16's two targets: the size for zarr (the
    training store; webdataset tars are plain tokens by design), the read rate without
    DataLoader workers (one core's own) for every layout."""
    def size(what: str, bytes_per_row: float) -> dict:
        return {"what": f"{what}: bytes per agent row", "measured": bytes_per_row, "target": f"<= {MAX_BYTES_PER_ROW}",
                "verdict": benchlib.against_target(bytes_per_row, MAX_BYTES_PER_ROW, at_least=False)}

    def rate(what: str, rows_per_cpu_s: float) -> dict:
        return {"what": f"{what}: read, rows per CPU-s", "measured": rows_per_cpu_s,
                "target": f">= {MIN_READ_ROWS_PER_CPU_S:,}",
                "verdict": benchlib.against_target(rows_per_cpu_s, MIN_READ_ROWS_PER_CPU_S)}

    verdicts = [size(w["format"], w["bytes_per_row"]) for w in writes if w["format"].startswith("zarr")]
    verdicts += [rate(r["format"], r["rows_per_cpu_s"]) for r in reads if r["workers"] == 0]
    for d in datasets:
        name = f"{d['dataset']} (v{d['schema']})"
        verdicts += [size(name, d["bytes_per_row"]), rate(name, d["rows_per_cpu_s"])]
    return verdicts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=400)
    parser.add_argument("--shards", type=int, default=4, help="shards in the read dataset")
    parser.add_argument("--epochs", type=int, default=4, help="epochs read per measurement")
    parser.add_argument("--batch-size", type=int, default=32, help="samples per batch")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--datasets", default="", help="generated dataset folders to size and "
                        "read too, comma-separated")
    parser.add_argument("--out", type=Path, help="result file (default: bench/results/storage.json)")
    args = parser.parse_args()

    trajectories = make_rows(args.instances, args.seed)
    rows = sum(t.rows[1].size for t in trajectories)
    waits = sum(int((t.rows[1] == 0).sum()) for t in trajectories) / rows
    info = benchlib.machine()
    print(f"{benchlib.machine_text(info)}; {rows} agent rows from {args.instances} tokenized random instances "
          f"({waits:.0%} waits)")
    codecs = codec_table(trajectories)
    print_table("zarr codecs (row arrays)", codecs,
                ["codec", "chunk_rows", "obs_bytes_per_row", "adj_bytes_per_row",
                 "bytes_per_row", "encode_rows_per_cpu_s", "decode_rows_per_cpu_s"])
    with tempfile.TemporaryDirectory() as tmp:
        writes = write_table(Path(tmp) / "write", trajectories)
        print_table("ShardWriter defaults (all arrays, on disk)", writes,
                    ["format", "bytes_per_row", "write_rows_per_cpu_s"])
        reads = read_table(Path(tmp) / "read", trajectories, args.shards, args.epochs,
                           args.batch_size)
        print_table(f"ShardStream -> collated batches of {args.batch_size} samples", reads,
                    ["format", "workers", "rows", "rows_per_wall_s", "rows_per_cpu_s",
                     "rows_per_main_cpu_s"])
    datasets = dataset_table([Path(d) for d in args.datasets.split(",") if d], args.batch_size)
    if datasets:
        print_table("generated datasets (zarr, one epoch, 0 workers)", datasets,
                    ["dataset", "schema", "agent_rows", "bytes_per_row", "rows_per_wall_s",
                     "rows_per_cpu_s"])
        split = [row for row in datasets if row["schema"] == 2]
        if split:
            print_table("where a schema v2 row's CPU goes (microseconds per agent row)", split,
                        ["dataset", "samples_per_instance", "zarr_us_per_row", "checksum_us_per_row",
                         "tokens_us_per_row", "rest_us_per_row"])
    verdicts = targets(writes, reads, datasets)
    print_table("against issue 16's targets", verdicts, ["what", "measured", "target", "verdict"])
    out = benchlib.write_results("storage", {
        "agent_rows": rows, "wait_share": waits,
        "rows": "tokenizer on random instances, random shortest-path motion (bench/storage_rows.py)", "codecs": codecs, "write": writes,
        "read": reads, "datasets": datasets, "targets": verdicts}, info=info, out=args.out)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
