"""Generation config: defaults, YAML, flag overrides, every bad value, the content hash."""

from __future__ import annotations

from pathlib import Path

import pytest

import yaml

from pipeline.config import ConfigError, GenerateConfig, load_config

REPO = Path(__file__).resolve().parents[2]
CONFIGS = REPO / "configs" / "generate"


@pytest.fixture
def resolve(tmp_path):
    """`resolve(file values, flags)`: the config of a YAML file holding those values, and flags."""
    def resolve(file_values: dict, flags: dict, name: str = "c.yaml") -> GenerateConfig:
        path = tmp_path / name
        path.write_text(yaml.safe_dump(file_values))
        return load_config(path, flags)[0]
    return resolve


def test_default_yaml_is_exactly_the_embedded_defaults():
    assert load_config(CONFIGS / "default.yaml")[0] == GenerateConfig() == load_config()[0]
    assert GenerateConfig().out == "./data/default"


def test_paper_config_resolves_to_the_paper_scale_mix():
    config, _ = load_config(CONFIGS / "lcmapf.yaml")
    assert config.maps == ("mazes", "random", "house") and config.mix == (0.6, 0.2, 0.2)
    assert config.samples == 23_500_000 and config.max_wait_fraction == 0.2


def test_flags_override_file_which_overrides_defaults(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("seed: 7\nagents: [8, 16]\nshard_size: 64\n")
    config, given = load_config(path, {"seed": "9", "expert.mode": "lacam"}, ["shard_size=32", "seed=8"])
    assert given == {"seed", "agents", "shard_size", "expert.mode"}
    assert config.shard_size == 32  # --set wins over the file
    config = load_config(path, {"seed": "9", "expert.mode": "lacam"})[0]
    assert config.seed == 9 and config.agents == (8, 16) and config.shard_size == 64 and config.expert.mode == "lacam"
    assert config.expert.max_iterations == 10000  # untouched default


def test_a_size_or_budget_flag_replaces_the_other_kind(resolve):
    assert resolve({}, {"instances": "12"}).unit == "instances"
    assert resolve({"samples": None, "instances": 5}, {"samples": "100"}).target == 100
    assert resolve({"instances": 5}, {}).unit == "instances"  # a file giving only instances
    timed = resolve({}, {"expert.time_limit": "0.5"})
    assert timed.expert.time_limit == 0.5 and timed.expert.max_iterations is None and not timed.deterministic
    assert resolve({"expert": {"time_limit": 2}}, {"expert.max_iterations": "50"}).expert.max_iterations == 50
    assert resolve({"expert": {"time_limit": 2}}, {}).expert.time_limit == 2.0  # a file giving only a time limit
    with pytest.raises(ConfigError, match="give --max-iterations or --time-limit, not both"):
        resolve({}, {"expert.max_iterations": "1", "expert.time_limit": "1"})
    with pytest.raises(ConfigError, match="not both"):
        resolve({}, {"samples": "1", "instances": "1"})
    with pytest.raises(ConfigError, match="exactly one of samples and instances"):
        resolve({"samples": 10, "instances": 10}, {})
    with pytest.raises(ConfigError, match="exactly one of expert.max_iterations and expert.time_limit"):
        resolve({"expert": {"max_iterations": None, "time_limit": None}}, {})


def test_mix_follows_maps_by_name(resolve):
    reordered = resolve({}, {"maps": "random,house,mazes"})
    assert reordered.mix == (0.2, 0.2, 0.6)
    assert resolve({}, {"maps": "random"}).mix == (1.0,)
    assert resolve({}, {"maps": "random,mazes", "mix": "0.5,0.5"}).mix == (0.5, 0.5)
    with pytest.raises(ConfigError, match="pass --mix"):
        resolve({}, {"maps": "random,mazes"})


@pytest.mark.parametrize(
    "flags, message",
    [
        ({"mix": "0.5,0.2,0.2"}, "sum to 1"),
        ({"mix": "0.5,0.5"}, "2 weights for 3 map types"),
        ({"mix": "1.2,-0.2,0"}, "negative"),
        ({"mix": "a,b,c"}, "expected a number"),
        ({"maps": "random,random"}, "repeated"),
        ({"agents": "16,0"}, "--agents: must be at least 1, got 0"),
        ({"agents": "16,x"}, "expected an integer, got 'x'"),
        ({"expert.mode": "astar"}, "--expert: unknown expert"),
        ({"format": "zarr,parquet"}, "unknown format"),
        ({"samples": "0"}, "at least 1"),
        ({"samples": "many"}, "expected an integer"),
        ({"expert.time_limit": "0"}, "--time-limit"),
        ({"max_wait_fraction": "1.5"}, "max-wait-fraction"),
        ({"seed": "-1"}, "at least 0"),
        ({"workers": "0"}, "--workers"),
        ({"shard_size": "0"}, "--shard-size"),
    ],
)
def test_bad_flag_values_name_the_flag(resolve, flags, message):
    with pytest.raises(ConfigError, match=message):
        resolve({}, flags)


def test_bad_file_values_name_the_file(resolve):
    with pytest.raises(ConfigError, match=r"my\.yaml:\d+: mix: weights must sum to 1"):
        resolve({"mix": [0.3, 0.3, 0.3]}, {}, name="my.yaml")
    with pytest.raises(ConfigError, match="mapping map type"):
        resolve({"map_params": {"random": 3}}, {})


def test_yaml_problems_name_file_and_line(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("seed: 1\nsampels: 10\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:2: unknown setting 'sampels'"):
        load_config(path)
    path.write_text("seed: 1\nmix: [0.5, 0.5\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:\d+: invalid YAML"):
        load_config(path)
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="YAML mapping"):
        load_config(path)
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.yaml")
    path.write_text("")
    assert load_config(path)[0] == GenerateConfig()
    with pytest.raises(ConfigError, match=r"--set sampels=3: unknown setting 'sampels' \(did you mean 'samples'\?\)"):
        load_config(None, {}, ["sampels=3"])


def test_content_ignores_run_settings_and_follows_content(resolve):
    base = resolve({}, {})
    same = resolve({}, {"workers": "1", "out": "/elsewhere", "address": "host:1", "retries": "0"})
    other = resolve({}, {"seed": "1"})
    assert base.content() == same.content()
    assert base.content() != other.content()
    assert "workers" not in base.content() and "out" not in base.content()
    assert base.to_dict()["out"] == "./data/default"


def test_the_neighbour_rule_is_content_and_the_default_keeps_earlier_hashes():
    """`neighbours` decides the tokens, so a non-default rule is in the manifest's content; the
    default is left out, so a dataset made before the option continues with the same hash."""
    default = GenerateConfig()
    assert default.neighbours == "path" and "neighbours" not in default.content()
    manhattan = load_config(overrides=["neighbours=manhattan"])[0]
    assert manhattan.content() == {**default.content(), "neighbours": "manhattan"}
    assert load_config(CONFIGS / "lcmapf.yaml")[0].neighbours == "manhattan"
    earlier = {k: v for k, v in default.to_dict().items() if k != "neighbours"}  # a manifest before the option
    assert GenerateConfig.from_dict(earlier) == default
    with pytest.raises(ConfigError, match="--set neighbours: unknown neighbour rule 'euclid'"):
        load_config(overrides=["neighbours=euclid"])


def test_the_expert_section_and_the_old_keys_each_get_one_line_naming_the_new_key(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text("seed: 1\nmax_iterations: 50\n")
    with pytest.raises(ConfigError, match=r"^\S*old\.yaml:2: 'max_iterations' is now 'expert.max_iterations'$"):
        load_config(path)
    path.write_text("expert: lacam\n")  # the old scalar where the section is now
    with pytest.raises(ConfigError, match=r"old\.yaml:1: 'expert' is now 'expert.mode'$"):
        load_config(path)
    with pytest.raises(ConfigError, match=r"^--set time_limit=1: 'time_limit' is now 'expert.time_limit'$"):
        load_config(overrides=["time_limit=1"])
    path.write_text("expert:\n  mode: lacam\n  max_iterations: 50\n")
    config = load_config(path)[0]
    assert (config.expert.mode, config.expert.max_iterations) == ("lacam", 50)
    assert load_config(overrides=["expert.max_iterations=7"])[0].expert.max_iterations == 7


def test_the_stored_config_keeps_its_names_so_that_existing_datasets_keep_their_hash():
    """Manifests written before the `expert:` section store `expert`, `max_iterations` and
    `time_limit` at the top level: `to_dict` / `content` still do, and `from_dict` reads them."""
    from storage.manifest import config_hash

    default = GenerateConfig()
    assert {"expert": "lacam*", "max_iterations": 10000, "time_limit": None}.items() <= default.content().items()
    assert "mode" not in default.to_dict() and GenerateConfig.from_dict(default.to_dict()) == default
    # the content hashes of datasets made by the code before the section (measured with it)
    assert config_hash(default.content()) == "131e163cd34f80b128378490bee0d5f407c0999c2e6698963973df3472fbf885"
    timed = load_config(None, {"expert.time_limit": "0.5", "expert.mode": "lacam"})[0]
    assert config_hash(timed.content()) == "b17c440f11e1d4d6dbb295a7dd73920aa680ee1f581d754947ecf3ff471fc74b"
    assert GenerateConfig.from_dict({**default.to_dict(), "expert": "lacam", "max_iterations": None,
                                     "time_limit": 0.5}) == timed
