"""The LC-MAPF model, its Lightning trainer, the policy API and the `training` commands
(`fit`, `evaluate`: the `evaluation` package with the trained policy, `scale`).

The public API, what other packages use: `Policy` (a trained network acting for every agent),
`load_checkpoint` (the Policy of a checkpoint file, shared while its content is unchanged),
`checkpoint_file` (the file a user's `--checkpoint` names: a path or `pretrained`),
`ModelPolicy` and `build_model_policy` (a Policy played in evaluation's episode loop);
`fit(...)` (`training fit` as a function: returns a `FitResult`; raises `ConfigError`,
`FitError` or `FitStopped`), `FitConfig` and `load_settings` (its checked settings).

The names are imported on first use (PEP 562), so `training --help` does not pay for torch.
"""

from __future__ import annotations

import importlib
from typing import Any

# Every public name and the module that defines it.
_HOMES = {
    "Policy": "policy", "ModelPolicy": "policy", "load_checkpoint": "policy",
    "build_model_policy": "support", "checkpoint_file": "support",  # without torch
    "fit": "fitting", "FitResult": "fitting", "FitError": "fitting", "FitStopped": "fitting",
    "ConfigError": "config", "FitConfig": "config", "load_settings": "config",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'training' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"training.{_HOMES[name]}"), name)
    globals()[name] = value  # later lookups skip this function
    return value
