"""Closed-loop episodes of a trained policy per CPU-second: eager against torch.compile, fp32
and bf16 (what `training evaluate`, `pipeline relabel` and the DAgger selection spend their time on).

Each variant plays the same held-out episodes (generated maps, the same seeds), in a fresh
process so that its compile warm-up is measured as a user meets it (torch's on-disk kernel
cache as this machine has it). Reported per variant: the warm-up (the first episode's extra
seconds over the median one), seconds per episode and per step after it, the policy's share of
a step, and the success rate (the variants should agree up to the sampling noise that float
rounding can flip).

    python bench/policy_episodes.py                        # the packaged policy, 24 agents
    python bench/policy_episodes.py --checkpoint run.ckpt --agents 48 --episodes 16

Prints a table and writes bench/results/policy_episodes.json (machine, date, commit).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

VARIANTS = {"eager fp32": (False, False), "compiled fp32": (True, False),
            "eager bf16": (False, True), "compiled bf16": (True, True)}


def play(args: argparse.Namespace, compile: bool, bf16: bool) -> dict:
    """This variant's episodes, in this process."""
    import torch

    from evaluation.episode import run_episode
    from evaluation.held_out import held_out_instances
    from training.policy import ModelPolicy, Policy

    torch.set_num_threads(args.threads)
    tic = time.process_time()
    policy = ModelPolicy(Policy.load(args.checkpoint, bf16=bf16, compile=compile), sample=True)
    load_cpu_s = time.process_time() - tic
    instances = [instance for map_type in args.map_types.split(",")
                 for instance in held_out_instances(map_type, count=args.episodes, agents=args.agents, seed=args.seed,
                                                    max_episode_steps=args.max_steps)]
    episodes = []
    for i, instance in enumerate(instances):
        tic = time.process_time()
        episode = run_episode(policy, instance, seed=args.seed + i)
        episodes.append({"cpu_s": time.process_time() - tic, "decision_s": episode.decision_time,
                         "runtime_s": episode.runtime, "steps": int(episode.metrics["ep_length"]),
                         "solved": float(episode.metrics["CSR"])})
    return {"load_cpu_s": load_cpu_s, "episodes": episodes}


def summary(name: str, played: dict) -> dict:
    episodes = played["episodes"]
    later = episodes[1:]
    per_step = [e["cpu_s"] / max(e["steps"], 1) for e in later]
    median_step = statistics.median(per_step)
    first = episodes[0]
    return {
        "variant": name,
        "warm_up_cpu_s": first["cpu_s"] - median_step * max(first["steps"], 1),
        "cpu_s_per_episode": sum(e["cpu_s"] for e in later) / len(later),
        "ms_per_step": 1000 * median_step,
        "policy_share": sum(e["decision_s"] for e in later) / sum(e["runtime_s"] for e in later),
        "success_rate": sum(e["solved"] for e in episodes) / len(episodes),
        "episodes": len(episodes),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", default="pretrained", help="a checkpoint, or pretrained (default)")
    parser.add_argument("--map-types", default="random,mazes")
    parser.add_argument("--agents", type=int, default=24)
    parser.add_argument("--episodes", type=int, default=8, help="per map type (default 8)")
    parser.add_argument("--max-steps", type=int, default=128)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma list of " + ", ".join(VARIANTS))
    parser.add_argument("--variant", help=argparse.SUPPRESS)  # one variant, in a child process
    args = parser.parse_args()
    if args.variant is not None:
        print(json.dumps(play(args, *VARIANTS[args.variant])))
        return
    names = [name.strip() for name in args.variants.split(",")]
    unknown = [name for name in names if name not in VARIANTS]
    if unknown:
        parser.exit(2, f"unknown variant {unknown[0]!r} (choose from {', '.join(VARIANTS)})\n")
    info = benchlib.machine()
    rows = []
    for name in names:
        child = [sys.executable, __file__, "--variant", name] + [
            f"--{key.replace('_', '-')}={value}" for key, value in vars(args).items() if key not in ("variant", "variants")]
        output = subprocess.run(child, capture_output=True, text=True, check=True).stdout
        rows.append(summary(name, json.loads(output.strip().splitlines()[-1])))
        print(f"{name}: done", file=sys.stderr)
    base = rows[0]["ms_per_step"]
    header = "| variant | warm-up CPU-s | CPU-s per episode | ms per step | vs first | policy share (tokenizer + network) | success |"
    print(f"{benchlib.machine_text(info)}, load {info['load_average_1min']:.1f}; {args.checkpoint}, {args.agents} agents, "
          f"{rows[0]['episodes']} episodes of {args.map_types} per variant, {args.threads} thread(s)")
    print(header)
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['variant']} | {r['warm_up_cpu_s']:.1f} | {r['cpu_s_per_episode']:.2f} | {r['ms_per_step']:.1f} | "
              f"{base / r['ms_per_step']:.2f}x | {r['policy_share']:.0%} | {r['success_rate']:.2f} |")
    path = benchlib.write_results("policy_episodes", {"settings": {k: v for k, v in vars(args).items() if k != "variant"},
                                                      "rows": rows}, info=info)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
