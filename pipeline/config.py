"""Generation config: embedded defaults, YAML file, command-line overrides, validation.

Resolution order: the embedded defaults (`GenerateConfig()`, mirrored exactly by
`configs/generate/default.yaml`), then the YAML file given with `--config`, then the flags.
Every value is checked here, before Ray starts and before anything is written; a bad value
raises `ConfigError` with one line naming the flag or the file and line.

The config splits in two: the *content* fields decide what the dataset contains (they are
stored in the manifest, which hashes them: a re-run with a different content config into the
same folder is refused) and the *run* fields (`out`, `workers`, `address`, `retries`) only decide
where and how fast it is made.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

EXPERT_MODES = ("lacam*", "lacam", "pibt")
FORMATS = ("zarr", "webdataset")
SCHEMAS = (1, 2)  # storage schema versions: 1 tokens, 2 plans (docs/storage.md)
DEFAULT_OUT = "./data/default"
MIX_TOLERANCE = 1e-6


class ConfigError(ValueError):
    """A config value that cannot be used; the message is one line naming its source."""


@dataclass(frozen=True)
class GenerateConfig:
    # --- content: decides the dataset (stored in the manifest) ---
    maps: tuple[str, ...] = ("mazes", "random", "house")
    mix: tuple[float, ...] = (0.6, 0.2, 0.2)  # one weight per entry of `maps`, summing to 1
    samples: int | None = 4096  # target size in samples (one sample = one timestep of one instance)
    instances: int | None = None  # ... or in kept instances (exactly one of the two is set)
    agents: tuple[int, ...] = (16, 24, 32, 48, 64)  # per-instance agent count drawn from this list
    expert: str = "lacam*"
    # The expert's budget per instance, exactly one of: planner iterations (deterministic: the same
    # seed gives identical shards on any machine, under any load; 10000 reaches lacam3-at-1-s
    # quality, see docs/benchmarks/pipeline.md) or wall-clock seconds.
    max_iterations: int | None = 10000
    time_limit: float | None = None
    max_episode_steps: int = 128  # plans longer than this are dropped
    max_wait_fraction: float | None = None  # cap on the share of wait actions per instance
    format: tuple[str, ...] = FORMATS
    schema: int = 1  # storage schema of the shards: 1 (tokens) or 2 (plans, ~3 B per agent row)
    shard_size: int = 512  # samples per shard (with `samples`)
    shard_instances: int = 16  # kept instances per shard (with `instances`)
    seed: int = 0
    map_params: dict[str, dict[str, Any]] = field(default_factory=dict)  # per map type -> generate_map kwargs
    benchmark: str = "default"  # folder of maps never to generate; "default" = the project's, "none" = no check
    # --- run: where and how fast (not stored) ---
    out: str = DEFAULT_OUT
    workers: int | None = None  # Ray CPUs to use; None = all
    address: str | None = None  # existing Ray cluster; None = start a local one
    retries: int = 3  # Ray retries of a failed shard task

    @property
    def unit(self) -> str:
        """What the size target counts: "samples" or "instances"."""
        return "samples" if self.samples is not None else "instances"

    @property
    def target(self) -> int:
        return self.samples if self.samples is not None else self.instances  # type: ignore[return-value]

    @property
    def deterministic(self) -> bool:
        return self.max_iterations is not None

    def content(self) -> dict[str, Any]:
        """The fields that decide the dataset, as plain JSON values; `schema` is stored as
        "schema_version", the key datasets made before schema 2 carry (so their hash holds)."""
        values = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)
                  if f.name not in RUN_FIELDS and f.name != "schema"}
        values["schema_version"] = self.schema
        return values

    def to_dict(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


RUN_FIELDS = frozenset({"out", "workers", "address", "retries"})
FIELD_NAMES = frozenset(f.name for f in dataclasses.fields(GenerateConfig))


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in sorted(value.items())}
    return value


# --------------------------------------------------------------------------------------------
# Reading YAML


def read_yaml_config(path: str | Path) -> dict[str, Any]:
    """The mapping in a YAML config file; unknown keys and bad YAML name the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"cannot read config {path}: {e.strerror or e}") from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ConfigError(f"{where}: invalid YAML: {problem}") from None
    if data is None:
        return {}
    if not isinstance(data, dict) or root is None:
        raise ConfigError(f"{path}: a generation config must be a YAML mapping of settings")
    for key_node, _ in root.value:
        key = key_node.value
        if key not in FIELD_NAMES:
            raise ConfigError(
                f"{path}:{key_node.start_mark.line + 1}: unknown setting '{key}' "
                f"(known: {', '.join(sorted(FIELD_NAMES))})"
            )
    return {str(k): v for k, v in data.items()}


