"""`training evaluate`'s settings: the schema, their frozen dataclass, and the checks between them.

    settings = load_settings(path="configs/eval/quick.yaml", overrides=["expert.time_limit=0.5"],
                             flags={"workers": ("--workers", "2")})
    settings.expert.time_limit, settings.suite

Defaults <- `--config` <- `--set` <- flags (`mapf.config`); every value and every rule between
values (a model-only setting without the model, ...) is checked here, before any work.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from evaluation.episode import HISTORIES
from evaluation.shield import SHIELDS
from evaluation.suites import SUITE_NAMES
from evaluation.variants import compile_setting, EVALUATION_EXPERT, POLICY_KINDS, SHIELDED_KINDS
from expert.settings import ExpertSettings
from mapf import config
from mapf.config import checked
from tokenizer.vocab import NEIGHBOUR_RULES, NUM_SLOTS  # slots: the largest useful neighbour limit


class EvaluationInputError(ValueError):
    """A flag, config value, file or folder that makes the evaluation impossible."""


def _count_or_all(minimum: int, maximum: int | None = None) -> config.Check:
    """An integer, or None for "the checkpoint's own" (written none, all or default)."""
    count = config.integer(minimum, maximum)

    def check(value: Any) -> int | None:
        if value is None or isinstance(value, str) and value.lower() in ("none", "all", "default"):
            return None
        return count(value)
    return check


@dataclass(frozen=True)
class EvaluateSettings:
    """Every setting of one evaluation, checked (a list setting of the model sweeps its values)."""

    policy: tuple[str, ...] | None = checked(
        None, config.list_of(config.choice(POLICY_KINDS, what="policy"), unique=True, optional=True))
    checkpoint: str | None = checked(None, config.text(optional=True))
    benchmark: str | None = checked(None, config.text(optional=True))  # None: the packaged benchmark
    suite: tuple[str, ...] = checked(SUITE_NAMES, config.list_of(config.text(), unique=True))
    agents: tuple[int, ...] | None = checked(  # None: each suite's own
        None, config.list_of(config.integer(minimum=1), optional=True))
    max_instances: int | None = checked(None, config.integer(minimum=1, optional=True))
    comm_rounds: tuple[int | None, ...] = checked((None,), config.list_of(_count_or_all(1)))  # the paper's R
    message_failure: tuple[float, ...] = checked((0.0,), config.list_of(config.number(0.0, 1.0)))
    neighbor_limit: tuple[int | None, ...] = checked((None,), config.list_of(_count_or_all(1, NUM_SLOTS)))
    shield: str | None = checked(None, config.choice(SHIELDS, what="shield", optional=True))
    sample: bool = checked(False, config.boolean())
    temperature: tuple[float, ...] = checked((1.0,), config.list_of(config.number(0.0, low_open=True)))
    compile: bool | str = checked("auto", compile_setting)
    # The observation: the tokenizer's neighbour rule ("checkpoint": the one it was trained on)
    # and what the move history holds ("executed" moves, or the "intended" actions).
    neighbours: str = checked("checkpoint", config.choice(("checkpoint", *NEIGHBOUR_RULES), what="neighbour rule"))
    history: str = checked("executed", config.choice(HISTORIES, what="history"))
    seed: int = checked(0, config.integer(minimum=0))
    workers: int = checked(1, config.integer(minimum=1))
    threads: int = checked(1, config.integer(minimum=1))
    address: str | None = checked(None, config.text(optional=True))
    device: str = checked("cpu", config.text())
    out: str = checked("outputs/eval", config.text())
    expert: ExpertSettings = config.section(ExpertSettings, time_limit=EVALUATION_EXPERT.time_limit)
    reference: str = checked("expert", config.choice(("expert", "none"), what="reference"))
    animate: str | None = checked(None, config.text(optional=True))
    plots: bool = checked(True, config.boolean())

    @property
    def policies(self) -> tuple[str, ...]:
        """The policy kinds to play: --policy, else the model when a checkpoint is given."""
        return self.policy or (("model",) if self.checkpoint else ())

    @property
    def out_dir(self) -> Path:
        return Path(self.out)


SCHEMA = config.dataclass_schema(EvaluateSettings)
# Keys before the `expert:` section (2026-12-25): refused with one line naming the new key.
RENAMED = {"expert_mode": "expert.mode", "expert_iterations": "expert.max_iterations",
           "expert_time_limit": "expert.time_limit"}
# Each key's own flag (the flags of the `expert:` section keep their names from before it).
FLAGS = {key: f"--{key.replace('_', '-')}" for key in SCHEMA} | {
    "plots": "--no-plots", "expert.mode": "--expert-mode", "expert.max_iterations": "--expert-iterations",
    "expert.time_limit": "--expert-time-limit"}
MODEL_ONLY = ("checkpoint", "comm_rounds", "message_failure", "neighbor_limit", "sample", "temperature", "compile",
              "neighbours", "history")


def load_settings(*, path: str | Path | None = None, overrides: Sequence[str] = (),
                  flags: Mapping[str, tuple[str, Any]] | None = None) -> EvaluateSettings:
    """Every setting, checked: SCHEMA's defaults <- the file <- `--set` <- flags (`{key: (flag,
    value)}`, None: not given). Raises ConfigError (naming the value's source) or
    EvaluationInputError."""
    values = config.resolve(SCHEMA, path=path, overrides=overrides, flags=flags, renamed=RENAMED, kind="eval")
    settings: EvaluateSettings = config.build(EvaluateSettings, values)
    _check_together(settings, values)
    return settings


def _check_together(settings: EvaluateSettings, values: config.Values) -> None:
    """The rules between settings: what to play, and settings that only some policies use."""
    kinds = settings.policies
    if not kinds:
        raise EvaluationInputError("nothing to evaluate: give --checkpoint or --policy expert|greedy|random")
    playing = ",".join(kinds)
    if settings.expert.max_iterations is None and settings.expert.time_limit is None:
        raise values.error("expert.time_limit", "the expert needs a budget: seconds, or expert.max_iterations")
    if settings.shield is not None and not set(kinds) & set(SHIELDED_KINDS):
        raise values.error("shield", f"applies to the {' and '.join(SHIELDED_KINDS)} policies only "
                                     f"(--policy is {playing})")
    if "model" not in kinds:
        given = [key for key in MODEL_ONLY if values[key] != SCHEMA[key].default]
        if given:
            raise values.error(given[0], f"applies to the model policy only (--policy is {playing})")
        return
    if not settings.checkpoint:
        raise EvaluationInputError("--policy model needs --checkpoint")
    if not settings.sample and any(t != 1.0 for t in settings.temperature):
        raise values.error("temperature", "applies to sampled actions only (add --sample)")
