"""The LC-MAPF model, its Lightning trainer, the policy API and the `training` commands
(`fit`, `evaluate`: the `evaluation` package with the trained policy, `scale`)."""

from __future__ import annotations

from typing import Any

__all__ = ["Policy"]


def __getattr__(name: str) -> Any:
    # Lazy, so `training --help` does not pay for importing torch.
    if name == "Policy":
        from training.policy import Policy

        return Policy
    raise AttributeError(f"module 'training' has no attribute {name!r}")
