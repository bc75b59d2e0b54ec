"""A checked DAgger loop: its settings and every stage's config, resolved before any work.

Every problem is one `ConfigError` line naming its source: the loop's key (`--set rounds`,
`cpu-recipe.yaml:14: relabel.every`) or a stage setting's own line
(`cpu-recipe.yaml:17: relabel.settings.agents`).
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapf.config import Assignment, ConfigError, Values, build, config_file, flatten, resolve
from mapf.io_util import output_folder_problem
from pipeline.config import GenerateConfig
from pipeline.dagger_settings import RENAMED, SCHEMA, DaggerSettings, identity, resumes
from pipeline.dagger_state import STATE, read_state
from pipeline.relabel_settings import SECTION, RelabelSettings

if TYPE_CHECKING:
    from training import FitConfig


@dataclass(frozen=True)
class Plan:
    settings: DaggerSettings
    out: Path
    expert_config: GenerateConfig | None  # None when expert.data is reused or not needed
    relabel_config: GenerateConfig  # of the relabel instances (out and seed set per round)
    train_config: Path
    # train.settings and round.settings as `training fit` --sets, each named by its source
    train_settings: tuple[Assignment, ...]
    round_settings: tuple[Assignment, ...]
    init_checkpoint: Path | None
    init_sha256: str | None  # the starting policy's content
    identity: str  # of every setting that decides the loop's results (dagger_settings.identity)

    def round_dir(self, k: int) -> Path:
        return self.out / f"round_{k}"

    @property
    def expert_data(self) -> Path:
        return Path(self.settings.expert.data) if self.settings.expert.data else self.out / "expert"

    @property
    def relabel(self) -> RelabelSettings:
        return build(RelabelSettings, flatten(self.settings), SECTION)

    def recorded_settings(self) -> dict[str, Any]:
        """The settings as the state file and policy.json record them (nested)."""
        return asdict(self.settings)


def load_plan(path: str | None, overrides: list[str], flags: dict[str, Any], *, check_state: bool = True) -> Plan:
    """Every setting and every stage's config checked (one-line ConfigError), nothing done;
    `check_state`: also that OUT holds no loop of other settings (a caller that checks the
    settings before it adds the last overrides of a loop skips it)."""
    from pipeline.config import load_config as load_generate

    values = resolve(SCHEMA, path=path, kind="dagger", overrides=overrides, renamed=RENAMED,
                     flags={key: (f"--{key}", value) for key, value in flags.items()})
    settings: DaggerSettings = build(DaggerSettings, values)
    out = Path(settings.out)
    problem = output_folder_problem(out, values.origin("out"), STATE)
    if problem:
        raise ConfigError(problem)
    init = _init_checkpoint_path(values) if settings.init.checkpoint is not None else None
    if settings.relabel.share is not None and settings.round.mode != "aggregate":
        raise values.error("relabel.share", "applies to round.mode aggregate (a share of batches beside the expert data)")
    if settings.round.window > 1 and settings.round.mode != "fine_tune":
        raise values.error("round.window", "applies to round.mode fine_tune (aggregate fits on every dataset)")
    # The stage's own settings, then those the loop decides (named by the loop's keys), which win.
    workers = Assignment("workers", settings.workers, values.origin("workers"))
    expert = None
    if settings.expert.data:
        _check_dataset(values, "expert.data")
    elif settings.needs_expert:  # else round 0 is the given policy and every round fine-tunes
        expert, _ = load_generate(settings.expert.config, None, [
            *values.assignments("expert.settings"), workers,
            Assignment("out", str(out / "expert"), values.origin("out"))])
    relabel, _ = load_generate(settings.relabel.config or settings.expert.config, None, [
        *values.assignments("relabel.settings"), workers,
        Assignment("instances", settings.relabel.instances, values.origin("relabel.instances")),
        Assignment("out", str(out / "round_1" / "relabel"), values.origin("out"))])
    init_sha256 = _file_sha256(init) if init else None
    plan = Plan(settings, out, expert, relabel, _train_config_path(values),
                tuple(values.assignments("train.settings")), tuple(values.assignments("round.settings")), init,
                init_sha256, identity="")
    for k in range(settings.rounds + 1):  # every fit's config, with placeholder data
        fit_config(plan, k, ["data/placeholder"], None)
    plan = dataclasses.replace(plan, identity=identity(flatten(settings), init_sha256))  # of checked settings
    if check_state:
        _check_state(plan)
    return plan


def _check_dataset(values: Values, key: str) -> None:
    from storage import Manifest, ManifestError

    try:
        Manifest.load(values[key])
    except (ManifestError, OSError) as error:
        raise values.error(key, f"not a dataset ({error})") from None


def _init_checkpoint_path(values: Values) -> Path:
    from training import checkpoint_file

    path = checkpoint_file(values["init.checkpoint"])
    if not path.is_file():
        raise values.error("init.checkpoint", f"{path}: no such checkpoint")
    return path


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _train_config_path(values: Values) -> Path:
    """`train.config`: a file, or a packaged training config (`quick`, `configs/train/quick.yaml`)."""
    try:
        return config_file(values["train.config"], "train")
    except ConfigError as error:
        raise values.error("train.config", str(error)) from None


def fit_config(plan: Plan, k: int, data: list[str], init_from: str | None) -> FitConfig:
    """The `training fit` settings of round k."""
    from training import load_settings

    settings = plan.settings
    steps = settings.train.steps if k == 0 else settings.round.steps
    every = max(1, steps // settings.select.candidates)
    overrides = [*plan.train_settings, *(plan.round_settings if k > 0 else ()), f"checkpoint.every_n_steps={every}",
                 f"seed={settings.seed + k}", "name=fit"]
    if settings.threads:
        overrides.append(f"trainer.threads={settings.threads}")
    flags = {"data": ",".join(data), "run_dir": str(plan.round_dir(k)), "max_steps": steps, "init_from": init_from}
    return load_settings(plan.train_config, overrides, flags)


def _check_state(plan: Plan) -> None:
    state = read_state(plan.out)
    if state is not None and not resumes(state, plan.identity, plan.init_sha256):
        raise ConfigError(f"{plan.out} holds a DAgger loop of another config ({state.get('identity')}); choose a "
                          "new --out, or re-run with the settings it was started with")
    if state is None and plan.out.exists() and any(plan.out.iterdir()):
        raise ConfigError(f"{plan.out} is not empty and holds no DAgger loop; choose a new --out")
