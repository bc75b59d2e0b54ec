"""Generation config: embedded defaults, YAML file, `--set`, flags, validation (`mapf.config`).

Resolution order: the embedded defaults (`GenerateConfig()`, mirrored exactly by
`configs/generate/default.yaml`), then the YAML file given with `--config`, then `--set
key=value`, then the flags. Every value is checked here, before Ray starts and before anything
is written; a bad value raises `ConfigError` with one line naming the flag or the file and line.

The config splits in two: the *content* fields decide what the dataset contains (they are
stored in the manifest, which hashes them: a re-run with a different content config into the
same folder is refused) and the *run* fields (`out`, `workers`, `address`, `retries`) only decide
where and how fast it is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from expert.settings import ExpertSettings
from expert.solver import MODES as EXPERT_MODES
from mapf.generators import MAP_GENERATORS
from storage.schema import KNOWN_SCHEMA_VERSIONS
from storage.schema import FORMATS
from tokenizer.vocab import DEFAULT_NEIGHBOURS, NEIGHBOUR_RULES
from mapf.config import (Assignment, ConfigError, Setting, Values, build, check, checked, choice, collect,
                         dataclass_schema, flatten, integer, items, list_of, mapping, number, section, text)

__all__ = ["ConfigError", "EXPERT_MODES", "ExpertSettings", "FORMATS", "GenerateConfig", "SCHEMA", "SCHEMAS",
           "load_config"]

SCHEMAS = KNOWN_SCHEMA_VERSIONS  # 1 tokens, 2 plans (docs/storage.md)
DEFAULT_OUT = "./data/default"
MIX_TOLERANCE = 1e-6


def _mix(value: Any) -> tuple[float, ...]:
    weights = list_of(number())(value)
    if any(w < 0 for w in weights):
        raise ValueError(f"weights must not be negative, got {','.join(map(str, weights))}")
    if abs(sum(weights) - 1.0) > MIX_TOLERANCE:
        raise ValueError(f"weights must sum to 1, got {','.join(map(str, weights))} (sum {sum(weights):g})")
    return weights


def _map_params(value: Any) -> dict[str, dict[str, Any]]:
    params = mapping(optional=True)(value) or {}
    if not all(isinstance(v, dict) for v in params.values()):
        raise ValueError("expected a mapping map type -> {parameter: value}")
    return {k: dict(v) for k, v in params.items()}


POSITIVE = integer(minimum=1)
TOO_LONG = ("drop", "cut")  # what becomes of a plan longer than max_episode_steps
WAIT_CAP_SCOPES = ("instance", "pooled")
# Map types, each a generator's name: an unknown one is named first, before any other check.
NAMES = list_of(choice(MAP_GENERATORS, what="map type"), unique=True)


@dataclass(frozen=True)
class GenerateConfig:
    # --- content: decides the dataset (stored in the manifest) ---
    maps: tuple[str, ...] = checked(("mazes", "random", "house"), NAMES)
    mix: tuple[float, ...] = checked((0.6, 0.2, 0.2), _mix)  # one weight per entry of `maps`, summing to 1
    samples: int | None = checked(4096, integer(minimum=1, optional=True))  # target size in samples (one
    # sample = one timestep of one instance) ...
    instances: int | None = checked(None, integer(minimum=1, optional=True))  # ... or in kept instances
    agents: tuple[int, ...] = checked((16, 24, 32, 48, 64), list_of(POSITIVE))  # agent counts an instance draws
    # exactly one budget: planner iterations (deterministic: the same seed gives identical shards on
    # any machine, under any load; 10000 reaches lacam3-at-1-s quality, docs/benchmarks/pipeline.md)
    # or wall-clock seconds
    expert: ExpertSettings = section(ExpertSettings, max_iterations=10000)
    max_episode_steps: int = checked(128, POSITIVE)  # the episode length; a longer plan: see too_long
    too_long: str = checked("drop", choice(TOO_LONG, what="too_long"))  # a longer plan is dropped, or cut
    # (its first max_episode_steps steps kept: LC-MAPF's authors, whose episodes end at 256 steps)
    max_wait_fraction: float | None = checked(None, number(0.0, 1.0, low_open=True, optional=True))  # wait cap
    # The cap's scope: each instance alone, or pooled over the timesteps of the instances a shard
    # task solves, `wait_cap_pool` at a time (the authors' buffer of >= 2,000 timesteps)
    wait_cap_scope: str = checked("instance", choice(WAIT_CAP_SCOPES, what="wait_cap_scope"))
    wait_cap_pool: int = checked(2000, POSITIVE)  # timesteps a pool gathers before the cap applies
    format: tuple[str, ...] = checked(FORMATS, list_of(choice(FORMATS, what="format"), unique=True))
    schema: int = checked(2, choice(SCHEMAS, what="storage schema"))  # 2 plans (~3 B per agent row), 1 tokens
    # The tokenizer's neighbour rule (docs/tokenizer.md): "path" MAPF-GPT's, "manhattan" the LC-MAPF authors'.
    neighbours: str = checked(DEFAULT_NEIGHBOURS, choice(NEIGHBOUR_RULES, what="neighbour rule"))
    shard_size: int = checked(512, POSITIVE)  # samples per shard (with `samples`)
    shard_instances: int = checked(16, POSITIVE)  # kept instances per shard (with `instances`)
    seed: int = checked(0, integer(minimum=0))
    map_params: dict[str, dict[str, Any]] = checked({}, _map_params)  # per map type -> generate_map kwargs
    benchmark: str = checked("default", text())  # maps never to generate; "default": the packaged, "none": no check
    # --- run: where and how fast (not stored) ---
    out: str = checked(DEFAULT_OUT, text())
    workers: int | None = checked(None, integer(minimum=1, optional=True))  # Ray CPUs to use; None = all
    address: str | None = checked(None, text(optional=True))  # existing Ray cluster; None = a local one
    retries: int = checked(3, integer(minimum=0))  # Ray retries of a failed shard task

    @property
    def unit(self) -> str:
        """What the size target counts: "samples" or "instances"."""
        return "samples" if self.samples is not None else "instances"

    @property
    def target(self) -> int:
        return self.samples if self.samples is not None else self.instances  # type: ignore[return-value]

    @property
    def deterministic(self) -> bool:
        return self.expert.max_iterations is not None

    def content(self) -> dict[str, Any]:
        """The fields that decide the dataset, as plain JSON values by their stored names
        (`to_dict`); `schema` is stored as "schema_version", the key datasets made before schema
        2 carry (so their hash holds), and `neighbours` only when it is not the default
        (storage.Manifest.neighbours reads it)."""
        values = {name: value for name, value in self.to_dict().items() if name not in RUN_FIELDS and name != "schema"
                  and not (name in LATER_FIELDS and value == STORED_DEFAULTS[name])}
        values["schema_version"] = self.schema
        if self.neighbours == DEFAULT_NEIGHBOURS:  # as datasets made before the option: their hash holds
            del values["neighbours"]
        return values

    def to_dict(self) -> dict[str, Any]:
        """Every field as plain JSON, flat, by the names stored before the `expert:` section
        (`expert`, `max_iterations`, `time_limit`): manifests and DAgger's pinned configs keep them."""
        return {STORED_NAMES.get(key, key): _plain(value) for key, value in flatten(self).items()}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> GenerateConfig:
        """A config from `to_dict`'s output, checked like a file; fields it lacks (a version that
        had them not yet) take their defaults."""
        keys = {name: RENAMED.get(name, name) for name in values}
        return build(cls, check(SCHEMA, collect(SCHEMA, mapping={keys[name]: v for name, v in values.items()})))


