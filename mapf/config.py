"""The configuration layer every command shares: a YAML file, `--set key=value`, flags, checks.

`pipeline generate`, `pipeline relabel`, `training fit` and `training evaluate` each declare
their settings as a schema, `{dotted key: Setting(default, check)}`, and resolve it:

    values = resolve(SCHEMA, path="configs/train/quick.yaml", overrides=["optim.lr=1e-3"],
                     flags={"trainer.max_steps": ("--max-steps", 200)})
    values["optim.lr"]              # checked and converted
    values.origin("optim.lr")       # "--set optim.lr", "quick.yaml:14: optim.lr", "default optim.lr"

Later sources win: the schema's defaults, then the file, then `--set`, then the command's own
flags. Every key is checked before the command does any work; a problem is one `ConfigError`
line that names where the value came from (the flag, or the file and line), and an unknown key
is refused with the nearest valid name. It lives in the lowest package because every layer's
command uses it.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import yaml

Check = Callable[[Any], Any]  # returns the converted value or raises ValueError("what is wrong")


class ConfigError(ValueError):
    """A setting that cannot be used; the message is one line naming its source."""


@dataclass(frozen=True)
class Setting:
    """One key of a schema: its default and the check that converts a given value."""

    default: Any
    check: Check


# --------------------------------------------------------------------------------------------
# Checks: each converts a value from YAML, a flag or `--set` (strings included) or says why not.


def _optional(check: Check, optional: bool) -> Check:
    return (lambda value: None if value is None else check(value)) if optional else check


def integer(minimum: int | None = None, maximum: int | None = None, *, optional: bool = False) -> Check:
    def check(value: Any) -> int:
        number = _to_int(value)
        if minimum is not None and number < minimum:
            raise ValueError(f"must be at least {minimum}, got {number}")
        if maximum is not None and number > maximum:
            raise ValueError(f"must be at most {maximum}, got {number}")
        return number
    return _optional(check, optional)


def _to_int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"expected an integer, got {value!r}")
    try:
        number = int(value)
    except ValueError:
        raise ValueError(f"expected an integer, got {value!r}") from None
    if isinstance(value, float) and value != number:
        raise ValueError(f"expected an integer, got {value!r}")
    return number


def number(low: float | None = None, high: float | None = None, *, low_open: bool = False,
           high_open: bool = False, optional: bool = False) -> Check:
    """A float in [low, high] (either end open with `low_open` / `high_open`, or absent)."""
    def check(value: Any) -> float:
        result = _to_float(value)
        too_low = low is not None and (result <= low if low_open else result < low)
        too_high = high is not None and (result >= high if high_open else result > high)
        if too_low or too_high:
            left = "-inf" if low is None else f"{low:g}"
            right = "inf" if high is None else f"{high:g}"
            raise ValueError(f"must be in {'(' if low_open or low is None else '['}{left}, {right}"
                             f"{')' if high_open or high is None else ']'}, got {result:g}")
        return result
    return _optional(check, optional)


def _to_float(value: Any) -> float:
    # YAML 1.1 reads `1e-4` (no dot) as a string: a number written so is still a number.
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"expected a number, got {value!r}")
    try:
        return float(value)
    except ValueError:
        raise ValueError(f"expected a number, got {value!r}") from None


def boolean() -> Check:
    words = {"true": True, "false": False}

    def check(value: Any) -> bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in words:
            return words[value.lower()]
        raise ValueError(f"expected true or false, got {value!r}")
    return check


def text(*, optional: bool = False) -> Check:
    def check(value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise ValueError(f"expected a non-empty string, got {value!r}")
        return value
    return _optional(check, optional)


def choice(options: Iterable[Any], *, what: str = "value", optional: bool = False) -> Check:
    options = tuple(options)

    def check(value: Any) -> Any:
        for option in options:  # "32" from a flag is the option 32; True is not the option 1
            if type(option) is type(value) and option == value or isinstance(value, str) and str(option) == value:
                return option
        hint = _nearest(str(value), map(str, options)) or f" (choose from {', '.join(map(str, options))})"
        raise ValueError(f"unknown {what} {value!r}{hint}")
    return _optional(check, optional)


def items(value: Any) -> list[Any]:
    """A list from a YAML list or a comma-separated string (flags)."""
    if isinstance(value, str):
        return [part.strip() for part in value.split(",") if part.strip()]
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def list_of(check: Check, *, minimum_length: int = 1, unique: bool = False, optional: bool = False) -> Check:
    """A tuple of values, each passing `check`, from a list or a comma-separated string."""
    def check_list(value: Any) -> tuple[Any, ...]:
        converted = [check(item) for item in items(value)]
        if len(converted) < minimum_length:
            raise ValueError(f"expected at least {minimum_length} value(s), got {value!r}")
        if unique and len(set(converted)) != len(converted):
            raise ValueError(f"a value is repeated in {','.join(map(str, converted))}")
        return tuple(converted)
    return _optional(check_list, optional)


def mapping(*, optional: bool = False) -> Check:
    def check(value: Any) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise ValueError(f"expected a mapping, got {value!r}")
        return {str(k): v for k, v in value.items()}
    return _optional(check, optional)


def settings_of(schema: Callable[[], Mapping[str, Setting]]) -> Check:
    """Another command's settings (a DAgger stage's): a mapping, nested or by dotted key, as
    dotted keys of that command's `schema` (a mapping value of one of its keys stays whole).
    Its keys and values are checked by that command, given them as `Values.assignments`."""
    def check(value: Any) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise ValueError(f"expected a mapping of settings (key: value), got {value!r}")
        sections, flat = _sections(schema()), {}

        def walk(node: dict[Any, Any], prefix: str) -> None:
            for key, item in node.items():
                if f"{prefix}{key}" in sections and isinstance(item, dict):
                    walk(item, f"{prefix}{key}.")
                else:
                    flat[f"{prefix}{key}"] = item
        walk(value, "")
        return flat
    return check


def any_value(value: Any) -> Any:
    return value


# --------------------------------------------------------------------------------------------
# Reading


def _nearest(key: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _unknown(key: str, schema: Mapping[str, Setting], renamed: Mapping[str, str]) -> str:
    """`unknown setting 'x' (did you mean 'y'?)`; a section's keys are listed when nothing is close;
    a key of an older version names its new one (`renamed`: old key -> new key)."""
    if key in renamed:
        return f"'{key}' is now '{renamed[key]}'"
    hint = _nearest(key, schema)
    if not hint:
        section = key.rpartition(".")[0]
        known = sorted(k for k in schema if k.rpartition(".")[0] == section)
        hint = f" (known: {', '.join(known)})" if known else ""
    return f"unknown setting '{key}'{hint}"


def _sections(schema: Mapping[str, Setting]) -> set[str]:
    return {key.rsplit(".", i)[0] for key in schema for i in range(1, key.count(".") + 1)}


# The configs that ship with the package: the repository's configs/, which a wheel carries as
# mapf/configs/ (pyproject.toml), one folder per command ("generate", "train", "eval", "scale",
# "dagger"), so that `--config quick` works from any folder.
PACKAGED = "mapf.configs"


def packaged_names(kind: str) -> list[str]:
    """The names of the packaged configs of `kind` (`quick` for configs/train/quick.yaml)."""
    folder = resources.files(PACKAGED).joinpath(kind)
    return sorted(entry.name.removesuffix(".yaml") for entry in folder.iterdir() if entry.name.endswith(".yaml"))


def config_file(given: str | Path, kind: str) -> Path:
    """The file a `--config` names: an existing path as given; else a packaged config, by name
    (`quick`: kind's folder) or by its path in the repository (`configs/train/quick.yaml`, as the
    dagger configs name their fit's), so that both work outside it; an unknown name is one line
    listing the known ones. Any other path is returned as given (`read_file` names it missing)."""
    path = Path(given)
    if path.exists() or len(path.parts) > 1 and path.parts[0] != "configs":
        return path
    parts = (kind, f"{path.name}.yaml") if len(path.parts) == 1 else path.parts[1:]
    entry = resources.files(PACKAGED)
    for part in parts:
        entry = entry.joinpath(part)  # one part at a time: Python 3.11's joinpath of a multiplexed folder
    if not entry.is_file():
        raise ConfigError(f"{given}: no such file, nor a packaged {kind} config "
                          f"(known: {', '.join(packaged_names(kind))})")
    return Path(str(entry))


def read_file(path: str | Path, schema: Mapping[str, Setting],
              renamed: Mapping[str, str] = {}) -> tuple[dict[str, Any], dict[str, int]]:
    """The file's values by dotted key, and the line of each; unknown keys and bad YAML raise
    `ConfigError` naming the file and line. Hyphens in keys are read as underscores."""
    path = Path(path)
    try:
        source = path.read_text()
    except OSError as error:
        raise ConfigError(f"{path}: cannot read config: {error.strerror or error}") from None
    return read_text(source, str(path), schema, renamed)


def read_text(source: str, where: str, schema: Mapping[str, Setting],
              renamed: Mapping[str, str] = {}) -> tuple[dict[str, Any], dict[str, int]]:
    """`read_file` of YAML text; messages name `where` and the line."""
    path = where
    try:
        root = yaml.compose(source, Loader=yaml.SafeLoader)
        yaml.safe_load(source)  # the constructor's own errors (e.g. bad tags) with their line
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ConfigError(f"{where}: invalid YAML: {problem}") from None
    if root is None:
        return {}, {}
    if not isinstance(root, yaml.MappingNode):
        raise ConfigError(f"{path}: a config must be a YAML mapping of settings")
    sections = _sections(schema)
    values: dict[str, Any] = {}
    lines: dict[str, int] = {}

    def walk(node: yaml.MappingNode, prefix: str) -> None:
        for key_node, value_node in node.value:
            key = prefix + str(key_node.value).replace("-", "_")
            line = key_node.start_mark.line + 1
            if key in sections and isinstance(value_node, yaml.MappingNode):
                walk(value_node, key + ".")
            elif key in schema:
                values[key] = yaml.safe_load(yaml.serialize(value_node))
                lines[key] = line
                _item_lines(value_node, key, lines)
            elif key in sections and key not in renamed:  # (a renamed key may be a section's name now)
                raise ConfigError(f"{path}:{line}: {key}: expected a mapping of settings")
            else:
                raise ConfigError(f"{path}:{line}: {_unknown(key, schema, renamed)}")
    walk(root, "")
    return values, lines


def _item_lines(node: yaml.Node, key: str, lines: dict[str, int]) -> None:
    """The line of every item of a mapping value, at any depth (`train.settings.optim.lr`), so
    that another command's settings in it are named by their own line (`Values.assignments`)."""
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            item = f"{key}.{key_node.value}"
            lines[item] = key_node.start_mark.line + 1
            _item_lines(value_node, item, lines)


@dataclass(frozen=True)
class Assignment:
    """A `--set` already read, with where it came from: an item of another command's settings
    in a config file (a DAgger loop's `expert.settings`), named by its own line."""

    key: str
    value: Any
    origin: str  # "cpu-recipe.yaml:14: expert.settings.seed"


def mapping_owner(key: str, schema: Mapping[str, Setting]) -> str | None:
    """The setting whose mapping value `key` names one item of (`expert.settings` for
    `expert.settings.seed`: a DAgger stage's settings), or None."""
    parts = key.split(".")
    for end in range(len(parts) - 1, 0, -1):
        owner = ".".join(parts[:end])
        if owner in schema:
            return owner if isinstance(schema[owner].default, dict) else None
    return None


def parse_override(assignment: str | Assignment, schema: Mapping[str, Setting],
                   renamed: Mapping[str, str] = {}) -> Assignment:
    """`dotted.key=value` (the value read as YAML) from `--set`, or an `Assignment`, its key checked."""
    if isinstance(assignment, Assignment):
        if assignment.key not in schema:
            raise ConfigError(f"{assignment.origin}: {_unknown(assignment.key, schema, renamed)}")
        return assignment
    key, equals, raw = assignment.partition("=")
    key = key.strip().replace("-", "_")
    if not equals or not key:
        raise ConfigError(f"--set {assignment}: expected KEY=VALUE")
    if key not in schema and mapping_owner(key, schema) is None:
        raise ConfigError(f"--set {assignment}: {_unknown(key, schema, renamed)}")
    try:
        return Assignment(key, yaml.safe_load(raw), f"--set {key}")
    except yaml.YAMLError:
        return Assignment(key, raw, f"--set {key}")


# --------------------------------------------------------------------------------------------
# Resolving


class Values(Mapping[str, Any]):
    """Resolved settings by dotted key, each with where it came from."""

    def __init__(self, values: dict[str, Any], origins: dict[str, str], given: dict[str, str]) -> None:
        self._values, self._origins, self.given = values, origins, given  # given: key -> file|set|flag

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def origin(self, key: str) -> str:
        return self._origins[key]

    def error(self, key: str, problem: str) -> ConfigError:
        """A `ConfigError` about `key`, naming where its value came from."""
        return ConfigError(f"{self._origins[key]}: {problem}")

    def replace(self, key: str, value: Any, origin: str | None = None) -> None:
        self._values[key] = value
        if origin is not None:
            self._origins[key] = origin

    def assignments(self, key: str) -> list[Assignment]:
        """The items of a mapping value (another command's settings, checked with `settings_of`),
        as `--set`s for that command, each named by its own line where a file gave it."""
        return [Assignment(item, value, self._origins.get(f"{key}.{item}", f"{self._origins[key]}.{item}"))
                for item, value in self._values[key].items()]

    def nested(self, prefix: str = "") -> dict[str, Any]:
        """The values under `prefix` as nested dicts (`optim.lr` -> {"optim": {"lr": ...}})."""
        tree: dict[str, Any] = {}
        for key, value in self._values.items():
            if not key.startswith(prefix):
                continue
            *parents, leaf = key[len(prefix):].split(".")
            node = tree
            for parent in parents:
                node = node.setdefault(parent, {})
            node[leaf] = value
        return tree


def collect(schema: Mapping[str, Setting], *, path: str | Path | None = None,
            overrides: Iterable[str | Assignment] = (),
            flags: Mapping[str, tuple[str, Any]] | None = None, mapping: Mapping[str, Any] | None = None,
            where: str = "settings", renamed: Mapping[str, str] = {}, kind: str | None = None) -> Values:
    """The raw values, unchecked: defaults <- file (or a nested `mapping` of the same keys, from
    code, its values' origins named `where`) <- `--set` <- flags (`{key: (flag, value)}`, a value
    of None meaning "not given"); `overrides` are `--set` strings or `Assignment`s. `check` converts them; a command may adjust raw values in
    between (e.g. one of two alternatives replacing the other). A key in `renamed` (old -> new)
    is refused with one line naming its new key. With `kind`, `path` may name a packaged config
    of that kind (`config_file`)."""
    values = {key: setting.default for key, setting in schema.items()}
    origins = {key: f"default {key}" for key in schema}
    given: dict[str, str] = {}
    if path is not None and kind is not None:
        path = config_file(path, kind)
    if path is not None or mapping is not None:
        source = str(path) if mapping is None else where
        file_values, lines = (read_file(path, schema, renamed) if mapping is None else
                              read_text(yaml.safe_dump(dict(mapping)), source, schema, renamed))
        for key, line in lines.items():  # the items of mapping values too (Values.assignments)
            origins[key] = f"{source}:{line}: {key}"
        for key, value in file_values.items():
            values[key], given[key] = value, "file"

    def give(key: str, value: Any, origin: str, how: str) -> None:
        for item in [item for item in origins if item.startswith(key + ".")]:
            del origins[item]  # a file's items of a mapping value this one replaces
        values[key], origins[key], given[key] = value, origin, how
    for override in overrides:
        assignment = parse_override(override, schema, renamed)
        owner = None if assignment.key in schema else mapping_owner(assignment.key, schema)
        if owner is None:
            give(assignment.key, assignment.value, assignment.origin, "set")
        else:  # one item of a mapping value, the rest kept (later items win over the file's)
            item = assignment.key[len(owner) + 1:]
            values[owner] = {**(values[owner] or {}), item: assignment.value}
            origins[assignment.key], given[owner] = assignment.origin, "set"
    for key, (flag, value) in (flags or {}).items():
        if value is not None:
            give(key, value, flag, "flag")
    return Values(values, origins, given)


def check(schema: Mapping[str, Setting], values: Values) -> Values:
    """Every value through its setting's check, in place; the first problem raises."""
    for key, setting in schema.items():
        try:
            values.replace(key, setting.check(values[key]))
        except ValueError as error:
            raise values.error(key, str(error)) from None
    return values


def resolve(schema: Mapping[str, Setting], **sources: Any) -> Values:
    """`collect` then `check`: the settings of one command, every one checked."""
    return check(schema, collect(schema, **sources))


def dataclass_schema(cls: type, prefix: str = "", defaults: Any = None) -> dict[str, Setting]:
    """The settings of a dataclass whose fields carry their check in `metadata["check"]`; a field
    whose default is itself such a dataclass (made with `section`) is a section of dotted keys,
    its defaults that instance's values (`defaults`: an instance whose values are the defaults)."""
    schema = {}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        if defaults is not None:
            default = getattr(defaults, f.name)
        if f.metadata.get("section"):
            schema.update(dataclass_schema(type(default), f"{prefix}{f.name}.", default))
        else:
            schema[prefix + f.name] = Setting(default, f.metadata.get("check", any_value))
    return schema


def section(cls: type, **defaults: Any) -> Any:
    """A dataclass field holding a nested settings dataclass: the keys `<field>.<its fields>`,
    with `defaults` in place of the class's own (one section type, each command's defaults)."""
    return dataclasses.field(default_factory=functools.partial(cls, **defaults), metadata={"section": True})


def build(cls: type, values: Mapping[str, Any], prefix: str = "") -> Any:
    """The (frozen) settings dataclass `cls` from checked values by dotted key (`resolve`'s), its
    sections built the same way: `settings.relabel.every` for `values["relabel.every"]`."""
    fields = {}
    for f in dataclasses.fields(cls):
        if f.metadata.get("section"):
            default = f.default_factory()  # type: ignore[misc]
            fields[f.name] = build(type(default), values, f"{prefix}{f.name}.")
        else:
            fields[f.name] = values[prefix + f.name]
    return cls(**fields)


def flatten(settings: Any, prefix: str = "") -> dict[str, Any]:
    """A settings dataclass's values by dotted key, as `build` reads them."""
    values = {}
    for f in dataclasses.fields(settings):
        if f.metadata.get("section"):
            values.update(flatten(getattr(settings, f.name), f"{prefix}{f.name}."))
        else:
            values[prefix + f.name] = getattr(settings, f.name)
    return values


def checked(default: Any, check: Check, **field_options: Any) -> Any:
    """A dataclass field with its check, for `dataclass_schema` and `check_fields`."""
    if isinstance(default, (dict, list)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata={"check": check},
                                 **field_options)
    return dataclasses.field(default=default, metadata={"check": check}, **field_options)


def check_fields(instance: Any, where: str = "") -> None:
    """Run every field's check on a dataclass built in code (the same checks a file gets)."""
    for f in dataclasses.fields(instance):
        if "check" in f.metadata:
            try:
                f.metadata["check"](getattr(instance, f.name))
            except ValueError as error:
                raise ConfigError(f"{where}{f.name}: {error}") from None