# --------------------------------------------------------------------------------------------
# Resolving: defaults <- file <- flags, each value checked


def resolve(file_values: dict[str, Any], flag_values: dict[str, Any], source: str = "config") -> GenerateConfig:
    """Merge file settings and flags (None = flag not given) over the defaults, and check them.

    `source` names the file in messages about its values; flag problems name the flag.
    """
    defaults = GenerateConfig()
    merged: dict[str, Any] = {}
    origin: dict[str, str] = {}
    for name in FIELD_NAMES:
        if flag_values.get(name) is not None:
            merged[name], origin[name] = flag_values[name], "--" + name.replace("_", "-")
        elif name in file_values:
            merged[name], origin[name] = file_values[name], f"{source}: {name}"
        else:
            merged[name], origin[name] = getattr(defaults, name), f"default {name}"

    for pair in ALTERNATIVES:
        _keep_one_of(pair, file_values, flag_values, merged)

    # A mix follows --maps: keep the file's weights only if --maps names the same map types.
    if flag_values.get("maps") is not None and flag_values.get("mix") is None:
        base_maps = _names(file_values.get("maps", defaults.maps), f"{source}: maps")
        new_maps = _names(merged["maps"], origin["maps"])
        merged["mix"] = _mix_for_new_maps(new_maps, base_maps, merged["mix"], origin["mix"])

    checked = {name: _CHECKS[name](merged[name], origin[name]) for name in FIELD_NAMES}
    config = GenerateConfig(**checked)
    _check_together(config, origin)
    return config


# Settings of which exactly one is used: a size in samples or instances, a budget in iterations or seconds.
ALTERNATIVES = (("samples", "instances"), ("max_iterations", "time_limit"))


def _keep_one_of(pair: tuple[str, str], file_values: dict[str, Any], flag_values: dict[str, Any],
                 merged: dict[str, Any]) -> None:
    """The alternative given by flag, or else the only one the file gives, replaces the other."""
    given = [name for name in pair if flag_values.get(name) is not None]
    if len(given) == 2:
        raise ConfigError(f"give --{pair[0].replace('_', '-')} or --{pair[1].replace('_', '-')}, not both")
    if not given:  # a file that sets only one of the two replaces the default of the other
        in_file = [name for name in pair if name in file_values]
        given = [name for name in in_file if file_values[name] is not None] if len(in_file) == 1 else []
    if given:
        merged[pair[1] if given[0] == pair[0] else pair[0]] = None


def _mix_for_new_maps(new_maps: tuple[str, ...], base_maps: tuple[str, ...], base_mix: Any, mix_origin: str) -> Any:
    """The weights for --maps when no --mix is given: one type gets 1, a reordering keeps the weights."""
    if len(new_maps) == 1:
        return (1.0,)
    weights = _split(base_mix)
    if sorted(new_maps) == sorted(base_maps) and len(weights) == len(base_maps):
        by_name = dict(zip(base_maps, weights))
        return tuple(by_name[m] for m in new_maps)
    raise ConfigError(
        f"--maps names {len(new_maps)} map types but the mix from {mix_origin} is for "
        f"{','.join(base_maps)}; pass --mix with one weight per map type, in --maps order"
    )


def _names(value: Any, origin: str) -> tuple[str, ...]:
    items = _split(value)
    if not items or not all(isinstance(v, str) and v for v in items):
        raise ConfigError(f"{origin}: expected a comma-separated list of names, got {value!r}")
    if len(set(items)) != len(items):
        raise ConfigError(f"{origin}: a name is repeated in {','.join(items)}")
    return tuple(items)


def _split(value: Any) -> list[Any]:
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def _numbers(value: Any, origin: str, kind: type) -> tuple[Any, ...]:
    out = []
    for item in _split(value):
        try:
            number = kind(item)
        except (TypeError, ValueError):
            raise ConfigError(f"{origin}: {item!r} is not a{'n integer' if kind is int else ' number'}") from None
        if kind is int and isinstance(item, float) and item != number:
            raise ConfigError(f"{origin}: {item!r} is not an integer")
        out.append(number)
    if not out:
        raise ConfigError(f"{origin}: expected at least one value")
    return tuple(out)


