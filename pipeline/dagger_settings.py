"""`pipeline dagger`'s settings: one frozen dataclass with a section per stage, and the loop's identity.

    name: cpu-recipe
    expert:
      settings: {maps: [mazes, random, house], instances: 3000, expert: {max_iterations: 2000}}
    train: {config: configs/train/quick.yaml, steps: 2000, settings: {optim.warmup_steps: 100}}
    relabel: {instances: 800, every: 4, settings: {agents: [16, 24, 32]}}

A stage's `settings` are another command's, as a mapping (nested or by dotted key): `pipeline
generate`'s for `expert` and `relabel`, `training fit`'s for `train` and `round`. That command
checks them, and a problem names the item's own file and line (`mapf.config.Assignment`).
Before 2026-12-25 they were lists of KEY=VALUE strings under `set`: such a key gets one line
naming `settings`, and a loop started then still resumes (`resumes`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import yaml

import mapf
from mapf.config import (Setting, boolean, checked, choice, dataclass_schema, integer, list_of, number, section,
                         settings_of, text)
from pipeline.relabel_settings import RelabelSettings

MODES = ("aggregate", "fine_tune")
POSITIVE = integer(minimum=1)


def _generate_schema() -> Mapping[str, Setting]:
    from pipeline.config import SCHEMA

    return SCHEMA


def _training_schema() -> Mapping[str, Setting]:
    from training import FitConfig

    return dataclass_schema(FitConfig)


GENERATE_SETTINGS, TRAINING_SETTINGS = settings_of(_generate_schema), settings_of(_training_schema)


@dataclass(frozen=True)
class ExpertStage:
    """The expert data: an existing dataset folder, or generated with a `pipeline generate` config."""

    data: str | None = checked(None, text(optional=True))
    config: str | None = checked(None, text(optional=True))  # None: generate's embedded defaults
    settings: dict[str, Any] = checked({}, GENERATE_SETTINGS)


@dataclass(frozen=True)
class InitStage:
    # A policy to start from (a checkpoint path, or `pretrained`): it is round 0, scored on the
    # held-out maps, not trained; the expert data is then needed only by `round.mode: aggregate`.
    checkpoint: str | None = checked(None, text(optional=True))


@dataclass(frozen=True)
class TrainStage:
    """Every fit: a `training fit` config and its settings; run_dir, name, data, init_from and
    max_steps are the loop's."""

    config: str = checked("configs/train/quick.yaml", text())
    settings: dict[str, Any] = checked({"validation.every_n_steps": 0}, TRAINING_SETTINGS)
    steps: int = checked(600, POSITIVE)  # optimizer steps of round 0


@dataclass(frozen=True)
class RoundStage:
    mode: str = checked("aggregate", choice(MODES, what="mode"))  # fit on all data so far, or round k's
    steps: int = checked(400, POSITIVE)  # optimizer steps of each later round
    window: int = checked(1, POSITIVE)  # fine_tune: the newest relabelled datasets fitted on
    settings: dict[str, Any] = checked({"optim.lr": 1.0e-3, "optim.min_lr": 1.0e-4, "optim.warmup_steps": 20},
                                       TRAINING_SETTINGS)  # on top of train.settings


@dataclass(frozen=True)
class RelabelStage(RelabelSettings):
    """`pipeline relabel`'s own settings (`relabel.share` applies to `round.mode: aggregate`: the
    relabelled data's share of every batch beside the expert data), and its instances: a
    generate config with these settings (seeds offset per round)."""

    instances: int = checked(200, POSITIVE)
    config: str | None = checked(None, text(optional=True))  # None: expert.config
    settings: dict[str, Any] = checked({"maps": ["random", "mazes"], "mix": [0.5, 0.5], "agents": [16, 24, 32],
                                        "expert.max_iterations": 2000, "max_wait_fraction": 0.3,
                                        "shard_instances": 20, "format": ["zarr"]}, GENERATE_SETTINGS)


@dataclass(frozen=True)
class SelectStage:
    """Checkpoint selection on generated held-out instances."""

    candidates: int = checked(3, POSITIVE)  # checkpoints per fit, evenly spaced
    map_types: tuple[str, ...] = checked(("random", "mazes"),
                                         list_of(choice(mapf.MAP_GENERATORS, what="map type"), unique=True))
    agents: int = checked(24, POSITIVE)
    instances: int = checked(8, POSITIVE)  # per map type
    seed: int = checked(11, integer(minimum=0))
    sample: bool = checked(True, boolean())  # agents sample their actions (argmax repeats deadlocks)
    max_episode_steps: int = checked(128, POSITIVE)
    min_gain: float = checked(0.0, number(0.0, 1.0))  # keep the previous pick unless a round beats it by this


