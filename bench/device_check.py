"""The GPU check on a lent machine in one command: install the carried wheels that the image
lacks, build the native modules, run bench/gpu_check.py; each step's time is printed as it ends,
and the table, the JSON and the logs land in $OUT.

    python3 bench/device_check.py                        # on the lent machine (all of gpu_check's parts)
    python3 bench/device_check.py --parts rollout        # a retry of one part (any bench/gpu_check.py flag)
    python3 bench/device_check.py --device cpu --quick   # the dry run, on a CPU machine

First, on the CPU machine: `python bench/prepare_device.py` (fills the ignored `.whl/`). The
device tool's call: command `python3 bench/device_check.py`, carry `[".whl"]`, timeout_s 600
(docs/BENCHMARKS.md, "GPU"). Steps:
1. wheels: every `.whl/*.whl` whose distribution is not installed at that version goes into
   /tmp/lcmapf-site with `pip install --no-index --no-deps --target` (no network there);
2. build: when `mapf._native`, `expert._native` and `tokenizer._native` do not import, CMake
   builds them with the image's nanobind (no pip, no build isolation) and installs them next to
   their packages in this checkout (ignored by git);
3. check: bench/gpu_check.py with the remaining flags and `--out $OUT`.
Writes $OUT/device_check.log (everything printed), $OUT/device_check.json (each step's seconds
and exit code), and gpu_check's gpu_check.{json,txt} and <part>.log: 7 files, under the tool's
8. $OUT defaults to bench/results/device_check. The standard library alone runs here: it works
before anything is installed. Exit: gpu_check's, 1 when a step failed, 2 on bad arguments.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO

sys.path.insert(0, str(Path(__file__).parent))
import gpu_check  # noqa: E402  (its module level is the standard library: argument checks only)

REPO = Path(__file__).resolve().parents[1]
WHEELS = REPO / ".whl"
SITE = Path("/tmp/lcmapf-site")
NATIVE = ("mapf._native", "expert._native", "tokenizer._native")
BUILD_LIMIT_S = 120  # 35 s measured on 2 EPYC cores; with gpu_check's limits a call ends inside 10 minutes


class Step:
    """Prints and logs lines, and times the steps."""

    def __init__(self, log: IO[str]) -> None:
        self.log, self.times = log, []

    def say(self, line: str) -> None:
        print(line, flush=True)
        self.log.write(line + "\n")
        self.log.flush()

    def run(self, command: list[str], env: dict[str, str], timeout_s: float | None = None) -> int:
        """A command with its output streamed to the console and the log; its exit code (124
        past `timeout_s`)."""
        self.say("$ " + " ".join(command))
        process = subprocess.Popen(command, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True, bufsize=1)
        watchdog = threading.Timer(timeout_s, process.kill) if timeout_s is not None else None
        if watchdog is not None:
            watchdog.start()
        assert process.stdout is not None
        for line in process.stdout:
            self.say(line.rstrip("\n"))
        code = process.wait()
        if watchdog is not None:
            watchdog.cancel()
            if code == -signal.SIGKILL:
                self.say(f"killed after {timeout_s:.0f} s")
                return 124
        return code

    def done(self, name: str, started: float, code: int, note: str = "") -> None:
        seconds = time.monotonic() - started
        self.times.append({"step": name, "seconds": seconds, "exit_code": code, "note": note})
        self.say(f"[device_check] {name}: {'ok' if code == 0 else f'FAILED ({code})'} in {seconds:.0f} s"
                 + (f" ({note})" if note else ""))


def wheel_name_version(wheel: Path) -> tuple[str, str]:
    name, version = wheel.name.split("-")[:2]
    return name, version


def missing_wheels() -> list[Path]:
    """The carried wheels whose distribution is not installed at that version here."""
    missing = []
    for wheel in sorted(WHEELS.glob("*.whl")):
        name, version = wheel_name_version(wheel)
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            installed = None
        if installed != version:
            missing.append(wheel)
    return missing


def native_import_error(env: dict[str, str]) -> str | None:
    """None when the native modules import under `env`, else the last line of the error."""
    done = subprocess.run([sys.executable, "-c", "import " + ", ".join(NATIVE)], cwd=REPO, env=env,
                          capture_output=True, text=True)
    return None if done.returncode == 0 else (done.stderr.strip().splitlines() or ["?"])[-1]


def build(step: Step, env: dict[str, str]) -> int:
    """CMake configure, build and install (into this checkout's packages) with the image's nanobind."""
    found = subprocess.run([sys.executable, "-m", "nanobind", "--cmake_dir"], capture_output=True, text=True)
    if found.returncode != 0:
        step.say("nanobind is not installed: the native modules cannot be built here")
        return 1
    tag = f"device-py{sys.version_info.major}{sys.version_info.minor}"
    build_dir = REPO / "build" / tag
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    commands = [
        ["cmake", "-S", str(REPO), "-B", str(build_dir), *generator, "-DCMAKE_BUILD_TYPE=Release",
         f"-DPython_EXECUTABLE={sys.executable}", f"-Dnanobind_DIR={found.stdout.strip()}"],
        ["cmake", "--build", str(build_dir), "--parallel", str(os.cpu_count() or 1)],
        ["cmake", "--install", str(build_dir), "--prefix", str(REPO)],
    ]
    deadline = time.monotonic() + BUILD_LIMIT_S
    for command in commands:
        code = step.run(command, env, timeout_s=max(1.0, deadline - time.monotonic()))
        if code != 0:
            return code
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        checked = gpu_check.parse_args(argv)  # bad flags stop before minutes of setup
    except gpu_check.UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = Path(checked.out or os.environ.get("OUT") or REPO / "bench" / "results" / "device_check")
    if out.exists() and not out.is_dir():
        print(f"error: $OUT {out}: not a folder", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    if checked.out is None:
        argv = [*argv, "--out", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    started_all = time.monotonic()
    with open(out / "device_check.log", "w") as log:
        step = Step(log)
        source = (WHEELS / "SOURCE").read_text().strip() if (WHEELS / "SOURCE").is_file() else "unknown"
        step.say(f"[device_check] Python {sys.version.split()[0]} at {sys.executable}; source {source} "
                 f"(bench/prepare_device.py); out {out}")

        started = time.monotonic()
        wheels = missing_wheels()
        code, note = 0, "every carried distribution is installed" if WHEELS.is_dir() else "no .whl/ here"
        if wheels:
            code = step.run([sys.executable, "-m", "pip", "install", "--disable-pip-version-check", "-q", "--no-index",
                             "--no-deps", "--no-compile", "--no-cache-dir", "--upgrade", "--target", str(SITE),
                             *map(str, wheels)], env)
            note = f"{len(wheels)} into {SITE}"
        # The checkout's packages first (a lent machine has the project uninstalled), then the wheels.
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), str(SITE) if wheels else "",
                                                          env.get("PYTHONPATH", "")]))
        step.done("wheels", started, code, note)

        if code == 0:
            started = time.monotonic()
            problem = native_import_error(env)
            if problem is None:
                step.done("build", started, 0, "the native modules import: nothing to build")
            else:
                step.say(f"[device_check] build: {problem}")
                code = build(step, env)
                if code == 0 and (problem := native_import_error(env)) is not None:
                    step.say(f"[device_check] built, but: {problem}")
                    code = 1
                step.done("build", started, code)

        if code == 0:
            started = time.monotonic()
            code = step.run([sys.executable, "bench/gpu_check.py", *argv], env)
            step.done("check", started, code, f"table in {out}/gpu_check.txt")

        total = time.monotonic() - started_all
        step.say(f"[device_check] total {total:.0f} s")
    (out / "device_check.json").write_text(json.dumps({"python": sys.version.split()[0], "source": source,
                                                       "steps": step.times,
                                                       "total_s": total, "exit_code": code}, indent=1) + "\n")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
