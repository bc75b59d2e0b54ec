"""Helpers shared by the benchmark scripts: the machine, the commit, and the JSON result file.

The scripts run as `python bench/<name>.py`; they put this folder on `sys.path` and
`import benchlib`. So no script is named after a package (`bench/pipeline.py` would be
`pipeline` there, and in Ray's workers, under an installed wheel): `<package>_bench.py`.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
from datetime import datetime
from pathlib import Path

from mapf.io_util import atomic_write_text, source_commit

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


# Instruction sets that change what a core does per cycle in our hot loops (matmuls, searches)
ISA_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")


def machine() -> dict:
    """CPU model, family and model number and the ISA_FLAGS it has (from lscpu: machines that
    share a model name can differ 3x, e.g. two "AMD EPYC" generations), core count, 1-minute
    load average and the local time (ISO 8601)."""
    fields = {}
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in lscpu.splitlines() if ":" in line)
        fields = {key.strip(): value.strip() for key, value in fields.items()}
    except (OSError, subprocess.CalledProcessError):
        pass
    flags = fields.get("Flags", "").split()
    return {"cpu": fields.get("Model name") or platform.processor() or "unknown CPU",
            "cpu_family": fields.get("CPU family"), "cpu_model": fields.get("Model"),
            "isa": [flag for flag in ISA_FLAGS if flag in flags],
            "cores": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
            "date": datetime.now().astimezone().isoformat(timespec="seconds")}


def machine_text(info: dict) -> str:
    """One line for a table's heading: "AMD EPYC (family 26, model 2; avx2, avx512f), 2 cores"."""
    detail = ", ".join(f"{name} {info[key]}" for name, key in (("family", "cpu_family"), ("model", "cpu_model"))
                       if info.get(key))
    if info.get("isa"):
        detail += "; " + ", ".join(info["isa"])
    return f"{info['cpu']}{f' ({detail})' if detail else ''}, {info['cores']} cores"


def against_target(value: float, target: float, *, at_least: bool = True) -> str:
    """How a measured value stands against an issue's target: "met (1.3x)" or "missed 2.2x",
    the factor always >= 1 (how far past the target, or how far short of it)."""
    if value <= 0:
        return "missed (nothing measured)"
    ratio = value / target if at_least else target / value
    return f"met ({ratio:.2f}x)" if ratio >= 1 else f"missed {1 / ratio:.1f}x"


def commit() -> str:
    """Short hash of the checked-out commit, or "unknown" outside a git checkout."""
    return source_commit(ROOT)


def write_results(name: str, payload: dict, *, info: dict | None = None, out: Path | None = None) -> Path:
    """Write `payload` with the machine (`info`, else measured now), its date and the commit to
    bench/results/<name>.json (or `out`), atomically."""
    info = info or machine()
    out = out or RESULTS / f"{name}.json"
    text = json.dumps({"machine": info, "date": info["date"], "commit": commit(), **payload}, indent=1) + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, text)
    return out
