"""Training throughput of LC-MAPF as a fraction of the hardware: agent rows per second over whole
optimizer steps (the data path, forward + backward of `--accumulate` micro-batches, gradient
clipping and the AdamW step), model FLOPs utilisation and peak memory, for fp32 / bf16-mixed,
eager / torch.compile.

    python bench/train.py [--device cpu|cuda] [--config configs/train/lcmapf-3m.yaml]
                          [--samples N] [--agents 32] [--steps 2] [--accumulate 4]
                          [--precisions 32-true,bf16-mixed] [--peak-size N] [--compile-backend inductor]
    python bench/train.py --curve runs/quick/version_0    # validation accuracy vs wall time

The data path is the collate of real tokenizer samples (random 20x20-ish maps, `--agents`
agents each: `storage.collate`, what the loader's workers run) and the transfer to the device
(pinned, non-blocking on a GPU, as the DataModule does); reading shards is not included. Model
FLOPs per agent row come from the config (`LCMAPF.flops_per_row`); MFU divides the achieved
model FLOP/s by the peak of a large matmul (4096^2 on CPU, 8192^2 on a GPU: `--peak-size`) of the
variant's dtype, measured in this run with the same threads. `--precisions` picks the dtypes: a
dry run on a CPU without native bf16 leaves bf16 out (its 4096^2 matmul alone takes minutes
there). Each variant runs in its own process (clean peak memory) with an empty compile cache,
so its warm-up shows a run's first compile. Prints a table and writes bench/results/train.json
(machine, date, commit).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

REPO = benchlib.ROOT
VARIANTS = [("32-true", False), ("bf16-mixed", False), ("32-true", True), ("bf16-mixed", True)]


def machine(device: str) -> dict:
    """benchlib's machine, plus the GPU's name when the model runs on one."""
    info = benchlib.machine()
    if device == "cuda":
        import torch

        info["gpu"] = torch.cuda.get_device_name()
    return info


def machine_text(info: dict) -> str:
    return benchlib.machine_text(info) + (f"; {info['gpu']}" if "gpu" in info else "")


def synchronize(device: str) -> None:
    import torch

    if device == "cuda":
        torch.cuda.synchronize()


def matmul_peak(device: str, precisions: list[str], size: int) -> dict[str, float]:
    """FLOP/s of a large square matmul (best of 3) in fp32 (no TF32) and bf16, for `precisions`."""
    import torch

    torch.backends.cuda.matmul.allow_tf32 = False
    peaks = {}
    dtypes = {"32-true": torch.float32, "bf16-mixed": torch.bfloat16}
    for name, dtype in ((name, dtypes[name]) for name in precisions):
        a, b = (torch.randn(size, size, dtype=dtype, device=device) for _ in range(2))
        out = torch.empty_like(a)
        torch.mm(a, b, out=out)  # warm-up, and the output's pages are touched
        times = []
        for _ in range(3):
            synchronize(device)
            started = time.perf_counter()
            torch.mm(a, b, out=out)
            synchronize(device)
            times.append(time.perf_counter() - started)
        peaks[name] = 2 * size**3 / min(times)
    return peaks


def make_samples(count: int, agents: int, seed: int) -> list[dict]:
    """`count` timesteps of fresh random instances, tokenized, as storage's readers yield them."""
    import numpy as np

    import mapf
    import tokenizer

    rng = np.random.default_rng(seed)
    samples = []
    for index in range(count):
        grid = mapf.generate_map("random", seed + index)
        starts, goals = mapf.sample_instance(grid, agents, seed + index)
        history = rng.integers(-1, 5, size=(agents, 5)).astype(np.int8)
        obs, adj = tokenizer.tokenize(grid, starts, goals, history)
        samples.append({"obs": obs, "adj": adj, "action": rng.integers(0, 5, agents).astype(np.uint8)})
    return samples


