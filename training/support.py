"""What `training evaluate` hands evaluation so that checkpoints can play (`MODEL_SUPPORT`),
importable without torch: settings are checked, and bad ones refused, before the network's
code loads; the policy itself is built where it plays (a Ray worker, or this process)."""

from __future__ import annotations

from pathlib import Path

from evaluation.variants import EvalPolicy, ModelSupport, PolicySpec

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
PRETRAINED = "pretrained"  # the name that stands for the packaged policy (docs/RESULTS.md's recipe)


def checkpoint_file(name: str | Path) -> Path:
    """The checkpoint a user names: a path, or `pretrained` for the policy the package ships
    (`training/pretrained/`, with its recipe and scores beside it)."""
    if str(name) == PRETRAINED:
        return PRETRAINED_DIR / "lcmapf-cpu.ckpt"
    return Path(name)


def build_model_policy(spec: PolicySpec) -> EvalPolicy:
    """`training.policy.build_model_policy`, imported when a policy is built."""
    from training.policy import build_model_policy as build

    return build(spec)


MODEL_SUPPORT = ModelSupport(build=build_model_policy, checkpoint_file=checkpoint_file)
