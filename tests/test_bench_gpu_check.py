"""The GPU check and its preparation (issue 30): the dry run of bench/device_check.py passes on a
CPU without Ray and prints every part's row; bad arguments end with one line and exit 2; the
carried wheel set is the closure of what the lent image lacks; the size check counts what a call
sends; the table says why a row is left out."""

from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "bench"
sys.path.insert(0, str(BENCH))
import device_check  # noqa: E402
import gpu_check  # noqa: E402
import prepare_device  # noqa: E402

# What the device tool brings back from $OUT: at most 8 files, named in letters, digits, '.', '_', '-'.
RETURNABLE = re.compile(r"^[A-Za-z0-9._-]+$")


@pytest.mark.heavy
def test_the_dry_run_passes_without_ray_and_prints_every_row(tmp_path, no_ray_env):
    out = tmp_path / "out"
    env = {**no_ray_env, "OUT": str(out)}
    done = subprocess.run([sys.executable, str(BENCH / "device_check.py"), "--device", "cpu", "--quick"], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
    for step in ("wheels", "build", "check"):
        assert re.search(rf"\[device_check\] {step}: ok in \d+ s", done.stdout), step
    for part in gpu_check.PARTS:
        assert re.search(rf"\[gpu_check\] {part}: exit 0 in \d+ s", done.stdout), part
    table = (out / "gpu_check.txt").read_text()
    for variant in ("32-true eager", "32-true compiled"):
        assert re.search(rf"{variant}\s+[\d,]+\s+[\d.]+%", table), variant
    for variant in ("bf16-mixed eager", "bf16-mixed compiled"):  # measured, or left out with the reason
        assert re.search(rf"{variant}\s+([\d,]+\s+[\d.]+%|left out: this CPU has )", table), variant
    assert re.search(r"8 agents, 32x32 random 10%\s+\d+\.\d+", table)
    assert "evaluate, 1 worker(s): 1 episodes" in table
    report = json.loads((out / "gpu_check.json").read_text())
    assert [part["exit_code"] for part in report["parts"]] == [0, 0, 0]
    assert report["machine"]["cpu"] and "isa" in report["machine"]  # the CPU model and its flags
    steps = json.loads((out / "device_check.json").read_text())["steps"]
    assert [step["exit_code"] for step in steps] == [0, 0, 0]
    files = sorted(path.name for path in out.iterdir())
    assert len(files) <= 8 and all(RETURNABLE.match(name) for name in files), files
    assert {"device_check.log", "gpu_check.json", "gpu_check.txt", "train.log", "rollout.log", "evaluate.log"} <= set(files)


@pytest.mark.parametrize("script", ["gpu_check.py", "device_check.py"])
@pytest.mark.parametrize("arguments, message", [
    (["--parts", "train,fly"], "--parts: unknown part 'fly' (expected train, rollout, evaluate)"),
    (["--parts", ","], "--parts: name at least one part"),
    (["--workers", "0"], "--workers: expected a positive integer, got '0'"),
    (["--out", "a-file"], "--out a-file: not a folder"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, script, arguments, message):
    (tmp_path / "a-file").write_text("")
    done = subprocess.run([sys.executable, str(BENCH / script), *arguments], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip() == f"error: {message}", done.stderr


def test_several_workers_need_ray(monkeypatch):
    monkeypatch.setattr(gpu_check, "module_available", lambda name: name != "ray")  # a machine without Ray
    with pytest.raises(gpu_check.UsageError, match="--workers 2: Ray is not installed here"):
        gpu_check.parse_args(["--workers", "2"])
    assert gpu_check.parse_args(["--workers", "2", "--parts", "train"]).workers == 2  # evaluate is not run


def report(**parts) -> dict:
    machine = {"cpu": "AMD EPYC", "cpu_family": "25", "cpu_model": "1", "isa": ["avx2"], "cores": 2,
               "torch": "2.11.0", "python": "3.12.3"}
    return {"device": "cpu", "quick": True, "bf16": False, "bf16_note": "this CPU has neither amx_bf16 nor avx512_bf16",
            "machine": machine, "date": "2026-12-24", "parts": [], **parts}


def test_the_table_says_why_a_row_is_missing():
    row = {"precision": "32-true", "compile": False, "rows_per_s": 1234.0, "mfu": 0.25, "peak_memory_bytes": 2**30,
           "warmup_s": 3.0}
    failed = {"precision": "32-true", "compile": True, "error": "RuntimeError: inductor"}
    text = gpu_check.table(report(train={"config": "configs/train/quick.yaml", "results": [row, failed]}))
    assert re.search(r"32-true eager\s+1,234\s+25\.0%\s+1,024\s+3", text)
    assert "32-true compiled" in text and "failed: RuntimeError: inductor" in text
    assert "FAILED train 32-true compiled: RuntimeError: inductor" in text
    played = report(parts=[{"part": "evaluate", "exit_code": 0, "wall_s": 5.0, "limit_s": 300}],
                    evaluate={"workers": 1, "episodes": []})
    assert gpu_check.problems(played) == ["evaluate: 0 of 1 episodes played"]
    assert text.count("left out: this CPU has neither amx_bf16 nor avx512_bf16") == 2
    cuda = report(train={"config": "configs/train/lcmapf-3m.yaml", "results": [{**row, "rows_per_s": 50_000.0}]},
                  device="cuda", quick=False, bf16=True)
    cuda["machine"]["gpu"] = "NVIDIA H100 80GB HBM3"
    text = gpu_check.table(cuda)
    assert "40,000 rows/s on one H100: met (1.25x)" in text and "NVIDIA H100 80GB HBM3" in text
    assert text.count("not measured") == 3  # bf16 is native there: its missing rows were not left out


def test_the_wheel_set_is_what_the_image_lacks_and_what_that_needs():
    graph = {"zarr": ["numcodecs>=0.14", "numpy", "donfig", "crc; python_version < '3.12'"],
             "numcodecs": ["numpy", "msgpack; extra == 'msgpack'"], "donfig": ["pyyaml"], "webdataset": ["braceexpand"],
             "braceexpand": []}
    top = ["numpy>=1.26", "zarr>=3", "ray>=2.40", "webdataset", "torch; sys_platform == 'darwin'"]
    names = prepare_device.wheel_set(top, requires=graph.__getitem__, image=frozenset({"numpy", "pyyaml"}))
    assert names == ["braceexpand", "donfig", "numcodecs", "webdataset", "zarr"]


def test_the_real_wheel_set_needs_nothing_else():
    names = prepare_device.wheel_set(prepare_device.project_requirements())
    assert "ray" not in names and "zarr" in names and not set(names) & prepare_device.IMAGE
    for name in names:  # every requirement of a carried wheel is carried or in the image
        for needed in prepare_device.needed_names(importlib.metadata.requires(name) or []):
            assert needed in names or needed in prepare_device.IMAGE, (name, needed)


def git(repo: Path, *arguments: str) -> None:
    subprocess.run(["git", *arguments], cwd=repo, check=True, capture_output=True)


def test_the_size_check_counts_what_a_call_sends(tmp_path):
    git(tmp_path, "init", "-q")
    (tmp_path / ".gitignore").write_text("ignored/\n.whl/\n")  # 15 bytes
    (tmp_path / "tracked.py").write_bytes(b"x" * 1000)
    git(tmp_path, "add", "tracked.py", ".gitignore")
    (tmp_path / "untracked.py").write_bytes(b"x" * 500)
    (tmp_path / "ignored").mkdir()
    (tmp_path / "ignored" / "big.bin").write_bytes(b"x" * 10_000)
    (tmp_path / ".whl").mkdir()
    (tmp_path / ".whl" / "a-1.0-py3-none-any.whl").write_bytes(b"x" * 300)
    assert prepare_device.travel_size(tmp_path) == (1515, 3)
    assert prepare_device.travel_size(tmp_path, [tmp_path / ".whl"]) == (1815, 4)


def test_the_carry_names_its_commit_and_whether_the_tree_differed(tmp_path):
    git(tmp_path, "init", "-q")
    (tmp_path / "a.py").write_text("1\n")
    git(tmp_path, "add", "a.py")
    git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "a")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tmp_path, capture_output=True,
                          text=True).stdout.strip()
    (tmp_path / ".whl").mkdir()
    assert prepare_device.write_source(tmp_path / ".whl", tmp_path) == head
    (tmp_path / "a.py").write_text("2\n")
    assert prepare_device.write_source(tmp_path / ".whl", tmp_path) == head + "+changes"
    assert (tmp_path / ".whl" / "SOURCE").read_text() == head + "+changes\n"


def test_device_check_installs_only_the_wheels_missing_here(tmp_path, monkeypatch):
    version = importlib.metadata.version("pyyaml")
    for name in (f"PyYAML-{version}-py3-none-any.whl", "PyYAML-0.0.1-py3-none-any.whl",
                 "no_such_distribution-1.0-py3-none-any.whl"):
        (tmp_path / name).write_bytes(b"")
    monkeypatch.setattr(device_check, "WHEELS", tmp_path)
    assert [wheel.name for wheel in device_check.missing_wheels()] == [
        "PyYAML-0.0.1-py3-none-any.whl", "no_such_distribution-1.0-py3-none-any.whl"]
