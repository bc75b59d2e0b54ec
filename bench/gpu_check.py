"""The GPU run in one command: issue 13's table on one card, in under 8 minutes.

    python bench/gpu_check.py                         # a machine with a CUDA GPU
    python bench/gpu_check.py --device cpu --quick    # the dry run: the same parts and code, tiny sizes
    python bench/device_check.py                      # a lent machine: carried wheels, the build, then this

Parts, each in its own process with its own time limit; a row is printed as each ends:
1. train: the paper model's training throughput (`configs/train/lcmapf-3m.yaml`, `bench/train.py`)
   in fp32 and bf16-mixed, eager and torch.compile: rows/s over whole optimizer steps, MFU
   against the card's matmul peak measured in the run, peak memory;
2. rollout: a closed-loop step's model part at 1,000 and 5,000 agents on 256 x 256 maps
   (`bench/rollout.py`; the paper: 0.12 s and 0.65 s per whole step), bf16 where native;
3. evaluate: `training evaluate --device cuda --workers 1` (in this process: no Ray) on a few
   episodes of a random-weight paper model; `--workers 2` adds the Ray actors' GPU share.

bf16 runs only where the device has it natively (training.precision: on a CPU without AMX or
AVX512-BF16 a bf16 matmul is ~57x slower than fp32); the rows left out say why. `--quick` uses
the quick model, a few agents and 1-2 steps: it checks the plumbing, not the card; on a CPU it
also compiles with the aot_eager backend (the graph capture of torch.compile, forward and
backward, without inductor's C++ build, which took 435 s for the quick model on a loaded 2-core
EPYC) and runs every part on one torch thread (two OpenMP threads on a loaded 2-core machine
ran 16x slower). `--parts` reruns some parts only (a retry inside a lent machine's minutes).

Writes bench/results/gpu_check.json (machine with CPU flags, GPU, torch, date, commit, every
part's command, exit code and time, the parts' own rows) after each part; with `--out DIR` also
DIR/gpu_check.json, the table DIR/gpu_check.txt and each part's whole output DIR/<part>.log.
Record the table with the card's name in docs/BENCHMARKS.md. Exit 1 when a part failed (its exit
code, a training variant's error, or fewer episodes than asked for: the table's FAILED lines),
2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# benchlib (and through it the project) is imported where it is used: bench/device_check.py
# checks these arguments with the standard library alone, before the project is built.
sys.path.insert(0, str(Path(__file__).parent))

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
PARTS = ("train", "rollout", "evaluate")
# Seconds per part: 7.5 minutes at most on one GPU (train: two cold compiles of the paper model),
# so with device_check's build (2 minutes at most) a lent machine's call ends inside its 10. A
# dry run on a loaded CPU gets more room: its figures do not matter.
LIMITS = {"train": 300, "rollout": 60, "evaluate": 90}
QUICK_CPU_LIMITS = {"train": 600, "rollout": 300, "evaluate": 300}
H100_TARGET_ROWS_PER_S = 40_000  # issue 13: the paper model on one H100
PAPER_STEP_S = {1000: 0.12, 5000: 0.65}  # LC-MAPF's whole closed-loop step on one GPU
EVAL_EPISODES = {False: 4, True: 1}  # evaluate's episodes (instances of one agent count), by --quick


class UsageError(ValueError):
    """A bad argument: one line, exit 2."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cuda", choices=("cuda", "cpu"))
    parser.add_argument("--quick", action="store_true", help="tiny sizes: check the plumbing, not the card")
    parser.add_argument("--parts", default=",".join(PARTS), help=f"comma list of {', '.join(PARTS)} (default all)")
    parser.add_argument("--workers", default="1", help="evaluate's workers (default 1: in this process, no Ray; "
                                                      "2 or more: Ray actors, each with its GPU share)")
    parser.add_argument("--out", help="also write the table, the JSON and each part's output here")
    args = parser.parse_args(argv)
    parts = [part for part in args.parts.split(",") if part]
    unknown = [part for part in parts if part not in PARTS]
    if unknown or not parts:
        raise UsageError(f"--parts: unknown part {unknown[0]!r} (expected {', '.join(PARTS)})" if unknown
                         else "--parts: name at least one part")
    args.parts = [part for part in PARTS if part in parts]
    if not args.workers.isdigit() or int(args.workers) < 1:
        raise UsageError(f"--workers: expected a positive integer, got {args.workers!r}")
    args.workers = int(args.workers)
    if args.workers > 1 and "evaluate" in args.parts and not module_available("ray"):
        raise UsageError(f"--workers {args.workers}: Ray is not installed here; --workers 1 plays in this process")
    if args.out is not None:
        args.out = Path(args.out)
        if args.out.exists() and not args.out.is_dir():
            raise UsageError(f"--out {args.out}: not a folder")
    return args


