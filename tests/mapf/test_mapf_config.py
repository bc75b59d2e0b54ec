"""The settings layer's sections: nested settings dataclasses resolve by dotted key and build
back into frozen instances; a mapping's origin names where it came from."""

import dataclasses
from dataclasses import dataclass

import pytest

from mapf.config import ConfigError, build, checked, collect, dataclass_schema, integer, resolve, section


@dataclass(frozen=True)
class Inner:
    every: int = checked(4, integer(minimum=1))
    sizes: list = checked([1, 2], lambda v: [int(x) for x in v])


@dataclass(frozen=True)
class Outer:
    seed: int = checked(0, integer(minimum=0))
    relabel: Inner = section(Inner)


def test_a_section_is_its_fields_under_a_dotted_prefix():
    assert set(dataclass_schema(Outer)) == {"seed", "relabel.every", "relabel.sizes"}


def test_build_returns_frozen_nested_settings_from_every_source(tmp_path):
    config = tmp_path / "loop.yaml"
    config.write_text("relabel:\n  every: 7\n")
    values = resolve(dataclass_schema(Outer), path=config, overrides=["seed=3"])
    settings = build(Outer, values)
    assert settings == Outer(seed=3, relabel=Inner(every=7))
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.relabel.every = 1  # type: ignore[misc]


def test_a_bad_value_in_a_section_names_the_file_and_line(tmp_path):
    config = tmp_path / "loop.yaml"
    config.write_text("seed: 1\nrelabel:\n  every: 0\n")
    with pytest.raises(ConfigError, match=r"loop.yaml:3: relabel.every: must be at least 1"):
        resolve(dataclass_schema(Outer), path=config)


def test_values_from_a_mapping_name_their_source():
    values = collect(dataclass_schema(Outer), mapping={"relabel": {"every": 2}}, where="dagger.json")
    assert values.origin("relabel.every") == "dagger.json:2: relabel.every"
    assert values.origin("seed") == "default seed"


def test_a_renamed_key_names_its_new_key_in_a_file_and_in_set(tmp_path):
    config = tmp_path / "old.yaml"
    config.write_text("seed: 1\nevery: 3\n")
    renamed = {"every": "relabel.every"}
    with pytest.raises(ConfigError, match=r"old.yaml:2: 'every' is now 'relabel.every'"):
        collect(dataclass_schema(Outer), path=config, renamed=renamed)
    with pytest.raises(ConfigError, match=r"--set every=3: 'every' is now 'relabel.every'"):
        collect(dataclass_schema(Outer), overrides=["every=3"], renamed=renamed)


@dataclass(frozen=True)
class Other:
    relabel: Inner = section(Inner, every=9)  # the same section type, this command's default


def test_a_section_can_give_its_type_other_defaults():
    assert dataclass_schema(Other)["relabel.every"].default == 9
    assert dataclass_schema(Outer)["relabel.every"].default == 4
    assert build(Other, resolve(dataclass_schema(Other))) == Other() == Other(relabel=Inner(every=9))


def test_set_changes_one_item_of_a_mapping_setting_and_keeps_the_rest(tmp_path):
    from mapf.config import Setting, mapping

    schema = {"stage.settings": Setting({}, mapping()), "seed": Setting(0, integer())}
    config = tmp_path / "loop.yaml"
    config.write_text("stage:\n  settings: {maps: [random], seed: 7}\n")
    values = resolve(schema, path=config, overrides=["stage.settings.seed=8", "stage.settings.agents=[16]"])
    assert values["stage.settings"] == {"maps": ["random"], "seed": 8, "agents": [16]}
    assert values.origin("stage.settings.seed") == "--set stage.settings.seed"
    with pytest.raises(ConfigError, match="unknown setting 'seed.x'"):
        resolve(schema, overrides=["seed.x=1"])  # not a mapping setting: no items