RUN_FIELDS = frozenset({"out", "workers", "address", "retries"})
# Content fields added after datasets were made: absent from content() at their default, so
# that those datasets keep their config (and its hash) and resume.
LATER_FIELDS = frozenset({"too_long", "wait_cap_scope", "wait_cap_pool"})
SCHEMA: dict[str, Setting] = dataclass_schema(GenerateConfig)
# Keys before the `expert:` section (2026-12-25): a file or `--set` using one gets one line
# naming the new key; the stored config (`to_dict`) keeps the old names.
RENAMED = {"expert": "expert.mode", "max_iterations": "expert.max_iterations", "time_limit": "expert.time_limit"}
STORED_NAMES = {new: old for old, new in RENAMED.items()}


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in sorted(value.items())}
    return value


STORED_DEFAULTS = GenerateConfig().to_dict()


# --------------------------------------------------------------------------------------------
# Resolving: defaults <- file <- --set <- flags, each value checked

# Settings of which exactly one is used: a size in samples or instances, a budget in iterations or seconds.
ALTERNATIVES = (("samples", "instances"), ("expert.max_iterations", "expert.time_limit"))
FLAG_NAMES = {"expert.mode": "--expert"}  # else the key's last part: --max-iterations, --every


def flag_name(key: str) -> str:
    return FLAG_NAMES.get(key) or "--" + key.rpartition(".")[2].replace("_", "-")


