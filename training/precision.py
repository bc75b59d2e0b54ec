"""`trainer.precision: auto` (the default): bf16-mixed where the device computes bf16 natively,
else 32-true.

A CPU without AMX or AVX512-BF16 emulates bf16 matmuls: on an AMD EPYC (Zen 3, AVX2) a 1024^3
bf16 matmul runs 57x slower than in fp32 (issue 28), and nothing says so. So `auto` picks bf16
only on a CUDA device that supports it and on a CPU with one of those instruction sets, and an
explicit bf16 on any other CPU gets one warning line.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

AUTO = "auto"
BF16 = ("bf16-mixed", "bf16-true")
# /proc/cpuinfo flags of the x86 instructions that multiply bf16 natively (Intel AMX since
# Sapphire Rapids; AVX512-BF16 since Cooper Lake and AMD Zen 4).
CPU_BF16_FLAGS = ("amx_bf16", "avx512_bf16")


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    """The first CPU's feature flags (empty where the file is missing: not Linux)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags") and ":" in line:
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def device_of(accelerator: str) -> str:
    """The torch device type that Lightning's `accelerator` setting trains on."""
    if accelerator in ("gpu", "cuda"):
        return "cuda"
    if accelerator == AUTO:
        import torch

        if torch.cuda.is_available():
            return "cuda"
        return "mps" if torch.backends.mps.is_available() else "cpu"
    return accelerator


def native_bf16(device: str, flags: frozenset[str] | None = None) -> tuple[bool, str]:
    """Whether `device` ("cuda", "cpu", ...) multiplies bf16 natively, and why, in a few words.
    `flags`: the CPU's (default: read from /proc/cpuinfo)."""
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            return False, "no CUDA device"
        name = torch.cuda.get_device_name()
        if torch.cuda.is_bf16_supported(including_emulation=False):
            return True, f"{name} has bf16"
        return False, f"{name} has no native bf16"
    if device == "cpu":
        found = [flag for flag in CPU_BF16_FLAGS if flag in (cpu_flags() if flags is None else flags)]
        if found:
            return True, f"this CPU has {' and '.join(found)}"
        return False, "this CPU has neither amx_bf16 nor avx512_bf16"
    return False, f"{device}: bf16 not chosen automatically"


@dataclass(frozen=True)
class PrecisionChoice:
    precision: str  # what Lightning gets
    note: str  # one line for the run's first lines
    warning: str | None = None  # one line for stderr: bf16 asked for where it is emulated


def choose_precision(requested: str, device: str, flags: frozenset[str] | None = None) -> PrecisionChoice:
    """The precision a run on `device` trains in, for the configured `requested` one."""
    if requested == AUTO:
        native, why = native_bf16(device, flags)
        chosen = "bf16-mixed" if native else "32-true"
        return PrecisionChoice(chosen, f"precision: {chosen} (auto: {why})")
    note = f"precision: {requested} (trainer.precision)"
    if requested in BF16 and device == "cpu":
        native, why = native_bf16(device, flags)
        if not native:
            return PrecisionChoice(requested, note, f"warning: trainer.precision {requested} on a CPU without native "
                                                    f"bf16 ({why}): its matmuls are emulated, up to ~57x slower "
                                                    f"than 32-true; auto picks 32-true here")
    return PrecisionChoice(requested, note)


def resolve_precision(requested: str, accelerator: str) -> str:
    """`choose_precision` for Lightning's `accelerator` setting; prints the choice (and the
    warning, on stderr) and returns the precision."""
    choice = choose_precision(requested, device_of(accelerator))
    print(choice.note, flush=True)
    if choice.warning:
        print(choice.warning, file=sys.stderr, flush=True)
    return choice.precision
