"""The old import path that pipeline/dagger.py still uses: `plan_fit`, `run_fit` and
`finished_run` over the nested dicts of `training.config.load_config`. Delete it when dagger
calls the `training.fit()` function; while this module is imported, `training.fit` names it,
not that function."""

from __future__ import annotations

from typing import Any

from training.config import FitConfig
from training.fitting import FitError, FitPlan, finished_run, run_fit
from training.fitting import plan_fit as plan_settings

__all__ = ["FitError", "FitPlan", "finished_run", "plan_fit", "run_fit"]


def plan_fit(config: dict[str, Any] | FitConfig, resume: str | None) -> FitPlan:
    return plan_settings(config if isinstance(config, FitConfig) else FitConfig.from_dict(config), resume)