@dataclass(frozen=True)
class DaggerSettings:
    """A loop's settings; the embedded defaults are the small version (minutes on 2 cores),
    configs/dagger/ has others."""

    name: str = checked("dagger", text())
    out: str = checked("runs/dagger", text())
    seed: int = checked(0, integer(minimum=0))
    workers: int | None = checked(None, integer(minimum=1, optional=True))  # Ray CPUs (generate, relabel, selection)
    threads: int | None = checked(None, integer(minimum=1, optional=True))  # torch threads of every fit
    rounds: int = checked(2, integer(minimum=0))
    expert: ExpertStage = section(ExpertStage)
    init: InitStage = section(InitStage)
    train: TrainStage = section(TrainStage)
    round: RoundStage = section(RoundStage)
    relabel: RelabelStage = section(RelabelStage)
    select: SelectStage = section(SelectStage)

    @property
    def needs_expert(self) -> bool:
        """Round 0 fits on the expert data, and so does every aggregate round."""
        return self.init.checkpoint is None or self.round.mode == "aggregate"


SCHEMA: dict[str, Setting] = dataclass_schema(DaggerSettings)
# Each stage's settings: whose schema checks them.
STAGE_SCHEMAS: dict[str, Callable[[], Mapping[str, Setting]]] = {
    "expert.settings": _generate_schema, "relabel.settings": _generate_schema,
    "train.settings": _training_schema, "round.settings": _training_schema}
RENAMED = {key.replace(".settings", ".set"): key for key in STAGE_SCHEMAS}  # the KEY=VALUE lists before
# Where and how fast, and how far (no stage's result depends on how many rounds follow it): a
# re-run may change these; more rounds extend a finished loop.
RUN_SETTINGS = ("out", "workers", "threads", "rounds")
# Settings added after loops were run: left out of the identity at their defaults, so that those
# loops keep theirs and resume.
LATER_SETTINGS = ("relabel.mode", "relabel.window", "relabel.jump", "relabel.expert_steps",
                  "relabel.fast_iterations", "relabel.share")


def identity(settings: Mapping[str, Any], init_sha256: str | None) -> str:
    """The hash of every setting (by dotted key) that decides the loop's results, not where or
    how fast; the starting policy counts by its content, wherever it lies. A stage's settings
    count by their checked values, however they are written."""
    content = {key: _canonical(key, value) for key, value in settings.items() if key not in RUN_SETTINGS
               and not (key in LATER_SETTINGS and value == SCHEMA[key].default)}
    if init_sha256 is not None:
        content["init.checkpoint"] = init_sha256
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _canonical(key: str, value: Any) -> Any:
    if key in STAGE_SCHEMAS and isinstance(value, dict):
        schema = STAGE_SCHEMAS[key]()
        return {item: schema[item].check(v) for item, v in value.items()}
    return list(value) if isinstance(value, tuple) else value


def resumes(state: Mapping[str, Any], identity_now: str, init_sha256: str | None) -> bool:
    """Whether a loop state (dagger.json) is this loop's: by its identity, or, for a state written
    while stage settings were KEY=VALUE lists, by its recorded settings, which must give its
    identity as the code that wrote it computed it and the same identity now once they are read
    as mappings (old generate keys renamed)."""
    if state.get("identity") == identity_now:
        return True
    recorded = _dotted(state.get("settings", {}))
    if not any(old in recorded for old in RENAMED):
        return False
    try:
        now = {RENAMED.get(key, key): _listed(RENAMED[key], value) if key in RENAMED else value
               for key, value in recorded.items()}
        return identity(recorded, init_sha256) == state["identity"] and identity(now, init_sha256) == identity_now
    except (KeyError, ValueError, yaml.YAMLError):  # a key or value this code does not know: another loop
        return False


def _dotted(nested: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A recorded `settings` block by dotted key (such a state's values hold no mapping)."""
    flat: dict[str, Any] = {}
    for key, value in nested.items():
        if isinstance(value, dict):
            flat.update(_dotted(value, f"{prefix}{key}."))
        else:
            flat[prefix + key] = value
    return flat


def _listed(key: str, assignments: list[str]) -> dict[str, Any]:
    """A stage's KEY=VALUE list as its settings mapping."""
    from pipeline.config import RENAMED as GENERATE_RENAMED

    renamed = GENERATE_RENAMED if STAGE_SCHEMAS[key] is _generate_schema else {}
    items = (assignment.partition("=") for assignment in assignments)
    return {renamed.get(item.strip(), item.strip()): yaml.safe_load(raw) for item, _, raw in items}
