"""Policy variants: a picklable description of each policy an evaluation plays, and its builder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from expert.settings import ExpertSettings
from mapf import config
from evaluation.baseline_policies import ExpertPolicy, GreedyPolicy, RandomPolicy
from evaluation.episode import EvalPolicy

POLICY_KINDS = ("model", "expert", "greedy", "random")
SHIELDED_KINDS = ("model", "greedy")  # the policies whose choices CS-PIBT can resolve
# Model episodes per worker from which `compile: auto` compiles the network: its warm-up (~10 s
# a process with torch's cache warm, ~30 s cold) is then repaid by ~1.6x faster steps
# (docs/benchmarks/rollout.md: a 24-agent held-out episode, 2.46 -> 1.56 CPU-s).
COMPILE_FROM_EPISODES = 16


# `training evaluate`'s expert: one second per instance by the clock, unless iterations are given
EVALUATION_EXPERT = ExpertSettings(time_limit=1.0)


@dataclass(frozen=True)
class PolicySpec:
    """A picklable description of a policy variant (what a Ray actor needs to build it)."""

    kind: str  # one of POLICY_KINDS
    checkpoint: str | None = None
    device: str = "cpu"
    comm_rounds: int | None = None  # None: the checkpoint's own number of rounds
    message_failure: float = 0.0
    neighbor_limit: int | None = None  # None: all 13 slots
    shield: str | None = None  # "cs-pibt" or None
    sample: bool = False  # sample actions from the policy's distribution instead of argmax
    temperature: float = 1.0  # sampled: from probabilities ** (1 / T), renormalised
    compile: bool = False  # torch.compile the network (same actions up to float rounding, faster)
    neighbours: str | None = None  # the tokenizer's neighbour rule; None: the checkpoint's (as it was trained)
    history: str = "executed"  # the moves made, or "intended": the actions chosen (episode.HISTORIES)
    expert: ExpertSettings = EVALUATION_EXPERT  # kind "expert": its budget
    # For kind "model": the trainer's function that builds the policy from this spec (a
    # module-level function, so it pickles by reference to Ray workers); evaluation itself
    # never imports the trainer.
    model_builder: Callable[["PolicySpec"], EvalPolicy] | None = None

    def row_fields(self) -> dict[str, Any]:
        """The fields of a results row that name this variant (see summary.VARIANT_FIELDS)."""
        if self.kind == "greedy":
            return {"policy": self.kind, "shield": self.shield}
        if self.kind != "model":
            return {"policy": self.kind}
        return {
            "policy": self.kind,
            "comm_rounds": self.comm_rounds,
            "message_failure": self.message_failure,
            "neighbor_limit": self.neighbor_limit,
            "shield": self.shield,
            "sampling": sampling_name(self.sample, self.temperature),
        }


def sampling_name(sample: bool, temperature: float) -> str:
    """The `sampling` field of a results row: argmax, sample, or sample T=<temperature>."""
    if not sample:
        return "argmax"
    return "sample" if temperature == 1.0 else f"sample T={temperature:g}"


def should_compile(setting: bool | str, episodes: int, workers: int) -> bool:
    """A `compile` setting (true, false or "auto") for a run of `episodes` model episodes."""
    if setting == "auto":
        return episodes >= COMPILE_FROM_EPISODES * workers
    return bool(setting)


def compile_setting(value: object) -> bool | str:
    """The check of a `compile` setting: true, false or auto."""
    if isinstance(value, str) and value.lower() == "auto":
        return "auto"
    try:
        return config.boolean()(value)
    except ValueError:
        raise ValueError(f"expected true, false or auto, got {value!r}") from None


def build_policy(spec: PolicySpec) -> EvalPolicy:
    """The policy object a `PolicySpec` describes."""
    if spec.kind == "random":
        return RandomPolicy()
    if spec.kind == "greedy":
        return GreedyPolicy(shield=spec.shield)
    if spec.kind == "expert":
        return ExpertPolicy(time_limit=spec.expert.time_limit, mode=spec.expert.mode,
                            max_iterations=spec.expert.max_iterations)
    if spec.kind == "model":
        if spec.model_builder is None:
            raise ValueError("the model policy needs the trainer's builder (run it with `training evaluate`)")
        return spec.model_builder(spec)
    raise ValueError(f"unknown policy kind {spec.kind!r} (expected one of {', '.join(POLICY_KINDS)})")


@dataclass(frozen=True)
class ModelSupport:
    """What the trainer hands evaluation so that checkpoints can play (evaluation never imports
    it): `build` makes a spec's policy (a module-level function: it travels to Ray workers by
    name), `checkpoint_file` turns what the user wrote (a path, or a name such as
    "pretrained") into the checkpoint's file."""

    build: Callable[[PolicySpec], EvalPolicy]
    checkpoint_file: Callable[[str], Path]


def checkpoint_problem(path: str, error: Exception) -> str:
    """One line for a checkpoint that cannot be loaded: the loader's message when it names the
    file, else the file and the error."""
    message = " ".join(str(error).split())
    return message if path in message else f"{path}: not a usable checkpoint ({type(error).__name__}: {message})"