def _int(value: Any, origin: str, minimum: int = 1, optional: bool = False) -> int | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise ConfigError(f"{origin}: expected an integer, got {value!r}")
    try:
        number = int(value)
    except ValueError:
        raise ConfigError(f"{origin}: expected an integer, got {value!r}") from None
    if number < minimum:
        raise ConfigError(f"{origin}: must be at least {minimum}, got {number}")
    return number


def _float(value: Any, origin: str, low: float, high: float, optional: bool = False) -> float | None:
    if value is None and optional:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{origin}: expected a number, got {value!r}") from None
    if isinstance(value, bool) or not low < number <= high:
        raise ConfigError(f"{origin}: must be in ({low:g}, {high:g}], got {value!r}")
    return number


def _check_maps(value: Any, origin: str) -> tuple[str, ...]:
    return _names(value, origin)


def _check_mix(value: Any, origin: str) -> tuple[float, ...]:
    weights = _numbers(value, origin, float)
    if any(w < 0 for w in weights):
        raise ConfigError(f"{origin}: weights must not be negative, got {','.join(map(str, weights))}")
    if abs(sum(weights) - 1.0) > MIX_TOLERANCE:
        raise ConfigError(f"{origin}: weights must sum to 1, got {','.join(map(str, weights))} (sum {sum(weights):g})")
    return weights


def _check_agents(value: Any, origin: str) -> tuple[int, ...]:
    counts = _numbers(value, origin, int)
    if any(n < 1 for n in counts):
        raise ConfigError(f"{origin}: agent counts must be positive, got {','.join(map(str, counts))}")
    return counts


def _check_expert(value: Any, origin: str) -> str:
    if value not in EXPERT_MODES:
        raise ConfigError(f"{origin}: unknown expert {value!r} (choose from {', '.join(EXPERT_MODES)})")
    return value


def _check_format(value: Any, origin: str) -> tuple[str, ...]:
    formats = _names(value, origin)
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ConfigError(f"{origin}: unknown format {unknown[0]!r} (choose from {', '.join(FORMATS)})")
    return formats


def _check_schema(value: Any, origin: str) -> int:
    number = _int(value, origin)
    if number not in SCHEMAS:
        raise ConfigError(f"{origin}: unknown storage schema {value!r} (choose from {', '.join(map(str, SCHEMAS))})")
    return number


def _check_map_params(value: Any, origin: str) -> dict[str, dict[str, Any]]:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise ConfigError(f"{origin}: expected a mapping map type -> {{parameter: value}}")
    return {str(k): dict(v) for k, v in value.items()}


def _check_optional_str(value: Any, origin: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{origin}: expected a string, got {value!r}")
    return value


def _check_str(value: Any, origin: str) -> str:
    result = _check_optional_str(value, origin)
    if result is None:
        raise ConfigError(f"{origin}: a value is required")
    return result


_CHECKS = {
    "maps": _check_maps,
    "mix": _check_mix,
    "samples": lambda v, o: _int(v, o, optional=True),
    "instances": lambda v, o: _int(v, o, optional=True),
    "agents": _check_agents,
    "expert": _check_expert,
    "time_limit": lambda v, o: _float(v, o, 0.0, float("inf"), optional=True),
    "max_iterations": lambda v, o: _int(v, o, optional=True),
    "max_episode_steps": lambda v, o: _int(v, o),
    "max_wait_fraction": lambda v, o: _float(v, o, 0.0, 1.0, optional=True),
    "format": _check_format,
    "schema": _check_schema,
    "shard_size": lambda v, o: _int(v, o),
    "shard_instances": lambda v, o: _int(v, o),
    "seed": lambda v, o: _int(v, o, minimum=0),
    "map_params": _check_map_params,
    "benchmark": _check_str,
    "out": _check_str,
    "workers": lambda v, o: _int(v, o, optional=True),
    "address": _check_optional_str,
    "retries": lambda v, o: _int(v, o, minimum=0),
}


def _check_together(config: GenerateConfig, origin: dict[str, str]) -> None:
    if len(config.mix) != len(config.maps):
        raise ConfigError(
            f"{origin['mix']}: {len(config.mix)} weights for {len(config.maps)} map types "
            f"({','.join(config.maps)}); give one weight per map type, in --maps order"
        )
    for first, second in ALTERNATIVES:
        if (getattr(config, first) is None) == (getattr(config, second) is None):
            raise ConfigError(f"{origin[first]}: set exactly one of {first} and {second}")