def load_config(path: str | Path | None = None, flags: Mapping[str, Any] | None = None,
                overrides: Iterable[str | Assignment] = ()) -> tuple[GenerateConfig, frozenset[str]]:
    """The checked config, and the keys of the settings given (by the file, `--set` or a flag);
    `flags`: {key: value} (None: not given)."""
    values = resolve_values(SCHEMA, path, flags, overrides)
    return build(GenerateConfig, values), frozenset(values.given)


def resolve_values(schema: Mapping[str, Setting], path: str | Path | None, flags: Mapping[str, Any] | None,
                   overrides: Iterable[str | Assignment]) -> Values:
    """Generate's settings (and those `schema` adds to them: `pipeline relabel`'s) checked, with
    the rules between them."""
    given_flags = {key: (flag_name(key), value) for key, value in (flags or {}).items() if key in schema}
    values = collect(schema, path=path, overrides=overrides, flags=given_flags, renamed=RENAMED, kind="generate")
    for pair in ALTERNATIVES:
        _keep_one_of(pair, values)
    # A mix follows --maps: keep the file's weights only if --maps names the same map types.
    if values.given.get("maps") in ("flag", "set") and "mix" not in values.given:
        base = collect(schema, path=path, renamed=RENAMED, kind="generate")
        values.replace("mix", _mix_for_new_maps(values, base["maps"], base["mix"], base.origin("mix")))
    check(schema, values)
    _check_together(values)
    return values


def _keep_one_of(pair: tuple[str, str], values: Values) -> None:
    """The alternative given on the command line, or else the only one the file gives, replaces the other."""
    command_line = [name for name in pair if values.given.get(name) in ("flag", "set")]
    if len(command_line) == 2:
        raise ConfigError(f"give {flag_name(pair[0])} or {flag_name(pair[1])}, not both")
    chosen = command_line or [name for name in pair if values.given.get(name) == "file" and values[name] is not None]
    if len(chosen) == 1:
        other = pair[1] if chosen[0] == pair[0] else pair[0]
        values.replace(other, None, values.origin(chosen[0]))


def _mix_for_new_maps(values: Values, base_maps: Any, base_mix: Any, mix_origin: str) -> Any:
    """The weights for --maps when no --mix is given: one type gets 1, a reordering keeps the weights."""
    try:
        new_maps, old_maps = NAMES(values["maps"]), items(base_maps)
    except ValueError as error:
        raise values.error("maps", str(error)) from None
    if len(new_maps) == 1:
        return (1.0,)
    weights = items(base_mix)
    if sorted(new_maps) == sorted(old_maps) and len(weights) == len(old_maps):
        by_name = dict(zip(old_maps, weights))
        return tuple(by_name[m] for m in new_maps)
    raise values.error("maps", f"names {len(new_maps)} map types but the mix from {mix_origin} is for "
                               f"{','.join(map(str, old_maps))}; pass --mix with one weight per map type, in --maps order")


def _check_together(values: Values) -> None:
    mix, maps = values["mix"], values["maps"]
    if len(mix) != len(maps):
        raise values.error("mix", f"{len(mix)} weights for {len(maps)} map types "
                                  f"({','.join(maps)}); give one weight per map type, in --maps order")
    for first, second in ALTERNATIVES:
        if (values[first] is None) == (values[second] is None):
            raise values.error(first, f"set exactly one of {first} and {second}")