def measure(args: argparse.Namespace) -> dict:
    """One variant in this process: `--steps` timed optimizer steps after `--warmup` ones."""
    import torch
    import torch.nn.functional as F

    from storage import collate
    from training.config import load_settings
    from training.model import LCMAPF
    from training.module import parameter_groups

    device = torch.device(args.device)
    torch.manual_seed(0)
    model = LCMAPF(load_settings(args.config).model).to(device)
    if args.compile:
        model.compile(dynamic=True, backend=args.compile_backend)  # as training.module does with trainer.compile
    optimizer = torch.optim.AdamW(parameter_groups(model, 0.1), lr=1e-4, betas=(0.9, 0.95),
                                  fused=device.type == "cuda")
    # Two micro-batches' worth of distinct samples, used in turn.
    samples = make_samples(2 * args.samples, args.agents, seed=0)
    bf16 = args.precision == "bf16-mixed"
    spent = {"data": 0.0, "model": 0.0, "optimizer": 0.0}
    rows = 0

    def timed(phase: str, started: float) -> float:
        synchronize(args.device)
        now = time.perf_counter()
        spent[phase] += now - started
        return now

    def optimizer_step(micro_steps: int) -> None:
        nonlocal rows
        started = time.perf_counter()
        for index in range(micro_steps):
            first = index % 2 * args.samples
            batch = collate(samples[first : first + args.samples])
            if device.type == "cuda":
                batch = {key: value.pin_memory() for key, value in batch.items()}
            batch = {key: value.to(device, non_blocking=True) for key, value in batch.items()}
            started = timed("data", started)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                logits = model(batch["obs"], batch["adj"])
            loss = F.cross_entropy(logits.float(), batch["action"])
            (loss / micro_steps).backward()
            rows += len(batch["action"])
            started = timed("model", started)
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        timed("optimizer", started)

    started = time.perf_counter()
    for _ in range(args.warmup):  # includes compilation
        optimizer_step(args.accumulate)
    warmup_s = time.perf_counter() - started
    gc.collect()  # of what compiling left, rather than in the timed steps
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    spent = dict.fromkeys(spent, 0.0)
    rows = 0
    started, cpu_started = time.perf_counter(), time.process_time()
    for _ in range(args.steps):
        optimizer_step(args.accumulate)
    elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    micro_steps = args.steps * args.accumulate
    peak = (torch.cuda.max_memory_allocated() if device.type == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
    return {"precision": args.precision, "compile": args.compile, "rows_per_micro_step": rows / micro_steps,
            "samples_per_micro_step": args.samples, "accumulate": args.accumulate, "optimizer_steps": args.steps,
            "rows_per_s": rows / elapsed, "rows_per_cpu_s": rows / cpu,
            "data_s_per_micro_step": spent["data"] / micro_steps,
            "model_s_per_micro_step": spent["model"] / micro_steps,
            "optimizer_s_per_step": spent["optimizer"] / args.steps,
            "flops_per_row": model.flops_per_row(), "parameters": model.num_parameters(),
            "warmup_s": warmup_s, "peak_memory_bytes": int(peak),
            "peak_memory_kind": "cuda allocated" if device.type == "cuda" else "process RSS",
            "torch_threads": torch.get_num_threads()}


def run_variants(args: argparse.Namespace) -> None:
    import torch

    peaks = matmul_peak(args.device, args.precisions, args.peak_size)
    print(f"matmul peak ({torch.get_num_threads()} threads): "
          + ", ".join(f"{name} {value / 1e9:,.0f} GFLOP/s" for name, value in peaks.items()))
    results, info = [], machine(args.device)
    for precision, compiled in (v for v in VARIANTS if v[0] in args.precisions):
        command = [sys.executable, __file__, "--one", "--device", args.device, "--config", args.config,
                   "--samples", str(args.samples), "--agents", str(args.agents), "--steps", str(args.steps),
                   "--warmup", str(args.warmup), "--accumulate", str(args.accumulate), "--precision", precision,
                   "--compile-backend", args.compile_backend]
        if compiled:
            command.append("--compile")
        with tempfile.TemporaryDirectory() as cache:  # a cold compile, as a run's first
            done = subprocess.run(command, capture_output=True, text=True, cwd=REPO,
                                  env={**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache})
        if done.returncode != 0:
            tail = done.stderr.strip().splitlines() or ["?"]
            print("\n".join(tail[-30:]), flush=True)  # the whole traceback's end: a GPU's first try must say why
            results.append({"precision": precision, "compile": compiled, "error": tail[-1]})
        else:
            result = json.loads(done.stdout.strip().splitlines()[-1])
            result["model_flops_per_s"] = result["flops_per_row"] * result["rows_per_s"]
            result["peak_flops_per_s"] = peaks[precision]
            result["mfu"] = result["model_flops_per_s"] / peaks[precision]
            results.append(result)
        print_row(results[-1])
        # After every variant: a run stopped at its time limit keeps the rows it has.
        out = benchlib.write_results("train", {"device": args.device, "config": args.config,
                                               "compile_backend": args.compile_backend,
                                               "agents_per_sample": args.agents, "matmul_peak_flops_per_s": peaks,
                                               "results": results}, info=info)
    print(f"\n{machine_text(info)} ({args.device}); wrote {out.relative_to(REPO)}")


def print_row(result: dict) -> None:
    name = f"{result['precision']:<11} {'compiled' if result['compile'] else 'eager':<9}"
    if "error" in result:
        print(f"{name} failed: {result['error']}")
        return
    print(f"{name} {result['rows_per_micro_step']:>6.0f} rows x {result['accumulate']}  "
          f"{result['rows_per_s']:>9.1f} rows/s  {result['rows_per_cpu_s']:>8.1f} rows/CPU-s  "
          f"MFU {result['mfu']:>6.1%}  data {result['data_s_per_micro_step'] * 1e3:>6.1f} ms  "
          f"model {result['model_s_per_micro_step'] * 1e3:>8.1f} ms  optimizer {result['optimizer_s_per_step'] * 1e3:>6.1f} ms  "
          f"warm-up {result['warmup_s']:>5.0f} s  peak {result['peak_memory_bytes'] / 2**20:>6.0f} MiB "
          f"({result['peak_memory_kind']})")


def learning_curve(version_dir: str) -> None:
    """Validation accuracy (overall, on wait rows, mean over the four moves) and loss against
    wall time since the run's first event."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(version_dir)
    events.Reload()
    start = min(event.wall_time for tag in events.Tags()["scalars"] for event in events.Scalars(tag)[:1])
    series = {tag: {e.step: e for e in events.Scalars(f"val/{tag}")}
              for tag in ("accuracy", "loss", "accuracy_wait", "accuracy_up", "accuracy_down", "accuracy_left",
                          "accuracy_right")}
    rows = []
    for step, accuracy in sorted(series["accuracy"].items()):
        moves = [series[f"accuracy_{name}"][step].value for name in ("up", "down", "left", "right")]
        rows.append({"step": step, "wall_s": accuracy.wall_time - start, "val_accuracy": accuracy.value,
                     "val_accuracy_wait": series["accuracy_wait"][step].value,
                     "val_accuracy_moves": sum(moves) / 4, "val_loss": series["loss"][step].value})
    print(f"{'step':>6} {'wall s':>8} {'val acc':>8} {'wait':>6} {'moves':>6} {'val loss':>9}")
    for row in rows:
        print(f"{row['step']:>6} {row['wall_s']:>8.0f} {row['val_accuracy']:>8.3f} {row['val_accuracy_wait']:>6.3f} "
              f"{row['val_accuracy_moves']:>6.3f} {row['val_loss']:>9.3f}")
    out = benchlib.write_results("train_curve", {"run": version_dir, "points": rows})
    print(f"wrote {out.relative_to(REPO)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--config", default="configs/train/lcmapf-3m.yaml")
    parser.add_argument("--samples", type=int, help="samples per micro-batch (default: 32 on cuda, 2 on cpu)")
    parser.add_argument("--agents", type=int, default=32)
    parser.add_argument("--steps", type=int, default=2, help="timed optimizer steps")
    parser.add_argument("--warmup", type=int, default=1, help="untimed optimizer steps first (compilation)")
    parser.add_argument("--accumulate", type=int, help="micro-batches per optimizer step (default: 16 on cuda, "
                        "4 on cpu)")
    parser.add_argument("--precision", default="32-true", choices=("32-true", "bf16-mixed"))
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--precisions", default="32-true,bf16-mixed",
                        help="comma list of the precisions to measure, each eager and compiled (default both)")
    parser.add_argument("--peak-size", type=int, help="side of the peak's square matmul (default 8192 on cuda, "
                        "4096 on cpu)")
    parser.add_argument("--compile-backend", default="inductor",
                        help="torch.compile backend of the compiled variants (aot_eager: the graph capture "
                             "without inductor's code generation, for a dry run)")
    parser.add_argument("--one", action="store_true", help="measure one variant in this process (internal)")
    parser.add_argument("--curve", metavar="VERSION_DIR", help="print a run's validation curve instead")
    args = parser.parse_args()
    on_cuda = args.device == "cuda"
    args.samples = args.samples or (32 if on_cuda else 2)
    args.accumulate = args.accumulate or (16 if on_cuda else 4)
    args.peak_size = args.peak_size or (8192 if on_cuda else 4096)
    args.precisions = args.precisions.split(",")
    unknown = sorted(set(args.precisions) - {precision for precision, _ in VARIANTS})
    if unknown or args.peak_size < 1:
        parser.error(f"--precisions: unknown {', '.join(unknown)} (32-true, bf16-mixed)" if unknown
                     else "--peak-size must be at least 1")
    if not args.curve:
        import torch

        if args.compile_backend not in torch.compiler.list_backends(exclude_tags=()):
            parser.error(f"--compile-backend: unknown {args.compile_backend!r}")
    if args.curve:
        learning_curve(args.curve)
    elif args.one:
        print(json.dumps(measure(args)))
    else:
        run_variants(args)


if __name__ == "__main__":
    main()
