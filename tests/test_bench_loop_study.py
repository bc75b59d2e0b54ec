"""bench/loop_study.py: each variant's loop differs from the recipe by its own settings alone."""

import shutil
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import loop_study  # noqa: E402
import pytest  # noqa: E402
from mapf.config import ConfigError  # noqa: E402
from pipeline import dagger  # noqa: E402
from pipeline.dagger_state import State  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def test_a_variant_appends_its_settings_to_every_fit(tmp_path):
    flags = {"out": str(tmp_path / "x"), "workers": 1, "threads": None}
    base = dagger.load_plan(str(loop_study.RECIPE), ["rounds=1"], flags)
    config, settings = loop_study.STUDIES["options"]["future_actions"]
    overrides = loop_study.variant_overrides(config, settings, ["rounds=1"], flags)
    plan = dagger.load_plan(str(config), overrides, flags)
    assert plan.settings.train.settings == {**base.settings.train.settings, "loss.future_actions": [4, 2, 1]}
    assert plan.settings.round == base.settings.round and plan.settings.rounds == 1
    assert plan.identity != base.identity
    assert loop_study.variant_overrides(config, [], ["rounds=1"], flags) == ["rounds=1"]


def test_unknown_variants_are_refused_with_exit_2():
    done = subprocess.run([sys.executable, "bench/loop_study.py", "--study", "options", "--variants", "base,nope"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "nope; the options study has base, future_actions" in done.stderr


def test_the_ddg_loop_reads_the_periodic_loops_expert_data_and_round_0_and_others_do_not(tmp_path):
    plans = {name: dagger.load_plan(str(config), ["rounds=1"], {"out": str(tmp_path / name)})
             for name, (config, _) in loop_study.STUDIES["ddg"].items()}
    assert loop_study._same_dataset(plans["ddg"].expert_config, plans["periodic"].expert_config)
    reseeded = tmp_path / "reseeded.yaml"  # the recipe with another expert data seed
    reseeded.write_text(loop_study.RECIPE.read_text().replace("    seed: 7\n", "    seed: 8\n"))
    other = dagger.load_plan(str(reseeded), ["rounds=1"], {"out": str(tmp_path / "o")})
    assert other.expert_config.seed == 8
    assert not loop_study._same_dataset(other.expert_config, plans["periodic"].expert_config)
    assert loop_study._same_round_zero(plans["ddg"], plans["periodic"])
    assert not loop_study._same_round_zero(other, plans["periodic"])
    flags = {"out": str(tmp_path / "f")}  # the options study's variants fit round 0 otherwise
    config, settings = loop_study.STUDIES["options"]["future_actions"]
    variant = dagger.load_plan(str(config), loop_study.variant_overrides(config, settings, ["rounds=1"], flags), flags)
    assert loop_study._same_dataset(variant.expert_config, plans["periodic"].expert_config)
    assert not loop_study._same_round_zero(variant, plans["periodic"])


def test_a_later_loop_resumes_with_what_it_reuses_from_the_first(tmp_path, dataset):
    """The DDG loop's state records the periodic loop's expert data and round-0 pick: checking
    the settings before the first loop runs must not hold the folder against the overrides it
    gets afterwards, and with them the folder is its own."""
    (periodic_config, _), (ddg_config, _) = loop_study.STUDIES["ddg"]["periodic"], loop_study.STUDIES["ddg"]["ddg"]
    first = dagger.load_plan(str(periodic_config), ["rounds=1"], {"out": str(tmp_path / "periodic")})
    shutil.copytree(dataset, first.expert_data)  # as if the first loop had run round 0
    pick = tmp_path / "periodic" / "pick.ckpt"
    pick.write_bytes(b"the round-0 pick")
    State(first.out, first.identity, first.recorded_settings()).finish(
        "round_0/select", {"checkpoint": str(pick), "success": 0.25})
    flags = {"out": str(tmp_path / "ddg")}
    draft = dagger.load_plan(str(ddg_config), ["rounds=1"], flags)
    reused = loop_study.reused_from_first(draft, first)
    assert reused == [f"init.checkpoint={pick}", f"expert.data={first.expert_data}"]
    later = dagger.load_plan(str(ddg_config), ["rounds=1", *reused], flags)
    assert later.init_checkpoint == pick and later.expert_config is None
    State(later.out, later.identity, later.recorded_settings()).save()  # the later loop has started

    with pytest.raises(ConfigError, match="holds a DAgger loop of another config"):
        dagger.load_plan(str(ddg_config), ["rounds=1"], flags)  # without what it reuses: not its loop
    draft = dagger.load_plan(str(ddg_config), ["rounds=1"], flags, check_state=False)
    assert loop_study.reused_from_first(draft, first) == reused
    assert loop_study.variant_overrides(ddg_config, {"model.head_norm": "sequence"}, ["rounds=1"], flags)
    assert dagger.load_plan(str(ddg_config), ["rounds=1", *reused], flags).identity == later.identity