def module_available(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


def machine(device: str) -> dict[str, Any]:
    """benchlib's machine (CPU model, family, flags, cores, load) plus Python, torch, CUDA and the GPU."""
    import benchlib
    import torch

    info = benchlib.machine()
    info.update(python=platform.python_version(), torch=torch.__version__, cuda=torch.version.cuda)
    if device == "cuda":
        info["gpu"] = torch.cuda.get_device_name()
        info["gpu_memory_bytes"] = torch.cuda.get_device_properties(0).total_memory
    return info


def paper_checkpoint(path: Path, config: str | None = None) -> Path:
    """A random-weight model saved as a policy checkpoint: the paper's, or `config`'s network
    (the step cost does not depend on the weights)."""
    from training.config import ModelConfig, load_settings
    from training.model import LCMAPF
    from training.policy import Policy

    model = ModelConfig() if config is None else load_settings(config).model
    Policy(LCMAPF(model)).save(path)
    return path


def plan(args: argparse.Namespace, scratch: Path, bf16: bool) -> dict[str, list[str]]:
    """Each part's command. Everything runs through this interpreter (`-m`, never a console
    script by its bare name: a lent machine has none on its PATH)."""
    python = sys.executable
    precisions = "32-true,bf16-mixed" if bf16 else "32-true"
    train = [python, "bench/train.py", "--device", args.device, "--precisions", precisions]
    rollout = [python, "bench/rollout.py", "--device", args.device] + (["--bf16"] if bf16 else [])
    evaluate = [python, "-m", "training.cli", "evaluate", "--device", args.device, "--workers", str(args.workers),
                "--suite", "random", "--reference", "none", "--no-plots", "--sample", "--out", str(scratch / "eval")]
    if args.quick:
        train += ["--config", "configs/train/quick.yaml", "--samples", "1", "--agents", "8", "--steps", "1",
                  "--warmup", "1", "--accumulate", "2", "--peak-size", "512"]
        if args.device == "cpu":
            train += ["--compile-backend", "aot_eager"]
        rollout += ["--agents", "8", "--size", "32", "--steps", "2", "--model-steps", "1"]  # paper model, 8 agents
        evaluate += ["--checkpoint", str(paper_checkpoint(scratch / "quick.ckpt", "configs/train/quick.yaml")),
                     "--agents", "8", "--max-instances", str(EVAL_EPISODES[True])]
    else:
        train += ["--config", "configs/train/lcmapf-3m.yaml"]
        rollout += ["--model-steps", "5"]  # 1,000 and 5,000 agents (the script's default)
        evaluate += ["--checkpoint", str(paper_checkpoint(scratch / "paper.ckpt")), "--agents", "16",
                     "--max-instances", str(EVAL_EPISODES[False])]
    # The large-scale experiment's first row (one 256 x 256 map, 1,000 agents, a step cap; issue
    # 30 item 4) becomes a part here once the fidelity issue has its command: add its name to
    # PARTS and LIMITS, its command to this dict and its row to `table`.
    return {"train": train, "rollout": rollout, "evaluate": evaluate}


def run_part(name: str, command: list[str], limit_s: float, env: dict[str, str], log: Path | None) -> dict:
    """One part in a subprocess: exit code, wall time, and its whole output (to `log`). A part
    past its limit is killed with its own children (bench/train.py runs each variant in one,
    which would otherwise hold the GPU through the next part)."""
    print(f"[gpu_check] {name}: {' '.join(command)}", flush=True)
    started = time.monotonic()
    process = subprocess.Popen(command, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, start_new_session=True)
    try:
        output, _ = process.communicate(timeout=limit_s)
        code = process.returncode
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        output, _ = process.communicate()
        code, output = 124, output + f"\ntimed out after {limit_s:.0f} s\n"
    wall = time.monotonic() - started
    if log is not None:
        log.write_text(output)
    print(f"[gpu_check] {name}: exit {code} in {wall:.0f} s (limit {limit_s:.0f} s)", flush=True)
    if code != 0:
        print("\n".join(output.strip().splitlines()[-8:]), flush=True)
    return {"part": name, "command": command, "exit_code": code, "wall_s": wall, "limit_s": limit_s,
            "started_unix": time.time() - wall}


def problems(report: dict) -> list[str]:
    """What failed: a part's exit code, a training variant's error, episodes that did not play."""
    found = [f"{part['part']}: exit {part['exit_code']}" for part in report["parts"] if part["exit_code"] != 0]
    found += [f"train {row['precision']} {'compiled' if row['compile'] else 'eager'}: {row['error']}"
              for row in (report.get("train") or {}).get("results", []) if "error" in row]
    if "evaluate" in report and len(report["evaluate"]["episodes"]) < EVAL_EPISODES[report["quick"]]:
        found.append(f"evaluate: {len(report['evaluate']['episodes'])} of {EVAL_EPISODES[report['quick']]} "
                     f"episodes played")
    return found


def fresh_json(name: str, since: float) -> dict:
    """bench/results/<name>.json if the part just wrote it (an older one is another run's)."""
    path = RESULTS / f"{name}.json"
    if path.is_file() and path.stat().st_mtime >= since:
        return json.loads(path.read_text())
    return {}


def episodes_of(folder: Path) -> list[dict]:
    path = folder / "episodes.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def table(report: dict) -> str:
    """Issue 13's table from the report's parts (those that ran)."""
    import benchlib

    lines = []
    train, bf16_note = report.get("train"), report["bf16_note"]
    if train is not None:
        lines.append(f"{'training, ' + train.get('config', '?'):<40} {'rows/s':>10} {'MFU':>7} {'peak MiB':>9} "
                     f"{'warm-up s':>9}")
        measured = {(r["precision"], r["compile"]): r for r in train.get("results", [])}
        for precision in ("32-true", "bf16-mixed"):
            for compiled in (False, True):
                name = f"  {precision} {'compiled' if compiled else 'eager'}"
                row = measured.get((precision, compiled))
                if row is None:
                    left_out = precision == "bf16-mixed" and not report["bf16"]
                    lines.append(f"{name:<40} {'left out: ' + bf16_note if left_out else 'not measured'}")
                elif "error" in row:
                    lines.append(f"{name:<40} failed: {row['error']}")
                else:
                    lines.append(f"{name:<40} {row['rows_per_s']:>10,.0f} {row['mfu']:>7.1%} "
                                 f"{row['peak_memory_bytes'] / 2**20:>9,.0f} {row['warmup_s']:>9.0f}")
        best = max((r["rows_per_s"] for r in measured.values() if "rows_per_s" in r), default=0.0)
        if report["device"] == "cuda" and not report["quick"]:
            lines.append(f"  best vs issue 13's {H100_TARGET_ROWS_PER_S:,} rows/s on one H100: "
                         f"{benchlib.against_target(best, H100_TARGET_ROWS_PER_S)}")
    rollout = report.get("rollout")
    if rollout is not None:
        lines.append("")
        lines.append(f"{'rollout, model on ' + str(rollout.get('model_device', '?')) + (' bf16' if rollout.get('bf16') else ' fp32'):<40} "
                     f"{'model s':>10} {'step s':>9} {'paper s':>9}")
        for row in rollout.get("rows", []):
            paper = PAPER_STEP_S.get(row["agents"])
            lines.append(f"  {str(row['agents']) + ' agents, ' + row['map']:<38} {row['model_s']:>10.4f} "
                         f"{row['step_s']:>9.4f} {paper if paper else '-':>9}")
    # The large-scale experiment's row goes here (see `plan`).
    evaluate = report.get("evaluate")
    if evaluate is not None:
        episodes = evaluate["episodes"]
        lines.append("")
        lines.append(f"evaluate, {evaluate['workers']} worker(s): {len(episodes)} episodes"
                     + (f", {sum(e['runtime'] for e in episodes) / len(episodes):.2f} s each "
                        f"({sum(e['decision_time'] for e in episodes) / max(sum(e['runtime'] for e in episodes), 1e-9):.0%} "
                        f"in the policy)" if episodes else ""))
    lines.append("")
    lines += [f"FAILED {problem}" for problem in problems(report)]
    lines.append(f"{'part':<10} {'exit':>4} {'wall s':>7} {'limit s':>8}")
    for part in report["parts"]:
        lines.append(f"{part['part']:<10} {part['exit_code']:>4} {part['wall_s']:>7.0f} {part['limit_s']:>8.0f}")
    info = report["machine"]
    gpu = f"; {info['gpu']}" if "gpu" in info else ""
    lines.append(f"{benchlib.machine_text(info)}{gpu}; torch {info['torch']}, Python {info['python']}; "
                 f"{report['device']}{' --quick' if report['quick'] else ''}; {report['date']}")
    return "\n".join(lines)


def write(report: dict, out: Path | None) -> Path:
    """The report as bench/results/gpu_check.json (and in `out`); write_results adds the machine and date."""
    import benchlib

    payload = {key: value for key, value in report.items() if key not in ("machine", "date")}
    path = benchlib.write_results("gpu_check", payload, info=report["machine"])
    if out is not None:
        benchlib.write_results("gpu_check", payload, info=report["machine"], out=out / "gpu_check.json")
    return path


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
        import torch

        if args.device == "cuda" and not torch.cuda.is_available():
            raise UsageError("--device cuda: torch sees no CUDA device (the dry run: --device cpu --quick)")
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    from training.precision import native_bf16

    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    bf16, why = native_bf16(args.device)
    print(f"[gpu_check] bf16 {'measured' if bf16 else 'left out'}: {why}", flush=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}  # a part killed at its limit keeps the rows it printed
    if args.device == "cpu":
        env["OMP_NUM_THREADS"] = "1"  # no OpenMP threads contending for a shared CPU's cores
    limits = QUICK_CPU_LIMITS if args.quick and args.device == "cpu" else LIMITS
    report: dict[str, Any] = {"device": args.device, "quick": args.quick, "bf16": bf16, "bf16_note": why,
                              "machine": machine(args.device), "parts": []}
    report["date"] = report["machine"]["date"]
    with tempfile.TemporaryDirectory() as scratch:
        commands = plan(args, Path(scratch), bf16)
        for name in args.parts:
            started = time.time()
            part = run_part(name, commands[name], limits[name], env, args.out / f"{name}.log" if args.out else None)
            report["parts"].append(part)
            if name == "evaluate":
                report["evaluate"] = {"workers": args.workers, "episodes": episodes_of(Path(scratch) / "eval")}
            else:
                report[name] = fresh_json(name, started)
            text = table(report)
            path = write(report, args.out)
            if args.out is not None:
                (args.out / "gpu_check.txt").write_text(text + "\n")
    print()
    print(text)
    print(f"wrote {path.relative_to(REPO)}" + (f" and {args.out}/gpu_check.{{json,txt}}" if args.out else ""))
    return 1 if problems(report) else 0


if __name__ == "__main__":
    raise SystemExit(main())
