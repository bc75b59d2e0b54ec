"""Start-up time of the commands: `--help` and a usage error, against issue 28's 0.5 s.

    python bench/startup.py [--repeats 5]

Each command runs `repeats` times in a fresh interpreter (`python -m <module> ...`, what the
console scripts run); the table gives the best wall time (the least disturbed by other load
on a shared machine), the median, and the verdict of the best against 0.5 s. Prints a table
and writes bench/results/startup.json (machine, date, commit).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import benchlib  # noqa: E402

TARGET_S = 0.5
COMMANDS = {
    "pipeline generate --help": ["pipeline.cli", "generate", "--help"],
    "pipeline dagger --help": ["pipeline.cli", "dagger", "--help"],
    "pipeline generate --maps nonsense (usage error)": ["pipeline.cli", "generate", "--maps", "nonsense"],
    "training fit --help": ["training.cli", "fit", "--help"],
    "training fit (usage error)": ["training.cli", "fit"],
    "training evaluate --help": ["training.cli", "evaluate", "--help"],
    "training evaluate --comm-rounds 0 (usage error)": ["training.cli", "evaluate", "--policy", "greedy",
                                                        "--comm-rounds", "0"],
    "training scale --help": ["training.cli", "scale", "--help"],
    "training scale --size 3 (usage error)": ["training.cli", "scale", "--size", "3"],
}


def wall_times(arguments: list[str], repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", *arguments], capture_output=True, text=True)
        times.append(time.perf_counter() - begin)
        if done.returncode not in (0, 2):
            raise SystemExit(f"{' '.join(arguments)} exited {done.returncode}: {done.stderr.strip()[-300:]}")
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.repeats < 1:
        print("error: --repeats must be at least 1", file=sys.stderr)
        return 2
    info = benchlib.machine()
    print(f"{benchlib.machine_text(info)}, load {info['load_average_1min']:.1f}")
    print(f"| command | best s | median s | against {TARGET_S} s |\n|---|---:|---:|---|")
    rows = []
    for name, arguments in COMMANDS.items():
        times = wall_times(arguments, args.repeats)
        best, median = min(times), statistics.median(times)
        verdict = benchlib.against_target(best, TARGET_S, at_least=False)
        rows.append({"command": name, "best_s": best, "median_s": median, "times_s": times, "verdict": verdict})
        print(f"| `{name}` | {best:.2f} | {median:.2f} | {verdict} |", flush=True)
    print(f"wrote {benchlib.write_results('startup', {'target_s': TARGET_S, 'rows': rows}, info=info)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
